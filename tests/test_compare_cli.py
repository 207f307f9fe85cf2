"""`etc-marl compare`: the JSON schema, the files it writes, resuming, and its errors."""

import json

import pytest

from etc_marl import preset
from etc_marl.cli import main


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def compare_args(scenario, policies, out, *extra, seeds=2):
    """``etc-marl compare``'s command line (``seeds=None``: no --seeds, for --draws in ``extra``)."""
    argv = ["compare", "--scenario", str(scenario), "--policies", policies, "--out", str(out), *extra]
    return argv if seeds is None else [*argv, "--seeds", str(seeds)]


def test_compare_json_schema_and_outputs(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = compare_args("di-formation", "analytic,periodic,static,random", out, "--json")
    data = run_json(capsys, *argv)
    assert data["scenario"] == "di-formation" and data["seeds"] == 2
    assert data["front_keys"] == ["messages", "P_T", "P_tail"]
    policies = {r["policy"] for r in data["records"]}
    assert policies == {"analytic", "periodic", "static", "random"}
    for r in data["records"]:
        for key in ("policy", "knob", "r_com", "P_T", "P_tail", "eps0_T", "messages", "dominated_by"):
            assert key in r
        assert 0.0 < r["r_com"] <= 100.0 and r["P_T"] >= 0.0 and isinstance(r["dominated_by"], list)
    # a point never dominates itself, and domination is consistent with the numbers
    by_label = {f"{r['policy']}({r['knob']:g})": r for r in data["records"]}
    for r in data["records"]:
        for lab in r["dominated_by"]:
            d = by_label[lab]
            assert all(d[k] <= r[k] for k in data["front_keys"])
    for name in ("summary.json", "summary.csv", "records.csv", "front.png", "P_t.png", "raster.png"):
        assert (out / name).exists(), name
    # one batch file per point; a rerun reads every point back from its file, same numbers
    files = {p.name: p.read_bytes() for p in (out / "batches").glob("*.parquet")}
    assert len(files) == len(data["records"])
    again = run_json(capsys, *argv)
    assert again["records"] == data["records"]
    assert {p.name: p.read_bytes() for p in (out / "batches").glob("*.parquet")} == files


def test_compare_tracking_has_eps0_key(tmp_path, capsys):
    data = run_json(capsys, *compare_args("di-tracking", "periodic", tmp_path, "--json"))
    assert data["front_keys"] == ["messages", "P_T", "P_tail", "eps0_T"]
    assert all(r["eps0_T"] > 0 for r in data["records"])


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["compare", "--policies", "analytic,oracle"], "oracle"),
        (["compare", "--scenario", "no-such-preset"], "no-such-preset"),
        (["compare", "--seeds", "0"], "seeds"),
    ],
)
def test_compare_errors(argv, needle, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("etc-marl: error:") and needle in err


# ----------------------------------------------------------------------------------------------------
# user-facing fixes: one random point per rate, diverged episodes apart, learned policies told apart,
# a damaged resume file, the figures' format and resolution, progress in a log
# ----------------------------------------------------------------------------------------------------
SHORT_DI = preset("di-formation").replace(T=0.5)  # 50 slots; several analytic points reach the same rate


def test_random_points_are_one_per_rate(tmp_path, capsys):
    from etc_marl.analysis.compare import run_compare

    summaries, _ = run_compare(SHORT_DI, ["analytic", "random"], 2, tmp_path, progress=False)
    S = SHORT_DI.num_slots
    rates = [
        round(float(s.mean["r_com_excl_t0"]) * S / (100.0 * (S - 1)), 6) for s in summaries if s.policy == "analytic"
    ]
    assert len(set(rates)) < len(rates), "the test needs two analytic points at one rate"
    knobs = [s.knob for s in summaries if s.policy == "random"]
    assert sorted(knobs) == sorted(set(rates))
    # and the table has no repeated row
    from etc_marl.analysis.compare import table

    text = table(summaries, [[] for _ in summaries], SHORT_DI)
    rows = [ln for ln in text.splitlines() if ln.startswith("random")]
    assert len(rows) == len(set(rows)) == len(set(rates))


def _diverging():
    # perturbations so large that some episodes (not all) leave the simulator's bound within T
    return preset("ss-formation").replace(T=0.3, **{"perturbation.dmax": 7e5})


def test_diverged_episodes_are_reported_apart(tmp_path, capsys):
    import csv

    argv = compare_args(_write_scenario(tmp_path, _diverging()), "periodic", tmp_path / "cmp", seeds=8)
    data = run_json(capsys, *argv, "--json")
    recs = data["records"]
    mixed = [r for r in recs if 0 < r["diverged"] < r["n"]]
    assert mixed, "the test needs points where some episodes diverged and some did not"
    per_episode = list(csv.DictReader((tmp_path / "cmp" / "records.csv").open()))
    for r in mixed:
        assert r["n_ok"] == r["n"] - r["diverged"]
        ok = [e for e in per_episode if e["label"] == r["label"] and e["diverged"] == "False"]
        assert len(ok) == r["n_ok"]
        assert r["P_T"] == pytest.approx(sum(float(e["P_T"]) for e in ok) / len(ok), rel=1e-12)
    summary = list(csv.DictReader((tmp_path / "cmp" / "summary.csv").open()))
    assert {int(s["n_ok"]) for s in summary} == {r["n_ok"] for r in recs}
    # the table shows the count beside the means and says the diverged ones are left out
    assert main(argv) == 0
    out = capsys.readouterr().out
    r = mixed[0]
    line = next(ln for ln in out.splitlines() if ln.startswith("periodic") and ln.split()[1] == f"{r['knob']:g}")
    assert f"{r['n_ok']}/{r['n']}" in line and "left out of the means" in line


def _write_scenario(tmp_path, sc):
    path = tmp_path / "sc.json"
    path.write_text(sc.to_json())
    return path


def _copy_policy(src_stem: str, dst_dir):
    import shutil

    from etc_marl.baselines.shipped import shipped_policies

    src = next(p for p in shipped_policies("di-formation") if p.stem == src_stem)
    dst_dir.mkdir(parents=True)
    for suffix in (".npz", ".json"):
        shutil.copy(src.with_suffix(suffix), dst_dir / f"policy{suffix}")
    return dst_dir / "policy.npz"


def test_learned_policies_with_one_file_name_are_told_apart(tmp_path, capsys):
    import csv

    # `etc-marl train` names every policy RUN/policy.npz: two runs, one stem
    a = _copy_policy("di-formation-eta-lam0.03", tmp_path / "run-eta")
    b = _copy_policy("di-formation-cloned", tmp_path / "run-cloned")
    out = tmp_path / "cmp"
    argv = compare_args(_write_scenario(tmp_path, SHORT_DI), "learned", out, "--policy-file", str(a), str(b))
    data = run_json(capsys, *argv, "--json")
    labels = [r["label"] for r in data["records"]]
    assert labels == ["learned:run-eta/policy (eta)", "learned:run-cloned/policy (broadcast)"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert all(lab in text for lab in labels)
    assert {r["label"] for r in csv.DictReader((out / "records.csv").open())} == set(labels)
    assert [r["label"] for r in csv.DictReader((out / "summary.csv").open())] == labels
    # and the figure: one legend entry per policy
    from etc_marl.analysis.compare import run_compare
    from etc_marl.analysis.plots import plot_front
    from etc_marl.baselines.learned import LearnedPolicy

    summaries, _ = run_compare(
        SHORT_DI, ["learned"], 2, out, progress=False, learned=[LearnedPolicy(a), LearnedPolicy(b)]
    )
    fig = plot_front(summaries, SHORT_DI)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == labels
    assert not fig.axes[0].get_legend() and not fig.axes[1].get_legend()  # one legend for both panels


def test_a_damaged_batch_file_is_named_a_killed_write_ignored_and_no_resume_starts_afresh(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = compare_args(_write_scenario(tmp_path, SHORT_DI), "periodic", out, "--json")
    first = run_json(capsys, *argv)
    files = sorted((out / "batches").glob("*.parquet"))
    # a run killed while writing leaves a .tmp file (atomic_write renames only whole files): ignored, deleted;
    # a point whose file is missing is run again, and the numbers are the same
    (out / "batches" / "x.parquet.tmp").write_bytes(b"PAR1 cut")
    files[0].unlink()
    again = run_json(capsys, *argv)
    assert again["records"] == first["records"]
    assert sorted((out / "batches").iterdir()) == files
    # a damaged file: an error naming the file and what to do
    files[1].write_bytes(b"not parquet")
    assert main(argv) == 2
    err = capsys.readouterr().err
    last = err.splitlines()[-1]  # after the progress lines of the points read back before it
    assert last.startswith("etc-marl: error:") and str(files[1]) in last and "delete it" in last
    # without resuming, the files are started afresh
    assert main([*argv, "--no-resume"]) == 0
    assert json.loads(capsys.readouterr().out)["records"] == first["records"]
    assert sorted((out / "batches").iterdir()) == files


def test_a_local_run_refuses_ray_options(tmp_path, capsys):
    for extra in (["--address", "auto"], ["--workers", "2"]):
        assert main(compare_args("di-formation", "periodic", tmp_path, *extra)) == 2
        err = capsys.readouterr().err
        assert f"{extra[0]}: got" in err and "--backend ray" in err
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--address", "auto"]) == 2
    assert "--address: got 'auto', but the backend is local" in capsys.readouterr().err
    assert not (tmp_path / "batches").exists() and not (tmp_path / "r").exists()  # checked before any work


def test_the_ray_backend_without_ray_says_which_extra(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    assert main(compare_args("di-formation", "periodic", tmp_path, "--backend", "ray")) == 2
    err = capsys.readouterr().err
    assert err.startswith("etc-marl: error: the ray backend needs the ray extra") and "etc_marl[ray]" in err
    assert not list(tmp_path.glob("batches/*.parquet"))  # refused before any point ran


def test_a_ray_address_where_nothing_answers_is_refused_at_once():
    import socket

    from etc_marl.sweep.ray_backend import check_address

    with socket.socket() as free:  # a port nothing listens on once closed
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    for bad in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(ValueError, match=rf"address: got '{bad}', where no Ray cluster answers"):
            check_address(bad)
    for malformed in ("headnode", "host:port", ":6379"):
        with pytest.raises(ValueError, match=r"expected auto, HOST:PORT"):
            check_address(malformed)
    with socket.socket() as listening:  # something answers: accepted (ray.init then talks to it)
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        check_address(f"127.0.0.1:{listening.getsockname()[1]}")
    check_address("auto")


def _png_size(path) -> tuple[int, int]:
    import struct

    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.mark.parametrize("fmt, magic", [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_compare_figures_format_and_dpi(tmp_path, fmt, magic):
    from etc_marl.analysis.compare import run_compare

    out = tmp_path / fmt
    run_compare(SHORT_DI, ["periodic"], 2, out, progress=False, fmt=fmt)
    for name in ("front", "P_t", "raster"):
        assert (out / f"{name}.{fmt}").read_bytes().startswith(magic)
        assert not (out / f"{name}.png").exists()
    small, large = tmp_path / "dpi50", tmp_path / "dpi100"
    run_compare(SHORT_DI, ["periodic"], 2, small, progress=False, dpi=50)
    run_compare(SHORT_DI, ["periodic"], 2, large, progress=False, dpi=100)
    for name in ("front", "P_t", "raster"):
        ws, hs = _png_size(small / f"{name}.png")
        wl, hl = _png_size(large / f"{name}.png")
        assert (wl, hl) == (2 * ws, 2 * hs)


@pytest.mark.parametrize("kwargs, needle", [({"fmt": "jpg"}, "fmt"), ({"dpi": 0}, "dpi")])
def test_compare_figure_options_are_checked(tmp_path, kwargs, needle):
    from etc_marl.analysis.compare import run_compare

    with pytest.raises(ValueError, match=needle):
        run_compare(SHORT_DI, ["periodic"], 2, tmp_path, progress=False, **kwargs)
    assert not (tmp_path / "batches").exists()  # checked before any work


def test_progress_and_summary_go_to_a_log(tmp_path):
    import io

    from etc_marl.analysis.compare import run_compare

    log = io.StringIO()  # not a terminal: plain lines, no bar
    run_compare(SHORT_DI, ["periodic"], 2, tmp_path, log=log)
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    n = len([k for k in (1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 18, 20, 22, 25, 30, 35, 40) if k < 50])
    assert lines[-1].startswith(f"compare {SHORT_DI.name}: done, {n} points ({n} evaluated, 0 from their batch files)")
    progress = [ln for ln in lines[:-1] if "points (" in ln]
    assert 5 <= len(progress) <= 11 and progress[-1].startswith(f"compare {SHORT_DI.name}: {n}/{n} points (100 %)")


def test_table_explains_its_columns(capsys, tmp_path):
    assert main(compare_args("di-tracking", "periodic", tmp_path)) == 0
    out = capsys.readouterr().out
    for needle in (
        "knob: periodic: the period K [slots]",
        "P_tail: its mean over the last quarter",
        "dominated by: the points with no more messages",
        "‖ε₀(T)‖: the distance",
        "n: the episodes",
    ):
        assert needle in out, needle


# ----------------------------------------------------------------------------------------------------
# dynamic and relative triggers in the preset comparison; comparisons over scenario families
# ----------------------------------------------------------------------------------------------------
def test_dynamic_and_relative_add_rows_and_change_no_other():
    from etc_marl.analysis.compare import DEFAULT_POLICIES, run_compare

    assert "dynamic" in DEFAULT_POLICIES and "relative" in DEFAULT_POLICIES
    before = ["analytic", "periodic", "static", "random"]
    old, _ = run_compare(SHORT_DI, before, 2, progress=False)
    new, _ = run_compare(SHORT_DI, [p for p in DEFAULT_POLICIES if p != "learned"], 2, progress=False)
    rows = {s.label: s.row() for s in new}
    for s in old:
        assert rows[s.label] == s.row(), s.label
    added = {s.policy for s in new} - {s.policy for s in old}
    assert added == {"dynamic", "relative"}
    # their knobs sweep the messages
    for name in added:
        msgs = {s.mean["messages"] for s in new if s.policy == name}
        assert len(msgs) > 3, name


def _family_file(tmp_path):
    from etc_marl.scenario.families import family

    d = family("di-formation-family").to_dict()
    d.update(T={"choice": [0.2, 0.3]}, formation={"polygon": {"N": [3, 4], "side": 2.0}}, name="tiny")
    path = tmp_path / "tiny-family.json"
    path.write_text(json.dumps(d))
    return path


def test_compare_over_a_family_json_and_files(tmp_path, capsys):
    out = tmp_path / "fam"
    argv = ["compare", "--scenario", str(_family_file(tmp_path)), "--draws", "3", "--policies", "analytic,periodic"]
    data = run_json(capsys, *argv, "--out", str(out), "--json")
    assert data["family"] == "tiny" and data["draws"] == 3
    assert data["draw_seeds"] == [5_000_000, 5_000_001, 5_000_002]
    assert [d["seed"] for d in data["draw_scenarios"]] == data["draw_seeds"]
    assert data["records"][0]["label"] == "always" and data["records"][0]["P_T_rel_always"] == 1.0
    assert {r["policy"] for r in data["records"]} == {"always", "analytic", "periodic"}
    for r in data["records"]:
        for key in ("r_com", "P_T_rel_always_lo", "P_tail_rel_always", "cheapest_baseline_no_worse"):
            assert key in r
    for name in ("draws.csv", "batches", "summary.json", "summary.csv", "records.csv", "family_front.png"):
        assert (out / name).exists(), name
    assert main([*argv, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "P(q,T)/always" in text and "vs cheapest baseline as good" in text and "5000000 … 5000002" in text


def test_a_preset_without_draws_is_the_preset_comparison(tmp_path, capsys):
    data = run_json(capsys, *compare_args("di-formation", "periodic", tmp_path, "--json"))
    assert data["scenario"] == "di-formation" and data["seeds"] == 2 and "family" not in data
    argv = compare_args("di-formation", "periodic", tmp_path / "one", "--draws", "2", "--json", seeds=None)
    one = run_json(capsys, *argv)
    assert one["family"] == "di-formation" and one["draw_seeds"] == [5_000_000, 5_000_001]


@pytest.mark.parametrize("draws", ["0", "-3", "abc", "2.5", "1000001", ""])
def test_bad_draws_are_usage_errors(draws, capsys, tmp_path):
    argv = ["compare", "--scenario", "di-formation-family", "--draws", draws, "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "etc-marl: error:" in err and "--draws" in err
    assert not (tmp_path / "x").exists()  # answered before any work


def test_seeds_with_a_family_is_an_error(capsys, tmp_path):
    assert main(["compare", "--scenario", "di-formation-family", "--seeds", "5", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("etc-marl: error: --seeds") and "--draws" in err


def test_unknown_scenario_names_the_families(capsys, tmp_path):
    assert main(["compare", "--scenario", "di-formation-famly", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("etc-marl: error: --scenario") and "di-formation-family" in err
