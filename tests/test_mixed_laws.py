"""Episodes of one batch with different perturbation laws and different manoeuvres (D36): a batch of iid, gusts
and OU episodes (each its own parameters and per-agent levels) and a batch of different drawn manoeuvres
equal the same episodes run one at a time, bit for bit; what stays shared (the reference's mode, the
perturbation's frame) is refused by name."""

import numpy as np
import pytest

from etc_marl import BatchSimulator, ScenarioError, preset
from etc_marl.analysis.family_compare import batches
from etc_marl.core.simulator import check_same_system, system_key
from etc_marl.envs.core import FormationBatch
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family


def team_family(name: str, N: int) -> Family:
    spec = family(name).to_dict()
    spec["formation"]["polygon"]["N"] = N
    return Family(spec, name=f"{name}-N{N}")


def run(sim: BatchSimulator, seeds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Theorem 1's trigger to every episode's end: P and ‖ε₀‖ [S, B] (held after an episode's end), messages."""
    sim.reset(seeds)
    P, E = [sim.P.copy()], [sim.eps0.copy()]
    while not sim.done:
        sim.step(sim.trigger())
        P.append(sim.P.copy())
        E.append(sim.eps0.copy())
    return np.array(P), np.array(E), sim.messages.copy()


def assert_equals_singles(scs, seeds, parallel):
    sim = BatchSimulator(scs, parallel=parallel)
    P, E, msgs = run(sim, seeds)
    for b, (sc, s) in enumerate(zip(scs, seeds, strict=True)):
        one = BatchSimulator(sc, 1, parallel=False)
        P1, E1, m1 = run(one, [s])
        S = len(P1)
        assert np.array_equal(P[:S, b], P1[:, 0]), f"episode {b}: P differs from its scenario run alone"
        assert np.array_equal(E[:S, b], E1[:, 0]), f"episode {b}: ‖ε₀‖ differs"
        assert np.array_equal(msgs[b], m1[0]) and np.array_equal(sim.X[b], one.X[0])
        assert np.array_equal(sim.dmax[b], one.dmax[0])
    return sim


def gust_mix() -> list:
    """Draws of di-gusts (each its own calm, gust, calm level), an iid and an OU episode, and per-agent levels."""
    gusts = [sc.replace(T=0.9) for sc in team_family("di-gusts", 5).draws(range(4))]
    assert len({(sc.perturbation.calm, sc.perturbation.gust, sc.perturbation.calm_level) for sc in gusts}) == 4
    base = gusts[0]
    iid = base.replace(**{"perturbation.process": "iid"})
    ou = base.replace(**{"perturbation.process": "ou", "perturbation.tau": 0.3, "perturbation.sigma": 0.8})
    levelled = gusts[1].replace(**{"perturbation.levels": [1.0, 0.2, 0.5, 0.0, 0.9]})
    return [gusts[0], iid, gusts[2], ou, levelled, gusts[3], iid.replace(T=0.5)]


@pytest.mark.parametrize("parallel", [False, True])
def test_a_batch_of_gusts_ou_and_iid_equals_its_episodes_alone(parallel):
    scs = gust_mix()
    sim = assert_equals_singles(scs, [11, 11, 3, 40, 5, 6, 11], parallel)
    # the laws really are per episode: the same seed under iid and gusts gives other perturbations
    assert not np.array_equal(sim._d[0], sim._d[1])
    np.testing.assert_array_equal(sim._process, [1, 0, 1, 2, 1, 1, 0])
    np.testing.assert_array_equal(sim.dmax[4], scs[4].perturbation.dmax * np.array([1.0, 0.2, 0.5, 0.0, 0.9]))


@pytest.mark.parametrize("parallel", [False, True])
def test_a_batch_of_different_manoeuvres_equals_its_episodes_alone(parallel):
    draws = team_family("di-manoeuvre", 4).draws(range(12))
    kinds = [sc.reference.kind for sc in draws]
    assert {"lissajous", "legs"} <= set(kinds)
    scs = [sc.replace(T=0.6) for sc in draws[:6]]
    # a manoeuvre in position mode (its own origin) is a manoeuvre too: same batch
    scs.append(scs[0].replace(**{"reference.mode": "position", "reference.origin": [1.0, -2.0]}))
    assert len({sc.reference for sc in scs}) == len(scs)
    sim = assert_equals_singles(scs, list(range(20, 20 + len(scs))), parallel)
    # the reference each episode tracks is its own: sim.reference() agrees with each one alone
    for b, sc in enumerate(scs):
        one = BatchSimulator(sc, 1)
        one.reset([20 + b])
        while not one.done:
            one.step(one.trigger())
        np.testing.assert_array_equal(sim.reference()[0][b], one.reference()[0][0])


def test_the_reference_mode_and_the_frame_stay_shared():
    tracking = preset("di-tracking")
    manoeuvre = team_family("di-manoeuvre", 6).draw(0)
    with pytest.raises(ScenarioError, match=r"scenario\.reference\.kind'.*expected 'paper'"):
        check_same_system(tracking, manoeuvre)
    with pytest.raises(ScenarioError, match=r"scenario\[1\]\.reference\.kind'"):
        BatchSimulator([tracking.replace(T=0.2), manoeuvre.replace(T=0.2)])
    ship = preset("ss-formation")
    with pytest.raises(ScenarioError, match=r"scenario\.perturbation\.frame'.*got 'body'"):
        check_same_system(ship, ship.replace(**{"perturbation.frame": "body"}))
    # what may now differ passes: the process and its parameters, the levels, a manoeuvre's kind and fields
    base = preset("di-formation")
    check_same_system(base, base.replace(**{"perturbation.process": "ou", "perturbation.levels": [0.5] * 6}))
    legs = manoeuvre.replace(reference={"kind": "legs"})
    check_same_system(manoeuvre.replace(reference={"kind": "lissajous"}), legs)
    assert system_key(legs) == system_key(manoeuvre)


def test_family_compare_batches_the_gusts_and_manoeuvre_draws_by_team_size():
    for name in ("di-gusts", "di-manoeuvre", "ss-gusts"):
        draws = family(name).draws(range(5_000_000, 5_000_040))
        groups = batches(draws)
        assert sorted(draws[g[0]].N for g in groups) == sorted({sc.N for sc in draws}), name  # one batch per N
        for g in groups:  # in order of the reference's kind (the kernel switches kind once per batch)
            kinds = [draws[d].reference.kind for d in g] if name == "di-manoeuvre" else []
            assert kinds == sorted(kinds)
    # a random policy keeps the batches of before D36: one per perturbation law and reference
    draws = family("di-gusts").draws(range(5_000_000, 5_000_010))
    assert batches(draws, by_law=True) == [[d] for d in sorted(range(10), key=lambda d: (draws[d].N, d))]


def test_an_env_batch_takes_a_family_of_drawn_gusts_and_manoeuvres():
    """FormationBatch over a family that draws the perturbation's law or the manoeuvre runs its B episodes in
    one simulator (D36); each episode's tracking errors are those of its own reference."""
    for name in ("di-gusts", "di-manoeuvre"):
        fam = team_family(name, 4)
        core = FormationBatch(fam, 3)
        assert core.mode == "missions"
        core.reset([1, 2, 3])
        if name == "di-manoeuvre":
            errs = core.tracking_errors()
            for b in range(3):
                one = FormationBatch(fam.draw(1 + b), 1)
                one.reset([1 + b])
                np.testing.assert_array_equal(errs[b], one.tracking_errors()[0])


def test_an_env_batch_refuses_a_family_that_may_draw_the_papers_reference():
    """The reference's mode stays shared: a family whose reference may be the paper's circle or a manoeuvre
    cannot run B > 1 episodes in one simulator, and the error names the field."""
    spec = team_family("di-manoeuvre", 4).to_dict()
    spec["reference"] = {"choice": [{"kind": "paper"}, {"kind": "lissajous"}]}
    with pytest.raises(ScenarioError, match=r"'reference'.*fixed value in a batch of 2 episodes"):
        FormationBatch(Family(spec), 2)
    assert FormationBatch(Family(spec), 1).mode == "rebuild"
