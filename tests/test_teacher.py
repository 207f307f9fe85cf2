"""The privileged lookahead teacher, DAgger and the evolution strategy: contracts and determinism."""

import json

import numpy as np
import pytest

from etc_marl.analysis.episodes import run
from etc_marl.analysis.family_compare import run_draws
from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.baselines.teacher import LookaheadTeacher, agent_potentials
from etc_marl.core.simulator import BatchSimulator
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family


def small_family(T=0.4, N=(4, 5)) -> Family:
    """di-formation-family with short horizons and small teams (cheap enough for tests)."""
    d = family("di-formation-family").to_dict()
    d["T"] = T
    d["formation"] = {"polygon": {"N": list(N), "side": 2.0}}
    d["name"] = "small-di"
    return Family.from_dict(d)


def test_agent_potentials_add_up_to_P():
    draws = [sc for sc in family("di-formation-family").draws(range(30)) if sc.N == 7][:3]
    sim = BatchSimulator(draws)
    sim.reset(seed=[1, 2, 3])
    sim.step(np.zeros((3, 7), dtype=bool))
    Pi = agent_potentials(sim)
    assert Pi.shape == (3, 7) and np.all(Pi >= 0)
    np.testing.assert_allclose(Pi.sum(axis=1), sim.P, rtol=1e-12)


def test_teacher_gain_is_the_lookahead_it_claims():
    """gain_i = 1 − J_i/J_0, recomputed by hand from two explicit copies of the episode."""
    sim = BatchSimulator("di-formation", num_episodes=1)
    sim.reset(seed=3)
    for _ in range(15):
        sim.step(np.zeros((1, 6), dtype=bool))
    before = (sim.slots.copy(), sim.X.copy())
    t = LookaheadTeacher(0.01, horizon=7, continuation="never")
    t.bind(sim)
    t.reset(1, sim.scenario, 3)
    gain = t.gains()
    for i in (0, 4):
        J = []
        for who in (None, i):
            c = BatchSimulator("di-formation", num_episodes=1)
            c.reset(seed=0)
            c.copy_episodes([0], sim, [0])
            total = 0.0
            for h in range(7):
                bc = np.zeros((1, 6), dtype=bool)
                if h == 0 and who is not None:
                    bc[0, who] = True
                c.step(bc)
                total += c.P[0]
            J.append(total)
        assert gain[0, i] == pytest.approx(1.0 - J[1] / J[0], rel=1e-12, abs=1e-15)
    # deciding did not move the episode itself
    np.testing.assert_array_equal(sim.slots, before[0])
    np.testing.assert_array_equal(sim.X, before[1])


def test_teacher_is_deterministic_and_trades_messages_for_error():
    seeds = [1_000_000, 1_000_001]
    a = run(LookaheadTeacher(0.01, 20, "never"), "di-formation", seeds)
    b = run(LookaheadTeacher(0.01, 20, "never"), "di-formation", seeds)
    assert [r.messages for r in a] == [r.messages for r in b]
    assert [r.P_T for r in a] == [r.P_T for r in b]
    cheap = run(LookaheadTeacher(0.1, 20, "never"), "di-formation", seeds)
    assert sum(r.messages for r in cheap) < sum(r.messages for r in a)  # a larger κ sends fewer messages
    never = run("never", "di-formation", seeds)
    assert all(r.P_T < n.P_T for r, n in zip(a, never, strict=True))  # and its messages are worth sending


def test_teacher_runs_over_mixed_draws_like_one_at_a_time():
    fam = small_family()
    scs = [sc for sc in fam.draws(range(20)) if sc.N == 4][:3]
    seeds = [7, 8, 9]
    batched = run_draws(LookaheadTeacher(0.01, 10, "never"), scs, seeds)
    single = run_draws(LookaheadTeacher(0.01, 10, "never"), scs, seeds, batch="loop")
    assert [r.messages for r in batched] == [r.messages for r in single]
    assert [r.P_T for r in batched] == [r.P_T for r in single]


