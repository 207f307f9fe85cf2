"""Per-agent heterogeneous θ (D35): ``theta_scale`` scales each agent's true mass and inertia; it is validated
(length N, A4's bounds, Theorem 1's k_M/k_C), written and read by scenario files, drawn per agent by a family,
reaches the kernel (a heavier agent responds slower), and a heterogeneous batch equals its episodes alone."""

import numpy as np
import pytest

from etc_marl import BatchSimulator, ScenarioError, load_scenario, preset
from etc_marl.core.triggering import THETA_BOUND, theta_bounds
from etc_marl.models import MODELS, true_theta
from etc_marl.scenario import Scenario
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family
from etc_marl.scenario.schema import THETA_SCALE_BOUND


def mixed(name: str = "di-formation", scale=(1.0, 1.1, 0.9, 1.05, 0.95, 1.0), **changes) -> Scenario:
    """A preset with a mixed team: its gains' kM, kC and ks left to their defaults for the heaviest agent."""
    d = preset(name).to_dict()
    for key in ("kM", "kC", "ks"):
        d["gains"].pop(key)
    d["theta_scale"] = list(scale)
    return Scenario.from_dict(d).replace(**changes)


def test_the_bound_is_a4s():
    assert THETA_SCALE_BOUND == THETA_BOUND


@pytest.mark.parametrize("model", ["DI", "SS"])
def test_the_true_theta_scales_the_mass_and_inertia_entries_inside_a4s_box(model):
    nominal = MODELS[model].THETA_NOMINAL
    lo, hi = theta_bounds(nominal)
    theta = true_theta(model, [0.9, 1.1, 1.0], 3)
    assert np.all(theta >= lo) and np.all(theta <= hi)  # the extreme factors stay inside A4's box
    mass = list(MODELS[model].MASS_INERTIA)
    rest = [k for k in range(nominal.size) if k not in mass]
    np.testing.assert_array_equal(theta[:, rest], np.broadcast_to(nominal[rest], (3, len(rest))))
    np.testing.assert_array_equal(theta[1, mass], nominal[mass] * 1.1)
    np.testing.assert_array_equal(true_theta(model, None, 3), np.broadcast_to(nominal, (3, nominal.size)))
    if model == "SS":  # C_b is built from M_b's entries: it scales with them
        assert mass == list(range(11))


def test_the_kernel_reads_each_agents_true_theta():
    sc = mixed(T=0.5)
    sim = BatchSimulator(sc, 2)
    np.testing.assert_array_equal(sim._theta_true[1], true_theta("DI", sc.theta_scale, 6))
    assert sim._theta_true[0, 1, 0] == 1.1 and sim._theta_true[0, 2, 0] == 0.9


@pytest.mark.parametrize("model", ["di-formation", "ss-formation"])
def test_a_heavier_agent_responds_slower(model):
    """The same controller (the gains of the heaviest team) and the same broadcasts, no perturbation: after
    three slots every agent of a lighter team moves faster than the nominal team's, and a heavier team's
    slower — the true θ reaches the kernel."""
    N = 6
    base = mixed(model, [1.1] * N, T=0.1, **{"perturbation.dmax": 0.0})
    speed = []
    for s in (0.9, 1.0, 1.1):
        sim = BatchSimulator(base.replace(theta_scale=[s] * N), 1)
        sim.reset(0)
        for _ in range(3):
            sim.step(np.ones((1, N), dtype=bool))
        speed.append(np.linalg.norm(sim.qd[0], axis=-1))
    assert np.all(speed[0] > speed[1]) and np.all(speed[1] > speed[2])


@pytest.mark.parametrize("parallel", [False, True])
def test_a_heterogeneous_batch_equals_its_episodes_alone(parallel):
    fam = family("ss-mixed-team")
    draws = [sc.replace(T=0.3) for sc in fam.draws(range(40)) if sc.N == 5][:4]
    assert len(draws) == 4 and len({sc.theta_scale for sc in draws}) == 4
    draws.append(draws[0].replace(theta_scale=None))  # a nominal team in the same batch
    sim = BatchSimulator(draws, parallel=parallel)
    seeds = [4, 5, 6, 7, 4]
    sim.reset(seeds)
    while not sim.done:
        sim.step(sim.trigger())
    for b, (sc, seed) in enumerate(zip(draws, seeds, strict=True)):
        one = BatchSimulator(sc, 1, parallel=False)
        one.reset([seed])
        while not one.done:
            one.step(one.trigger())
        assert np.array_equal(sim.X[b], one.X[0]) and np.array_equal(sim.messages[b], one.messages[0])
        assert sim.P[b] == one.P[0]
    assert not np.array_equal(sim.X[0], sim.X[4])  # the masses matter


