"""Distil the privileged lookahead teacher into a local triggering policy with DAgger (needs the rl extra).

The teacher (:class:`etc_marl.baselines.teacher.LookaheadTeacher`) decides from the whole team's true state
by trying each broadcast on a copy of the episode; the student decides from agent i's local observation
only (:mod:`etc_marl.core.observation`: no episode clock, no other agent's state), so the same policy runs on
any team size, graph and horizon. DAgger (Ross, Gordon & Bagnell, "A reduction of imitation learning and
structured prediction to no-regret online learning", AISTATS 2011):

1. iteration 0 runs the teacher on the training draws and records, at every decision slot and for every
   agent, the local observation and the teacher's decision there;
2. every later iteration runs the *student* on fresh training draws — the states the student itself visits —
   and labels each of them with the teacher's decision at that state (the teacher is asked, its answer not
   executed); the data of all iterations are pooled and the student is fitted again.

The student is an MLP (tanh) with two logits, exported in the format of
:class:`etc_marl.baselines.learned.LearnedPolicy` (broadcast mode; torch-free at run time). The fit is a
weighted logistic regression: broadcasts are rare (a few per cent of the decisions), so the positive class
gets the weight ``pos_weight``.

Seeds: training draws are ``family.draw(TRAIN_SEED + k)``, k = 0 … (fresh ones every iteration), far
from the validation block and the comparison's held-out draws (5 000 000 + k, D34). Everything —
draws, teacher, rollouts, the fit (torch seeded, one thread) — is a function of ``seed``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from etc_marl.analysis.family_compare import as_family, batches
from etc_marl.baselines.learned import FORMAT, LearnedPolicy
from etc_marl.baselines.teacher import LookaheadTeacher
from etc_marl.core.observation import OBS_DIM_ACK, OBS_DIM_HISTORY, layout, local_observations
from etc_marl.core.simulator import BatchSimulator
from etc_marl.envs.spaces import clip_observations
from etc_marl.scenario import Scenario
from etc_marl.util.atomic import atomic_write

__all__ = ["TRAIN_SEED", "DaggerConfig", "collect", "distil", "fit_student"]

#: First training draw seed; iteration j of a run with seed s uses TRAIN_SEED + 100 000·s + j·draws + k.
TRAIN_SEED = 1_000


@dataclass
class DaggerConfig:
    """The recipe (each field a flag of ``etc-marl distil``)."""

    kappa: float = 0.01  # the teacher's κ (LookaheadTeacher)
    horizon: int = 40  # the teacher's lookahead H in slots
    continuation: str = "never"  # the teacher's continuation rule
    iterations: int = 4  # DAgger iterations (iteration 0 runs the teacher itself)
    draws: int = 24  # training draws per iteration
    hidden: tuple[int, ...] = (64, 64)  # the student's hidden layers
    epochs: int = 30  # passes over the pooled data per fit
    batch_size: int = 4096
    lr: float = 3e-3
    pos_weight: float = 3.0  # weight of the broadcast class in the logistic loss
    beta: float = 0.5  # iteration j ≥ 1 executes the teacher's decision with probability beta**j per decision
    seed: int = 0
    history: bool = False  # the student reads layout 3: layout 1 + agent i's history fields (D64)

    def __post_init__(self) -> None:
        for name in ("iterations", "draws", "epochs", "batch_size", "horizon"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: got {v!r}, expected an integer >= 1")
        if not (isinstance(self.beta, int | float) and 0.0 <= self.beta <= 1.0):
            raise ValueError(f"beta: got {self.beta!r}, expected a number in [0, 1]")
        for name in ("lr", "pos_weight"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: got {v!r}, expected a finite number > 0")
        if not self.hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.hidden):
            raise ValueError(f"hidden: got {self.hidden!r}, expected one or more layer widths >= 1")
        LookaheadTeacher(self.kappa, self.horizon, self.continuation)  # validates the teacher's fields


def collect(
    scenarios: list[Scenario],
    seeds: list[int],
    teacher: LookaheadTeacher,
    student: Callable[[np.ndarray], np.ndarray] | None,
    normalization: str = "symlog",
    beta: float = 0.0,
    seed: int = 0,
    history: bool = False,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Run the draws (one episode each, seeds ``seeds``) with ``student`` deciding — the teacher when None, and
    the teacher with probability ``beta`` per decision (a stream seeded by ``seed``) — and label every
    decision with the teacher's. Returns observations [M, D] float32 (D = OBS_DIM, or OBS_DIM_ACK over a channel
    with acknowledgements, D40; OBS_DIM_HISTORY with ``history``, D64), labels [M] bool and counts
    (messages sent, agent-steps)."""
    rng = np.random.default_rng([seed, 0xDA66E2])
    obs_all: list[np.ndarray] = []
    lab_all: list[np.ndarray] = []
    messages = agent_steps = 0
    for idx in batches(scenarios):
        sim = BatchSimulator([scenarios[d] for d in idx], parallel=False)
        sim.reset([seeds[d] for d in idx])
        teacher.bind(sim)
        teacher.reset(sim.B, scenarios[idx[0]], seeds[idx[0]])
        while not sim.done:
            live = ~sim.episode_done & ~sim.diverged
            obs = clip_observations(local_observations(sim, normalization, history=history), normalization)
            label = teacher(obs)
            act = label
            if student is not None:
                act = np.asarray(student(obs), dtype=bool).reshape(label.shape)
                if beta > 0.0:
                    act = np.where(rng.random(act.shape) < beta, label, act)
            obs_all.append(obs[live].reshape(-1, obs.shape[-1]))
            lab_all.append(label[live].reshape(-1))
            sim.step(act & live[:, None], active=live)
            messages += int(sim.delivered[live].sum())
            agent_steps += int(live.sum()) * sim.N
    return (
        np.concatenate(obs_all),
        np.concatenate(lab_all),
        {"messages": messages, "agent_steps": agent_steps},
    )


