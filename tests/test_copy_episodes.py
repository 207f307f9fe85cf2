"""BatchSimulator.copy_episodes: a copied episode is the original, bit for bit, from then on."""

import numpy as np
import pytest

from etc_marl.core.simulator import BatchSimulator
from etc_marl.scenario.families import family


def _run(sim, rng_seed, slots):
    """Step ``sim`` ``slots`` times with pseudo-random decisions; the trajectory of P and messages."""
    rng = np.random.default_rng(rng_seed)
    out = []
    for _ in range(slots):
        bc = rng.random((sim.B, sim.N)) < 0.2
        sim.step(bc, active=~sim.episode_done)
        out.append((sim.X.copy(), sim.P.copy(), sim.messages.copy(), sim.sides.copy()))
    return out


@pytest.mark.parametrize("preset", ["di-formation", "ss-formation", "di-tracking"])
def test_copy_then_step_equals_original(preset):
    a = BatchSimulator(preset, num_episodes=3)
    a.reset(seed=11)
    _run(a, 0, 70)  # past one perturbation chunk (64 slots), so the copy takes a stream mid-chunk
    b = BatchSimulator(preset, num_episodes=4)
    b.reset(seed=99)
    b.copy_episodes([3, 0], a, [1, 2])
    ra = _run(a, 5, 40)
    # b's rows 3, 0 get the decisions a's rows 1, 2 get: draw them the same way and reorder
    rng = np.random.default_rng(5)
    for k in range(40):
        bc_a = rng.random((a.B, a.N)) < 0.2
        bc = np.zeros((b.B, b.N), dtype=bool)
        bc[3], bc[0] = bc_a[1], bc_a[2]
        b.step(bc, active=~b.episode_done)
        X, P, m, sides = ra[k]
        np.testing.assert_array_equal(b.X[[3, 0]], X[[1, 2]])
        np.testing.assert_array_equal(b.P[[3, 0]], P[[1, 2]])
        np.testing.assert_array_equal(b.messages[[3, 0]], m[[1, 2]])
        np.testing.assert_array_equal(b.sides[[3, 0]], sides[[1, 2]])


def test_copy_mixed_missions_within_one_simulator():
    fam = family("di-formation-family")
    draws = [sc for sc in fam.draws(range(40)) if sc.N == 6][:3]
    sim = BatchSimulator(draws)
    sim.reset(seed=[4, 5, 6])
    _run(sim, 1, 10)
    sim.copy_episodes([0], sim, [2])
    assert sim.scenarios[0] is sim.scenarios[2] and sim.seeds[0] == sim.seeds[2]
    bc = np.zeros((3, 6), dtype=bool)
    for _ in range(30):
        sim.step(bc, active=~sim.episode_done)
        np.testing.assert_array_equal(sim.X[0], sim.X[2])


def test_every_episode_array_is_copied():
    """A per-episode array added to the simulator must be copied (or declared not episode state)."""
    sim = BatchSimulator("di-formation", num_episodes=5)
    sim.reset(seed=0)
    listed = set(sim._EPISODE_ARRAYS) | set(sim._NOT_EPISODE_STATE)
    rows = {k for k, v in vars(sim).items() if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == sim.B}
    assert rows - listed == set(), "per-episode arrays copy_episodes does not copy"


def test_copy_errors_name_the_argument():
    a = BatchSimulator("di-formation", num_episodes=2)
    a.reset(seed=0)
    with pytest.raises(ValueError, match="dst: got 1 episodes"):
        a.copy_episodes([0], a, [0, 1])
    with pytest.raises(ValueError, match=r"src: got \[5\]"):
        a.copy_episodes([0], a, [5])
    ship = BatchSimulator("ss-formation")
    ship.reset(seed=0)
    with pytest.raises(ValueError, match="source"):
        a.copy_episodes([0], ship, [0])
    fresh = BatchSimulator("di-formation", num_episodes=2)
    with pytest.raises(RuntimeError, match="never reset"):
        a.copy_episodes([0], fresh, [0])