def test_teacher_refuses_to_run_unbound_and_bad_arguments():
    t = LookaheadTeacher()
    with pytest.raises(RuntimeError, match="privileged: bind"):
        t.reset(1, family("di-formation-family").draw(0), 0)
    for kw, match in (
        ({"kappa": 1.0}, "kappa: got 1.0"),
        ({"kappa": -0.1}, "kappa"),
        ({"horizon": 0}, "horizon: got 0"),
        ({"continuation": "sometimes"}, "continuation: got 'sometimes'"),
        ({"cost": "global"}, "cost: got 'global'"),
    ):
        with pytest.raises(ValueError, match=match):
            LookaheadTeacher(**kw)


def test_evolution_is_deterministic_resumes_and_runs_on_another_N(tmp_path):
    from etc_marl.learning.evolution import EvolutionConfig, evolve

    fam = small_family(T=0.3)
    cfg = EvolutionConfig(generations=2, population=2, draws=2, validate_every=1, validation_draws=2, hidden=(4,))
    p1 = evolve(fam, tmp_path / "a", cfg, log=None)
    p2 = evolve(fam, tmp_path / "b", EvolutionConfig(**{**cfg.__dict__, "generations": 1}), log=None)
    p2 = evolve(fam, tmp_path / "b", EvolutionConfig(**{**cfg.__dict__}), log=None)  # resumes from generation 1
    for (W1, b1), (W2, b2) in zip(p1.layers, p2.layers, strict=True):
        np.testing.assert_array_equal(W1, W2)
        np.testing.assert_array_equal(b1, b2)
    meta = json.loads((tmp_path / "a" / "policy.json").read_text())
    assert meta["recipe"] == "evolution" and meta["scenario"] == "small-di"
    # trained on N in {4, 5}; runs on a team of 9 (the local observation does not depend on N)
    big = small_family(T=0.3, N=(9, 9)).draw(0)
    rec = run_draws(LearnedPolicy(tmp_path / "a" / "policy.npz"), [big], [5])[0]
    assert rec.messages >= big.N and np.isfinite(rec.P_T)
    with pytest.raises(ValueError, match="another family or config"):
        evolve(fam, tmp_path / "a", EvolutionConfig(**{**cfg.__dict__, "alpha": 1.0}), log=None)


def test_evolution_config_errors_name_the_field():
    from etc_marl.learning.evolution import EvolutionConfig

    for kw, match in (({"population": 0}, "population: got 0"), ({"sigma": -1.0}, "sigma: got -1.0")):
        with pytest.raises(ValueError, match=match):
            EvolutionConfig(**kw)


def test_dagger_is_deterministic_and_numpy_student_equals_torch(tmp_path):
    torch = pytest.importorskip("torch")
    from etc_marl.learning.dagger import DaggerConfig, distil

    fam = small_family(T=0.3)
    cfg = DaggerConfig(iterations=2, draws=2, horizon=5, epochs=2, hidden=(8,))
    a = distil(fam, tmp_path / "a", cfg, log=None)
    b = distil(fam, tmp_path / "b", cfg, log=None)
    for (W1, b1), (W2, b2) in zip(a.layers, b.layers, strict=True):
        np.testing.assert_array_equal(W1, W2)
        np.testing.assert_array_equal(b1, b2)
    # the exported numpy actor against the same weights in torch
    x = np.random.default_rng(0).normal(size=(50, a.layers[0][0].shape[1]))
    h = torch.from_numpy(x)
    for W, bias in a.layers[:-1]:
        h = torch.tanh(h @ torch.from_numpy(W).T + torch.from_numpy(bias))
    W, bias = a.layers[-1]
    logits = (h @ torch.from_numpy(W).T + torch.from_numpy(bias)).numpy()
    np.testing.assert_allclose(a.head(x), logits, atol=1e-6)
    assert (
        a.action_mode == "broadcast" and json.loads((tmp_path / "a" / "policy.json").read_text())["recipe"] == "dagger"
    )


