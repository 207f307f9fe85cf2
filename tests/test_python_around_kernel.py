"""What the simulator and the observation keep between slots (docs/PERFORMANCE.md, "Python around the kernel"):
the compiled slot function bound once (``BatchSimulator._bound``), the perturbation refill countdown
(``_refill_in``) and :class:`~etc_marl.core.observation.Observer`. Each must follow every change of the batch:
these tests compare against a simulator that goes through numba's dispatcher and checks the refill every slot,
which is what the simulator did before it kept anything."""

import numpy as np
import pytest

from etc_marl.core.observation import Observer, local_observations
from etc_marl.core.simulator import _CHUNK, BatchSimulator
from etc_marl.scenario import preset
from etc_marl.scenario.families import family


class Unbound(BatchSimulator):
    """The reference: every slot through numba's dispatcher, every slot's refill checked."""

    def _advance(self, bc, active):
        self._bound = None
        self._refill_in = 0
        return super()._advance(bc, active)


def _state(sim):
    return (sim.X.copy(), sim.P.copy(), sim.messages.copy(), sim.sides.copy(), sim.slots.copy(), sim._d_pos.copy())


def _assert_same(a, b):
    for x, y in zip(_state(a), _state(b), strict=True):
        np.testing.assert_array_equal(x, y)


def _step_both(a, b, rng, slots, active_p=1.0):
    for _ in range(slots):
        bc = rng.random((a.B, a.N)) < 0.2
        act = ~a.episode_done & (rng.random(a.B) < active_p)
        if not act.any():
            continue
        a.step(bc, active=act)
        b.step(bc, active=act)
        _assert_same(a, b)


def test_the_bound_slot_function_is_the_dispatchers():
    sim = BatchSimulator("di-formation", 2)
    sim.reset(seed=3)
    sim.step(sim.trigger())
    assert sim._bound is not None and sim._bound[0] is sim._kernel  # the fast path is taken
    ref = Unbound("di-formation", 2)
    ref.reset(seed=3)
    ref.step(ref.trigger())
    _assert_same(sim, ref)
    _step_both(sim, ref, np.random.default_rng(0), 30)


def test_a_widened_graph_reaches_the_bound_slot_function():
    """reset(scenarios=...) with denser graphs rebuilds the graphs' tuple: a kept one would hold the old arrays."""
    draws = [sc for sc in family("di-formation-family").draws(range(60)) if sc.N == 6]
    edges = [int(np.count_nonzero(sc.array("K"))) for sc in draws]
    sparse, dense = draws[int(np.argmin(edges))], draws[int(np.argmax(edges))]
    assert min(edges) < max(edges)
    sim, ref = BatchSimulator([sparse, sparse]), Unbound([sparse, sparse])
    for s in (sim, ref):
        s.reset(seed=1)
    rng = np.random.default_rng(1)
    _step_both(sim, ref, rng, 5)
    before = sim._k_graphs
    for s in (sim, ref):
        s.reset(seed=7, episodes=[1], scenarios=[dense])
    assert sim._k_graphs is not before  # widened
    _assert_same(sim, ref)
    _step_both(sim, ref, rng, 20)


def test_the_switch_to_per_edge_estimates_reaches_the_bound_slot_function():
    base = preset("di-formation")
    sim, ref = BatchSimulator(base, 2), Unbound(base, 2)
    for s in (sim, ref):
        s.reset(seed=5)
    rng = np.random.default_rng(2)
    _step_both(sim, ref, rng, 5)
    lossy = base.replace(channel={"kind": "bernoulli", "p_loss": 0.3})
    for s in (sim, ref):
        s.reset(seed=9, episodes=[1], scenarios=lossy)
    assert sim.per_edge
    _step_both(sim, ref, rng, 20)


def test_a_kernel_set_by_hand_is_the_one_that_runs():
    """tests/test_model_kernels.py swaps in the generic kernel by assignment: the bound one must not run instead."""
    from etc_marl.core import kernels as kn

    sim = BatchSimulator("di-formation", 1)
    sim.reset(seed=0)
    sim.step(sim.trigger())
    calls = []

    def counting(*args):
        calls.append(1)
        return kn.slot_serial(*args)

    sim._kernel = counting
    sim.step(sim.trigger())
    sim.step(sim.trigger())
    assert len(calls) == 2


