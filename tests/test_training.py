"""Training: a short PPO run, its checkpoint, resume, export to numpy, and the sidecar's validation."""

import json
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from etc_marl import preset  # noqa: E402
from etc_marl.analysis.compare import run_compare  # noqa: E402
from etc_marl.baselines.learned import LearnedPolicy  # noqa: E402
from etc_marl.learning.training import train  # noqa: E402

SC = preset("di-formation").replace(T=0.4)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    path = train(SC, timesteps=2000, num_envs=4, out=out, progress=False, seed=0)
    return out, path


def test_train_writes_checkpoint_and_loadable_policy(trained):
    out, path = trained
    assert (out / "checkpoint.zip").exists() and (out / "state.json").exists()
    assert (out / "eval.csv").read_text().startswith("timesteps,")
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["seed"] == 0 and meta["lam"] == 0.01 and meta["timesteps"] >= 2000
    pol = LearnedPolicy(path)
    obs = np.zeros((3, SC.N, 25), np.float32)
    assert pol(obs).shape == (3, SC.N) and pol(obs).dtype == np.bool_
    summaries, dom = run_compare(SC, policies=["analytic", "learned"], num_seeds=2, learned=[pol], progress=False)
    assert any(s.policy == "learned" for s in summaries)
    assert len(dom) == len(summaries)


def test_numpy_actor_equals_sb3_actor(trained):
    out, path = trained
    model = PPO.load(out / "checkpoint.zip", device="cpu")
    pol = LearnedPolicy(path)
    obs = np.random.default_rng(1).normal(scale=3.0, size=(256, 25)).astype(np.float32)
    with torch.no_grad():
        latent = model.policy.mlp_extractor.forward_actor(torch.as_tensor(obs))
        logits = model.policy.action_net(latent).numpy()
        actions, _ = model.predict(obs, deterministic=True)
    assert np.max(np.abs(pol.head(obs) - logits)) < 1e-6
    assert np.array_equal(pol(obs).astype(int), actions)


def test_resume_continues_from_checkpoint_step_count(trained, tmp_path):
    out, _ = trained
    run = tmp_path / "run"
    shutil.copytree(out, run)
    before = json.loads((run / "state.json").read_text())["num_timesteps"]
    path = train(SC, timesteps=before + 1000, num_envs=4, out=run, resume=True, progress=False)
    after = json.loads((run / "state.json").read_text())["num_timesteps"]
    assert after >= before + 1000
    # it continued: the step count grew by about the extra budget, not by a whole new run
    assert after - before < before + 1000
    assert json.loads(path.with_suffix(".json").read_text())["timesteps"] == after


def test_sidecar_is_validated(trained, tmp_path):
    _, path = trained
    dst = tmp_path / "p.npz"
    shutil.copy(path, dst)
    meta = json.loads(path.with_suffix(".json").read_text())
    bad = dict(meta, obs_layout={**meta["obs_layout"], "dim": 17})
    dst.with_suffix(".json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="obs_layout"):
        LearnedPolicy(dst)
    del meta["action_mode"]
    dst.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="action_mode"):
        LearnedPolicy(dst)
    dst.with_suffix(".json").unlink()
    with pytest.raises(FileNotFoundError, match="json"):
        LearnedPolicy(dst)


