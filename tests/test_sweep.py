"""`etc-marl sweep` on the local backend: the table is the comparison's records, one file per batch, resuming
after a kill or lost files gives the same table, and bad specs are answered with the field (docs/SWEEPS.md)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from etc_marl.analysis.evaluation import evaluate
from etc_marl.analysis.family_compare import run_draws
from etc_marl.baselines.spec import policy_from_spec
from etc_marl.cli import main
from etc_marl.scenario.families import family
from etc_marl.sweep import SweepSpec, load_spec
from etc_marl.sweep.ray_backend import warm_cache
from etc_marl.sweep.run import tasks_of

SPEC = """
name = "small"
scenario = "di-formation"
[seeds]
count = 3
per_batch = 2
[grid]
"perturbation.dmax" = [2.0, 6.0]
[policies]
analytic = [5.0]
periodic = [10]
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def rows(table) -> list[dict]:
    return table.to_pylist()


def test_the_table_holds_the_comparisons_records(tmp_path):
    pytest.importorskip("pyarrow")
    from etc_marl.sweep import run_sweep

    res = run_sweep(write(tmp_path, SPEC), tmp_path / "out", progress=False)
    table = rows(res.table)
    # 2 dmax × 2 policies × 3 seeds; batches of 2 and 1 seeds: 8 batches
    assert len(table) == 12 and res.ran == 8 and res.reused == 0
    assert len(list((tmp_path / "out" / "batches").glob("*.parquet"))) == 8
    for dmax in (2.0, 6.0):
        sc = load_spec(tmp_path / "spec.toml").variants()[0].family.draw(0).replace(**{"perturbation.dmax": dmax})
        for label in ("analytic:5.0", "periodic:10"):
            got = [r for r in table if r["grid.perturbation.dmax"] == dmax and r["label"] == label]
            assert [r["seed"] for r in got] == [1_000_000, 1_000_001, 1_000_002]  # compare's held-out seeds
            assert [r["draw"] for r in got] == [0, 1, 2]
            ref = evaluate(policy_from_spec(label), sc, [r["seed"] for r in got]).records
            for r, e in zip(got, ref, strict=True):
                for k in ("messages", "r_com", "r_com_excl_t0", "P_T", "P_tail", "eps0_T", "diverged"):
                    assert r[k] == getattr(e, k), (label, dmax, k)
            assert got[0]["policy"] == label.split(":")[0] and got[0]["knob"] == float(label.split(":")[1])
            assert got[0]["dmax"] == dmax
    # batch order: variants × policies × seed chunks
    assert [r["batch"] for r in table] == [0, 0, 1, 2, 2, 3, 4, 4, 5, 6, 6, 7]
    assert (tmp_path / "out" / "summary.csv").read_text().count("\n") == 5  # header + 4 points


def test_a_family_sweep_runs_the_draws_and_batches_do_not_change_episodes(tmp_path):
    pytest.importorskip("pyarrow")
    from etc_marl.sweep import run_sweep

    text = """
scenario = "di-formation-family"
[seeds]
count = 4
per_batch = {per}
[grid]
"perturbation.dmax" = [{{ uniform = [2.0, 4.0] }}, 8.0]
[policies]
always = true
relative = [0.3]
"""
    one = run_sweep(write(tmp_path, text.format(per=1), "a.toml"), tmp_path / "a", progress=False).table
    four = run_sweep(write(tmp_path, text.format(per=4), "b.toml"), tmp_path / "b", progress=False).table
    assert one.num_rows == four.num_rows == 16
    # an episode does not depend on the batch it runs in: only the batch index differs
    assert one.drop_columns(["batch"]).equals(four.drop_columns(["batch"]))
    t = rows(four)
    assert [r["seed"] for r in t[:4]] == [5_000_000, 5_000_001, 5_000_002, 5_000_003]  # the family's held-out draws
    assert t[0]["grid.perturbation.dmax"] == '{"uniform": [2.0, 4.0]}'  # a distribution: as JSON text
    assert {r["dmax"] for r in t if r["grid.perturbation.dmax"] == "8.0"} == {8.0}
    assert all(2.0 <= r["dmax"] <= 4.0 for r in t[:8])
    spec = family("di-formation-family").to_dict()
    spec["perturbation"]["dmax"] = 8.0
    from etc_marl.scenario.family import Family

    draws = Family(spec, name="x").draws([5_000_000 + k for k in range(4)])
    ref = run_draws(policy_from_spec("relative:0.3"), draws, [5_000_000 + k for k in range(4)])
    got = [r for r in t if r["grid.perturbation.dmax"] == "8.0" and r["policy"] == "relative"]
    assert [r["messages"] for r in got] == [e.messages for e in ref]
    assert [r["P_T"] for r in got] == [e.P_T for e in ref]
    assert [r["N"] for r in got] == [sc.N for sc in draws]


