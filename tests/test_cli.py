"""The ``etc-marl`` command line: simulate's JSON schema and summary, --plot, errors, and a quick reproduce."""

import csv
import json
import subprocess
import sys

import pytest

from etc_marl import preset
from etc_marl.cli import main

SHORT = ["--T", "0.5"]  # 50 slots: fast, still a few broadcasts

JSON_KEYS = {
    "scenario": str,
    "seed": int,
    "policy": str,
    "model": str,
    "estimator": str,
    "T": float,
    "dt": float,
    "dmax": float,
    "eta": float,
    "eta2": float,
    "N": int,
    "num_slots": int,
    "max_messages": int,
    "messages": int,
    "r_com": float,
    "r_com_excl_t0": float,
    "P_T": float,
    "P_tail": float,
    "eps0_T": float,
    "diverged": bool,
    "xi_reason": str,
    "event_times": list,
}


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_simulate_json_schema(capsys):
    rc, out, err = run(
        capsys, "simulate", "--scenario", "di-formation", "--json", "--seed", "3", "--dmax", "4", "--eta", "3", *SHORT
    )
    assert rc == 0, err
    data = json.loads(out)  # exactly one JSON object on stdout
    for key, typ in JSON_KEYS.items():
        assert key in data, key
        assert isinstance(data[key], typ), (key, data[key])
    assert data["scenario"] == "di-formation" and data["seed"] == 3 and data["policy"] == "ctc"
    assert data["dmax"] == 4.0 and data["eta"] == 3.0 and data["T"] == 0.5
    N, S = data["N"], data["num_slots"]
    assert (N, S, data["max_messages"]) == (6, 50, 300)
    # the paper's gains put ks on Theorem 1's bound: xi is infinite -> null, with its reason
    assert data["xi"] is None and "c3 = 0" in data["xi_reason"]
    ev = data["event_times"]
    assert len(ev) == N and all(times[0] == 0.0 for times in ev)  # every agent broadcasts at t = 0
    assert all(0.0 <= t < data["T"] for times in ev for t in times)
    assert sum(len(times) for times in ev) == data["messages"]
    assert data["r_com"] == pytest.approx(100.0 * data["messages"] / (N * S))
    assert data["r_com_excl_t0"] == pytest.approx(100.0 * (data["messages"] - N) / (N * S))
    assert data["diverged"] is False


@pytest.mark.parametrize("policy, per_agent", [("always", 50), ("never", 1), ("periodic:10", 5)])
def test_simulate_policies(capsys, policy, per_agent):
    rc, out, err = run(capsys, "simulate", "--scenario", "ss-formation", "--json", "--policy", policy, *SHORT)
    assert rc == 0, err
    data = json.loads(out)
    assert data["policy"] == policy
    assert [len(t) for t in data["event_times"]] == [per_agent] * 6


def test_simulate_tracking_and_overrides(capsys):
    rc, out, err = run(
        capsys, "simulate", "--scenario", "ss-tracking", "--json", "--estimator", "constant", "--eta2", "5", *SHORT
    )
    assert rc == 0, err
    data = json.loads(out)
    assert data["estimator"] == "constant" and data["eta2"] == 5.0 and data["eps0_T"] > 0.0


