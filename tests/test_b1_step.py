"""The simulator's short ways (docs/PERFORMANCE.md, "B = 1 again"): a batch of one episode reads its one clock as an
int and counts its messages once (``BatchSimulator._single``); a refill that covers every episode fills the
perturbation buffers in place; a reset of every episode writes through slices; the SoA slot keeps its arguments in
one tuple. Each is compared here, bit for bit, against the general path it stands for — a simulator with the short
way switched off, or the gathering written out again — over states, P, ‖ε₀‖, deliveries, messages, clocks,
perturbation cursors and what ``step`` returns, for both models, with and without perturbations, over channels
and per-edge estimates, through autoresets."""

import numpy as np
import pytest

from etc_marl.core import disturbances
from etc_marl.core.simulator import _CHUNK, BatchSimulator
from etc_marl.scenario import preset
from etc_marl.scenario.families import family


class General(BatchSimulator):
    """The reference: B = 1 through the path of any B (np.less for the clocks, np.add.reduce for the messages)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._single = False


def _state(sim):
    arrays = (sim.X, sim.theta_msg, sim.P, sim.eps0, sim.delivered, sim.messages, sim.last_broadcast, sim.sides)
    extra = (sim._ctc, sim.diverged, sim.slots, sim._d_pos, sim._d_start, sim._d, sim._d_state)
    edges = (sim._XE, sim._ch_lost, sim._arrive, sim._ch_acked) if sim.per_edge else ()
    return tuple(a.copy() for a in arrays + extra + edges)


def _assert_same(a, b):
    for x, y in zip(_state(a), _state(b), strict=True):
        np.testing.assert_array_equal(x, y)


def _assert_same_result(r, s):
    assert r.t == s.t and type(r.t) is type(s.t) is float
    for x, y in ((r.P, s.P), (r.eps0, s.eps0), (r.messages, s.messages), (r.diverged, s.diverged)):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)


def _run_both(a, b, rng, slots, p=0.3, autoreset=True):
    """Step both with the same random decisions; when the episode ends, reset both (an autoreset) and go on.
    Returns the furthest perturbation chunk either reached (its first slot)."""
    furthest = 0
    for k in range(slots):
        assert a.done == b.done
        if a.done:
            if not autoreset:
                return
            _assert_same_result(a.reset(seed=100 + k), b.reset(seed=100 + k))
        else:
            bc = rng.random((1, a.N)) < p
            _assert_same_result(a.step(bc), b.step(bc))
        _assert_same(a, b)
        furthest = max(furthest, int(a._d_start[0]))
    return furthest


CASES = {
    "di": preset("di-formation"),
    "di-tracking": preset("di-tracking"),
    "ss": preset("ss-formation"),
    "di-unperturbed": preset("di-formation").replace(perturbation={"dmax": 0.0}),
    "ss-unperturbed": preset("ss-formation").replace(perturbation={"dmax": 0.0}),
    "di-lossy": preset("di-formation").replace(channel={"kind": "bernoulli", "p_loss": 0.3, "ack": True}),
    "ss-delayed": preset("ss-formation").replace(channel={"delay": 2}),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_one_episode_gives_the_general_paths_bits(name):
    """Over 2.5 episodes of T = 1 s (autoresets included, several perturbation chunks)."""
    sc = CASES[name].replace(T=1.0)
    a, b = BatchSimulator(sc, 1), General(sc, 1)
    assert a._single and not b._single
    _assert_same_result(a.reset(seed=7), b.reset(seed=7))
    furthest = _run_both(a, b, np.random.default_rng(0), 250)
    assert a.per_edge == (name in ("di-lossy", "ss-delayed"))
    assert furthest == (0 if sc.perturbation.dmax == 0.0 else 2 * _CHUNK)  # 100 slots an episode: a second chunk


@pytest.mark.parametrize("model", ["di-formation", "ss-formation"])
def test_per_edge_estimates_over_a_perfect_channel(model):
    sc = preset(model).replace(T=0.8)
    a, b = BatchSimulator(sc, 1, per_edge=True), General(sc, 1, per_edge=True)
    a.reset(seed=3)
    b.reset(seed=3)
    _run_both(a, b, np.random.default_rng(1), 120)


def test_theorem_1s_trigger_and_a_divergence():
    """The trigger's own decisions, and an episode that diverges (its slots return at once) and then ends."""
    sc = preset("di-formation").replace(T=1.0)
    a, b = BatchSimulator(sc, 1, bound=5.0), General(sc, 1, bound=5.0)
    for s in (a, b):
        s.reset(seed=2)
    for _ in range(40):
        _assert_same_result(a.step(a.trigger()), b.step(b.trigger()))
        _assert_same(a, b)
    assert a.diverged[0]  # the small bound was left: the rest of the episode is the diverged one's
    while not a.done:
        _assert_same_result(a.step(a.trigger()), b.step(b.trigger()))
    assert b.done
    _assert_same(a, b)


