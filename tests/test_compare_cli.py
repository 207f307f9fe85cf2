"""`etc-marl compare`: the JSON schema, the files it writes, resuming, and its errors."""

import json

import pytest

from etc_marl.cli import main


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_compare_json_schema_and_outputs(tmp_path, capsys):
    out = tmp_path / "cmp"
    data = run_json(capsys, "compare", "--scenario", "di-formation", "--seeds", "2", "--policies",
                    "analytic,periodic,static,random", "--out", str(out), "--json")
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
    for name in ("summary.json", "summary.csv", "records.csv", "front.png", "P_t.png", "raster.png", "points.jsonl"):
        assert (out / name).exists(), name
    # rerun: every point is read back from points.jsonl, same numbers
    lines = (out / "points.jsonl").read_text().splitlines()
    again = run_json(capsys, "compare", "--scenario", "di-formation", "--seeds", "2", "--policies",
                     "analytic,periodic,static,random", "--out", str(out), "--json")
    assert again["records"] == data["records"]
    assert (out / "points.jsonl").read_text().splitlines() == lines


def test_compare_tracking_has_eps0_key(tmp_path, capsys):
    data = run_json(capsys, "compare", "--scenario", "di-tracking", "--seeds", "2", "--policies", "periodic",
                    "--out", str(tmp_path), "--json")
    assert data["front_keys"] == ["messages", "P_T", "P_tail", "eps0_T"]
    assert all(r["eps0_T"] > 0 for r in data["records"])


@pytest.mark.parametrize("argv, needle", [
    (["compare", "--policies", "analytic,oracle"], "oracle"),
    (["compare", "--scenario", "no-such-preset"], "no-such-preset"),
    (["compare", "--seeds", "0"], "seeds"),
])
def test_compare_errors(argv, needle, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("etc-marl: error:") and needle in err