def test_resume_reruns_only_the_missing_batches_and_gives_the_same_table(tmp_path):
    pytest.importorskip("pyarrow")
    from etc_marl.sweep import run_sweep

    spec, out = write(tmp_path, SPEC), tmp_path / "out"
    first = run_sweep(spec, out, progress=False).table
    files = sorted((out / "batches").glob("*.parquet"))
    lost = [files[1], files[5]]
    for p in lost:
        p.unlink()
    (out / "table.parquet").unlink()
    with pytest.raises(ValueError, match="resume"):  # a folder holding a sweep needs --resume (or --force)
        run_sweep(spec, out, progress=False)
    rerun = []
    res = run_sweep(spec, out, resume=True, progress=False, on_batch=rerun.append)
    assert sorted(f"{b.key}.parquet" for b in rerun) == sorted(p.name for p in lost)
    assert res.ran == 2 and res.reused == 6
    assert res.table.equals(first)
    # a spec grown by one policy reruns only that policy's batches
    grown = write(tmp_path, SPEC + "always = true\n", "grown.toml")
    res = run_sweep(grown, out, resume=True, progress=False)
    assert res.ran == 4 and res.reused == 8
    assert rows(res.table)[:3] == rows(first)[:3]
    # force starts afresh
    res = run_sweep(spec, out, force=True, progress=False)
    assert res.ran == 8 and res.table.equals(first)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from etc_marl.cli import main; sys.exit(main(sys.argv[1:]))", *args]


