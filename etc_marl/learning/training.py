"""Train triggering policies with stable-baselines3 PPO on :class:`SharedPolicyVecEnv` (needs the rl extra).

``train(scenario, config, **overrides)`` (``etc-marl train``) runs PPO with parameter sharing over the agents
and batched episodes; its options are the fields of :class:`etc_marl.learning.config.TrainConfig` (and of
its :class:`etc_marl.envs.config.EnvConfig`), documented and given their defaults there. It runs with
``torch.set_num_threads(1)`` (2-core machines), TensorBoard logs in ``OUT/tb``, a progress line,
periodic evaluation on validation seeds 900 000 … (``OUT/eval.csv``; not the comparison's held-out block
1 000 000 …, so that watching training does not select on the seeds results are reported on), checkpoints
written atomically (``OUT/checkpoint.zip`` + ``OUT/state.json``: a ``kill -9`` leaves the last complete
one) and ``resume`` continuing from the checkpoint's step count (the evaluations made after it are
dropped: the resumed run makes them again). An ``OUT`` that holds an earlier run is refused unless
``resume`` or ``force``. At the end the actor is exported to ``OUT/policy.npz`` with its sidecar
``OUT/policy.json``, which :class:`etc_marl.baselines.LearnedPolicy` loads without torch.

``warm_start=TEACHER`` (``--warm-start FILE``) first fits the actor to a teacher's broadcast decisions on the
teacher's own trajectories (behaviour cloning, :func:`behaviour_clone`), then runs PPO from there. The
teacher may read what the policy cannot — an :class:`etc_marl.baselines.OpenLoopSchedule` reads the clock —
and the student keeps only what the local observation can express; from a random start PPO in broadcast
mode collapses to "never" (docs/RESULTS.md).

``train_front(...)`` (``etc-marl train-front``) trains one policy per λ (and action mode) into
``OUT/<mode>_lam<λ>/``, skipping those already exported, so it resumes too
(:class:`etc_marl.learning.config.FrontConfig`).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from etc_marl.analysis.evaluation import evaluate
from etc_marl.baselines.learned import FORMAT, LearnedPolicy
from etc_marl.core.observation import OBS_DIM_ACK, OBS_DIM_HISTORY, layout
from etc_marl.envs.core import ACTION_MODES
from etc_marl.learning.config import PPO_DEFAULTS, FrontConfig, TrainConfig, configure
from etc_marl.scenario import Scenario, ScenarioError, resolve_scenario
from etc_marl.util.atomic import atomic_write
from etc_marl.util.paths import path_component

VALIDATION_SEED = 900_000  # the evaluation during training; the comparison's held-out block starts at 1 000 000
DEFAULTS = PPO_DEFAULTS  # the name examples and benchmarks import


class MissingExtraError(ImportError):
    """Training was asked for without the rl extra (torch, stable-baselines3) installed."""


def _import_rl():
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError as err:
        raise MissingExtraError("training needs the rl extra: pip install torch==2.13.0 'etc_marl[rl]'") from err
    return torch, PPO, BaseCallback


def git_revision() -> str:
    try:
        return (
            subprocess.run(
                ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).parent
            ).stdout.strip()
            or "unknown"
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def actor_layers(model) -> tuple[list[tuple[np.ndarray, np.ndarray]], str, np.ndarray | None]:
    """The actor of an SB3 ActorCriticPolicy as numpy (W, b) pairs, its activation and log_std."""
    import torch.nn as nn

    pol = model.policy
    layers = []
    act = None
    for m in pol.mlp_extractor.policy_net:
        if isinstance(m, nn.Linear):
            layers.append((m.weight.detach().cpu().numpy().copy(), m.bias.detach().cpu().numpy().copy()))
        elif isinstance(m, nn.Tanh):
            act = "tanh"
        elif isinstance(m, nn.ReLU):
            act = "relu"
    layers.append(
        (pol.action_net.weight.detach().cpu().numpy().copy(), pol.action_net.bias.detach().cpu().numpy().copy())
    )
    log_std = pol.log_std.detach().cpu().numpy().copy() if hasattr(pol, "log_std") else None
    return layers, act or "tanh", log_std


def export_policy(model, path: str | Path, meta: dict) -> Path:
    """Write ``path`` (.npz weights) and its .json sidecar atomically; returns the .npz path."""
    path = Path(path).with_suffix(".npz")
    layers, act, log_std = actor_layers(model)
    arrays = {}
    for k, (W, b) in enumerate(layers):
        arrays[f"W{k}"] = W
        arrays[f"b{k}"] = b
    if log_std is not None:
        arrays["log_std"] = log_std
    atomic_write(path, lambda fh: np.savez(fh, **arrays))
    # layout 2 when the policy was trained on acknowledgements (D40), 3 with the history fields (D64): its input's
    # width says which
    width = layers[0][0].shape[1]
    lay = layout(width == OBS_DIM_ACK, history=width == OBS_DIM_HISTORY)
    side = {"format": FORMAT, "activation": act, "obs_layout": lay, **meta}
    atomic_write(path.with_suffix(".json"), json.dumps(side, indent=2))
    return path


#: The files a run writes into its directory (``tb/`` aside): an ``out`` holding one of them holds a run.
RUN_FILES = (
    "checkpoint.zip",
    "state.json",
    "policy.npz",
    "policy.json",
    "eval.csv",
    "eval_policy.npz",
    "eval_policy.json",
    "warm_start.npz",
    "warm_start.json",
)
EVAL_HEADER = "timesteps,wall_seconds,r_com,P_T,P_tail,eps0_T,return"
_STATE_KEYS = ("action_mode", "lam", "reward_mode", "obs_normalization")


def default_out(scenario: Scenario, config: TrainConfig) -> Path:
    """Where a run goes when ``out`` is not given: ``runs/SCENARIO-MODE-lamλ``."""
    return Path("runs") / f"{path_component(scenario.name)}-{config.env.action_mode}-lam{config.env.lam:g}"


def _check(cfg: TrainConfig) -> None:
    """The options no other part checks (the environment's are FormationBatch's, the scenario's its own)."""
    for name, low in (
        ("num_envs", 1),
        ("eval_seeds", 1),
        ("bc_epochs", 0),
        ("critic_warmup", 0),
        ("eval_every", 1),
        ("checkpoint_every", 1),
    ):
        value = getattr(cfg, name)
        if value is None and name in ("eval_every", "checkpoint_every"):
            continue
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise ValueError(f"{name}: got {value!r}, expected an integer >= {low}")
    if cfg.resume and cfg.force:
        raise ValueError(
            "force: got True together with resume, expected one of them (force starts the run over, "
            "resume continues it)"
        )


def _prepare_out(out: Path, cfg: TrainConfig) -> None:
    """Refuse to write a fresh run over an earlier one unless told to (``force`` deletes its files first)."""
    if cfg.resume or not out.exists():
        return
    existing = [name for name in RUN_FILES if (out / name).exists()]
    if not existing:
        return
    if not cfg.force:
        raise ValueError(
            f"out: {out} holds an earlier run ({', '.join(existing)}): continue it with resume "
            "(--resume), start it over with force (--force, deletes those files), or choose another out"
        )
    for name in existing:
        (out / name).unlink()
    shutil.rmtree(out / "tb", ignore_errors=True)  # its TensorBoard logs would otherwise mix with the new run's


def _read_state(state_file: Path) -> dict:
    """state.json of a checkpoint (wall time and the settings a resume must keep); a damaged file is named."""
    if not state_file.exists():
        return {}
    try:
        st = json.loads(state_file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        st, why = None, f"not valid JSON ({err})"
    else:
        why = "not a JSON object"
    if not isinstance(st, dict):
        raise ValueError(
            f"resume: {state_file} is {why}: delete it to resume from checkpoint.zip alone (it holds "
            "the step count; state.json the wall time and the settings checked), or start over "
            "with force (--force)"
        )
    return st


def _trim_evaluations(path: Path, step: int) -> None:
    """Drop the rows of ``eval.csv`` after the checkpoint's ``step``: they were made by weights the resumed run
    does not have, and it evaluates those steps again (one row per step). Rewritten atomically."""
    if not path.exists():
        return
    lines = path.read_text().splitlines()
    what = (
        "delete it (the evaluations after the checkpoint are made again; those before are lost) or start over "
        "with force (--force)"
    )
    if not lines or lines[0] != EVAL_HEADER:
        raise ValueError(f"resume: {path} does not start with the header {EVAL_HEADER!r}: {what}")
    keep = []
    for number, line in enumerate(lines[1:], 2):
        cells = line.split(",")
        try:
            n = int(cells[0])
            if len(cells) != EVAL_HEADER.count(",") + 1:
                raise ValueError
            [float(c) for c in cells[1:]]
        except ValueError:
            raise ValueError(f"resume: {path} line {number} is damaged ({line[:60]!r}): {what}") from None
        if n <= step:
            keep.append(line)
    if len(keep) != len(lines) - 1:
        atomic_write(path, "\n".join([EVAL_HEADER, *keep]) + "\n")


def _load_checkpoint(PPO, ckpt: Path, venv):
    """The checkpoint's model; a file that cannot be loaded (truncated, not a zip, another action space) is named
    with what to do rather than left to SB3's message."""
    try:
        return PPO.load(ckpt, env=venv, device="cpu")
    except (AssertionError, ValueError, KeyError, EOFError, RuntimeError, OSError, zipfile.BadZipFile) as err:
        raise ValueError(
            f"resume: the checkpoint {ckpt} cannot be loaded ({type(err).__name__}: {err}): it is "
            "damaged or from another configuration; delete it and state.json to start over in the "
            "same directory, or pass force (--force)"
        ) from err


def _rollouts_to(done: int, target: int, per_rollout: int) -> int:
    """The step count after learning from ``done`` towards ``target``: SB3 collects whole rollouts."""
    return done if done >= target else done + -(-(target - done) // per_rollout) * per_rollout


def train(
    scenario: Scenario | str | Path = "di-formation", config: TrainConfig | None = None, **overrides: Any
) -> Path:
    """Train (or resume) one PPO triggering policy; returns the exported policy's path (``OUT/policy.npz``).

    ``config`` (default :class:`~etc_marl.learning.config.TrainConfig`, whose fields document every option
    and hold the defaults ``etc-marl train`` shows) updated with ``overrides``: any field of TrainConfig or
    of its :class:`~etc_marl.envs.config.EnvConfig`, e.g. ``train(sc, timesteps=20_000, action_mode="eta",
    lam=0.03)``. The defaults: local rewards with the shaping term w_e = 1, 600 000 agent-steps (without
    the shaping, local-reward runs collapsed to *never*: docs/RESULTS.md).

    ``timesteps`` is rounded up to whole PPO rollouts (n_steps × num_envs × N agent-steps; said on stderr
    when it changes anything); the sidecar's ``timesteps`` is the number run. An ``out`` that holds an
    earlier run is refused unless ``resume`` (continue it: evaluations after its checkpoint are dropped,
    they are made again) or ``force`` (delete its files and start over).

    ``warm_start``: a teacher policy, or the path of a schedule file (:mod:`etc_marl.learning.schedule_search`),
    cloned into the actor before PPO starts (``bc_epochs`` epochs; fresh runs only, a resumed run has its
    weights). ``critic_warmup``: with a warm start, the first this-many agent-steps train the critic only
    (the cloned actor frozen), so that PPO's first advantages are not those of an untrained critic.
    """
    cfg = configure(config or TrainConfig(), overrides)
    _check(cfg)
    torch, PPO, BaseCallback = _import_rl()
    from etc_marl.envs.sb3 import SharedPolicyVecEnv

    torch.set_num_threads(1)
    sc = resolve_scenario(scenario)
    if cfg.horizon is not None:
        try:
            sc = sc.replace(T=cfg.horizon)
        except ScenarioError as err:
            raise ValueError(f"horizon: got {cfg.horizon!r}, expected {err.expected}") from None
    out = Path(cfg.out) if cfg.out is not None else default_out(sc, cfg)
    env, timesteps, lam = cfg.env, cfg.timesteps, cfg.env.lam
    warm_start = cfg.warm_start
    if (
        isinstance(timesteps, bool)
        or not isinstance(timesteps, int | np.integer)
        or timesteps < (0 if warm_start is not None else 1)
    ):
        raise ValueError(
            f"timesteps: got {timesteps!r}, expected a positive number of agent-steps (0 is allowed "
            "with a warm start: the cloned actor is exported as it is)"
        )
    if warm_start is not None and env.action_mode != "broadcast":
        raise ValueError(f"warm_start: needs action_mode 'broadcast', got {env.action_mode!r}")
    venv = SharedPolicyVecEnv(sc, num_envs=cfg.num_envs, **env.kwargs())
    kwargs = cfg.ppo()
    kwargs["batch_size"] = min(kwargs["batch_size"], kwargs["n_steps"] * venv.num_envs)
    rollout_size = kwargs["n_steps"] * venv.num_envs  # agent-steps per PPO rollout (venv.num_envs = B·N)
    eval_every = cfg.eval_every or max(rollout_size, timesteps // 10)
    checkpoint_every = cfg.checkpoint_every or max(rollout_size, timesteps // 20)
    meta = {
        "action_mode": env.action_mode,
        "obs_normalization": env.obs_normalization,
        "lam": lam,
        "eta_max": venv.core.eta_max,
        "scenario": sc.to_dict(),
        "seed": cfg.seed,
        "reward_mode": env.reward_mode,
        "num_envs": cfg.num_envs,
        "git_revision": git_revision(),
        "ppo": kwargs,
        "env_kwargs": {k: v for k, v in env.kwargs().items() if k not in _STATE_KEYS},
        "eta_action": "unit" if venv.unit_eta else "raw",
        "command": cfg.command or " ".join(sys.argv),
    }
    teacher = None
    if warm_start is not None:
        if isinstance(warm_start, str | Path):
            from etc_marl.learning.schedule_search import OpenLoopSchedule

            teacher = OpenLoopSchedule.load(warm_start)
            if teacher.scenario_searched is not None and teacher.scenario_searched != sc.to_dict():
                diff = sorted(
                    k
                    for k in set(sc.to_dict()) | set(teacher.scenario_searched)
                    if sc.to_dict().get(k) != teacher.scenario_searched.get(k)
                )
                raise ValueError(
                    f"warm_start: the schedule {warm_start} was searched on another scenario "
                    f"(fields {diff} differ): train on the scenario it was searched on (with its "
                    "horizon: --horizon)"
                )
        else:
            teacher = warm_start
        meta["warm_start"] = {
            "teacher": str(warm_start) if isinstance(warm_start, str | Path) else repr(warm_start),
            "bc_epochs": int(cfg.bc_epochs),
            "critic_warmup": int(cfg.critic_warmup),
        }
    _prepare_out(out, cfg)
    out.mkdir(parents=True, exist_ok=True)
    ckpt = out / "checkpoint.zip"
    state_file = out / "state.json"
    eval_file = out / "eval.csv"
    started = time.time()
    prior_wall = 0.0
    if cfg.resume and ckpt.exists():
        st = _read_state(state_file)
        for key in _STATE_KEYS:
            if key in st and st[key] != meta[key]:
                raise ValueError(
                    f"resume {out}: the checkpoint was trained with {key} = {st[key]!r}, this run asks "
                    f"for {meta[key]!r}: pass the same value or another out"
                )
        model = _load_checkpoint(PPO, ckpt, venv)
        prior_wall = float(st.get("wall_seconds", 0.0))
        print(f"resuming from {ckpt} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        model = PPO(
            "MlpPolicy", venv, seed=cfg.seed, verbose=0, device="cpu", tensorboard_log=str(out / "tb"), **kwargs
        )
        if teacher is not None:
            meta["warm_start"]["clone"] = behaviour_clone(model, venv, teacher, epochs=cfg.bc_epochs, seed=cfg.seed + 1)
            print(
                f"behaviour cloning of {meta['warm_start']['teacher']}: {meta['warm_start']['clone']}", file=sys.stderr
            )
            export_policy(model, out / "warm_start", meta)
    done_steps = model.num_timesteps
    _trim_evaluations(eval_file, done_steps)
    warmup = min(int(cfg.critic_warmup), timesteps) if warm_start is not None else 0
    planned = _rollouts_to(_rollouts_to(done_steps, warmup, rollout_size), timesteps, rollout_size)
    if planned != max(timesteps, done_steps):
        print(
            f"timesteps: {timesteps:,} is not a whole number of PPO rollouts ({kwargs['n_steps']} steps × "
            f"{cfg.num_envs} episodes × {sc.N} agents = {rollout_size:,} agent-steps each): training to "
            f"{planned:,} agent-steps",
            file=sys.stderr,
        )
    show = sys.stderr.isatty() if cfg.progress is None else cfg.progress

    class Hooks(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_ckpt = (done_steps // checkpoint_every + 1) * checkpoint_every
            self.next_eval = (done_steps // eval_every + 1) * eval_every
            self.last_print = 0.0

        def _on_step(self) -> bool:
            n = self.model.num_timesteps
            if n >= self.next_ckpt:
                self.next_ckpt += checkpoint_every
                save_checkpoint(self.model)
            if n >= self.next_eval:
                self.next_eval += eval_every
                self._evaluate(n)
            if show and time.time() - self.last_print > 1.0:
                self.last_print = time.time()
                frac = min(1.0, n / max(planned, 1))
                sys.stderr.write(
                    f"\r[{'#' * int(30 * frac):<30s}] {n:,}/{planned:,} agent-steps {time.time() - started:6.0f} s"
                )
                sys.stderr.flush()
            return True

        def _evaluate(self, n: int) -> None:
            p = export_policy(self.model, out / "eval_policy", meta)
            seeds = range(VALIDATION_SEED, VALIDATION_SEED + cfg.eval_seeds)
            s = evaluate(
                LearnedPolicy(p), sc, seeds, lam=lam, obs_normalization=env.obs_normalization, eta_max=venv.core.eta_max
            )
            line = (
                f"{n},{time.time() - started + prior_wall:.1f},{s.mean['r_com']:.4f},{s.mean['P_T']:.6g},"
                f"{s.mean['P_tail']:.6g},{s.mean['eps0_T']:.6g},{s.mean['episode_return']:.6g}\n"
            )
            # the whole file rewritten atomically: a kill leaves whole rows only
            before = eval_file.read_text() if eval_file.exists() else EVAL_HEADER + "\n"
            atomic_write(eval_file, before + line)
            self.logger.record("eval/r_com", s.mean["r_com"])
            self.logger.record("eval/P_T", s.mean["P_T"])
            self.logger.record("eval/P_tail", s.mean["P_tail"])

    def save_checkpoint(m) -> None:
        atomic_write(ckpt, m.save)
        atomic_write(
            state_file,
            json.dumps(
                {
                    "num_timesteps": int(m.num_timesteps),
                    "wall_seconds": time.time() - started + prior_wall,
                    **{k: meta[k] for k in _STATE_KEYS},
                }
            ),
        )

    if done_steps < warmup:
        # a cloned actor meets a critic that has never been trained: its first advantages are noise and
        # PPO's first updates would undo the cloning; so train the critic alone first (actor frozen)
        actor = [*model.policy.mlp_extractor.policy_net.parameters(), *model.policy.action_net.parameters()]
        for prm in actor:
            prm.requires_grad_(False)
        model.learn(warmup - done_steps, callback=Hooks(), reset_num_timesteps=False, tb_log_name="ppo")
        for prm in actor:
            prm.requires_grad_(True)
        done_steps = model.num_timesteps
    remaining = timesteps - done_steps
    if remaining > 0:
        model.learn(remaining, callback=Hooks(), reset_num_timesteps=False, tb_log_name="ppo")
        if show:
            sys.stderr.write("\n")
    save_checkpoint(model)
    meta["timesteps"] = int(model.num_timesteps)
    meta["wall_seconds"] = round(time.time() - started + prior_wall, 1)
    return export_policy(model, out / "policy", meta)


def behaviour_clone(
    model,
    venv,
    teacher,
    *,
    episodes: int = 3,
    epochs: int = 80,
    lr: float = 1e-3,
    batch_size: int = 4096,
    seed: int = 0,
) -> dict:
    """Fit ``model``'s actor (broadcast mode) to ``teacher``'s decisions by maximum likelihood.

    The teacher drives ``venv`` (a :class:`SharedPolicyVecEnv`, observations ``[B·N, D]`` seen by the
    teacher as ``[B, N, D]``) for ``episodes`` episodes per sub-episode; every decision is a sample. Returns
    ``{"samples", "teacher_rate", "agreement", "recall"}`` measured on the samples after the last epoch
    (recall: the share of the teacher's broadcasts the argmax actor reproduces).
    """
    import torch

    if venv.core.action_mode != "broadcast":
        raise ValueError(
            f"behaviour_clone: the env's action_mode is {venv.core.action_mode!r}, expected "
            "'broadcast' (a teacher's decisions are broadcast decisions)"
        )
    core = venv.core
    B, N = core.B, core.N
    venv.seed(seed)
    obs = venv.reset()
    xs, ys = [], []
    for _ in range(episodes):
        teacher.reset(B, core.scenario, seed)
        for _k in range(core.max_cycles):
            a = np.asarray(teacher(obs.reshape(B, N, -1)), dtype=np.int64).reshape(-1)
            xs.append(obs.copy())
            ys.append(a)
            venv.step_async(a)
            obs, _, _, _ = venv.step_wait()
    X = torch.as_tensor(np.concatenate(xs))
    Y = torch.as_tensor(np.concatenate(ys))
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(model.policy.parameters(), lr=lr)
    for _ in range(epochs):
        for idx in torch.randperm(len(X), generator=gen).split(batch_size):
            loss = -model.policy.get_distribution(X[idx]).log_prob(Y[idx]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        pred = torch.cat([model.policy.get_distribution(x).distribution.probs.argmax(-1) for x in X.split(65536)])
    pos = Y == 1
    return {
        "samples": int(len(X)),
        "teacher_rate": float(Y.float().mean()),
        "agreement": float((pred == Y).float().mean()),
        "recall": float((pred[pos] == 1).float().mean()) if bool(pos.any()) else float("nan"),
    }


def train_front(
    scenario: Scenario | str | Path = "di-formation", config: FrontConfig | None = None, **overrides: Any
) -> list[Path]:
    """One policy per (action mode, λ) into ``OUT/MODE_lamλ/``; finished ones (exported) are skipped,
    unfinished ones resumed. ``config`` (default :class:`~etc_marl.learning.config.FrontConfig`) updated
    with ``overrides``: fields of FrontConfig, of its TrainConfig or of that one's EnvConfig."""
    cfg = configure(config or FrontConfig(), overrides)
    for name in ("lams", "action_modes"):
        if not getattr(cfg, name):
            raise ValueError(f"{name}: got {getattr(cfg, name)!r}, expected at least one")
    bad = [m for m in cfg.action_modes if m not in ACTION_MODES]
    if bad:  # before the first run trains for hours, not after
        raise ValueError(f"action_modes: got {bad[0]!r}, expected modes from {ACTION_MODES}")
    sc = resolve_scenario(scenario)
    out = Path(cfg.out) if cfg.out is not None else Path("runs") / f"front-{path_component(sc.name)}"
    paths = []
    for mode in cfg.action_modes:
        for lam in cfg.lams:
            d = out / f"{mode}_lam{lam:g}"
            if (d / "policy.npz").exists() and (d / "policy.json").exists():
                paths.append(d / "policy.npz")
                continue
            paths.append(train(sc, cfg.train, action_mode=mode, lam=lam, out=str(d), resume=True, force=False))
    return paths