def test_family_compare_marks_the_teacher_and_judges_learned_points_against_all_baselines(monkeypatch):
    import etc_marl.analysis.family_compare as fc

    monkeypatch.setattr(fc, "TEACHER_KAPPAS", (0.01,))
    monkeypatch.setattr(fc, "TEACHER_HORIZON", 5)
    res = fc.run_family_compare(small_family(T=0.3), ["analytic", "periodic", "teacher"], 3, progress=False)
    kinds = [s.policy for s in res.summaries]
    assert "teacher" in kinds
    assert "privileged" in fc.table(res)
    j = kinds.index("teacher")
    best = res.verdicts.best[j]  # the cheapest baseline as good on each draw: analytic points may be it
    allowed = {k for k in fc.ALL_BASELINES if k != "teacher"}
    assert all(kinds[b] in allowed for b in best if b >= 0)
    # an analytic point is still measured against the non-event-triggered baselines only
    a = kinds.index("analytic")
    assert all(kinds[b] in fc.BASELINES for b in res.verdicts.best[a] if b >= 0)


def test_periodic_cost_is_the_log_ratio_to_the_periodic_schedule_as_good():
    from etc_marl.learning.evolution import EvolutionConfig, periodic_cost

    # one draw, a synthetic periodic front: messages 10 … 1000, errors falling as messages⁻¹
    m = np.array([10.0, 100.0, 1000.0])
    front = {"messages": m[:, None], "P_T": (100.0 / m)[:, None], "P_tail": (200.0 / m)[:, None]}
    cols = np.array([0])

    def res(messages, pt, ptail):
        return {
            "messages": np.array([[messages]]),
            "P_T": np.array([[pt]]),
            "P_tail": np.array([[ptail]]),
            "diverged": np.array([[False]]),
        }

    # as good as the 100-message schedule with 50 messages: half its messages (up to the 2 % tolerance)
    c = periodic_cost(res(50.0, 1.0, 2.0), front, cols)[0]
    assert c == pytest.approx(np.log(50.0 / (100.0 / 1.02)), rel=1e-9)
    # better than always with 500 messages: measured against always's 1000
    assert periodic_cost(res(500.0, 0.01, 0.02), front, cols)[0] == pytest.approx(np.log(0.5))
    # held at max_error × always's P: 2·log of the excess is added for each of P_T and P_tail
    capped = periodic_cost(res(50.0, 1.0, 2.0), front, cols, max_error=5.0)[0]
    assert capped == pytest.approx(c + 2 * np.log(1.0 / 0.5) + 2 * np.log(2.0 / 1.0), rel=1e-9)
    # cap="mean": the penalty on the geometric mean over the draws (two draws, P_T/(5·always) = 2 and 1/8)
    two = {k: np.concatenate([v, v], axis=1) for k, v in front.items()}
    r2 = {k: np.concatenate([v, v], axis=1) for k, v in res(50.0, 1.0, 2.0).items()}
    r2["P_T"] = np.array([[1.0, 1.0 / 16.0]])
    r2["P_tail"] = np.array([[0.2, 0.2]])
    plain = periodic_cost(r2, two, np.array([0, 0]))[0]
    assert periodic_cost(r2, two, np.array([0, 0]), max_error=5.0, cap="mean")[0] == pytest.approx(plain, rel=1e-9)
    r2["P_T"] = np.array([[1.0, 1.0]])
    on_mean = periodic_cost(r2, two, np.array([0, 0]), max_error=5.0, cap="mean")[0]
    assert on_mean == pytest.approx(periodic_cost(r2, two, np.array([0, 0]))[0] + 2 * np.log(2.0), rel=1e-9)
    with pytest.raises(ValueError, match="cap: got 'each'"):
        EvolutionConfig(cap="each")
    diverged = res(50.0, 1.0, 2.0)
    diverged["diverged"][0, 0] = True
    assert periodic_cost(diverged, front, cols)[0] == np.inf
    with pytest.raises(ValueError, match="max_error: got 0.5"):
        EvolutionConfig(max_error=0.5)
    with pytest.raises(ValueError, match="objective: got 'best'"):
        EvolutionConfig(objective="best")


def test_train_family_cli_runs_the_recipe_and_refuses_a_plain_scenario(tmp_path, capsys):
    pytest.importorskip("torch")
    from etc_marl.cli import main

    fam_file = tmp_path / "small.json"
    fam_file.write_text(json.dumps(small_family(T=0.3).to_dict()))
    out = tmp_path / "run"
    argv = ["train-family", "--scenario", str(fam_file), "--out", str(out), "--horizon", "3"]
    argv += ["--dagger-iterations", "1", "--dagger-draws", "1", "--generations", "1", "--population", "1"]
    assert main([*argv, "--draws", "1", "--pool", "2"]) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["recipe"] == "family: dagger + evolution" and meta["family"] == small_family(T=0.3).to_dict()
    assert (out / "dagger" / "policy.npz").exists() and (out / "evolution" / "progress.jsonl").exists()
    assert "policy written to" in capsys.readouterr().out
    assert main(["train-family", "--scenario", "di-formation", "--out", str(tmp_path / "x")]) == 2
    assert "train-family takes a family" in capsys.readouterr().err


