"""One BatchSimulator batch of different missions (D32): episodes of different scenarios of one system — starts,
velocities, offsets, K (weights and graph), horizon, D_max, mismatch — equal the same scenarios run one at a
time, bit for bit; what a batch must share is refused by name; the per-episode views and group_by_team."""

import numpy as np
import pytest

from etc_marl import BatchSimulator, ScenarioError, preset
from etc_marl.core.formation import Graph, Graphs
from etc_marl.core.simulator import check_same_system, group_by_team
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family


def team_family(name: str, N: int) -> Family:
    """A built-in family with the team size fixed to N (the other fields still drawn)."""
    spec = family(name).to_dict()
    spec["formation"]["polygon"]["N"] = N
    return Family(spec, name=f"{name}-N{N}")


def missions(name: str, N: int, count: int, horizons=(0.2, 0.3, 0.45)) -> list:
    """``count`` draws of the family at team size N, with short horizons (cycled) so the test runs quickly."""
    fam = team_family(name, N)
    return [fam.draw(s).replace(T=horizons[s % len(horizons)]) for s in range(count)]


def run(sim: BatchSimulator, seed, **reset) -> tuple[np.ndarray, np.ndarray]:
    """Theorem 1's trigger to the end of every episode: P [S, B] (held after an episode's end) and messages."""
    sim.reset(seed, **reset)
    P = [sim.P.copy()]
    while not sim.done:
        sim.step(sim.trigger())
        P.append(sim.P.copy())
    return np.array(P), sim.messages.copy()