def test_the_clock_and_the_messages_at_b1():
    sc = preset("di-formation").replace(T=0.05)
    sim = BatchSimulator(sc, 1)
    r0 = sim.reset(seed=0)
    assert r0.messages.tolist() == [sim.N] and r0.t == sc.dt  # the t = 0 broadcast, slot 0 integrated
    kept = []
    while not sim.done:
        kept.append(sim.step(np.ones((1, sim.N), dtype=bool)).messages)
    assert sim.slots.tolist() == [sim.num_slots] and len(kept) == sim.num_slots - 1
    assert [m.tolist() for m in kept] == [[sim.N]] * len(kept)  # each its own array, kept as it was
    assert len({id(m) for m in kept}) == len(kept) and all(m.dtype == np.int64 for m in kept)
    with pytest.raises(RuntimeError, match="reached its T"):
        sim.step(sim.trigger())
    assert sim.slots.tolist() == [sim.num_slots]  # nothing moved
    sim.reset(seed=1)
    assert not sim.done
    # an active mask takes the general path, with the same checks
    with pytest.raises(ValueError, match="no active episode"):
        sim.step(sim.trigger(), active=np.zeros(1, dtype=bool))
    sim.step(sim.trigger(), active=np.ones(1, dtype=bool))
    assert sim.slots.tolist() == [2]


def test_b1_refuses_bad_decisions_as_before():
    sim = BatchSimulator("di-formation", 1)
    sim.reset(seed=0)
    with pytest.raises(ValueError, match="broadcast: got shape"):
        sim.step(np.zeros((2, sim.N), dtype=bool))
    with pytest.raises(ValueError, match="expected 0/1 or booleans"):
        sim.step(np.full((1, sim.N), 2))
    sim.step(np.ones((1, sim.N), dtype=np.int8))  # 0/1 integers are accepted
    assert sim.slots.tolist() == [2] and sim._one_active.tolist() == [True]


def test_the_environment_at_b1_sees_the_general_paths_numbers():
    """Formation-v0 (one episode): observations, rewards, flags and infos, autoreset over two episodes."""
    from etc_marl.envs.gym_env import FormationGymEnv

    sc = preset("di-formation").replace(T=0.5)
    envs = [FormationGymEnv(scenario=sc), FormationGymEnv(scenario=sc)]
    envs[1].core.sim._single = False
    rng = np.random.default_rng(5)
    for episode in range(2):
        got = [env.reset(seed=10 + episode) for env in envs]
        np.testing.assert_array_equal(got[0][0], got[1][0])
        while True:
            action = (rng.random(sc.N) < 0.3).astype(np.int8)
            a, b = (env.step(action) for env in envs)
            for x, y in zip(a[:4], b[:4], strict=True):
                np.testing.assert_array_equal(x, y)
            assert a[4].keys() == b[4].keys()
            for key in a[4]:
                np.testing.assert_array_equal(a[4][key], b[4][key])
            if a[2] or a[3]:
                break
    assert envs[0].core.sim._single and not envs[1].core.sim._single  # the same simulators throughout


class Gathering(BatchSimulator):
    """The reference refill: the rows of the episodes that need one gathered, filled and put back (as every refill
    did before a refill of the whole batch went in place)."""

    def _refill_perturbations(self, active):
        pos = self._d_pos
        refill = np.flatnonzero(active & (pos >= _CHUNK))
        state = self._d_state[refill]
        out = np.empty((refill.size, _CHUNK, self.N, self.n))
        disturbances.fill(
            self._process[refill],
            self._d_keys[refill],
            self._d_start[refill],
            self.dmax[refill],
            float(self.dt),
            self._process_params[refill],
            state,
            out,
        )
        self._d[refill] = out
        self._d_state[refill] = state
        self._d_start[refill] += _CHUNK
        pos[refill] = 0