def test_simulate_summary(capsys):
    rc, out, err = run(capsys, "simulate", "--scenario", "di-tracking", *SHORT)
    assert rc == 0, err
    assert "R_com" in out and "P(q,T)" in out and "ε₀" in out and "ξ = inf" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_simulate_scenario_file(capsys, tmp_path):
    path = tmp_path / "my_run.json"
    preset("di-formation").replace(T=0.5, **{"trigger.eta": 1.0}).save(path)
    rc, out, err = run(capsys, "simulate", "--scenario", str(path), "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert data["eta"] == 1.0 and data["num_slots"] == 50


def test_simulate_plot_writes_png(capsys, tmp_path):
    path = tmp_path / "episode.png"
    rc, out, err = run(capsys, "simulate", "--scenario", "ss-tracking", "--plot", str(path), *SHORT)
    assert rc == 0, err
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert f"figure: {path}" in out


def test_simulate_plot_into_a_directory_writes_there_and_says_where(capsys, tmp_path):
    """--plot DIR wrote DIR.png beside DIR and printed "figure: DIR"."""
    rc, out, err = run(
        capsys, "simulate", "--scenario", "di-formation", "--plot", str(tmp_path), "--json", "--seed", "2", *SHORT
    )
    assert rc == 0, err
    written = tmp_path / "di-formation-ctc-seed2.png"
    assert json.loads(out)["plot"] == str(written) and written.read_bytes()[:4] == b"\x89PNG"
    assert not tmp_path.with_suffix(".png").exists()


def test_simulate_plot_never_creates_directories(capsys, tmp_path):
    """--plot /nonexistent/x.png created /nonexistent; the parent of --plot must exist."""
    target = tmp_path / "missing" / "x.png"
    rc, out, err = run(capsys, "simulate", "--scenario", "di-formation", "--plot", str(target), *SHORT)
    assert rc == 2 and out == "" and err.startswith("etc-marl: error: --plot: ") and "does not exist" in err
    assert not (tmp_path / "missing").exists()
    rc, _, err = run(capsys, "simulate", "--scenario", "di-formation", "--plot", str(tmp_path / "noext"), *SHORT)
    assert rc == 2 and "expected a file name ending in a figure format" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--scenario", "di-formation", "--policy", "sometimes"], "policy"),
        (["--scenario", "di-formation", "--policy", "periodic:0"], "periodic:K"),
        (["--scenario", "no-such-preset"], "preset"),
        (["--scenario", "missing/file.json"], "missing/file.json"),
        (["--scenario", "di-formation", "--T", "0.555"], "'T'"),
        (["--scenario", "di-formation", "--eta", "-1"], "trigger.eta"),
    ],
)
def test_simulate_errors(capsys, argv, needle):
    rc, out, err = run(capsys, "simulate", *argv)
    assert rc == 2
    assert out == ""
    assert err.startswith("etc-marl: error: ") and needle in err
    assert "Traceback" not in err


def test_bad_scenario_file_content(capsys, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"model": "XX"}))
    rc, _, err = run(capsys, "simulate", "--scenario", str(path))
    assert rc == 2 and err.startswith(f"etc-marl: error: --scenario {path}: scenario field ")