def fit_student(obs: np.ndarray, labels: np.ndarray, cfg: DaggerConfig, init: list | None = None):
    """Fit the MLP (torch) to (obs [M, D], labels [M]); returns its layers as numpy (W, b) pairs, the last
    one the two-logit head (logit 1 − logit 0 = the fitted log-odds)."""
    import torch

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)
    sizes = (obs.shape[1], *cfg.hidden)  # OBS_DIM, or OBS_DIM_ACK with acknowledgements (D40)
    mods: list = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        mods += [torch.nn.Linear(a, b), torch.nn.Tanh()]
    mods.append(torch.nn.Linear(sizes[-1], 1))
    net = torch.nn.Sequential(*mods).double()
    if init is not None:  # warm start from the previous iteration's fit (head folded back to one logit)
        lin = [m for m in net if isinstance(m, torch.nn.Linear)]
        with torch.no_grad():
            for m, (W, b) in zip(lin[:-1], init[:-1], strict=True):
                m.weight.copy_(torch.from_numpy(W))
                m.bias.copy_(torch.from_numpy(b))
            W, b = init[-1]
            lin[-1].weight.copy_(torch.from_numpy(W[1:2] - W[0:1]))
            lin[-1].bias.copy_(torch.from_numpy(b[1:2] - b[0:1]))
    X = torch.from_numpy(obs.astype(np.float64))
    y = torch.from_numpy(labels.astype(np.float64))
    loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor(float(cfg.pos_weight), dtype=torch.float64))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed)
    M = X.shape[0]
    for _ in range(cfg.epochs):
        perm = torch.randperm(M, generator=gen)
        for s in range(0, M, cfg.batch_size):
            j = perm[s : s + cfg.batch_size]
            opt.zero_grad()
            loss = loss_fn(net(X[j]).squeeze(-1), y[j])
            loss.backward()
            opt.step()
    lin = [m for m in net if isinstance(m, torch.nn.Linear)]
    layers = [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) for m in lin]
    W, b = layers[-1]  # one logit z → two logits (0, z): LearnedPolicy broadcasts when logit 1 > logit 0
    layers[-1] = (np.concatenate([np.zeros_like(W), W]), np.concatenate([np.zeros_like(b), b]))
    return layers


class _Student:
    """The fitted layers as a batched decision function (the same arithmetic as LearnedPolicy.head)."""

    def __init__(self, layers):
        self.layers = layers

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = obs.astype(np.float64)
        for W, b in self.layers[:-1]:
            x = np.tanh(x @ W.T + b)
        W, b = self.layers[-1]
        z = x @ W.T + b
        return z[..., 1] > z[..., 0]