@pytest.mark.parametrize("process", ["iid", "gusts", "ou"])
def test_a_refill_of_the_whole_batch_in_place(process):
    """Three episodes in lockstep (every refill covers the batch), then one reset mid-chunk (refills of some)."""
    laws = {"iid": {}, "gusts": {"process": "gusts"}, "ou": {"process": "ou"}}
    sc = preset("di-formation").replace(T=3.0, perturbation={"dmax": 4.0, **laws[process]})
    a, b = BatchSimulator(sc, 3), Gathering(sc, 3)
    rng = np.random.default_rng(6)
    for s in (a, b):
        s.reset(seed=40)
    for k in range(200):
        if k == 90:
            for s in (a, b):
                s.reset(seed=77, episodes=[1])
        bc = rng.random((3, sc.N)) < 0.2
        a.step(bc, active=~a.episode_done)
        b.step(bc, active=~b.episode_done)
        _assert_same(a, b)
    assert a._d_start.max() > 2 * _CHUNK


def test_a_reset_of_every_episode_is_the_reset_that_names_them():
    """reset() (slices) against reset(episodes=all) (the fancy index of the others), mixed missions, a given dmax and
    given starts, and a copy taken from another simulator in between."""
    draws = [sc for sc in family("di-formation-family").draws(range(40)) if sc.N == 6][:3]
    a, b = BatchSimulator(draws), BatchSimulator(draws)
    a.reset(seed=5)
    b.reset(seed=5, episodes=[0, 1, 2])
    _assert_same(a, b)
    q0 = np.random.default_rng(0).uniform(-3.0, 3.0, (3, 6, 2))
    ra = a.reset(seed=[8, 9, 10], dmax=[0.0, 2.0, 5.0], initial_positions=q0)
    rb = b.reset(seed=[8, 9, 10], episodes=[0, 1, 2], dmax=[0.0, 2.0, 5.0], initial_positions=q0)
    _assert_same_result(ra, rb)
    _assert_same(a, b)
    assert a.seeds == b.seeds and a._all_started and a._perturbed
    rng = np.random.default_rng(2)
    for _ in range(70):
        bc = rng.random((3, 6)) < 0.3
        _assert_same_result(a.step(bc), b.step(bc))
    _assert_same(a, b)
    ss = BatchSimulator(preset("ss-formation"), 2), BatchSimulator(preset("ss-formation"), 2)
    ss[0].reset(seed=3)
    ss[1].reset(seed=3, episodes=[1, 0])
    _assert_same(*ss)


def test_the_soa_slots_kept_arguments_follow_a_wider_graph():
    """A batch on the SoA slot (32 DI episodes) whose every episode takes a denser graph: the kept tuple must hold
    the new graphs' arrays, as a tuple rebuilt every slot does."""
    from etc_marl.core import kernels_soa as soa

    draws = [sc for sc in family("di-formation-family").draws(range(60)) if sc.N == 6]
    edges = [int(np.count_nonzero(sc.array("K"))) for sc in draws]
    sparse, dense = draws[int(np.argmin(edges))], draws[int(np.argmax(edges))]
    B = soa.SOA_MIN_B
    a, b = BatchSimulator(sparse, B, parallel=False), BatchSimulator(sparse, B, parallel=False)
    assert a._soa is not None
    ran = []

    def counting(*args):
        ran.append(soa.slot_serial(*args))
        return ran[-1]

    a._soa = counting
    rng = np.random.default_rng(3)
    for s in (a, b):
        s.reset(seed=1)
    for k in range(30):
        if k == 10:
            for s in (a, b):
                s.reset(seed=2, scenarios=dense)
        b._soa_kept = None  # the reference builds the tuple every slot
        bc = rng.random((B, 6)) < 0.2
        a.step(bc)
        b.step(bc)
        _assert_same(a, b)
    assert a._soa_kept[1] is a._k_graphs
    assert ran == [True] * 32  # every slot (the two resets' too) ran on the SoA slot
