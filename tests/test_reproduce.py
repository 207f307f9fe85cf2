"""The reproduction's parts: the CSV store (keys shared by CSV rows and points, resuming), the runner (its
rows are the episode driver's records), and the paper's numbers beside ours."""

import csv
import io

import numpy as np
import pytest

from etc_marl import preset
from etc_marl.analysis.episodes import run_episodes
from etc_marl.reproduce.experiments import EXPERIMENTS, Experiment, point_scenario
from etc_marl.reproduce.figures import FIGURES
from etc_marl.reproduce.paper_values import comparison_markdown, paper_comparison
from etc_marl.reproduce.runner import run_experiment
from etc_marl.reproduce.store import CsvAppender, dedupe, point_key, read_csv, row_point


def test_a_csv_row_and_its_point_share_a_key(tmp_path):
    path = tmp_path / "x.csv"
    point = {"grid": "di_formation_grid", "dmax": 12.0, "eta": 11}
    CsvAppender(path, ["grid", "dmax", "eta", "seeds", "variant"]).write([{**point, "seeds": 3}])
    (row,) = read_csv(path)
    assert point_key(row_point(row, ["grid", "dmax", "eta", "variant"]), int(row["seeds"])) == point_key(point, 3)
    assert point_key(point, 3) != point_key(point, 4)


def test_dedupe_keeps_the_last_row_of_a_point():
    rows = [
        {"dmax": "1.0", "seed": "0", "v": "old"},
        {"dmax": "2.0", "seed": "0", "v": "x"},
        {"dmax": "1.0", "seed": "0", "v": "new"},
    ]
    assert [r["v"] for r in dedupe(rows, ["dmax"], "seed")] == ["new", "x"]


def test_a_csv_with_another_header_is_moved_aside(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("a,b\n1,2\n")
    CsvAppender(path, ["a", "b", "c"]).write([{"a": 1, "b": 2, "c": 3}])
    assert (tmp_path / "x.old.csv").read_text() == "a,b\n1,2\n"
    assert read_csv(path) == [{"a": "1", "b": "2", "c": "3"}]


def test_every_experiment_has_scenarios_and_the_plotted_ones_figures():
    for name, exp in EXPERIMENTS.items():
        for quick in (True, False):
            for p in exp.points(quick):
                assert point_scenario(exp, p).num_slots > 0
        assert name in FIGURES or name == "sensitivity"


def test_runner_rows_are_the_driver_records(tmp_path):
    exp = Experiment(
        "tiny",
        "tiny",
        lambda: preset("di-formation").replace(T=0.3),
        lambda quick: [{"eta": 1.0}, {"eta": 9.0}],
        {"eta": "trigger.eta"},
    )
    res = run_experiment(exp, tmp_path, seeds=3, log=io.StringIO())
    assert res["points_run"] == 2 and len(res["rows"]) == 2
    episodes = list(csv.DictReader((tmp_path / "tiny_episodes.csv").open()))
    for row in res["rows"]:
        sc = point_scenario(exp, {"eta": float(row["eta"])})
        recs = run_episodes("ctc", sc, [0, 1, 2]).records()
        assert float(row["r_com_mean"]) == pytest.approx(np.mean([r.r_com for r in recs]), rel=1e-12)
        assert float(row["P_T_max"]) == max(r.P_T for r in recs)
        mine = [e for e in episodes if float(e["eta"]) == float(row["eta"])]
        assert [float(e["P_T"]) for e in mine] == [r.P_T for r in recs]
    # rerun: resumed, nothing run, the CSV unchanged
    before = (tmp_path / "tiny.csv").read_text()
    log = io.StringIO()
    assert run_experiment(exp, tmp_path, seeds=3, log=log)["points_run"] == 0
    assert "2/2 points already run, read back" in log.getvalue() and (tmp_path / "tiny.csv").read_text() == before
    # a run killed after its first point: the other point's batch file is missing; only it runs again, and the
    # CSVs hold the same numbers (the wall time aside)
    files = sorted((tmp_path / "batches").glob("*.parquet"))
    assert len(files) == 2
    files[1].unlink()
    eps_before = (tmp_path / "tiny_episodes.csv").read_text()
    assert run_experiment(exp, tmp_path, seeds=3, log=None)["points_run"] == 1
    assert (tmp_path / "tiny_episodes.csv").read_text() == eps_before

    def no_wall(text):
        return [r for r in csv.DictReader(io.StringIO(text)) if r.pop("wall_s")]

    assert no_wall((tmp_path / "tiny.csv").read_text()) == no_wall(before)


def test_paper_comparison_reads_our_numbers_from_the_csvs(tmp_path):
    cols = ["experiment", "estimator", "seeds", "n_ok"] + [
        f"{m}_{s}" for m in ("r_com", "r_com_excl_t0", "P_T") for s in ("mean", "std", "min", "max")
    ]
    w = CsvAppender(tmp_path / "ss_formation.csv", cols)
    w.write(
        [
            {
                "experiment": "ss_formation",
                "estimator": "accurate",
                "seeds": 2,
                "n_ok": 2,
                "r_com_mean": 12.5,
                "r_com_std": 0.5,
                "r_com_min": 12.0,
                "r_com_max": 13.0,
                "P_T_mean": 0.002,
                "P_T_std": 0.0,
                "P_T_min": 0.002,
                "P_T_max": 0.002,
            }
        ]
    )
    rows = paper_comparison(tmp_path, 2)
    rc = next(r for r in rows if r["quantity"] == "R_com [%], accurate")
    assert rc["paper"] == "10.75" and rc["ours"] == "12.50 ± 0.50 [12.00, 13.00]" and rc["seeds"] == "2/2"
    assert paper_comparison(tmp_path, 3) == []  # rows of another number of seeds are not ours
    assert "| ss_formation | R_com [%], accurate | 10.75 |" in comparison_markdown(rows)