@pytest.mark.parametrize(
    "make",
    [
        lambda bc: np.asfortranarray(bc),
        lambda bc: np.repeat(bc, 2, axis=1)[:, ::2],  # a strided view
        lambda bc: np.broadcast_to(bc[:1], bc.shape) if bc.shape[0] == 1 else bc.copy(),  # read-only
        lambda bc: bc.astype(np.int8),
    ],
)
def test_broadcast_arrays_of_other_layouts_give_the_same_bits(make):
    sim, ref = BatchSimulator("di-formation", 2), Unbound("di-formation", 2)
    for s in (sim, ref):
        s.reset(seed=4)
    rng = np.random.default_rng(3)
    for _ in range(6):
        bc = rng.random((2, sim.N)) < 0.3
        sim.step(make(bc))
        ref.step(bc)
        _assert_same(sim, ref)
        sim.step(bc)  # and back on the fast path
        ref.step(bc)
        _assert_same(sim, ref)


def test_the_refill_countdown_follows_partial_resets_active_masks_and_copies():
    """Over several perturbation chunks (64 slots), with episodes reset one by one mid-chunk, stepped only some
    of the time and copied from another simulator: the same draws as checking every slot."""
    sc = preset("di-formation").replace(T=6.0)
    sim, ref = BatchSimulator(sc, 3), Unbound(sc, 3)
    for s in (sim, ref):
        s.reset(seed=11)
    rng = np.random.default_rng(4)
    _step_both(sim, ref, rng, 70, active_p=0.7)
    for s in (sim, ref):
        s.reset(seed=20, episodes=[2])
    _step_both(sim, ref, rng, 50, active_p=0.8)
    src = BatchSimulator(sc, 1)
    src.reset(seed=30)
    for _ in range(_CHUNK - 2):  # its cursor two slots before the chunk's end
        src.step(src.trigger())
    for s in (sim, ref):
        s.copy_episodes([0], src, [0])
    _step_both(sim, ref, rng, 10)
    assert sim._d_pos.max() < _CHUNK and sim._d_start.max() > _CHUNK  # refilled more than once


def test_done_follows_the_clocks():
    sc = preset("di-formation").replace(T=0.05)
    sim = BatchSimulator(sc, 2)
    sim.reset(seed=0)
    assert not sim.done
    while not sim.done:
        sim.step(sim.trigger())
    assert sim.slots.tolist() == [sim.num_slots] * 2
    sim.reset(seed=1, episodes=[0])
    assert not sim.done


@pytest.mark.parametrize(
    "name, extra, normalization",
    [
        ("di-formation", {}, "symlog"),
        ("di-formation", {}, "none"),
        ("di-tracking", {}, "symlog"),
        ("ss-formation", {}, "symlog"),
        ("di-formation", {"channel": {"kind": "bernoulli", "p_loss": 0.3, "ack": True}}, "symlog"),
    ],
)
def test_the_observer_gives_local_observations(name, extra, normalization):
    sc = preset(name).replace(**extra)
    sim = BatchSimulator(sc, 3)
    sim.reset(seed=2)
    observe = Observer(sim, normalization)
    rng = np.random.default_rng(5)
    for k in range(12):
        want = local_observations(sim, normalization)
        got = observe()
        assert got.dtype == np.float32 and got.tobytes() == want.tobytes()
        wide = np.zeros((sim.B, sim.N, want.shape[2] + 3), dtype=np.float32)
        assert observe(out=wide[:, :, : want.shape[2]]) is not None  # not C-contiguous: the dispatcher's path
        assert wide[:, :, : want.shape[2]].tobytes() == want.tobytes()
        if k == 5:  # new missions for some episodes: offsets, starts and clocks change under the observer
            sim.reset(seed=40, episodes=[0, 2], scenarios=sc.replace(offsets=(np.array(sc.offsets) * 1.5).tolist()))
        else:
            sim.step(rng.random((sim.B, sim.N)) < 0.3)


def test_the_observer_refuses_an_unknown_normalization():
    sim = BatchSimulator("di-formation", 1)
    with pytest.raises(ValueError, match="obs_normalization"):
        Observer(sim, "minmax")


def test_the_environment_observes_its_current_simulator():
    """FormationBatch keeps an Observer: a new simulator (a family's reset binds one) or normalisation gets a new
    one."""
    from etc_marl.envs.core import FormationBatch
    from etc_marl.envs.spaces import clip_observations

    core = FormationBatch("di-formation", 2)
    obs = core.reset([1, 2])
    assert obs.tobytes() == clip_observations(local_observations(core.sim, "symlog"), "symlog").tobytes()
    old = core.sim
    core._bind(preset("di-tracking"))
    core.sim.reset(seed=[3, 4])
    assert core.sim is not old
    want = clip_observations(local_observations(core.sim, "symlog"), "symlog")
    assert core.observations().tobytes() == want.tobytes()
    core.obs_normalization = "none"
    want = clip_observations(local_observations(core.sim, "none"), "none")
    assert core.observations().tobytes() == want.tobytes()