@pytest.mark.parametrize(
    ("scale", "field", "expected"),
    [
        ([1.0] * 5, "theta_scale", "6 factors"),
        ([1.0] * 5 + [1.2], r"theta_scale\[5\]", r"\[0\.9, 1\.1\]"),
        ([0.0] + [1.0] * 5, r"theta_scale\[0\]", r"\[0\.9, 1\.1\]"),
        ([float("nan")] + [1.0] * 5, r"theta_scale\[0\]", "A4"),
        ([True] + [1.0] * 5, r"theta_scale\[0\]", "a number"),
        ("heavy", "theta_scale", "one per agent"),
    ],
)
def test_bad_theta_scale_names_the_field(scale, field, expected):
    with pytest.raises(ScenarioError, match=rf"'{field}'.*{expected}"):
        mixed(scale=scale)


def test_theorem_1s_bounds_follow_the_heaviest_agent():
    sc = mixed()
    assert sc.gains.kM == 1.1 and sc.gains.kC == 0.1  # the DI's drag does not scale with its mass
    assert sc.gains.ks == pytest.approx(1 + sc.gains.kp * 2.1)
    ship = mixed("ss-formation", [1.05] * 6)
    assert ship.gains.kM == pytest.approx(33.8 * 1.05) and ship.gains.kC == pytest.approx(43.96 * 1.05)
    assert mixed(scale=[0.9] * 6).gains.kM == 1.0  # a lighter team keeps the nominal bound
    with pytest.raises(ScenarioError, match=r"'gains\.kM'.*heaviest agent"):
        preset("di-formation").replace(theta_scale=[1.0] * 5 + [1.05])  # the preset's kM = 1 is too small
    preset("di-formation").replace(theta_scale=[1.0] * 5 + [1.05], allow_outside_theorem=True)
    assert preset("di-formation").theta_scale is None  # the default: θ_nominal for every agent (D4)


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_drawn_mixed_team_round_trips_through_a_file(tmp_path, suffix):
    sc = family("ss-mixed-team").draw(5_000_003)
    assert sc.theta_scale is not None and len(sc.theta_scale) == sc.N
    path = tmp_path / f"draw{suffix}"
    sc.save(path)
    back = load_scenario(path)
    assert back == sc and back.theta_scale == sc.theta_scale


def test_a_family_draws_one_factor_per_agent_reproducibly():
    fam = family("ss-mixed-team")
    a, b = fam.draw(11), fam.draw(11)
    assert a == b and len(set(a.theta_scale)) == a.N
    assert all(0.9 <= x <= 1.1 for s in range(30) for x in fam.draw(s).theta_scale)
    assert fam.draw(12).theta_scale != a.theta_scale
    # its missions are ss-formation-family's: the same starts, graph, D_max and T on every seed
    base = family("ss-formation-family").draw(11)
    assert (a.initial_positions, a.K, a.perturbation, a.T) == (
        base.initial_positions,
        base.K,
        base.perturbation,
        base.T,
    )
    # the gains are the heaviest possible ship's on every draw: the draws of one N run in one batch
    assert len({sc.gains for sc in fam.draws(range(20))}) == 1
    # "each" also draws perturbation.levels, and an ill-formed one names its field
    spec = family("di-formation-family").to_dict()
    spec["perturbation"]["levels"] = {"each": {"uniform": [0.5, 1.0]}}
    levels = Family(spec).draw(3).perturbation.levels
    assert len(levels) == Family(spec).draw(3).N and all(0.5 <= x <= 1.0 for x in levels)
    spec["theta_scale"] = {"each": {"uniform": [1.1, 0.9]}}
    with pytest.raises(ScenarioError, match=r"'theta_scale\.each'.*lo <= hi"):
        Family(spec)
