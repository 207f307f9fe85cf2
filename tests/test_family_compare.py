"""Comparisons over scenario families: a family of one is the preset path, ratios to always-broadcast, the
cheapest-baseline-as-good column, held-out draw seeds, resumable files, and what --scenario names."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from etc_marl import ScenarioError, preset, resolve_scenario
from etc_marl.analysis.compare import HELD_OUT_SEED, run_compare
from etc_marl.analysis.evaluation import summarize
from etc_marl.analysis.family_compare import (
    FAMILY_SEED,
    MAX_DRAWS,
    cheapest_as_good,
    draw_seeds,
    family_or_scenario,
    family_rows,
    log_ratio_stats,
    run_draws,
    run_family_compare,
)
from etc_marl.analysis.metrics import EpisodeRecord
from etc_marl.baselines import AnalyticTrigger, DynamicTrigger, Periodic
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family

#: 30 slots, so a whole family comparison takes seconds
SHORT_DI = preset("di-formation").replace(T=0.3)


def small_family_spec() -> dict:
    """di-formation-family on short missions of 3 or 4 agents."""
    d = family("di-formation-family").to_dict()
    d["T"] = {"choice": [0.2, 0.3]}
    d["formation"] = {"polygon": {"N": [3, 4], "side": 2.0}}
    d["name"] = "small-family"
    return d


def _scalars(r: EpisodeRecord) -> dict:
    """A record's numbers but the environment's return, which a family comparison does not compute."""
    return {k: v for k, v in r.scalars().items() if k != "episode_return"}


def test_a_family_of_one_gives_the_preset_paths_numbers(tmp_path):
    names = ["analytic", "periodic", "static", "dynamic", "relative", "random"]
    fam = run_family_compare(SHORT_DI, names, 3, progress=False)
    summaries, _ = run_compare(SHORT_DI, names, 3, progress=False, first_seed=FAMILY_SEED)
    by_label = {s.label: s for s in summaries}
    shared = [s for s in fam.summaries if s.label in by_label]
    # every point of the preset comparison but periodic(1), which the family run calls "always"
    assert {s.label for s in shared} == set(by_label) - {"periodic(1)"}
    assert any(s.policy == "random" for s in shared)
    for s in shared:
        ref = by_label[s.label]
        assert [_scalars(r) for r in s.records] == [_scalars(r) for r in ref.records], s.label
        assert {k: v for k, v in s.mean.items() if k != "episode_return"} == {
            k: v for k, v in ref.mean.items() if k != "episode_return"
        }
        assert s.n == ref.n and s.diverged == ref.diverged
    always = [_scalars(r) for r in fam.summaries[0].records]
    assert always == [_scalars(r) for r in by_label["periodic(1)"].records]
    assert fam.seeds == [FAMILY_SEED, FAMILY_SEED + 1, FAMILY_SEED + 2]


def test_ratios_to_always_are_one_for_always_and_geometric_for_the_others():
    res = run_family_compare(Family(small_family_spec()), ["analytic", "periodic"], 4, progress=False)
    always = res.rows[0]
    assert always["label"] == "always"
    for key in ("P_T", "P_tail"):
        assert always[f"{key}_rel_always"] == 1.0
        assert always[f"{key}_rel_always_lo"] == 1.0 and always[f"{key}_rel_always_hi"] == 1.0
    a = np.array([r.P_T for r in res.summaries[0].records])
    for s, row in zip(res.summaries[1:], res.rows[1:], strict=True):
        p = np.array([r.P_T for r in s.records])
        assert row["P_T_rel_always"] == pytest.approx(math.exp(np.mean(np.log(p / a))), rel=1e-12)
        assert row["P_T_rel_always_lo"] <= row["P_T_rel_always"] <= row["P_T_rel_always_hi"]
    # the draws differ, so the ratios are not all 1
    assert any(abs(r["P_T_rel_always"] - 1.0) > 1e-3 for r in res.rows[1:])


def test_log_ratio_stats_leaves_out_diverged_and_non_positive_draws():
    x = np.array([2.0, 8.0, 1.0, 0.0, 5.0])
    ref = np.array([1.0, 2.0, 1.0, 1.0, np.nan])
    ok = np.array([True, True, False, True, True])
    st = log_ratio_stats(x, ref, ok)
    assert st["n"] == 2 and st["gmean"] == pytest.approx(math.sqrt(2.0 * 4.0))
    assert st["lo"] < st["gmean"] < st["hi"]
    assert math.isnan(log_ratio_stats(x, ref, np.zeros(5, bool))["gmean"])


def _records(messages, P_T, P_tail, diverged=None):
    diverged = diverged or [False] * len(messages)
    return [
        EpisodeRecord(seed=FAMILY_SEED + d, messages=m, r_com=float(m), r_com_excl_t0=float(m), P_T=p, P_tail=t,
                      eps0_T=0.0, episode_return=0.0, diverged=dv)
        for d, (m, p, t, dv) in enumerate(zip(messages, P_T, P_tail, diverged, strict=True))
    ]  # fmt: skip


def test_cheapest_baseline_as_good_on_a_constructed_example():
    # four draws; point 0 the policy, 1–3 baselines
    messages = np.array([[10, 10, 10, 10], [12, 12, 12, 12], [8, 8, 8, 8], [100, 100, 100, 100]], float)
    P = np.array([[1.0, 1.0, 1.0, 1.0], [1.019, 0.5, 0.5, 2.0], [1.03, 1.0, 2.0, 1.0], [0.1, 0.1, 0.1, 5.0]])
    ok = np.ones((4, 4), bool)
    ok[0, 2] = False  # the policy diverged on draw 2
    ok[2, 1] = False  # the cheap baseline diverged on draw 1
    best, ratio = cheapest_as_good(0, messages, [P, P], ok, np.array([False, True, True, True]))
    # draw 0: baseline 2 is cheaper but 3 % worse, baseline 1 within 2 %: it; draw 1: baseline 2 as good
    # but diverged, so baseline 1; draw 2: the policy diverged; draw 3: only baseline 2 is as good
    assert best.tolist() == [1, 1, -2, 2]
    np.testing.assert_allclose(ratio, [10 / 12, 10 / 12, np.nan, 10 / 8])
    # no candidate as good: -1
    worse = P.copy()
    worse[2] = 10.0
    best, _ = cheapest_as_good(0, messages, [worse], ok, np.array([False, False, True, False]))
    assert best.tolist() == [-1, -1, -2, -1]
    # the same through the rows: always first, a periodic point of the same numbers as baseline 1
    S = [
        summarize(_records([400] * 4, [0.1] * 4, [0.1] * 4), "always", None, "f"),
        summarize(_records([10] * 4, [1.0] * 4, [1.0] * 4, [False, False, True, False]), "analytic", 5.0, "f"),
        summarize(_records([12] * 4, [1.019, 0.5, 0.5, 2.0], [1.0] * 4), "periodic", 20.0, "f"),
        summarize(_records([8] * 4, [1.03, 1.0, 2.0, 1.0], [1.0] * 4, [False, True, False, False]), "static", 1.0, "f"),
    ]
    row = family_rows(S, ("P_T", "P_tail"))[1]
    # draws 0, 1: periodic(20) (12 messages); draw 3: static (8); draw 2 diverged
    assert row["cheapest_baseline_compared"] == 3 and row["cheapest_baseline_beyond"] == 0
    assert row["cheapest_baseline_ratio_median"] == pytest.approx(10 / 12)
    assert row["cheapest_baseline_no_worse"] == 2 and row["cheapest_baseline_usually"] == "periodic"
    # against the periodic schedules: periodic(20), the cheapest, already as good on draws 0 and 1 (a bound);
    # on draw 3 the budget where P_T, interpolated log-log from (12, 2.0) to (400, 0.1), reaches 1.02
    m3 = math.exp(math.log(12) + (math.log(1.02 / 2.0) / math.log(0.1 / 2.0)) * math.log(400 / 12))
    assert row["periodic_ratio_median"] == pytest.approx(10 / 12)
    assert row["periodic_no_worse"] == 3 and row["periodic_compared"] == 3 and row["periodic_floor"] == 2
    from etc_marl.analysis.family_compare import draw_verdicts

    v = draw_verdicts(S, ("P_T", "P_tail"))
    assert v.periodic[1, 3] == pytest.approx(m3) and v.ratio_periodic[1, 3] == pytest.approx(10 / m3)
    assert math.isnan(v.periodic[1, 2])  # diverged: not compared
    # a periodic point is not measured against periodic schedules, nor "always" against periodic points
    rows = family_rows(S, ("P_T", "P_tail"))
    assert rows[2]["periodic_compared"] is None and rows[0]["periodic_compared"] is None
    # "always" only meets static (its P is 10× lower): no baseline is as good on any draw
    assert rows[0]["cheapest_baseline_beyond"] == 4 and rows[0]["cheapest_baseline_no_worse"] == 4
    assert rows[0]["cheapest_baseline_usually"] is None


def test_periodic_budget_interpolates_log_log():
    from etc_marl.analysis.family_compare import periodic_budget

    m = np.array([40.0, 10.0, 20.0])  # any order
    e = np.array([[1.0, 4.0, 2.0]])  # P = 2 (m / 20)^-1
    assert periodic_budget(m, e, np.array([1.5])) == (pytest.approx(80 / 3), False)
    assert periodic_budget(m, e, np.array([5.0])) == (10.0, True)  # the cheapest is as good: a bound
    assert periodic_budget(m, e, np.array([0.5])) == (math.inf, False)
    # two errors: the budget meets both (the second reaches 0.6 at m = 100/3)
    two = np.array([[1.0, 4.0, 2.0], [0.5, 2.0, 1.0]])
    assert periodic_budget(m, two, np.array([1.5, 0.6]))[0] == pytest.approx(100 / 3)
    # equal messages (two periods with one count on a draw): the lower error counts
    assert periodic_budget(np.array([10.0, 10.0, 20.0]), np.array([[3.0, 2.0, 1.0]]), np.array([2.0])) == (10.0, True)


def test_draw_seeds_are_held_out():
    from etc_marl.learning.config import TrainConfig
    from etc_marl.learning.training import VALIDATION_SEED

    seeds = draw_seeds(MAX_DRAWS)
    lo, hi = seeds[0], seeds[-1]
    assert lo == FAMILY_SEED and hi < 6_000_000 and len(set(seeds)) == MAX_DRAWS
    cfg = TrainConfig()
    training = range(cfg.seed, cfg.seed + 10_000)  # reset seeds seed + b
    validation = range(VALIDATION_SEED, VALIDATION_SEED + 10_000)
    comparison = range(HELD_OUT_SEED, HELD_OUT_SEED + 2_000_000)  # the preset blocks 1 000 000 and 2 000 000 …
    for block in (training, validation, comparison):
        assert block.stop <= lo or block.start > hi
    with pytest.raises(ValueError, match="draws"):
        draw_seeds(MAX_DRAWS + 1)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="draws"):
            draw_seeds(bad)
    # and they are the seeds the comparison runs and reports
    res = run_family_compare(Family(small_family_spec()), ["periodic"], 3, progress=False)
    assert res.seeds == [FAMILY_SEED, FAMILY_SEED + 1, FAMILY_SEED + 2]
    assert [r.seed for r in res.summaries[1].records] == res.seeds
    assert [d["seed"] for d in res.draws()] == res.seeds


@pytest.mark.parametrize("make", [lambda: AnalyticTrigger(5.0), lambda: DynamicTrigger(0.1), lambda: Periodic(3)])
def test_run_draws_in_mixed_batches_equals_one_draw_at_a_time(make):
    from etc_marl.analysis.episodes import run
    from etc_marl.analysis.family_compare import batches

    fam = Family(small_family_spec())
    seeds = draw_seeds(8)
    scs = fam.draws(seeds)
    groups = batches(scs)
    # the draws differ in N and T; a batch holds one N and several horizons
    assert len(groups) == len({sc.N for sc in scs}) < len(scs)
    assert any(len({scs[d].T for d in g}) > 1 for g in groups)
    mixed = run_draws(make(), scs, seeds)
    loop = run_draws(make(), scs, seeds, batch="loop")
    assert [_scalars(r) for r in mixed] == [_scalars(r) for r in loop]
    for sc, s, r in zip(scs, seeds, mixed, strict=True):  # and each is the episode run on its own
        assert r.seed == s and _scalars(run(make(), sc, [s])[0]) == _scalars(r)
        assert math.isnan(r.episode_return)


def test_outputs_are_written_as_it_goes_and_resumed(tmp_path, monkeypatch):
    import etc_marl.analysis.family_compare as fc

    spec = Family(small_family_spec())
    out = tmp_path / "cmp"
    real = fc.run_draws
    calls = {"n": 0}

    def dying(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 4:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(fc, "run_draws", dying)
    with pytest.raises(KeyboardInterrupt):
        run_family_compare(spec, ["analytic", "periodic"], 3, out, progress=False)
    assert (out / "draws.csv").read_text().splitlines()[1].startswith(f"0,{FAMILY_SEED},")
    assert len(list((out / "batches").glob("*.parquet"))) == 4  # one file per point, as each finished
    monkeypatch.setattr(fc, "run_draws", real)
    import io

    log = io.StringIO()
    resumed = run_family_compare(spec, ["analytic", "periodic"], 3, out, log=log)
    assert "4 from their batch files" in log.getvalue().splitlines()[-1]
    fresh = run_family_compare(spec, ["analytic", "periodic"], 3, tmp_path / "fresh", progress=False)
    assert json.dumps(resumed.rows) == json.dumps(fresh.rows)  # NaN (the return) as NaN
    data = json.loads((out / "summary.json").read_text())
    assert data["draw_seeds"] == resumed.seeds and len(data["records"]) == len(resumed.rows)
    for name in ("summary.csv", "records.csv", "family_front.png", "family_savings.png"):
        assert (out / name).exists(), name
    # other draws are other points: nothing is read back
    log = io.StringIO()
    run_family_compare(spec, ["periodic"], 2, out, log=log)
    assert "0 from their batch files" in log.getvalue().splitlines()[-1]


def test_what_scenario_names(tmp_path):
    assert isinstance(family_or_scenario("di-formation-family"), Family)
    assert family_or_scenario("di-formation") == preset("di-formation")
    fam_file = tmp_path / "fam.json"
    fam_file.write_text(json.dumps(small_family_spec()))
    assert family_or_scenario(str(fam_file)).random
    plain = tmp_path / "plain.json"
    plain.write_text(SHORT_DI.to_json())
    assert family_or_scenario(str(plain)) == resolve_scenario(str(plain))  # read as a scenario, unchanged
    # a family file with a bad distribution: the family's error, naming the field
    bad = small_family_spec()
    bad["perturbation"]["dmax"] = {"uniform": [10, 2]}
    bad_file = tmp_path / "bad.json"
    bad_file.write_text(json.dumps(bad))
    with pytest.raises(ScenarioError) as err:
        family_or_scenario(str(bad_file))
    assert err.value.field == "perturbation.dmax"
    with pytest.raises(ScenarioError) as err:
        family_or_scenario("no-such-family")
    assert "di-formation-family" in str(err.value) and "di-formation" in str(err.value)