def export_student(layers, path: str | Path, meta: dict, extra: dict | None = None) -> Path:
    """Write the student as ``path`` (.npz) + sidecar (.json), loadable by LearnedPolicy (``extra``: more
    arrays, e.g. an eta-mode policy's ``log_std``; ``meta`` may override the sidecar's action_mode)."""
    path = Path(path).with_suffix(".npz")
    arrays = dict(extra or {})
    for k, (W, b) in enumerate(layers):
        arrays[f"W{k}"], arrays[f"b{k}"] = W, b
    atomic_write(path, lambda fh: np.savez(fh, **arrays))
    # the layout its first layer reads: 1, 2 with the ack field (D40) or 3 with the history fields (D64)
    width = layers[0][0].shape[1]
    lay = layout(width == OBS_DIM_ACK, history=width == OBS_DIM_HISTORY)
    side = {"format": FORMAT, "activation": "tanh", "obs_layout": lay, "action_mode": "broadcast", **meta}
    atomic_write(path.with_suffix(".json"), json.dumps(side, indent=2))
    return path


def log_progress(out: Path, row: dict, log: Callable[[str], None] | None) -> None:
    """Append one iteration's (or generation's) summary to ``out/progress.jsonl`` and show it."""
    with open(out / "progress.jsonl", "a") as fh:
        fh.write(json.dumps(row) + "\n")
    if log:
        log(json.dumps(row))


def student_meta(fam, knob: float, seed: int, recipe: str) -> dict:
    """The sidecar fields every family student carries (LearnedPolicy's, and the family it was trained on)."""
    return {
        "obs_normalization": "symlog",
        "lam": knob,
        "knob": None,  # no λ: the comparison's tables name the policy by its file instead
        "eta_max": 0.0,
        "scenario": fam.name,
        "family": fam.to_dict(),
        "seed": seed,
        "recipe": recipe,
    }


def distil(
    family_spec,
    out: str | Path,
    cfg: DaggerConfig | None = None,
    log: Callable[[str], None] | None = print,
) -> LearnedPolicy:
    """Run DAgger on ``family_spec``'s training draws and export the student to ``out/policy.npz``.

    Each iteration's data are kept in ``out/data_<j>.npz`` and its summary in ``out/progress.jsonl``, so a
    stopped run resumes from the last complete iteration (same config and seed: same bits).
    """
    cfg = cfg or DaggerConfig()
    fam = as_family(family_spec)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    conf_file = out / "config.json"
    conf = {"family": fam.to_dict(), "config": asdict(cfg)}
    if not cfg.history:  # a run written before the field existed is the same run
        del conf["config"]["history"]
    if conf_file.exists() and json.loads(conf_file.read_text()) != json.loads(json.dumps(conf)):
        raise ValueError(f"out: {out} holds a distillation with another family or config; use another folder")
    atomic_write(conf_file, json.dumps(conf, indent=2))
    teacher = LookaheadTeacher(cfg.kappa, cfg.horizon, cfg.continuation)
    obs_pool: list[np.ndarray] = []
    lab_pool: list[np.ndarray] = []
    layers = None
    t0 = time.perf_counter()
    total_steps = 0
    for j in range(cfg.iterations):
        data = out / f"data_{j}.npz"
        if data.exists():
            with np.load(data) as z:
                obs, lab, steps = z["obs"], z["labels"], int(z["agent_steps"])
        else:
            first = TRAIN_SEED + 100_000 * cfg.seed + j * cfg.draws
            seeds = list(range(first, first + cfg.draws))
            scenarios = fam.draws(seeds)
            student = None if layers is None else _Student(layers)
            obs, lab, counts = collect(
                scenarios, seeds, teacher, student, beta=cfg.beta**j, seed=first, history=cfg.history
            )
            steps = counts["agent_steps"]
            atomic_write(data, lambda fh, o=obs, la=lab, s=steps: np.savez(fh, obs=o, labels=la, agent_steps=s))
        total_steps += steps
        obs_pool.append(obs)
        lab_pool.append(lab)
        layers = fit_student(np.concatenate(obs_pool), np.concatenate(lab_pool), cfg, init=layers)
        pred = _Student(layers)(np.concatenate(obs_pool))
        y = np.concatenate(lab_pool)
        row = {
            "iteration": j,
            "samples": int(y.size),
            "teacher_rate": float(y.mean()),
            "student_rate": float(pred.mean()),
            "agreement": float((pred == y).mean()),
            "recall": float(pred[y].mean()) if y.any() else math.nan,
            "agent_steps": total_steps,
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        log_progress(out, row, log)
    meta = {
        **student_meta(fam, cfg.kappa, cfg.seed, "dagger"),  # the table's knob: the teacher's κ it imitates
        "teacher": {"kappa": cfg.kappa, "horizon": cfg.horizon, "continuation": cfg.continuation},
        "dagger": asdict(cfg),
        "agent_steps": total_steps,
        "wall_seconds": round(time.perf_counter() - t0, 1),
    }
    path = export_student(layers, out / "policy.npz", meta)
    return LearnedPolicy(path)