def test_since_rule_is_periodic_on_the_agents_own_clock_and_starts_the_search(tmp_path):
    from etc_marl.baselines import Periodic
    from etc_marl.core.observation import OBS_DIM
    from etc_marl.learning.evolution import EvolutionConfig, evaluate_population, evolve, flatten, since_rule

    fam = small_family(T=0.4)
    seeds = [3, 4]
    scs = fam.draws(seeds)
    for K, hidden in ((3, (6,)), (7, (6, 5))):
        sizes = [OBS_DIM, *hidden, 1]
        w = flatten(since_rule(sizes, K, np.random.default_rng(1)))
        got = evaluate_population(w[None], sizes, scs, seeds)
        want = run_draws(Periodic(K), scs, seeds)
        np.testing.assert_array_equal(got["messages"][0], [r.messages for r in want])
        np.testing.assert_array_equal(got["P_T"][0], [r.P_T for r in want])
    cfg = EvolutionConfig(generations=1, population=1, draws=1, pool=2, validation_draws=1, init_period=4, hidden=(5,))
    pol = evolve(fam, tmp_path / "s", cfg, log=None)
    assert pol.layers[0][0].shape == (5, OBS_DIM)
    with pytest.raises(ValueError, match="init_period: got 1"):
        EvolutionConfig(init_period=1)
    with pytest.raises(ValueError, match="init_period: got 4 beside init"):
        EvolutionConfig(init_period=4, init="x.npz")


def test_eta_mode_search_starts_at_the_analytic_trigger_and_exports_an_eta_policy(tmp_path):
    from etc_marl.baselines import AnalyticTrigger
    from etc_marl.learning.evolution import EvolutionConfig, evaluate_population, evolve, initial_weights

    fam = small_family(T=0.3)
    cfg = EvolutionConfig(
        generations=1, population=1, draws=1, pool=2, validation_draws=1, hidden=(4,), action_mode="eta", init_eta=2.5
    )
    sizes, w = initial_weights(cfg)
    scs, seeds = fam.draws([7, 8]), [7, 8]
    # the start is Theorem 1's condition at η = 2.5 on every draw, bit for bit
    got, want = (
        evaluate_population(w[None], sizes, scs, seeds, cfg.eta_max),
        run_draws(AnalyticTrigger(2.5), scs, seeds),
    )
    np.testing.assert_array_equal(got["messages"][0], [r.messages for r in want])
    np.testing.assert_array_equal(got["P_T"][0], [r.P_T for r in want])
    # one generation later it still loads and runs as an eta-mode LearnedPolicy, sampled or not
    pol = evolve(fam, tmp_path / "e", cfg, log=None)
    assert pol.action_mode == "eta" and pol.eta_max == 10.0
    again = evolve(fam, tmp_path / "e2", cfg, log=None)  # the same seed, the same bits
    for (W1, b1), (W2, b2) in zip(pol.layers, again.layers, strict=True):
        np.testing.assert_array_equal(W1, W2)
        np.testing.assert_array_equal(b1, b2)
    assert np.isfinite(run_draws(LearnedPolicy(pol.path, deterministic=False), scs[:1], seeds[:1])[0].P_T)
    with pytest.raises(ValueError, match="action_mode: got 'both'"):
        EvolutionConfig(action_mode="both")
    with pytest.raises(ValueError, match="init_eta: got 20"):
        EvolutionConfig(action_mode="eta", init_eta=20.0)
    with pytest.raises(ValueError, match="expected 'broadcast' \\(action_mode\\)"):
        evolve(
            fam, tmp_path / "x", EvolutionConfig(**{**cfg.__dict__, "action_mode": "broadcast", "init": str(pol.path)})
        )