def single(sc, seed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    one = BatchSimulator(sc, 1, parallel=False)
    P, msgs = run(one, [seed])
    return P[:, 0], msgs[0], one.X[0].copy()


def assert_equals_singles(sim, scs, seeds, P, msgs):
    for b, (sc, s) in enumerate(zip(scs, seeds, strict=True)):
        P1, m1, X1 = single(sc, s)
        S = len(P1)
        assert np.array_equal(P[:S, b], P1), f"episode {b}: P differs from its scenario run alone"
        assert np.all(P[S:, b] == P1[-1])  # a finished episode is held
        assert np.array_equal(msgs[b], m1)
        assert np.array_equal(sim.X[b], X1)


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("name", ["di-formation-family", "ss-formation-family"])
def test_mixed_batch_equals_its_scenarios_run_alone(name, parallel):
    scs = missions(name, 6, 6)
    # the batch really is mixed: graphs of different structure, horizons, D_max, starts
    assert len({int(np.count_nonzero(sc.array("K"))) for sc in scs}) > 1
    assert len({sc.T for sc in scs}) == 3 and len({sc.perturbation.dmax for sc in scs}) == 6
    assert len({sc.initial_positions for sc in scs}) == 6
    if name.startswith("ss"):  # and mismatch levels (θ̄(0) drawn per episode, none at level 0)
        scs = [sc.replace(mismatch=m) for sc, m in zip(scs, [0.1, 0.0, 0.3, 0.1, 0.2, 0.05], strict=True)]
    sim = BatchSimulator(scs, parallel=parallel)
    assert sim.B == 6 and sim.parallel == parallel
    seeds = [3, 17, 4, 4, 100, 9]
    P, msgs = run(sim, seeds)
    np.testing.assert_array_equal(sim.episode_num_slots, [round(sc.T / sc.dt) for sc in scs])
    assert_equals_singles(sim, scs, seeds, P, msgs)


def test_offsets_velocities_and_weights_differ_per_episode():
    """Same graph structure, other weights, offsets and initial velocities: each episode reads its own."""
    base = preset("di-formation").replace(T=0.3)
    K = base.array("K")
    scs = [
        base,
        base.replace(K=(K * 2.0).tolist()),
        base.replace(offsets=(base.array("offsets") * 1.5).tolist(), initial_velocities=[[0.5, -0.2]] * 6),
    ]
    sim = BatchSimulator(scs)
    np.testing.assert_array_equal(sim.alpha_M, [Graph.from_K(sc.array("K")).alpha_M for sc in scs])
    P, msgs = run(sim, 5)
    assert len({P[-1, b] for b in range(3)}) == 3
    assert_equals_singles(sim, scs, [5, 6, 7], P, msgs)


@pytest.mark.parametrize("parallel", [False, True])
def test_reset_installs_new_missions_while_others_run(parallel):
    """reset(episodes, scenarios): the restarted episodes take new missions (a wider graph included), the
    others go on untouched, and every episode still equals its scenario run alone."""
    ring = preset("di-formation").replace(T=0.4, K=_ring(6, 0.185).tolist())
    scs = missions("di-formation-family", 6, 4)
    sim = BatchSimulator([ring] * 4, parallel=parallel)
    assert sim.graphs.width == 6
    sim.reset([1, 2, 3, 4])
    for _ in range(10):
        sim.step(sim.trigger())
    complete = ring.replace(K=(0.1 * (1.0 - np.eye(6))).tolist(), T=0.3)  # 15 edges: the rows must widen
    new = [scs[0], complete]
    sim.reset([50, 60], episodes=[1, 3], scenarios=new)
    assert sim.graphs.width >= 15
    assert sim.scenarios == (ring, scs[0], ring, complete)
    P = [sim.P.copy()]
    while not sim.done:
        sim.step(sim.trigger(), active=~sim.episode_done)
        P.append(sim.P.copy())
    P = np.array(P)
    for b, sc, seed in ((1, scs[0], 50), (3, complete, 60)):
        P1, m1, X1 = single(sc, seed)
        assert np.array_equal(P[: len(P1), b], P1)
        assert np.array_equal(sim.messages[b], m1) and np.array_equal(sim.X[b], X1)
    for b, seed in ((0, 1), (2, 3)):  # never restarted: as if alone from their first reset
        _, m1, X1 = single(ring, seed)
        assert np.array_equal(sim.messages[b], m1) and np.array_equal(sim.X[b], X1)
    # the default of a later reset: every episode restarts its own mission
    P2, msgs2 = run(sim, [7, 8, 9, 10])
    assert_equals_singles(sim, [ring, scs[0], ring, complete], [7, 8, 9, 10], P2, msgs2)


def test_one_scenario_for_all_reset_episodes():
    scs = missions("di-formation-family", 6, 3)
    sim = BatchSimulator(preset("di-formation").replace(T=0.2), 3)
    sim.reset(0, scenarios=scs[1])
    assert sim.scenarios == (scs[1],) * 3 and sim.scenario is scs[1]
    assert sim.num_slots == scs[1].num_slots


def test_single_valued_views_answer_only_for_one_scenario():
    scs = missions("di-formation-family", 6, 3)
    sim = BatchSimulator(scs)
    for attr, hint in (
        ("scenario", "scenarios"),
        ("offsets", "episode_offsets"),
        ("graph", "graphs"),
        ("bound", "bounds"),
        ("num_slots", "episode_num_slots"),
    ):
        with pytest.raises(RuntimeError, match=hint):
            getattr(sim, attr)
    assert sim.episode_offsets.shape == (3, 6, 2) and not sim.episode_offsets.flags.writeable
    assert [b.xi for b in sim.bounds] == [BatchSimulator(sc).bound.xi for sc in scs]
    # equal scenarios (not the same object) make a one-scenario batch again
    twins = [scs[0].replace(name="a").replace(name=scs[0].name) for _ in range(3)]
    sim.reset(0, scenarios=twins)
    assert sim.scenario == scs[0] and sim.num_slots == scs[0].num_slots
    np.testing.assert_array_equal(sim.offsets, scs[0].array("offsets"))
    assert sim.graph.num_edges == Graph.from_K(scs[0].array("K")).num_edges


def test_list_sugar_and_num_episodes():
    scs = missions("di-formation-family", 6, 2)
    assert BatchSimulator(scs).B == 2
    assert BatchSimulator(scs, num_episodes=2).B == 2
    with pytest.raises(ValueError, match="num_episodes"):
        BatchSimulator(scs, num_episodes=3)
    with pytest.raises(ValueError, match="empty"):
        BatchSimulator([])
    assert BatchSimulator("di-formation").B == 1


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"gains.gamma": 0.1}, "gains.gamma"),
        ({"dt": 0.02}, "dt"),
        ({"substeps": 8}, "substeps"),
        ({"estimator": "accurate"}, "estimator"),
        ({"trigger.eta": 3.0}, "trigger.eta"),
    ],
)
def test_a_different_system_is_refused_by_field_with_both_values(change, field):
    base = preset("di-formation").replace(T=0.2)
    other = base.replace(**change)
    (value,) = change.values()
    with pytest.raises(ScenarioError, match=rf"scenario\[1\]\.{field}'") as err:
        BatchSimulator([base, other])
    assert err.value.value == value and repr(_get(base, field)) in err.value.expected
    sim = BatchSimulator(base, 2)
    with pytest.raises(ScenarioError, match=rf"scenarios\[0\]\.{field}'"):
        sim.reset(0, scenarios=[other, base])
    with pytest.raises(ScenarioError, match=rf"scenarios\.{field}'"):
        sim.reset(0, scenarios=other)