def test_console_exit_code():
    """A real process: the message on stderr and exit status 2."""
    proc = subprocess.run(
        [sys.executable, "-m", "etc_marl.cli", "simulate", "--scenario", "di-formation", "--policy", "bogus"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("etc-marl: error: --policy: got 'bogus'")


def test_no_command(capsys):
    rc, _, err = run(capsys)
    assert rc == 2 and "simulate" in err


def test_reproduce_quick_is_resumable(capsys, tmp_path):
    out = tmp_path / "rep"
    rc, stdout, err = run(
        capsys, "reproduce", "--quick", "--out", str(out), "--only", "di_formation_grid", "ss_formation"
    )
    assert rc == 0, err
    with (out / "di_formation_grid.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["seeds"] for r in rows} == {"2"}
    assert {(float(r["dmax"]), float(r["eta"])) for r in rows} == {(0.0, 0.0), (0.0, 11.0), (12.0, 0.0), (12.0, 11.0)}
    for r in rows:
        assert float(r["r_com_mean"]) > 0.0 and float(r["diverged_frac"]) == 0.0
    for name in (
        "di_formation_grid.png",
        "di_formation_grid_P_vs_Rcom.png",
        "ss_formation.png",
        "paper_comparison.md",
        "paper_comparison.csv",
        "run_info.json",
        "di_formation_grid_episodes.csv",
    ):
        assert (out / name).exists(), name
    assert "[di_formation_grid 4/4]" in err  # progress on stderr
    comparison = (out / "paper_comparison.md").read_text()
    assert "10.75" in comparison and "40.25" in comparison
    # rerun: nothing left to do, the CSV is unchanged
    before = (out / "di_formation_grid.csv").read_text()
    rc, stdout, err = run(capsys, "reproduce", "--quick", "--out", str(out), "--only", "di_formation_grid")
    assert rc == 0
    assert "4/4 points already" in err and "0 points run" in stdout
    assert (out / "di_formation_grid.csv").read_text() == before


def test_reproduce_bad_experiment(capsys, tmp_path):
    rc, _, err = run(capsys, "reproduce", "--quick", "--out", str(tmp_path), "--only", "nope")
    assert rc == 2 and err.startswith("etc-marl: error: --only: got 'nope'")


# -- the configurations the CLI's train flags come from --------------------------------------------------------
def test_env_config_mirrors_the_environment_keywords():
    """EnvConfig has FormationBatch's keyword arguments (and SharedPolicyVecEnv's unit_eta) with their defaults,
    and its Literal choices are the environment's."""
    import dataclasses
    import inspect
    import typing

    from etc_marl.core.observation import NORMALIZATIONS
    from etc_marl.envs.config import EnvConfig
    from etc_marl.envs.core import ACTION_MODES, REWARD_MODES, FormationBatch

    SharedPolicyVecEnv = pytest.importorskip("etc_marl.envs.sb3").SharedPolicyVecEnv

    sig = {
        **inspect.signature(FormationBatch.__init__).parameters,
        "unit_eta": inspect.signature(SharedPolicyVecEnv.__init__).parameters["unit_eta"],
    }
    expected = {k: p.default for k, p in sig.items() if p.kind is inspect.Parameter.KEYWORD_ONLY or k == "unit_eta"}
    assert {f.name: f.default for f in dataclasses.fields(EnvConfig)} == expected
    hints = typing.get_type_hints(EnvConfig)
    assert typing.get_args(hints["action_mode"]) == ACTION_MODES
    assert typing.get_args(hints["reward_mode"]) == REWARD_MODES
    assert typing.get_args(hints["obs_normalization"]) == NORMALIZATIONS


def test_every_config_field_is_documented():
    import dataclasses

    from etc_marl.envs.config import EnvConfig
    from etc_marl.learning.config import FrontConfig, TrainConfig
    from etc_marl.util.config_flags import field_docs

    for cls in (EnvConfig, TrainConfig, FrontConfig):
        docs = field_docs(cls)
        assert [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)] == [], cls.__name__


def test_train_is_called_with_the_configs_defaults(monkeypatch, capsys):
    """`etc-marl train` restated train()'s 20 defaults; now its flags come from TrainConfig, so with no
    options the CLI asks train() for exactly TrainConfig() (the command line aside)."""
    import dataclasses

    import etc_marl.learning.training as training
    from etc_marl.learning.config import TrainConfig

    seen = []

    def fake_train(scenario, config=None, **overrides):
        seen.append((scenario, training.configure(config or TrainConfig(), overrides)))
        raise KeyboardInterrupt  # stop here: nothing is trained

    monkeypatch.setattr(training, "train", fake_train)
    assert main(["train", "--scenario", "di-formation"]) == 130
    ((sc, cfg),) = seen
    assert sc == preset("di-formation")  # resolved once, at the boundary
    assert dataclasses.replace(cfg, command=None) == TrainConfig()
    assert cfg.command == "etc-marl train --scenario di-formation"
    # and the flags reach the config they name
    seen.clear()
    main(
        [
            "train",
            "--scenario",
            "di-formation",
            "--lambda",
            "0.1",
            "--eta-space",
            "raw",
            "--w-p",
            "3",
            "--learning-rate",
            "1e-3",
            "--action-mode",
            "eta",
            "--timesteps",
            "5000",
            "--force",
        ]
    )
    cfg = seen[0][1]
    assert (cfg.env.lam, cfg.env.unit_eta, cfg.env.w_P, cfg.env.action_mode) == (0.1, False, 3.0, "eta")
    assert (cfg.timesteps, cfg.force, cfg.ppo()["learning_rate"]) == (5000, True, 1e-3)


def test_train_front_cli_and_function_train_the_same_runs(monkeypatch, tmp_path, capsys):
    """train-front's defaults differed between the CLI (λ 0.003…0.1, eta) and train_front() (λ 0.001…0.1,
    broadcast): both now come from FrontConfig."""
    import etc_marl.learning.training as training
    from etc_marl.learning.config import TrainConfig

    calls = []

    def fake_train(scenario, config=None, **overrides):
        cfg = training.configure(config or TrainConfig(), overrides)
        calls.append(
            (cfg.env.action_mode, cfg.env.lam, cfg.timesteps, cfg.num_envs, cfg.env.reward_mode, cfg.env.w_e, cfg.out)
        )
        return tmp_path / "policy.npz"

    monkeypatch.setattr(training, "train", fake_train)
    assert main(["train-front", "--scenario", "di-formation", "--out", str(tmp_path / "f")]) == 0
    from_cli, calls[:] = list(calls), []
    training.train_front("di-formation", out=str(tmp_path / "f"))
    assert calls == from_cli and [c[:2] for c in calls] == [("eta", 0.003), ("eta", 0.01), ("eta", 0.03), ("eta", 0.1)]


# -- --help ----------------------------------------------------------------------------------------------------
COMMANDS = ("compare", "train", "train-family", "train-front", "search-schedule", "simulate", "reproduce", "sweep")


def test_the_command_list_shows_no_default():
    """The subcommands' list is one positional whose default is None: "(default: None)" after every command
    told the reader nothing (it did, before the formatter skipped defaults that do not exist)."""
    from etc_marl.cli import _build_parser

    text = _build_parser().format_help()
    assert "train-family" in text and "default: None" not in text


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_and_shows_its_default(command):
    import argparse

    from etc_marl.cli import _build_parser

    parser = _build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    text = "".join(sub.format_help().split())  # the wrapping aside
    for action in sub._actions:
        if "-h" in action.option_strings:
            continue
        assert action.help, action.option_strings
        shown = sub._get_formatter()._expand_help(action)
        assert "".join(shown.split()) in text
        if action.nargs != 0 and not action.required:
            assert "default" in shown, (action.option_strings, shown)


def test_compare_help_explains_its_columns(capsys):
    assert main(["compare", "--help"]) == 0
    out = capsys.readouterr().out
    for column in ("knob", "R_com %", "P(q,T)", "P_tail", "dominated by"):
        assert f"\n  {column} " in out, column
    assert "the last quarter [0.75 T, T]" in out and "at least as good on every front key" in out


# -- errors ----------------------------------------------------------------------------------------------------
def test_usage_errors_return_2_in_process(capsys):
    """argparse's own errors (a bad int, a missing required option) return 2 from main() with the same
    'etc-marl: error:' line, instead of raising SystemExit."""
    for argv in (["compare", "--seeds", "x"], ["train"], ["simulate", "--scenario", "di-formation", "--nope"]):
        rc, out, err = run(capsys, *argv)
        assert rc == 2 and out == "" and "\netc-marl: error: " in err and "Traceback" not in err, argv


def test_keyboard_interrupt_exits_130(monkeypatch, capsys):
    import etc_marl.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.COMMANDS, "simulate", interrupted)
    rc, _, err = run(capsys, "simulate", "--scenario", "di-formation")
    assert rc == 130 and "interrupted" in err and "Traceback" not in err


def test_compare_rejects_an_empty_policy_list(capsys, tmp_path):
    """`--policies ,` ran every policy."""
    rc, out, err = run(capsys, "compare", "--policies", ",", "--seeds", "1", "--out", str(tmp_path / "c"))
    assert rc == 2 and out == "" and err.startswith("etc-marl: error: --policies: got ','")
    assert not (tmp_path / "c").exists()


SEARCH = ("search-schedule", "--scenario", "di-formation", "--messages", "2")


@pytest.mark.parametrize(
    "argv, flag, named, absent",
    [
        # out directories are created, but not their parents
        (("compare", "--policies", "periodic", "--seeds", "1", "--out", "a/b/c"), "--out", "does not exist", "a"),
        ((*SEARCH, "--out", "no/s.json"), "--out", "no", "no"),
        # a missing input file exited with 1 (an OSError) while every other bad input exited with 2
        (("compare", "--policies", "learned", "--policy-file", "p.npz", "--out", "c"), "--policy-file", "p.npz", "c"),
        ((*SEARCH, "--out", "s.json", "--init", "none.json"), "--init", "none.json", "s.json"),
    ],
)
def test_a_bad_path_exits_2_naming_the_flag(capsys, tmp_path, argv, flag, named, absent):
    paths = {"--out", "--policy-file", "--init"}  # the values of these flags are paths below tmp_path
    argv = [str(tmp_path / a) if i and argv[i - 1] in paths else a for i, a in enumerate(argv)]
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == "" and err.startswith(f"etc-marl: error: {flag}: ") and named in err, err
    assert not (tmp_path / absent).exists()


def test_search_schedule_gets_a_resolved_scenario(monkeypatch, capsys, tmp_path):
    import functools

    import etc_marl.learning.schedule_search as ss
    from etc_marl.scenario import Scenario

    got = {}

    @functools.wraps(ss.search_schedule)  # the parser reads its defaults from the signature
    def fake(scenario, messages, out, **kw):
        got.update(scenario=scenario, **kw)
        return {"score": 1.0, "evaluations": 0}

    monkeypatch.setattr(ss, "search_schedule", fake)
    path = tmp_path / "sc.json"
    preset("di-formation").replace(T=0.5).save(path)
    argv = ["search-schedule", "--scenario", str(path), "--messages", "2", "--out", str(tmp_path / "s.json")]
    assert main([*argv, "--reference-period", "5,10", "--ends", "0.4,0.5"]) == 0
    assert isinstance(got["scenario"], Scenario) and got["scenario"].T == 0.5
    assert (
        got["reference_period"] == (5, 10) and got["ends"] == (0.4, 0.5) and list(got["seeds"]) == list(range(500, 516))
    )


# -- the shipped policies: picked by compatibility, not by name ------------------------------------------------
def test_shipped_policies_are_picked_by_compatibility(tmp_path):
    from etc_marl.baselines.shipped import select_shipped, shipped_policies

    names = {p.stem for p in shipped_policies("di-formation")}
    assert names == {
        "di-formation-cloned-ppo",
        "di-formation-cloned",
        "di-formation-eta-lam0.003",
        "di-formation-eta-lam0.03",
        "di-formation-eta-lam0.1",
    }
    # a file that keeps the name but changes the perturbation gets none of them, and says why
    modified = preset("di-formation").replace(**{"perturbation.dmax": 3.0})
    assert modified.name == "di-formation"
    fit, skipped = select_shipped(modified)
    assert fit == [] and all("perturbation.dmax" in why for p, why in skipped if p.stem in names)
    # a copy under another name (and another horizon: the policies read no clock) gets them
    copy = tmp_path / "my-copy.json"
    preset("di-formation").replace(T=0.5).save(copy)
    assert {p.stem for p in shipped_policies(str(copy))} == names
    assert {p.stem for p in shipped_policies("ss-tracking")} == set()


def test_compare_says_which_shipped_policies_it_loaded(capsys, tmp_path):
    copy = tmp_path / "renamed.json"
    preset("di-formation").replace(T=0.2).save(copy)
    rc, out, err = run(
        capsys,
        "compare",
        "--scenario",
        str(copy),
        "--policies",
        "learned",
        "--seeds",
        "1",
        "--out",
        str(tmp_path / "c"),
        "--json",
    )
    assert rc == 0, err
    assert {r["tag"] for r in json.loads(out)["records"]} == {
        "di-formation-cloned-ppo",
        "di-formation-cloned",
        "di-formation-eta-lam0.003",
        "di-formation-eta-lam0.03",
        "di-formation-eta-lam0.1",
    }
    assert "learned: loaded the shipped di-formation-cloned-ppo, " in err
    assert (
        "learned: skipped di-tracking-eta-lam0.003, di-tracking-eta-lam0.03: trained on a scenario that differs "
        "in gains.k0, reference" in err
    )
    bad = tmp_path / "di-formation.json"  # keeps the preset's name, changes η
    preset("di-formation").replace(T=0.2, **{"trigger.eta": 4.0}).save(bad)
    rc, out, err = run(
        capsys,
        "compare",
        "--scenario",
        str(bad),
        "--policies",
        "periodic,learned",
        "--seeds",
        "1",
        "--out",
        str(tmp_path / "d"),
        "--json",
    )
    assert rc == 0, err
    assert {r["policy"] for r in json.loads(out)["records"]} == {"periodic"}
    assert "no learned policy fits scenario 'di-formation'" in err and "differs in trigger.eta" in err


def test_a_relative_out_inside_the_working_directory_creates_its_folders(capsys, tmp_path, monkeypatch):
    """`--out results/x` (the docs' form) works in a fresh checkout; an absolute path still needs its parent."""
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(capsys, "reproduce", "--quick", "--out", "results/rep", "--only", "ss_formation")
    assert rc == 0, err
    assert (tmp_path / "results" / "rep" / "ss_formation.csv").exists()
    rc, out, err = run(capsys, "reproduce", "--quick", "--out", "../escape/rep", "--only", "ss_formation")
    assert rc == 2 and "does not exist" in err and not (tmp_path.parent / "escape").exists()


def test_train_over_a_family_runs_the_family_recipe_and_refuses_ppo_options(monkeypatch, tmp_path, capsys):
    """`etc-marl train --scenario FAMILY` runs the recipe that reaches the baselines (D43), with its defaults,
    --seed and --out; a PPO option there is an error that names it instead of being silently dropped."""
    import etc_marl.learning.family_recipe as recipe
    from etc_marl.learning.family_recipe import FamilyTrainConfig
    from etc_marl.scenario.families import family

    seen = []

    def fake_train_family(fam, cfg):
        seen.append((fam, cfg))
        raise KeyboardInterrupt  # stop here: nothing is trained

    monkeypatch.setattr(recipe, "train_family", fake_train_family)
    out = str(tmp_path / "run")
    assert main(["train", "--scenario", "di-formation-family", "--seed", "3", "--out", out]) == 130
    ((fam, cfg),) = seen
    assert fam.to_dict() == family("di-formation-family").to_dict()
    assert cfg == FamilyTrainConfig(seed=3, out=out)
    capsys.readouterr()
    assert main(["train", "--scenario", "di-formation-family", "--timesteps", "5000", "--lambda=0.1"]) == 2
    err = capsys.readouterr().err
    assert "--timesteps, --lambda: PPO's options" in err and "train-family --scenario di-formation-family" in err
    assert len(seen) == 1