def test_a_killed_sweep_resumes_to_the_table_of_an_uninterrupted_run(tmp_path):
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    # 16 batches of one long episode each, so that the sweep is still running when its first file appears
    spec = write(
        tmp_path,
        'scenario = "di-formation"\n[seeds]\ncount = 8\nper_batch = 1\n[grid]\nT = [20.0]\n'
        "[policies]\nanalytic = [5.0]\nperiodic = [10]\n",
    )
    whole, out = tmp_path / "whole", tmp_path / "killed"
    assert main(["sweep", str(spec), "--out", str(whole)]) == 0
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1]), *sys.path])}
    proc = subprocess.Popen(_cli("sweep", str(spec), "--out", str(out)), env=env, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while not any((out / "batches").glob("*.parquet")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = len(list((out / "batches").glob("*.parquet")))
    assert 1 <= done < 16 and not (out / "table.parquet").exists()
    rerun = []
    from etc_marl.sweep import run_sweep

    res = run_sweep(spec, out, resume=True, progress=False, on_batch=rerun.append)
    assert len(rerun) == 16 - done and res.reused == done
    assert pq.read_table(out / "table.parquet").equals(pq.read_table(whole / "table.parquet"))
    assert not list((out / "batches").glob("*.tmp"))


def test_the_cli_prints_the_summary_and_names_the_files(tmp_path, capsys):
    pytest.importorskip("pyarrow")
    spec = write(tmp_path, SPEC)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert "analytic:5.0" in text and "grid.perturbation.dmax" in text and "12 episodes in 8 batches" in text
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "etc-marl: error: --out" in err and "--resume" in err
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--resume"]) == 0
    assert "(0 run, 8 read back)" in capsys.readouterr().out


def test_warm_cache_runs_one_draw_per_system_and_policy_class(tmp_path):
    spec = SweepSpec.from_dict(
        {
            "scenario": ["di-formation", "ss-formation"],
            "seeds": {"count": 3},
            "grid": {"perturbation.dmax": [1.0, 2.0]},
            "policies": {"periodic": [5, 10], "always": True},
        }
    )
    tasks = tasks_of(spec, spec.batches())
    assert len(tasks) == 12
    # dmax is not shared by a batch's episodes: 2 systems (DI, ship) × 2 policy classes
    assert warm_cache(tasks) == 4


@pytest.mark.parametrize(
    "text, needle",
    [
        ('scenario = "di-formation"\nfoo = 1\n[policies]\nalways = true', "foo: got 1, expected no such field"),
        ("[policies]\nalways = true", "scenario: got None"),
        ('scenario = "no-such"\n[policies]\nalways = true', "scenario: got 'no-such', expected a preset"),
        ('scenario = ["di-formation", 3]\n[policies]\nalways = true', "scenario[1]: got 3"),
        ('scenario = "di-formation"', "policies: got None"),
        ('scenario = "di-formation"\n[policies]\noracle = [1]', "policies.oracle: got [1], expected a policy from"),
        ('scenario = "di-formation"\n[policies]\nperiodic = [0]', "policies.periodic: policy: got 'periodic:0'"),
        ('scenario = "di-formation"\n[policies]\nperiodic = true', "policies.periodic: got True, expected a list"),
        ('scenario = "di-formation"\n[policies]\nalways = [1]', "policies.always: got [1], expected true"),
        ('scenario = "di-formation"\n[policies]\nperiodic = [5, 5]', "policies.periodic: got [5, 5], expected each"),
        ('scenario = "di-formation"\n[policies]\nlearned = ["nope.npz"]', "policies.learned: got 'nope.npz'"),
        ('scenario = "di-formation"\n[seeds]\ncount = 0\n[policies]\nalways = true', "seeds.count: got 0"),
        ('scenario = "di-formation"\n[seeds]\nfirst = -1\n[policies]\nalways = true', "seeds.first: got -1"),
        ('scenario = "di-formation"\n[seeds]\nn = 3\n[policies]\nalways = true', "seeds.n: got 3, expected no such"),
        ('scenario = "di-formation"\nseeds = 3\n[policies]\nalways = true', "seeds: got 3, expected a table"),
        ('scenario = "di-formation"\n[grid]\nT = 2.0\n[policies]\nalways = true', "grid.T: got 2.0, expected a non"),
        ('scenario = "di-formation"\n[grid]\nT = []\n[policies]\nalways = true', "grid.T: got [], expected a non"),
        ('scenario = "di-formation"\n[grid]\nmodel = ["SS"]\n[policies]\nalways = true', "grid.model"),
        (
            'scenario = "di-formation"\n[grid]\nperturbation.dmax = [1.0, -2.0]\n[policies]\nalways = true',
            "(perturbation.dmax = -2.0) on scenario di-formation: scenario field 'perturbation.dmax': got -2.0",
        ),
        ('scenario = "di-formation"\n[grid]\n"T.x" = [1]\n[policies]\nalways = true', "grid.T.x: got 1, expected a "),
        (
            'scenario = "di-formation"\n[seeds]\ncount = 100000000\n[grid]\nT=[2.0, 4.0]\n[policies]\nalways = true',
            "100,000,000",
        ),
    ],
)
def test_bad_specs_name_the_field_the_value_and_what_was_expected(tmp_path, text, needle):
    with pytest.raises(ValueError) as err:
        load_spec(write(tmp_path, text))
    assert needle in str(err.value)


def test_bad_files_and_options(tmp_path, capsys):
    with pytest.raises(ValueError, match="spec: got .*expected an existing .toml file"):
        load_spec(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="valid UTF-8 TOML"):
        load_spec(write(tmp_path, "scenario = ", "bad.toml"))
    spec = write(tmp_path, SPEC)
    pytest.importorskip("pyarrow")
    from etc_marl.sweep import run_sweep

    with pytest.raises(ValueError, match="backend: got 'spark'"):
        run_sweep(spec, tmp_path / "o", backend="spark")
    with pytest.raises(ValueError, match="address: got 'auto', but the backend is 'local'"):
        run_sweep(spec, tmp_path / "o", address="auto")
    with pytest.raises(ValueError, match="workers: got 0"):
        run_sweep(spec, tmp_path / "o", backend="ray", workers=0)
    with pytest.raises(ValueError, match="workers: got 2, but the backend is 'local'"):
        run_sweep(spec, tmp_path / "o", workers=2)
    assert main(["sweep", str(spec), "--backend", "spark"]) == 2
    assert "invalid choice: 'spark'" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--resume", "--force"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_the_example_spec_is_valid():
    spec = load_spec(Path(__file__).parents[1] / "examples" / "sweeps" / "dmax-eta.toml")
    batches = spec.batches()
    assert len(batches) == 3 * 7 * 2  # dmax × policy points × seed chunks
    assert [b.seeds[0] for b in batches[:2]] == [1_000_000, 1_000_010]


def test_every_sweep_option_has_help(capsys):
    assert main(["sweep", "--help"]) == 0
    out = capsys.readouterr().out
    for flag in ("--backend", "--address", "--workers", "--out", "--resume", "--force"):
        assert flag in out
    assert "docs/SWEEPS.md" in out and "(default: local)" in out


def test_train_front_options_of_the_ray_backend_need_it(capsys):
    for extra in (["--seeds", "0,1"], ["--address", "auto"], ["--workers", "2"]):
        assert main(["train-front", "--scenario", "di-formation", *extra]) == 2
        assert "given, but the backend is local: add --backend ray" in capsys.readouterr().err


def test_without_pyarrow_or_ray_the_error_says_which_extra(tmp_path, monkeypatch, capsys):
    spec = write(tmp_path, SPEC)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow now raises ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert (
        "etc-marl: error: etc-marl sweep writes Parquet and needs pyarrow: pip install pyarrow"
        in capsys.readouterr().err
    )
    monkeypatch.setitem(sys.modules, "ray", None)
    from etc_marl.sweep.extras import MissingSweepExtraError, import_ray

    with pytest.raises(
        MissingSweepExtraError, match=r"the ray backend needs the ray extra: pip install 'etc_marl\[ray\]'"
    ):
        import_ray()


def test_scenario_files_are_read_relative_to_the_spec(tmp_path, monkeypatch):
    pytest.importorskip("pyarrow")
    from etc_marl import preset
    from etc_marl.sweep import run_sweep

    (tmp_path / "spec").mkdir()
    preset("di-formation").replace(T=1.0).save(tmp_path / "spec" / "short.toml")
    spec = write(tmp_path / "spec", 'scenario = "short.toml"\n[seeds]\ncount = 2\n[policies]\nperiodic = [5]\n')
    monkeypatch.chdir(tmp_path)  # elsewhere than the spec's folder
    t = rows(run_sweep(spec, tmp_path / "o", progress=False).table)
    assert [r["scenario"] for r in t] == ["short.toml"] * 2  # as the spec names it
    assert [r["num_slots"] for r in t] == [100, 100] and [r["messages"] for r in t] == [6 * 20] * 2


def test_the_progress_lines_count_batches_and_those_read_back(tmp_path):
    """The sweep's progress counts batches (not the comparison's points) and says which were read back."""
    pytest.importorskip("pyarrow")
    import io

    from etc_marl.sweep import run_sweep

    spec, out = write(tmp_path, SPEC), tmp_path / "out"
    run_sweep(spec, out, progress=False)
    next(iter(sorted((out / "batches").glob("*.parquet")))).unlink()
    log = io.StringIO()
    run_sweep(spec, out, resume=True, progress=None, log=log)  # not a terminal: plain lines
    lines = log.getvalue().splitlines()
    assert lines[-1].startswith("sweep small: done, 8 batches (1 evaluated, 7 from their files) in ")
    assert any(ln.startswith("sweep small: 8/8 batches (100 %)") for ln in lines[:-1])