def test_baselines_cost_is_the_log_ratio_to_the_cheapest_rule_as_good():
    from etc_marl.learning.evolution import FRONT_KINDS, baseline_fronts, periodic_cost

    # one draw: a periodic front (errors ∝ messages⁻¹) and a relative one twice as good at each budget
    m = np.array([10.0, 100.0, 1000.0])
    front = {
        "messages": np.concatenate([m, m[:2]])[:, None],
        "P_T": np.concatenate([100.0 / m, 50.0 / m[:2]])[:, None],
        "P_tail": np.concatenate([200.0 / m, 100.0 / m[:2]])[:, None],
        "diverged": np.zeros((5, 1), dtype=bool),
        "kind": np.array([0, 0, 0, 1, 1]),
    }
    front["messages"][[2, 3, 4]] = front["messages"][[3, 4, 2]]  # rows in any order; always (1000) last
    for k in ("P_T", "P_tail"):
        front[k][[2, 3, 4]] = front[k][[3, 4, 2]]
    front["kind"] = np.array([0, 0, 1, 1, 0])
    res = {k: np.array([[v]]) for k, v in (("messages", 25.0), ("P_T", 1.0), ("P_tail", 2.0))}
    res["diverged"] = np.array([[False]])
    # periodic alone needs 100/1.02 messages for P_T 1, P_tail 2; the relative rule 50/1.02
    c = periodic_cost(res, front, np.array([0]))[0]
    assert c == pytest.approx(np.log(25.0 / (50.0 / 1.02)), rel=1e-9)
    # a diverged baseline point does not count as as good
    front["diverged"][2:4] = True
    assert periodic_cost(res, front, np.array([0]))[0] == pytest.approx(np.log(25.0 / (100.0 / 1.02)), rel=1e-9)
    # the median over draws (the selection's statistic, select="baselines") against the mean
    two = {k: np.concatenate([v, v], axis=-1) for k, v in front.items() if k != "kind"} | {"kind": front["kind"]}
    r2 = {k: np.array([[25.0, 400.0]]) if k == "messages" else np.concatenate([v, v], axis=1) for k, v in res.items()}
    per = [np.log(25.0 / (100.0 / 1.02)), np.log(400.0 / (100.0 / 1.02))]
    assert periodic_cost(r2, two, np.array([0, 1]))[0] == pytest.approx(np.mean(per), rel=1e-9)
    assert periodic_cost(r2, two, np.array([0, 1]), reduce="median")[0] == pytest.approx(np.median(per), rel=1e-9)
    # the real fronts: every rule's grid on each draw, always last
    fam = small_family(T=0.3)
    got = baseline_fronts(fam.draws([1, 2]), [1, 2])
    assert got["messages"].shape[1] == 2 and got["kind"][-1] == FRONT_KINDS.index("periodic")
    assert set(got["kind"]) == set(range(len(FRONT_KINDS)))
    assert np.all(got["messages"][-1] >= got["messages"].max(axis=0))  # always sends the most


def test_recipe_refines_against_every_rule_from_the_since_rule_and_never_ends_worse_than_its_start(tmp_path):
    from etc_marl.learning.family_recipe import FamilyTrainConfig, train_family

    cfg = FamilyTrainConfig(
        out=str(tmp_path / "r"), init_period=3, refine_generations=1, generations=1, population=1, draws=1, pool=2
    )
    cfg.select, cfg.validation_draws = "baselines", 2  # the kept generation chosen against every rule
    pol = train_family(small_family(T=0.3), cfg, log=None)
    assert not (tmp_path / "r" / "dagger").exists()  # the since-rule start needs no teacher
    rows = [json.loads(line) for line in (tmp_path / "r" / "refine" / "progress.jsonl").read_text().splitlines()]
    assert rows[0]["generation"] == -1  # the refinement's start is validated first
    start_cost = rows[0]["validation_cost"]
    assert pol.meta["validation_cost"] <= start_cost
    assert pol.meta["recipe"] == "family: evolution from the since-rule (period 3) + refinement against every rule"
    assert pol.meta["evolution"]["objective"] == "baselines"
    assert pol.meta["evolution"]["select"] == "baselines" and pol.meta["evolution"]["validation_draws"] == 2
    with pytest.raises(ValueError, match="refine_generations: got -1"):
        FamilyTrainConfig(refine_generations=-1)