def test_team_size_model_and_reference_must_agree():
    base = preset("di-formation").replace(T=0.2)
    seven = team_family("di-formation-family", 7).draw(0)
    with pytest.raises(ScenarioError, match=r"scenario\[1\]\.N'.*got 7.*expected 6.*group_by_team"):
        BatchSimulator([base, seven])
    with pytest.raises(ScenarioError, match=r"\.model'"):
        check_same_system(base, preset("ss-formation"))
    tracking = preset("di-tracking")
    with pytest.raises(ScenarioError, match=r"scenario\.reference\.mode'.*got 'position'.*expected 'velocity'"):
        check_same_system(tracking, tracking.replace(**{"reference.mode": "position"}))
    with pytest.raises(ScenarioError, match=r"scenario\.gains\.k0'"):  # formation only against tracking
        check_same_system(base, tracking)
    # what may differ passes: T, D_max, starts, K, offsets, mismatch, name
    check_same_system(base, base.replace(T=1.0, mismatch=0.2, name="x", **{"perturbation.dmax": 1.0}))


def test_reset_scenarios_argument_errors():
    scs = missions("di-formation-family", 6, 3)
    sim = BatchSimulator(scs)
    with pytest.raises(ValueError, match="scenarios: got 2, expected 3"):
        sim.reset(0, scenarios=scs[:2])
    with pytest.raises(ValueError, match="scenarios: got 2, expected 1"):
        sim.reset(0, episodes=[1], scenarios=scs[:2])
    with pytest.raises(ValueError, match="increasing"):
        sim.reset(0, episodes=[2, 0], scenarios=scs[:2])
    with pytest.raises(ValueError, match="scenarios: got int"):
        sim.reset(0, scenarios=3)
    assert sim.scenarios == tuple(scs)  # the refused calls installed nothing


def test_group_by_team():
    fam = family("di-formation-family")
    scs = fam.draws(range(30))
    groups = group_by_team(scs)
    assert list(groups) == sorted(groups) and sorted(j for g in groups.values() for j in g) == list(range(30))
    for N, idx in groups.items():
        assert idx == sorted(idx) and all(scs[j].N == N for j in idx)
        BatchSimulator([scs[j] for j in idx])  # each group is one batch


def test_graphs_rows_equal_graph_from_K():
    """The batch's padded graphs hold, entry for entry, each episode's Graph.from_K (and widen on demand)."""
    rng = np.random.default_rng(1)
    Ks = []
    for _ in range(12):
        A = np.triu(rng.random((9, 9)) < 0.35, 1)
        A[np.arange(8), np.arange(1, 9)] = True  # a path: connected
        W = np.triu(rng.uniform(1e-3, 3.0, (9, 9)), 1)
        Ks.append((A | A.T) * (W + W.T))
    K = np.array(Ks)
    graphs = Graphs.from_K(K)
    for b in range(len(K)):
        one, row = Graph.from_K(K[b]), graphs.episode(b)
        for f in Graph._fields:
            assert np.array_equal(getattr(one, f), getattr(row, f)), f
    narrow = Graphs.from_K(np.array([_ring(9, 0.2)] * 3))
    wide = narrow.put(np.array([2]), Graphs.from_K(K[:1]))
    assert wide is not narrow and wide.width > narrow.width
    for b, Kb in ((0, _ring(9, 0.2)), (2, K[0])):
        for f in Graph._fields:
            assert np.array_equal(getattr(wide.episode(b), f), getattr(Graph.from_K(Kb), f))


def _ring(N: int, w: float) -> np.ndarray:
    K = np.zeros((N, N))
    i = np.arange(N)
    K[i, (i + 1) % N] = K[(i + 1) % N, i] = w
    return K


def _get(sc, dotted: str):
    value = sc
    for part in dotted.split("."):
        value = getattr(value, part)
    return value