def test_resume_after_kill_9(tmp_path):
    """A run killed with SIGKILL after a checkpoint resumes from that checkpoint's step count."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "etc_marl.cli",
        "train",
        "--scenario",
        "di-formation",
        "--timesteps",
        "400000",
        "--num-envs",
        "4",
        "--out",
        str(out),
        "--seed",
        "0",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    state = out / "state.json"
    deadline = time.time() + 240
    try:
        while not state.exists() and time.time() < deadline:
            time.sleep(0.2)
        assert state.exists(), "no checkpoint written"
        time.sleep(0.5)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    saved = json.loads(state.read_text())["num_timesteps"]
    assert 0 < saved < 400000
    assert not (out / "policy.npz").exists(), "the run was killed before it finished"
    model = PPO.load(out / "checkpoint.zip", device="cpu")  # the checkpoint on disk is complete
    assert model.num_timesteps == saved
    with pytest.raises(ValueError, match="action_mode"):
        train("di-formation", action_mode="eta", timesteps=saved + 2000, num_envs=4, out=out, resume=True)
    path = train("di-formation", timesteps=saved + 2000, num_envs=4, out=out, resume=True, progress=False)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert saved + 2000 <= meta["timesteps"] < saved + 2000 + 4 * 6 * 32 * 2


def test_train_front_skips_finished_policies(tmp_path):
    from etc_marl.learning.training import train_front

    paths = train_front(SC, lams=(0.01, 0.1), out=tmp_path, timesteps=800, num_envs=2, progress=False)
    assert [p.parent.name for p in paths] == ["eta_lam0.01", "eta_lam0.1"]  # FrontConfig's action mode
    stamps = [p.stat().st_mtime_ns for p in paths]
    again = train_front(SC, lams=(0.01, 0.1), out=tmp_path, timesteps=800, num_envs=2, progress=False)
    assert again == paths and [p.stat().st_mtime_ns for p in again] == stamps


def test_behaviour_clone_reproduces_a_teacher(tmp_path):
    """Cloning periodic(4) (a rule on the observation's "since" field) gives an actor that agrees with it on
    fresh episodes, and the exported numpy policy then sends what the teacher sends."""
    from etc_marl.analysis.evaluation import evaluate
    from etc_marl.baselines.simple import Periodic
    from etc_marl.envs.sb3 import SharedPolicyVecEnv
    from etc_marl.learning.training import DEFAULTS, behaviour_clone, export_policy

    torch.set_num_threads(1)
    venv = SharedPolicyVecEnv(SC, num_envs=8)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", **{**DEFAULTS, "batch_size": 256})
    stats = behaviour_clone(model, venv, Periodic(4), episodes=2, epochs=200, batch_size=256, seed=3)
    assert stats["samples"] == 2 * 8 * SC.N * (SC.num_slots - 1)
    assert stats["teacher_rate"] == pytest.approx(0.25, abs=0.02)
    assert stats["agreement"] > 0.98 and stats["recall"] > 0.95
    meta = {
        "action_mode": "broadcast",
        "obs_normalization": "symlog",
        "lam": 0.01,
        "eta_max": 50.0,
        "scenario": SC.to_dict(),
        "seed": 0,
    }
    pol = LearnedPolicy(export_policy(model, tmp_path / "bc", meta))
    a, b = evaluate(pol, SC, [11, 12]), evaluate(Periodic(4), SC, [11, 12])
    assert abs(a.mean["messages"] - b.mean["messages"]) <= 0.05 * b.mean["messages"]


def test_train_with_a_schedule_warm_start(tmp_path):
    from etc_marl.learning.schedule_search import search_schedule

    sched = tmp_path / "s.json"
    search_schedule(SC, 2, sched, reference_period=10, seeds=[0], deltas=(8,))
    path = train(SC, timesteps=1000, num_envs=4, out=tmp_path / "run", progress=False, warm_start=sched, bc_epochs=5)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["warm_start"]["teacher"] == str(sched)
    assert set(meta["warm_start"]["clone"]) == {"samples", "teacher_rate", "agreement", "recall"}
    assert (tmp_path / "run" / "warm_start.npz").exists()
    with pytest.raises(ValueError, match=r"searched on another scenario \(fields \['T'\] differ\)"):
        train(SC.replace(T=0.5), timesteps=1000, num_envs=4, out=tmp_path / "run2", warm_start=sched)
    # a critic warm-up over the whole budget leaves the cloned actor exactly as it was
    frozen = train(
        SC,
        timesteps=1000,
        num_envs=4,
        out=tmp_path / "frozen",
        progress=False,
        warm_start=sched,
        bc_epochs=5,
        critic_warmup=1000,
    )
    with np.load(frozen) as a, np.load(tmp_path / "frozen" / "warm_start.npz") as b:
        assert set(a.files) == set(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    with np.load(path) as a, np.load(tmp_path / "run" / "warm_start.npz") as b:
        assert not all(np.array_equal(a[k], b[k]) for k in a.files), "without the warm-up PPO moves the actor"
    clone_only = train(
        SC, timesteps=0, num_envs=4, out=tmp_path / "clone", progress=False, warm_start=sched, bc_epochs=5
    )
    assert json.loads(clone_only.with_suffix(".json").read_text())["timesteps"] == 0
    with pytest.raises(ValueError, match="timesteps: got 0, expected a positive number"):
        train(SC, timesteps=0, num_envs=4, out=tmp_path / "run4")
    with pytest.raises(ValueError, match="warm_start: needs action_mode 'broadcast'"):
        train(SC, action_mode="eta", timesteps=1000, num_envs=4, out=tmp_path / "run3", warm_start=sched)


def test_compare_cache_tells_apart_policies_with_the_same_lambda_and_name(trained, tmp_path):
    """The resumable comparison keys a learned point by its weights, not only by λ and file name."""
    _, path = trained
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        shutil.copy(path, tmp_path / d / "policy.npz")
        shutil.copy(path.with_suffix(".json"), tmp_path / d / "policy.json")
    for d, bias in (("a", [50.0, -50.0]), ("b", [-50.0, 50.0])):  # never / always broadcast
        with np.load(tmp_path / d / "policy.npz") as z:
            arrays = {k: z[k] for k in z.files}
        last = max(int(k[1:]) for k in arrays if k.startswith("b"))
        arrays[f"b{last}"] = np.array(bias, dtype=arrays[f"b{last}"].dtype)
        np.savez(tmp_path / d / "policy.npz", **arrays)
    out = tmp_path / "cmp"  # one resume file for both runs
    a, b = (
        run_compare(SC, ["learned"], 2, out, progress=False, learned=[LearnedPolicy(tmp_path / d / "policy.npz")])[0]
        for d in ("a", "b")
    )
    assert b[-1].mean["r_com"] == 100.0 and a[-1].mean["r_com"] < 100.0


# -- the run directory: refused, forced, resumed ---------------------------------------------------------------
def _cli(capsys, *argv):
    from etc_marl.cli import main

    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


TINY = ["--scenario", "di-formation", "--horizon", "0.4", "--num-envs", "2", "--eval-seeds", "2"]


def test_cli_train_refuses_an_earlier_run_unless_resume_or_force(capsys, tmp_path):
    """A second `etc-marl train` into the same folder overwrote the policy and checkpoint and left the old
    eval rows; now it is refused (exit 2) unless --resume or --force, and --force starts clean."""
    run = tmp_path / "run"
    rc, out, err = _cli(capsys, "train", *TINY, "--timesteps", "768", "--out", str(run))
    assert rc == 0, err
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    rc, out, err = _cli(capsys, "train", *TINY, "--timesteps", "384", "--out", str(run), "--seed", "1")
    assert rc == 2 and out == ""
    assert err.startswith(f"etc-marl: error: --out: {run} holds an earlier run (checkpoint.zip, state.json, ")
    assert "--resume" in err and "--force" in err and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before  # untouched
    rc, out, err = _cli(capsys, "train", *TINY, "--timesteps", "384", "--out", str(run), "--force", "--resume")
    assert rc == 2 and "--force: " in err
    rc, out, err = _cli(capsys, "train", *TINY, "--timesteps", "384", "--out", str(run), "--seed", "1", "--force")
    assert rc == 0, err
    rows = (run / "eval.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["384"]  # the old run's 768 row is gone
    assert json.loads((run / "policy.json").read_text())["seed"] == 1


def test_cli_train_rounds_timesteps_to_whole_rollouts_and_says_so(capsys, tmp_path):
    """--timesteps 1000 silently ran 1152 (3 rollouts of 32 steps × 2 episodes × 6 agents)."""
    rc, out, err = _cli(capsys, "train", *TINY, "--timesteps", "1000", "--out", str(tmp_path / "r"))
    assert rc == 0, err
    assert (
        "timesteps: 1,000 is not a whole number of PPO rollouts (32 steps × 2 episodes × 6 agents = 384 "
        "agent-steps each): training to 1,152 agent-steps"
    ) in err
    assert "after 1,152 agent-steps" in out
    assert json.loads((tmp_path / "r" / "policy.json").read_text())["timesteps"] == 1152


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--num-envs", "0"], "--num-envs: got 0"),  # was "num_episodes: got 0"
        (["--lambda", "-1"], "--lambda: got -1.0"),  # was "lam: got -1.0"
        (["--w-p", "nan"], "--w-p: got nan"),
        (["--timesteps", "0"], "--timesteps: got 0"),
        (["--horizon", "0.555"], "--horizon: got 0.555"),  # was "scenario field 'T'"
        (["--eval-seeds", "0"], "--eval-seeds: got 0"),
        (["--action-mode", "eta", "--warm-start", "s.json"], "--warm-start: needs --action-mode 'broadcast'"),
    ],
)
def test_cli_train_errors_name_the_flag(capsys, tmp_path, argv, needle):
    rc, out, err = _cli(capsys, "train", "--scenario", "di-formation", "--out", str(tmp_path / "r"), *argv)
    assert rc == 2 and err.startswith(f"etc-marl: error: {needle}") and "Traceback" not in err
    assert not (tmp_path / "r").exists()  # nothing written for a refused run


def test_resume_drops_the_evaluations_after_the_checkpoint(tmp_path):
    """Killed just after an evaluation that postdated the last checkpoint, a resumed run wrote a second, different
    row for the same step; now the rows after the checkpoint are dropped and made again."""
    run = tmp_path / "run"
    train(SC, timesteps=768, num_envs=2, out=run, progress=False, eval_every=384, eval_seeds=2)
    assert json.loads((run / "state.json").read_text())["num_timesteps"] == 768
    with (run / "eval.csv").open("a") as fh:  # the evaluation at 1152 of weights the checkpoint does not have
        fh.write("1152,9.9,12.5,123,456,0,-7\n")
    train(SC, timesteps=1152, num_envs=2, out=run, progress=False, eval_every=384, eval_seeds=2, resume=True)
    rows = [r.split(",") for r in (run / "eval.csv").read_text().splitlines()[1:]]
    assert [r[0] for r in rows] == ["384", "768", "1152"]
    assert rows[-1][3] != "123"


def test_damaged_resume_files_are_named_with_what_to_do(trained, tmp_path):
    out, _ = trained

    def copy(name):
        d = tmp_path / name
        shutil.copytree(out, d)
        return d

    d = copy("state")
    (d / "state.json").write_text('{"num_timesteps": 2')
    with pytest.raises(ValueError, match=r"state\.json is not valid JSON .*: delete it to resume from checkpoint"):
        train(SC, timesteps=4000, num_envs=4, out=d, resume=True, progress=False)
    d = copy("ckpt")
    data = (d / "checkpoint.zip").read_bytes()
    (d / "checkpoint.zip").write_bytes(data[: len(data) // 2])
    with pytest.raises(
        ValueError,
        match=r"the checkpoint .*checkpoint\.zip cannot be loaded .*delete it and "
        r"state\.json to start over",
    ):
        train(SC, timesteps=4000, num_envs=4, out=d, resume=True, progress=False)
    d = copy("eval")
    (d / "eval.csv").write_text((d / "eval.csv").read_text() + "3000,1.0,5\n")
    with pytest.raises(ValueError, match=r"eval\.csv line \d+ is damaged \('3000,1\.0,5'\): delete it"):
        train(SC, timesteps=4000, num_envs=4, out=d, resume=True, progress=False)


def test_atomic_write_takes_a_writer_and_leaves_the_old_file_when_it_fails(tmp_path):
    from etc_marl.util.atomic import atomic_write

    f = tmp_path / "a.npz"
    atomic_write(f, lambda fh: np.savez(fh, x=np.arange(3)))
    with np.load(f) as z:
        assert z["x"].tolist() == [0, 1, 2]
    before = f.read_bytes()

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(f, broken)
    assert f.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]
    atomic_write(tmp_path / "t.txt", "λ = 0.01")
    assert (tmp_path / "t.txt").read_text(encoding="utf-8") == "λ = 0.01"
