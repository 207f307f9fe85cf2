"""Comparisons over a scenario family: every policy point on held-out draws of missions, judged draw by draw.

``etc-marl compare --scenario FAMILY [--draws 50] [--policies ...] [--out DIR] [--json]``, where FAMILY is a
built-in family (:data:`etc_marl.scenario.families.FAMILIES`) or a JSON/TOML file with distributions
(:class:`etc_marl.scenario.family.Family`). A preset or a plain scenario file is a family of one and goes
through :mod:`etc_marl.analysis.compare` unchanged unless ``--draws`` is given.

Draws (D34). Draw k is the scenario ``family.draw(s_k)`` with the seed s_k = 5 000 000 + k, run for one
episode whose seed is s_k as well. These seeds are held out: training runs the seeds cfg.seed + b and
autoreset seeds drawn from them, validation 900 000 …, the preset comparison 1 000 000 … (and the cloned
policies' second look 2 000 000 …); at most :data:`MAX_DRAWS` draws keep them below 6 000 000. Every
policy point meets the same draws, so the comparison is paired draw by draw; the seeds and each draw's
mission (N, T, D_max, η) are written to ``draws.csv`` and the JSON before any episode runs.

Per policy point (each policy swept over its knob, as in :mod:`~etc_marl.analysis.compare`; "always" is
the reference point, every agent broadcasting every slot):

* **R_com** — the mean and 95 % t-interval over the draws the point did not diverge on;
* **P(q,T)/always, P_tail/always** — P spans decades across draws (team size, starts, D_max, T), so the
  point's P on a draw is divided by always-broadcast's P on the same draw and the ratios are averaged
  geometrically: exp(mean log r) with the 95 % interval exp(mean ± t·s/√n) of the log ratio, over the
  draws on which neither the point nor always diverged;
* **cheapest baseline as good** — on each draw, the fewest-message baseline point (:data:`BASELINES`,
  none of the point's own kind) whose P(q,T) and P_tail (and ‖ε₀(T)‖ when the family tracks a
  reference) are within :data:`RTOL` = 2 % of the point's or lower. Reported: the median over draws of
  the point's messages relative to that baseline's (< 1: the point is cheaper), on how many draws the
  point sends no more messages than it (a draw on which no baseline is as good counts as no worse; how
  many such draws there were is said too) and which kind of baseline it was most often;
* **periodic as good** — the same against the periodic schedules (periodic and always), with the
  messages a periodic schedule needs on the draw interpolated log-log between the periods run
  (:func:`periodic_budget`), so that the grid of periods does not round the periodic budget up in the
  point's favour: this answers "does event-triggering beat a periodic schedule, and by how much".

Files in ``DIR`` (default results/compare-FAMILY): ``draws.csv`` (first), ``batches/KEY.parquet`` (each
point's draws as one batch, written as it finishes — on this process or on Ray tasks, the sweep's table of
:mod:`etc_marl.analysis.batches`; a rerun with the same family and draws reads them back, D55),
``summary.json``, ``summary.csv``, ``records.csv`` (one row per point and draw, with the ratios and the
cheapest baseline of that draw) and the figures ``family_front`` and ``family_savings``
(:mod:`etc_marl.analysis.family_plots`).

Every draw's episode goes through :func:`run_draws`: the draws of one team size N (and one system, D32) run
in one simulator, each episode of its own scenario and horizon — a family of one in one batch, as the
preset comparison runs its seeds, so it gives the preset path's numbers.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import functools
import json
import math
import os
import textwrap
import threading
import tomllib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from etc_marl.analysis.batches import (
    COLUMNS,
    RECORD_COLUMNS,
    BatchStore,
    BatchTask,
    Runner,
    grid_value,
    run_batch,
)
from etc_marl.analysis.compare import (
    POLICY_NAMES,
    batch_key,
    check_policies,
    csv_text,
    distinct_rates,
    eta_sweep,
    knob_grid,
    learned_label,
    learned_tags,
    point_bar,
    row_start,
    run_points,
)
from etc_marl.analysis.evaluation import Summary, summarize, t_quantile
from etc_marl.analysis.metrics import EpisodeRecord
from etc_marl.baselines import Always, Never, Periodic, RandomRate, RelativeThreshold
from etc_marl.baselines.base import Policy
from etc_marl.baselines.teacher import LookaheadTeacher, bind_privileged
from etc_marl.core import threads
from etc_marl.core.metrics import p_tail, r_com, r_com_excl_t0
from etc_marl.core.observation import Observer
from etc_marl.core.simulator import BatchSimulator, system_key
from etc_marl.core.warmup import compile_helper
from etc_marl.envs.spaces import clip_observations
from etc_marl.scenario import PRESETS, Scenario, ScenarioError, resolve_scenario
from etc_marl.scenario.families import FAMILIES, family
from etc_marl.scenario.family import DISTRIBUTIONS, Family
from etc_marl.util.atomic import atomic_write

__all__ = [
    "BASELINES",
    "FAMILY_SEED",
    "GROUP_POINTS",
    "MAX_DRAWS",
    "RTOL",
    "FamilyComparison",
    "as_family",
    "cheapest_as_good",
    "draw_seeds",
    "draws_columns",
    "family_grid",
    "family_or_scenario",
    "family_rows",
    "log_ratio_stats",
    "batches",
    "groupable",
    "run_draws",
    "run_grouped",
    "run_points_draws",
    "run_random_points_draws",
    "soa_repays",
    "SOA_REPAYS",
    "run_family_compare",
    "table",
]

#: the first draw seed: far from training (cfg.seed + b), validation (900 000 …) and compare (1 000 000 …)
FAMILY_SEED = 5_000_000
#: at most this many draws, so that the draw seeds stay in [5 000 000, 6 000 000)
MAX_DRAWS = 1_000_000
DEFAULT_DRAWS = 50
#: a baseline is "as good" on a draw when each of its errors is at most (1 + RTOL) × the point's
RTOL = 0.02
#: the points a policy point is measured against, draw by draw (never against points of its own kind)
BASELINES = ("always", "periodic", "static", "relative", "random")
#: a learned or privileged point is measured against every rule a user could deploy instead, the
#: event-triggered ones (analytic over η, dynamic over θ) included
ALL_BASELINES = (*BASELINES, "analytic", "dynamic", "never")
JUDGED_AGAINST_ALL = ("learned", "teacher")
#: the privileged lookahead teacher's points (``policies`` naming "teacher"; not in the default list:
#: it costs (N + 1)·H times an episode): κ at H = 40 slots, no broadcast in the lookahead, the team's P
TEACHER_KAPPAS = (0.003, 0.01, 0.03)
#: sparser baseline points, run when learned or teacher points are compared: such a point may send fewer
#: messages than the sparsest point of the regular grids, and must then meet baselines at its own budget (a
#: period beyond a draw's horizon broadcasts at t = 0 only there, as "never" does)
SPARSE_PERIODS = (200, 250, 300, 400, 500)
SPARSE_RELATIVE_SIGMAS = (100.0, 300.0, 1000.0)
TEACHER_HORIZON = 40
#: the periodic schedules ("always" is period 1)
PERIODIC = ("always", "periodic")
#: periods [slots] swept over a family: denser than the preset comparison's at long periods, where a
#: period's step is a large step in messages (the cheapest period as good is at most the next one down);
#: every period of the preset comparison's but 1 ("always")
FAMILY_PERIODS = tuple(sorted({*range(2, 21), *range(22, 41, 2), 25, 35, 45, 50, 55, 60, 70, 80, 100, 120, 150}))


# ---------------------------------------------------------------------------------------------------
# What --scenario names
# ---------------------------------------------------------------------------------------------------
def _looks_like_family(path: Path) -> bool:
    """Whether a file that is no valid family holds family syntax (a generator or a distribution)."""
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (OSError, ValueError, RecursionError):
        return False

    def walk(x) -> bool:
        if isinstance(x, dict):
            if len(x) == 1 and next(iter(x)) in DISTRIBUTIONS:
                return True
            return any(walk(v) for v in x.values())
        return False

    return isinstance(data, dict) and (
        "formation" in data or "graph" in data or isinstance(data.get("initial_positions"), dict) or walk(data)
    )


def family_or_scenario(spec: str | Path | Family | Scenario | dict) -> Family | Scenario:
    """What ``--scenario`` names: a built-in family or a family file (any field drawn) as a :class:`Family`;
    a preset, a plain scenario file, a dict or a Scenario as the Scenario (a family of one), read exactly as
    :func:`~etc_marl.scenario.resolve_scenario` reads it. Unknown names and bad files raise ScenarioError."""
    if isinstance(spec, Family | Scenario):
        return spec
    if isinstance(spec, dict):
        fam = Family(spec)
        return fam if fam.random else resolve_scenario(spec)
    if isinstance(spec, str) and spec in FAMILIES:
        return family(spec)
    text = os.fspath(spec) if isinstance(spec, str | os.PathLike) else None
    if text is None or text in PRESETS:
        return resolve_scenario(spec)
    path = Path(text)
    try:
        is_file = path.suffix in (".json", ".toml") and path.is_file()
        exists = path.exists()
    except (OSError, ValueError):  # a name too long for the file system, an embedded NUL
        is_file = exists = False
    if not is_file:
        if path.suffix in (".json", ".toml") or exists:
            return resolve_scenario(spec)  # the scenario reader's answer for a missing file or a directory
        raise ScenarioError(
            "scenario", text, f"a preset {sorted(PRESETS)}, a family {sorted(FAMILIES)} or a .json/.toml file"
        )
    try:
        fam = Family.load(path)
    except ScenarioError:
        if _looks_like_family(path):
            raise
        return resolve_scenario(spec)  # a plain scenario file: the scenario reader's answers
    return fam if fam.random else resolve_scenario(spec)


def as_family(spec: str | Path | Family | Scenario | dict) -> Family:
    """:func:`family_or_scenario` as a Family (a scenario as its family of one)."""
    obj = family_or_scenario(spec)
    return obj if isinstance(obj, Family) else Family(obj)


def draw_seeds(num_draws: int, first_seed: int = FAMILY_SEED) -> list[int]:
    """The draw seeds ``first_seed`` … ``first_seed + num_draws − 1`` (``num_draws`` in [1, MAX_DRAWS])."""
    if isinstance(num_draws, bool) or not isinstance(num_draws, int | np.integer) or not 1 <= num_draws <= MAX_DRAWS:
        raise ValueError(f"draws: got {num_draws!r}, expected an integer in [1, {MAX_DRAWS}]")
    if isinstance(first_seed, bool) or not isinstance(first_seed, int | np.integer) or first_seed < 0:
        raise ValueError(f"first_seed: got {first_seed!r}, expected an integer >= 0")
    return list(range(int(first_seed), int(first_seed) + int(num_draws)))


# ---------------------------------------------------------------------------------------------------
# The one per-draw driver
# ---------------------------------------------------------------------------------------------------
BATCH_MODES = ("auto", "loop")
#: the simulator's threads: serial — a team size's batch of draws is small (50 draws: 4 to 14 episodes), and the
#: threaded kernel took 2 ms a slot against 0.05 ms serial for such batches on a loaded 2-core machine
PARALLEL: bool | None = False


def _system_key(sc: Scenario, by_law: bool = False) -> tuple:
    """What the episodes of one simulator share (D32, D36): the shared fields, the reference's mode and the
    perturbation's frame (:func:`etc_marl.core.simulator.system_key`); ``by_law`` adds the reference and the
    perturbation's law, as batches were split before D36."""
    key = system_key(sc)
    return (*key, sc.reference, dataclasses.replace(sc.perturbation, dmax=0.0)) if by_law else key


def batches(scenarios: Sequence[Scenario], batch: str = "auto", *, by_law: bool = False) -> list[list[int]]:
    """The draws (indices) that run together: "auto" one batch per system — the team size N and every other
    field the episodes of one simulator share (D32, D36), ascending in N — "loop" one draw per batch.
    ``by_law`` also splits by the reference and the perturbation's law (the batches of before D36)."""
    if batch not in BATCH_MODES:
        raise ValueError(f"batch: got {batch!r}, expected one of {BATCH_MODES}")
    if batch == "loop":
        return [[d] for d in range(len(scenarios))]
    groups: dict[tuple, list[int]] = {}
    # a batch's draws in order of their reference's kind: the kernel then switches kind once, not from episode
    # to episode (3–6 % of a di-manoeuvre slot, docs/PERFORMANCE.md); an episode does not depend on its place
    order = sorted(range(len(scenarios)), key=lambda d: (_kind(scenarios[d]), d)) if not by_law else None
    for d in order or range(len(scenarios)):
        groups.setdefault(_system_key(scenarios[d], by_law), []).append(d)
    return sorted(groups.values(), key=lambda idx: (scenarios[idx[0]].N, min(idx)))


def _kind(sc: Scenario) -> str:
    return "" if sc.reference is None else sc.reference.kind


def run_draws(
    policy: Policy, scenarios: Sequence[Scenario], seeds: Sequence[int], *, batch: str = "auto"
) -> list[EpisodeRecord]:
    """One episode per draw — draw d is ``scenarios[d]`` on seed ``seeds[d]`` — and its record, in draw order.

    ``batch`` (:func:`batches`): "auto" runs the draws of one system (one N, …) in one simulator, each
    episode of its own scenario and horizon (D32); "loop" one draw at a time (B = 1). An episode does not
    depend on the batch it runs in; a random policy's decisions do (its stream is seeded by the batch's
    first seed), so it keeps the batches of before D36, one per reference and perturbation law: its points,
    and the published figures that compare against them, stay those measured then. The records'
    ``episode_return`` is NaN: a family comparison runs no environment rewards.
    """
    if len(scenarios) != len(seeds):
        raise ValueError(f"seeds: got {len(seeds)}, expected {len(scenarios)} (one per draw)")
    out: list[EpisodeRecord | None] = [None] * len(scenarios)
    for idx in batches(scenarios, batch, by_law=isinstance(policy, RandomRate)):
        recs = _run_batch(policy, [scenarios[d] for d in idx], [int(seeds[d]) for d in idx])
        for d, rec in zip(idx, recs, strict=True):
            out[d] = rec
    return out  # type: ignore[return-value]


def _run_batch(policy: Policy, scenarios: list[Scenario], seeds: list[int]) -> list[EpisodeRecord]:
    """Episodes b = 0 … B − 1 of ``scenarios[b]`` on ``seeds[b]`` in one simulator, each to its own T: the
    records of :func:`_run_points_batch` for one policy."""
    return _run_points_batch([policy], scenarios, seeds)[0]


def _run_points_batch(
    policies: Sequence[Policy], scenarios: list[Scenario], seeds: list[int]
) -> list[list[EpisodeRecord]]:
    """Per policy j, the records of episodes b = 0 … D − 1 of ``scenarios[b]`` on ``seeds[b]`` under policy j,
    the episodes of every policy in one simulator of J·D episodes (policy j's rows [j·D, (j + 1)·D)).

    An episode does not depend on the batch it runs in, and policy j sees only its own rows, reset with D
    episodes and the batch's first scenario and seed as when it runs alone: so each policy's records are
    those of a simulator of its own (tests/test_family_points_batch.py), and a slot's simulator, observation
    and clip run once for every policy (D65). The policies share the action mode and normalisation; none is
    privileged (a privileged policy reads the whole simulator).

    The loop body is what a family comparison repeats most (≈ 400 000 times for 20 draws, one policy a batch):
    per slot it makes the observations, asks each policy and steps, and keeps only P(q,t) of every episode
    ([S_max, B], of which each episode's record reads its own first S_b rows). ‖ε₀(T)‖ and the messages are
    read off the simulator at the end: an episode past its T is not stepped, so its ε₀ and message count stay
    those of its last slot (the simulator counts the t = 0 broadcast and every later message, and none of a
    diverged episode)."""
    first = policies[0]
    norm = getattr(first, "normalization", "symlog")
    eta = first.action_mode == "eta"
    history = bool(getattr(first, "history", False))
    if len(policies) > 1:
        for pol in policies:
            if getattr(pol, "privileged", False) or (pol.action_mode == "eta") != eta:
                raise ValueError(f"policies: got {pol!r} among others, expected unprivileged ones of one action mode")
            if bool(getattr(pol, "history", False)) != history:
                raise ValueError(f"policies: got {pol!r} among others, expected one observation layout (D64)")
            if getattr(pol, "normalization", "symlog") != norm:
                raise ValueError(f"policies: got {pol!r} among others, expected one normalisation ({norm!r})")
    J, D = len(policies), len(scenarios)
    # the SoA slot only where it repays its compilation within this batch (D67)
    soa = soa_repays(J * D, scenarios[0].N, max(sc.num_slots for sc in scenarios))
    sim = BatchSimulator(list(scenarios) * J, parallel=PARALLEL, soa_slot=soa)
    B, N = sim.B, sim.N
    S = np.array(sim.episode_num_slots)  # [B]
    P = np.empty((int(S.max()), B))  # [S_max, B] P(q,t) at the slot ends (rows past an episode's T: not read)
    for pol in policies:
        if J == 1:
            bind_privileged(pol, sim)
        pol.reset(D, scenarios[0], seeds[0])
    sim.reset(list(seeds) * J)
    P[0] = sim.P  # slot 0 belongs to reset (D8)
    # local_observations(sim, norm), its arguments gathered once; layout 3 for a policy that reads it (D64)
    observe = Observer(sim, norm, history=history)
    rows = [slice(j * D, (j + 1) * D) for j in range(J)]
    act = np.empty((B, N), np.float64 if eta else np.bool_)  # every policy's decisions (J > 1)
    stop = getattr(_UNIT, "stop", None)  # run_grouped's, in one of its threads
    for k in range(1, P.shape[0]):
        if stop is not None and stop.is_set():
            raise Cancelled(f"stopped at slot {k} of {P.shape[0]}: another unit failed or the run was interrupted")
        obs = clip_observations(observe(), norm)
        if J == 1:
            act = np.asarray(first(obs)).reshape(B, N)
        else:  # each policy its own rows; the assignment casts as astype does
            for pol, r in zip(policies, rows, strict=True):
                act[r] = np.asarray(pol(obs[r])).reshape(D, N)
        if eta:
            sim.step(sim.trigger(eta=act.astype(np.float64)))
        else:  # the step only reads the decisions: a policy's booleans need no copy
            sim.step(act if act.dtype == np.bool_ else act.astype(bool))
        P[k] = sim.P
    messages = sim.messages.sum(axis=1)  # [B]
    return [
        [
            EpisodeRecord(
                seed=seeds[b],
                messages=int(messages[e]),
                r_com=float(r_com(messages[e], N, int(S[e]))),
                r_com_excl_t0=float(r_com_excl_t0(messages[e], N, int(S[e]))),
                P_T=float(P[S[e] - 1, e]),
                P_tail=float(p_tail(P[: S[e], e])),
                eps0_T=float(sim.eps0[e]),
                episode_return=math.nan,
                diverged=bool(sim.diverged[e]),
            )
            for b in range(D)
            for e in (j * D + b,)
        ]
        for j in range(J)
    ]


#: the agent-slots a batch must hold for the episodes-innermost slot (D56) to repay its first compilation within
#: it (D67): ≈ 20 s of CPU to compile (the 2-core machine of 2026-12-22) against ≈ 0.4 µs saved per agent-slot
#: (0.73 → 0.30 µs, docs/PERFORMANCE.md "Episodes innermost"); a family comparison's batches hold ≈ 10⁶ at most
SOA_REPAYS = 50_000_000


def soa_repays(num_episodes: int, N: int, num_slots: int) -> bool:
    """Whether a batch of ``num_episodes`` episodes of N agents and at most ``num_slots`` slots may try the SoA
    slot (D67): its work B·N·S (an upper bound of what the SoA slot would run: it runs only while the batch
    qualifies) is at least :data:`SOA_REPAYS` agent-slots. The numbers are the same either way (D56)."""
    return num_episodes * N * num_slots >= SOA_REPAYS


def groupable(policy: Policy) -> bool:
    """Whether ``policy`` may share a simulator with other points (:func:`_run_points_batch`): its decisions
    on an episode depend on that episode's observations alone — not a privileged policy (it reads the whole
    simulator), not a random one (its stream follows its rows and batches), not a learned one (its own
    module's business). Random points may share one with each other (:func:`run_random_points_draws`, D68)."""
    from etc_marl.baselines.learned import LearnedPolicy

    return not (getattr(policy, "privileged", False) or isinstance(policy, RandomRate | LearnedPolicy))


def run_points_draws(
    policies: Sequence[Policy], scenarios: Sequence[Scenario], seeds: Sequence[int]
) -> list[list[EpisodeRecord]]:
    """:func:`run_draws` (batch "auto") of every policy, in one simulator per system for every policy together
    (D65): the same records, in policy and draw order. The policies must be :func:`groupable` and share the
    action mode and normalisation."""
    if len(scenarios) != len(seeds):
        raise ValueError(f"seeds: got {len(seeds)}, expected {len(scenarios)} (one per draw)")
    for pol in policies:
        if not groupable(pol):
            raise ValueError(f"policies: got {pol!r}, expected policies that may share a simulator (groupable)")
    return _points_draws(policies, scenarios, seeds, by_law=False)


def run_random_points_draws(
    policies: Sequence[RandomRate], scenarios: Sequence[Scenario], seeds: Sequence[int]
) -> list[list[EpisodeRecord]]:
    """:func:`run_draws` of every random point, in one simulator per batch of :func:`run_draws` for every point
    together (D68): the same records, in policy and draw order. Each point's stream is seeded by its batch's first
    seed and draws [D, N] numbers a slot, alone or beside other points (it is reset with its own D rows and called
    on them), so only the batches must be those it runs alone: the batches of before D36 (``by_law``)."""
    if len(scenarios) != len(seeds):
        raise ValueError(f"seeds: got {len(seeds)}, expected {len(scenarios)} (one per draw)")
    for pol in policies:
        if not isinstance(pol, RandomRate):
            raise ValueError(f"policies: got {pol!r}, expected random points (RandomRate)")
    return _points_draws(policies, scenarios, seeds, by_law=True)


def _points_draws(
    policies: Sequence[Policy], scenarios: Sequence[Scenario], seeds: Sequence[int], *, by_law: bool
) -> list[list[EpisodeRecord]]:
    out: list[list[EpisodeRecord | None]] = [[None] * len(scenarios) for _ in policies]
    for idx in batches(scenarios, "auto", by_law=by_law):
        recs = _run_points_batch(policies, [scenarios[d] for d in idx], [int(seeds[d]) for d in idx])
        for j, rj in enumerate(recs):
            for d, rec in zip(idx, rj, strict=True):
                out[j][d] = rec
    return out  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------------
# The points
# ---------------------------------------------------------------------------------------------------
def family_grid(names: Sequence[str], scenarios: Sequence[Scenario]) -> list[tuple[str, Callable[[], Policy]]]:
    """(label, factory) per point: "always" first (the reference), then each named policy over its knob,
    as :func:`etc_marl.analysis.compare.policy_grid` sweeps them — η around the draws' median η, the
    :data:`FAMILY_PERIODS` shorter than the shortest draw (period 1 is "always"); random and learned points
    come later."""
    check_policies(names)
    base = float(np.median([sc.trigger.eta for sc in scenarios])) or 1.0
    min_slots = min(sc.num_slots for sc in scenarios)
    periods = [k for k in FAMILY_PERIODS if k < min_slots]
    return [("always", Always), *knob_grid(names, eta_sweep(base), periods)]


def _slot_rate(s: Summary, scenarios: Sequence[Scenario]) -> float:
    """The mean per-slot broadcast probability after t = 0 over the draws ``s`` did not diverge on."""
    rates = [
        (r.messages - sc.N) / (sc.N * (sc.num_slots - 1))
        for r, sc in zip(s.records, scenarios, strict=True)
        if not r.diverged and sc.num_slots > 1
    ]
    return float(np.clip(np.mean(rates), 0.0, 1.0)) if rates else math.nan


# ---------------------------------------------------------------------------------------------------
# Draw-by-draw statistics
# ---------------------------------------------------------------------------------------------------
def log_ratio_stats(x: np.ndarray, ref: np.ndarray, ok: np.ndarray) -> dict:
    """Geometric mean of x/ref over the draws ``ok`` [D] (and x, ref finite and > 0), with the 95 % interval
    exp(mean ± t·s/√n) of the log ratio: ``{"gmean", "lo", "hi", "n"}`` (NaN when n < 1, interval when n < 2)."""
    x, ref = np.asarray(x, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        good = np.asarray(ok, dtype=bool) & np.isfinite(x) & np.isfinite(ref) & (x > 0) & (ref > 0)
        lr = np.log(x[good]) - np.log(ref[good])
    n = int(lr.size)
    if n == 0:
        return {"gmean": math.nan, "lo": math.nan, "hi": math.nan, "n": 0}
    m = float(lr.mean())
    half = float(t_quantile(0.975, n - 1) * lr.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"gmean": math.exp(m), "lo": math.exp(m - half), "hi": math.exp(m + half), "n": n}


def cheapest_as_good(
    j: int,
    messages: np.ndarray,
    errors: Sequence[np.ndarray],
    ok: np.ndarray,
    candidates: np.ndarray,
    rtol: float = RTOL,
) -> tuple[np.ndarray, np.ndarray]:
    """Per draw, the fewest-message candidate point as good as point ``j``, and j's messages relative to it.

    ``messages`` [P, D], ``errors`` a list of [P, D] (lower is better), ``ok`` [P, D] (not diverged),
    ``candidates`` [P] bool. A candidate b is as good on draw d when it did not diverge and every error is
    at most (1 + rtol) × point j's. Returns ``best`` [D] (the candidate's index; −1 when none is as good,
    −2 when j diverged on d) and ``ratio`` [D] = messages[j] / messages[best] (NaN where best < 0).
    Ties in messages go to the lower index.
    """
    messages = np.asarray(messages, dtype=np.float64)
    P, D = messages.shape
    good = np.asarray(ok, dtype=bool) & np.asarray(candidates, dtype=bool)[:, None]
    for e in errors:
        e = np.asarray(e, dtype=np.float64)
        good &= e <= e[j][None, :] * (1.0 + rtol)
    cost = np.where(good, messages, np.inf)
    best = np.argmin(cost, axis=0)
    best = np.where(np.isfinite(cost[best, np.arange(D)]), best, -1)
    best = np.where(np.asarray(ok, dtype=bool)[j], best, -2)
    ratio = np.full(D, math.nan)
    found = best >= 0
    ratio[found] = messages[j, found] / messages[best[found], np.flatnonzero(found)]
    return best, ratio


def _saving(j: int, best: np.ndarray, ratio: np.ndarray, kinds: Sequence[str]) -> dict:
    """The cheapest-as-good column of point ``j``: median ratio, draws no worse, draws beyond every candidate."""
    compared = best != -2
    found = best >= 0
    no_worse = int(np.sum(compared & (~found | (ratio <= 1.0))))
    usually = Counter(kinds[b] for b in best[found]).most_common(1)
    return {
        "median": float(np.median(ratio[found])) if found.any() else math.nan,
        "no_worse": no_worse,
        "compared": int(compared.sum()),
        "beyond": int(np.sum(compared & ~found)),
        "usually": usually[0][0] if usually else None,
    }


def periodic_budget(messages: np.ndarray, errors: np.ndarray, thresholds: np.ndarray) -> tuple[float, bool]:
    """The fewest messages a periodic schedule needs on one draw to have every error at most its threshold,
    interpolating each error log-log linearly in the messages between the periods that ran.

    ``messages`` [Q] of the periodic points that ran (any order), ``errors`` [K, Q], ``thresholds`` [K].
    Returns (budget, floor): ``inf`` when even the richest point misses a threshold; ``floor`` True when
    the cheapest point already meets every one (the budget is then that point's, an upper bound). At equal
    messages the lowest error of each kind counts. A grid of periods alone would round the budget up to
    the next period that is as good, in favour of the point compared (by up to the step between periods).
    """
    m = np.asarray(messages, dtype=np.float64)
    e = np.asarray(errors, dtype=np.float64).reshape(len(thresholds), m.size)
    keep = np.isfinite(m) & (m > 0) & np.all(np.isfinite(e) & (e > 0), axis=0)
    m, e = m[keep], e[:, keep]
    if m.size == 0:
        return math.inf, False
    xs = np.unique(m)
    ys = np.array([[e[k, m == x].min() for x in xs] for k in range(e.shape[0])])  # [K, Q']
    with np.errstate(divide="ignore"):
        t = np.log(np.asarray(thresholds, dtype=np.float64))
    x, y = np.log(xs), np.log(ys)
    if np.all(y[:, 0] <= t):
        return float(xs[0]), True
    for i in range(len(xs) - 1):
        lo, hi = x[i], x[i + 1]
        for k in range(len(t)):  # the part of the segment where error k is below its threshold
            y0, y1 = y[k, i], y[k, i + 1]
            if y0 <= t[k] and y1 <= t[k]:
                continue
            if y0 > t[k] and y1 > t[k]:
                lo = math.inf
                break
            xc = x[i] + (t[k] - y0) * (x[i + 1] - x[i]) / (y1 - y0)
            lo, hi = (max(lo, xc), hi) if y0 > t[k] else (lo, min(hi, xc))
        if lo <= hi:
            return float(math.exp(lo)), False
    return math.inf, False


def error_keys(scenarios: Sequence[Scenario]) -> tuple[str, ...]:
    """The errors a baseline must match: P(q,T), P_tail, and ‖ε₀(T)‖ when the draws track a reference."""
    return ("P_T", "P_tail") + (("eps0_T",) if any(sc.reference is not None for sc in scenarios) else ())


def _matrices(summaries: Sequence[Summary]) -> dict[str, np.ndarray]:
    """[P, D] arrays of the per-draw records: messages, P_T, P_tail, eps0_T, ok (not diverged)."""
    out = {
        k: np.array([[getattr(r, k) for r in s.records] for s in summaries], dtype=np.float64)
        for k in ("messages", "P_T", "P_tail", "eps0_T")
    }
    out["ok"] = np.array([[not r.diverged for r in s.records] for s in summaries], dtype=bool)
    return out


@dataclass
class DrawVerdicts:
    """Per point [P] and draw [D]: the cheapest baselines as good and the point's messages relative to them."""

    best: np.ndarray  # [P, D] index of the cheapest baseline as good (−1 none, −2 the point diverged)
    ratio: np.ndarray  # [P, D]
    periodic: np.ndarray  # [P, D] the periodic budget as good (periodic_budget; inf none, NaN not compared)
    periodic_floor: np.ndarray  # [P, D] bool: the budget is the cheapest period's, an upper bound
    ratio_periodic: np.ndarray  # [P, D] messages / periodic


def draw_verdicts(summaries: Sequence[Summary], keys: Sequence[str], rtol: float = RTOL) -> DrawVerdicts:
    """For every point: :func:`cheapest_as_good` against the baselines, and :func:`periodic_budget` (the
    periodic schedules' messages for the point's errors within ``rtol``) on each draw it did not diverge on."""
    m = _matrices(summaries)
    kinds = [s.policy for s in summaries]
    P, D = m["messages"].shape
    out = DrawVerdicts(
        np.full((P, D), -2, dtype=np.int64),
        np.full((P, D), math.nan),
        np.full((P, D), math.nan),
        np.zeros((P, D), dtype=bool),
        np.full((P, D), math.nan),
    )
    errs = np.stack([m[k] for k in keys])  # [K, P, D]
    # "always" is period 1: one kind with the periodic points, so neither is measured against the other
    kind = ["periodic" if k in PERIODIC else k for k in kinds]
    per = np.array([k == "periodic" for k in kind])
    # learned and teacher points may sit below the sparsest period: "never" (t = 0 only, period ∞) bounds the
    # periodic front there, so that a policy worse than every period is not credited with a floor budget
    per_all = per | np.array([k == "never" for k in kinds])
    for j in range(P):
        against = ALL_BASELINES if kinds[j] in JUDGED_AGAINST_ALL else BASELINES
        base = np.array([k in against and kind[i] != kind[j] for i, k in enumerate(kinds)])
        out.best[j], out.ratio[j] = cheapest_as_good(j, m["messages"], list(errs), m["ok"], base, rtol)
        if kind[j] == "periodic":
            continue
        for d in np.flatnonzero(m["ok"][j]):
            q = (per_all if kinds[j] in JUDGED_AGAINST_ALL else per) & m["ok"][:, d]
            budget, floor = periodic_budget(m["messages"][q, d], errs[:, q, d], errs[:, j, d] * (1.0 + rtol))
            out.periodic[j, d], out.periodic_floor[j, d] = budget, floor
            out.ratio_periodic[j, d] = m["messages"][j, d] / budget if math.isfinite(budget) else math.nan
    return out


def family_rows(summaries: Sequence[Summary], keys: Sequence[str], verdicts: DrawVerdicts | None = None) -> list[dict]:
    """One row per point: its summary row (means over the non-diverged draws) and the draw-by-draw columns
    (module docstring). ``summaries[0]`` must be the "always" point."""
    if not summaries or summaries[0].policy != "always":
        raise ValueError("summaries: expected the 'always' point first (the reference of the ratios)")
    m = _matrices(summaries)
    v = draw_verdicts(summaries, keys) if verdicts is None else verdicts
    kinds = [s.policy for s in summaries]
    rows = []
    for j, s in enumerate(summaries):
        row = {"label": s.label, **s.row()}
        both = m["ok"][j] & m["ok"][0]
        for key in ("P_T", "P_tail"):
            st = log_ratio_stats(m[key][j], m[key][0], both)
            row[f"{key}_rel_always"] = st["gmean"]
            row[f"{key}_rel_always_lo"] = st["lo"]
            row[f"{key}_rel_always_hi"] = st["hi"]
        row["n_rel_always"] = st["n"]
        sv = _saving(j, v.best[j], v.ratio[j], kinds)
        for k in ("ratio_median", "no_worse", "compared", "beyond", "usually"):
            row[f"cheapest_baseline_{k}"] = sv[k.replace("ratio_", "")]
        compared = np.isfinite(v.periodic[j]) | np.isinf(v.periodic[j])
        if kinds[j] in PERIODIC:
            per = {"ratio_median": math.nan, "no_worse": None, "compared": None, "beyond": None, "floor": None}
        else:
            found = np.isfinite(v.periodic[j])
            r = v.ratio_periodic[j]
            per = {
                "ratio_median": float(np.median(r[found])) if found.any() else math.nan,
                "no_worse": int(np.sum(compared & (~found | (r <= 1.0)))),
                "compared": int(compared.sum()),
                "beyond": int(np.sum(np.isinf(v.periodic[j]))),
                "floor": int(v.periodic_floor[j].sum()),
            }
        for k, val in per.items():
            row[f"periodic_{k}"] = val
        rows.append(row)
    return rows


def draws_columns(task: BatchTask, *, batch: str = "auto") -> dict[str, list]:
    """The job of a batch of draws (:mod:`etc_marl.analysis.batches`): :func:`run_draws` on the task's
    scenarios and seeds, as the table :data:`~etc_marl.analysis.batches.COLUMNS` (a sweep's grid columns
    after ``name``) — the rows of ``etc-marl sweep`` and of a family comparison."""
    return _columns(task, run_draws(task.policy, task.scenarios, task.seeds, batch=batch))


#: the points ``etc-marl compare`` runs in one simulator (D65): J·D episodes, a few MB of state each thousand
GROUP_POINTS = 64


def run_grouped(
    tasks: Sequence[BatchTask],
    done: Callable[[BatchTask, dict], None],
    *,
    group: int = GROUP_POINTS,
    workers: int = 1,
) -> None:
    """A local backend of a family comparison (D65): the tasks whose policies may share a simulator
    (:func:`groupable`; same action mode and normalisation, same draws) run together by
    :func:`run_points_draws`, up to ``group`` at a time; the random points with each other alike
    (:func:`run_random_points_draws`, D68); every other task alone, as
    :func:`~etc_marl.analysis.batches.run_local` runs it.

    The units (a group's part, or a task alone) run on ``workers`` threads (1, the default: one after the
    other in this thread; :func:`run_family_compare` gives :func:`etc_marl.core.threads.get_num_threads`), each unit
    in simulators of its own whose serial kernels release the GIL (D73): the records do not depend on which
    thread ran a unit or when. With more than one worker each group is cut into ``workers`` parts of about equal
    size (at most ``group`` points each), so that no thread idles while another runs a whole group (the random
    points come last in a comparison: nothing else would keep the other threads busy). ``done`` is called in this
    thread, in task order within a unit, as each unit finishes: an interrupted run keeps the units that finished
    (not those running)."""
    if isinstance(group, bool) or not isinstance(group, int) or group < 1:
        raise ValueError(f"group: got {group!r}, expected a positive number of points")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: got {workers!r}, expected a positive number of threads")
    groups: dict[tuple, list[BatchTask]] = {}
    for t in tasks:
        pol = t.policy
        if not isinstance(pol, str) and t.job is draws_columns and (groupable(pol) or isinstance(pol, RandomRate)):
            mode = (pol.action_mode, getattr(pol, "normalization", "symlog"), bool(getattr(pol, "history", False)))
            key = (isinstance(pol, RandomRate), *mode, id(t.scenarios), tuple(t.seeds))  # random among random (D68)
        else:
            key = ("alone", id(t))
        groups.setdefault(key, []).append(t)
    units: list[list[BatchTask]] = []
    for members in groups.values():
        size = group
        if workers > 1:
            size = min(group, -(-len(members) // workers))
        units += [members[i : i + size] for i in range(0, len(members), size)]
    if workers == 1 or len(units) == 1:
        for part in units:
            for t, cols in zip(part, _run_unit(part), strict=True):
                done(t, cols)
        return
    stop = threading.Event()
    with concurrent.futures.ThreadPoolExecutor(max_workers=min(workers, len(units))) as pool:
        running = {pool.submit(_run_unit, part, stop): part for part in units}
        try:
            for fut in concurrent.futures.as_completed(running):
                for t, cols in zip(running[fut], fut.result(), strict=True):
                    done(t, cols)
        except BaseException:  # an error, or Ctrl-C: no other unit starts, and those running stop at their next slot
            stop.set()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


class Cancelled(Exception):
    """A unit of :func:`run_grouped` stopped at a slot because another unit failed or the run was interrupted."""


#: the stop event of the run_grouped unit this thread runs (_run_points_batch checks it every slot)
_UNIT = threading.local()


def _run_unit(part: Sequence[BatchTask], stop: threading.Event | None = None) -> list[dict]:
    """The columns of a unit of :func:`run_grouped`, in task order; with ``stop``, a :class:`Cancelled` at the
    first slot after it is set."""
    _UNIT.stop = stop
    try:
        return _unit_columns(part)
    finally:
        _UNIT.stop = None


def _unit_columns(part: Sequence[BatchTask]) -> list[dict]:
    if len(part) == 1:
        return [run_batch(part[0])]
    run = run_random_points_draws if isinstance(part[0].policy, RandomRate) else run_points_draws
    recs = run([t.policy for t in part], part[0].scenarios, part[0].seeds)
    return [_columns(t, r) for t, r in zip(part, recs, strict=True)]


def _columns(task: BatchTask, records: list[EpisodeRecord]) -> dict[str, list]:
    """The task's columns (:func:`draws_columns`) from its draws' ``records``."""
    pol = task.policy
    n = len(records)
    knob = pol.knob
    cols: dict[str, list] = {
        "scenario": [task.scenario] * n,
        "name": [task.name] * n,
        **{k: [grid_value(v, t)] * n for k, (v, t) in task.grid.items()},
        "policy": [pol.name] * n,
        "knob": [None if knob is None else float(knob)] * n,  # null: a policy without a knob
        "label": [task.label] * n,
        "draw": [task.first_draw + d for d in range(n)],
        "seed": [int(s) for s in task.seeds],
        "N": [sc.N for sc in task.scenarios],
        "T": [float(sc.T) for sc in task.scenarios],
        "num_slots": [sc.num_slots for sc in task.scenarios],
        "dmax": [float(sc.perturbation.dmax) for sc in task.scenarios],
        "eta": [float(sc.trigger.eta) for sc in task.scenarios],
    }
    for k in RECORD_COLUMNS:
        cols[k] = [getattr(r, k) for r in records]
    return cols


# ---------------------------------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------------------------------
@dataclass
class FamilyComparison:
    """What :func:`run_family_compare` returns: the draws, every point's per-draw records and its row."""

    family: str
    seeds: list[int]
    scenarios: list[Scenario]
    summaries: list[Summary]  # "always" first; records in draw order
    rows: list[dict]
    keys: tuple[str, ...]  # the errors a baseline must match
    verdicts: DrawVerdicts
    rtol: float = RTOL

    def draws(self) -> list[dict]:
        """One row per draw: its seed and mission."""
        return [_draw_row(k, s, sc) for k, (s, sc) in enumerate(zip(self.seeds, self.scenarios, strict=True))]


def _draw_row(k: int, seed: int, sc: Scenario) -> dict:
    return {
        "draw": k,
        "seed": seed,
        "scenario": sc.name,
        "N": sc.N,
        "T": sc.T,
        "num_slots": sc.num_slots,
        "dmax": sc.perturbation.dmax,
        "eta": sc.trigger.eta,
    }


def run_family_compare(
    family_spec: str | Path | Family | Scenario | dict = "di-formation-family",
    policies: Sequence[str] | None = None,
    num_draws: int = DEFAULT_DRAWS,
    out: str | Path | None = None,
    progress: bool | None = None,
    learned: Sequence[Policy] | None = None,
    first_seed: int = FAMILY_SEED,
    *,
    resume: bool = True,
    fmt: str = "png",
    dpi: int = 110,
    log: TextIO | None = None,
    batch: str = "auto",
    runner: Runner | None = None,
    group: int = 1,
) -> FamilyComparison:
    """Every policy point on draws ``first_seed`` … ``first_seed + num_draws − 1`` of the family, one episode
    per draw (module docstring). ``out``, ``resume``, ``progress``, ``fmt``, ``dpi``, ``log``, ``runner`` as in
    :func:`etc_marl.analysis.compare.run_compare`; ``batch`` as in :func:`run_draws`. Each point is one batch
    of every draw (a random point's stream is seeded by its batch's first seed: one batch keeps its numbers).
    ``group`` > 1 (this process only, ``runner`` None, ``batch`` "auto"): up to that many points share a simulator
    (:func:`run_grouped`, D65; the same numbers), the groups run on :func:`etc_marl.core.threads.get_num_threads`
    threads (D73; ``ETC_MARL_NUM_THREADS=1``: one after the other), and their batch files are written as each
    group finishes."""
    from etc_marl.analysis.plots import check_format

    fam = as_family(family_spec)
    names = list(policies or POLICY_NAMES)
    with_teacher = "teacher" in names
    names = check_policies([n for n in names if n != "teacher"])
    seeds = draw_seeds(num_draws, first_seed)
    check_format(fmt, dpi)
    if batch not in BATCH_MODES:
        raise ValueError(f"batch: got {batch!r}, expected one of {BATCH_MODES}")
    scenarios = fam.draws(seeds)
    outdir = Path(out) if out is not None else None
    if outdir is not None:
        outdir.mkdir(parents=True, exist_ok=True)
        draws = [_draw_row(k, s, sc) for k, (s, sc) in enumerate(zip(seeds, scenarios, strict=True))]
        atomic_write(outdir / "draws.csv", csv_text(list(draws[0]), [list(r.values()) for r in draws]))
    what = fam.to_dict()
    grid = family_grid(names, scenarios)
    if with_teacher:
        grid += [
            (f"teacher:{k:g}:{TEACHER_HORIZON}", lambda k=k: LookaheadTeacher(k, TEACHER_HORIZON, "never"))
            for k in TEACHER_KAPPAS
        ]
    learned = list(learned or []) if "learned" in names else []
    if learned or with_teacher:  # the bound of the periodic front below its sparsest period (draw_verdicts)
        grid.append(("never", Never))
        if "periodic" in names:
            grid += [(f"periodic:{k}", lambda k=k: Periodic(k)) for k in SPARSE_PERIODS]
        if "relative" in names:
            grid += [(f"relative:{v:g}", lambda v=v: RelativeThreshold(v)) for v in SPARSE_RELATIVE_SIGMAS]
    tags = learned_tags(learned)
    n_random = len([g for g in grid if g[0].startswith("analytic")]) if "random" in names else 0
    store = BatchStore(outdir, resume=resume)
    bar = point_bar(log, len(grid) + n_random + len(learned), f"compare {fam.name}", progress)
    job = draws_columns if batch == "auto" else functools.partial(draws_columns, batch=batch)
    if isinstance(group, bool) or not isinstance(group, int) or group < 1:
        raise ValueError(f"group: got {group!r}, expected a positive number of points")
    local = runner
    if runner is None and batch == "auto" and group > 1:
        local = functools.partial(run_grouped, group=group, workers=threads.get_num_threads())

    def task_of(label: str, pol: Policy) -> BatchTask:
        key = batch_key(f"draws:{batch}", label, what, seeds)
        return BatchTask(key, fam.name, fam.name, {}, label, pol, 0, scenarios, seeds, job=job)

    def summary_of(cols: dict[str, list], pol: Policy) -> Summary:
        records = [
            EpisodeRecord(seed=cols["seed"][d], episode_return=math.nan, **{k: cols[k][d] for k in RECORD_COLUMNS})
            for d in range(len(seeds))
        ]
        s = summarize(records, pol.name, pol.knob, fam.name)
        s.action_mode = pol.action_mode
        return s

    def points(pts: list) -> list[Summary]:
        return run_points(pts, task_of, summary_of, store, COLUMNS, bar, local)

    first = [(label, make, None) for label, make in grid]
    first += [(learned_label(pol, tag), lambda pol=pol: pol, tag) for pol, tag in zip(learned, tags, strict=True)]
    # on an empty numba cache a helper process compiles the observation while this one compiles the slot (D67)
    with compile_helper(scenarios[0]) if runner is None else contextlib.nullcontext():
        summaries = points(first)
    if "random" in names:
        # Bernoulli at the mean per-slot rate each analytic point reached over the draws (t = 0 excluded)
        rates = distinct_rates([_slot_rate(s, scenarios) for s in summaries if s.policy == "analytic"])
        bar.set_total(bar.total - (n_random - len(rates)))
        summaries += points([(f"random:{p!r}", lambda p=p: RandomRate(p), None) for p in rates])
    keys = error_keys(scenarios)
    verdicts = draw_verdicts(summaries, keys)
    result = FamilyComparison(
        fam.name, seeds, scenarios, summaries, family_rows(summaries, keys, verdicts), keys, verdicts
    )
    if outdir is not None:
        write_outputs(result, outdir, fmt=fmt, dpi=dpi)
    bar.close("" if outdir is None else f"outputs in {outdir}")
    return result


# ---------------------------------------------------------------------------------------------------
# The table, JSON and CSV
# ---------------------------------------------------------------------------------------------------
def _g(x: float | None, spec: str = ".3g") -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, spec)


def _ratio(row: dict, key: str) -> str:
    g, lo, hi = row[f"{key}_rel_always"], row[f"{key}_rel_always_lo"], row[f"{key}_rel_always_hi"]
    return f"{_g(g, '.3g')} [{_g(lo, '.3g')}, {_g(hi, '.3g')}]"


def _verdict(row: dict, name: str) -> str:
    if row[f"{name}_compared"] is None:
        return "(own kind)"
    usually, beyond = row.get(f"{name}_usually"), row[f"{name}_beyond"]
    text = f"{_g(row[f'{name}_ratio_median'], '.3g')} {row[f'{name}_no_worse']}/{row[f'{name}_compared']}"
    if usually:
        text += f" {usually}"
    if row.get(f"{name}_floor"):
        text += f" ({row[f'{name}_floor']} ≤)"
    return text + (f" ({beyond} none)" if beyond else "")


def table(result: FamilyComparison) -> str:
    """The comparison as aligned text, with a footer explaining the columns."""
    head = (
        f"{'policy':<10s} {'knob':>9s} {'n':>7s} {'R_com %':>15s} {'P(q,T)/always':>24s} {'P_tail/always':>24s}"
        f"  {'vs cheapest baseline as good':<30s} {'vs periodic as good':<20s}"
    )
    lines = [head, "-" * len(head)]
    notes = []
    for s, r in zip(result.summaries, result.rows, strict=True):
        line = (
            f"{row_start(s, notes)} {r['r_com']:7.2f} ± {r['r_com_ci95']:5.2f} "
            f"{_ratio(r, 'P_T'):>24s} {_ratio(r, 'P_tail'):>24s}  {_verdict(r, 'cheapest_baseline'):<30s} "
            f"{_verdict(r, 'periodic'):<20s}"
        )
        if s.diverged:
            line += f"  [diverged on {s.diverged} of {s.n} draws, left out]"
        lines.append(line.rstrip())
    lines += [f"[{k}] {t}" for k, t in enumerate(notes, 1)]
    sizes = sorted({sc.N for sc in result.scenarios})
    Ts = sorted({sc.T for sc in result.scenarios})
    dm = [sc.perturbation.dmax for sc in result.scenarios]
    errs = ", ".join({"P_T": "P(q,T)", "P_tail": "P_tail", "eps0_T": "‖ε₀(T)‖"}[k] for k in result.keys)
    footer = [
        f"{result.family}: {len(result.seeds)} draws, seeds {result.seeds[0]} … {result.seeds[-1]} (held out; one "
        f"episode per draw, its seed the draw's): N in {sizes}, T in {Ts} s, D_max {min(dm):.3g} … {max(dm):.3g}.",
        "n: the draws the point did not diverge on. R_com %: mean ± 95 % t-interval over them.",
        "P(q,T)/always, P_tail/always: the geometric mean over the draws of the point's P divided by always-"
        "broadcast's on the same draw [95 % interval of the log ratio], over the draws neither diverged on.",
        f"vs cheapest baseline as good: on each draw the fewest-message point of {', '.join(BASELINES)} (not of "
        f"the point's own kind; for learned and teacher points also of analytic and dynamic) whose {errs} are "
        f"within {100 * RTOL:g} % of the point's or lower; shown: the "
        "median over draws of the point's messages / that baseline's (< 1: cheaper), on how many draws the "
        "point sends no more, the baseline's usual kind and (k none) the draws on which no baseline was as good "
        "(counted as no worse, left out of the median).",
        "vs periodic as good: the same against the periodic schedules (periodic, always), the messages a "
        "periodic schedule needs on the draw interpolated log-log between the periods run; (k ≤) the draws on "
        "which the longest period run was already as good (its messages, an upper bound, are used).",
        *(
            [
                "teacher: the privileged lookahead teacher (it reads the whole team's true state and simulates "
                "ahead): not a local policy, a near-upper bound for one."
            ]
            if any(r["policy"] == "teacher" for r in result.rows)
            else []
        ),
    ]
    lines += ["", *(w for f in footer for w in textwrap.wrap(f, 110, subsequent_indent="  "))]
    return "\n".join(lines)


def records_json(result: FamilyComparison) -> dict:
    """``{"family", "draws", "draw_seeds", "draw_scenarios", "baselines", "rtol", "error_keys", "records"}``."""
    return {
        "family": result.family,
        "draws": len(result.seeds),
        "draw_seeds": list(result.seeds),
        "draw_scenarios": result.draws(),
        "baselines": list(BASELINES),
        "baselines_of_learned": list(ALL_BASELINES),
        "rtol": result.rtol,
        "error_keys": list(result.keys),
        "records": result.rows,
    }


def per_draw_rows(result: FamilyComparison) -> list[dict]:
    """One row per point and draw: the draw, the record, the ratios to always and the cheapest baselines."""
    always = result.summaries[0].records
    labels = [s.label for s in result.summaries]
    v = result.verdicts
    rows = []
    for j, s in enumerate(result.summaries):
        for d, (r, sc) in enumerate(zip(s.records, result.scenarios, strict=True)):
            a = always[d]
            ok = not r.diverged and not a.diverged
            b = int(v.best[j, d])
            rows.append(
                {
                    "label": s.label,
                    "policy": s.policy,
                    "knob": s.knob,
                    "draw": d,
                    "N": sc.N,
                    "T": sc.T,
                    "dmax": sc.perturbation.dmax,
                    **r.scalars(),
                    "P_T_rel_always": r.P_T / a.P_T if ok and a.P_T > 0 else math.nan,
                    "P_tail_rel_always": r.P_tail / a.P_tail if ok and a.P_tail > 0 else math.nan,
                    "cheapest_baseline": labels[b] if b >= 0 else "",
                    "messages_rel_cheapest_baseline": v.ratio[j, d],
                    "periodic_messages_as_good": v.periodic[j, d],
                    "periodic_as_good_is_bound": bool(v.periodic_floor[j, d]),
                    "messages_rel_periodic": v.ratio_periodic[j, d],
                }
            )
    return rows


def write_outputs(result: FamilyComparison, outdir: Path, *, fmt: str = "png", dpi: int = 110) -> list[Path]:
    """draws.csv, summary.json, summary.csv, records.csv and the figures family_front, family_savings."""
    from etc_marl.analysis import family_plots, plots

    plots.check_format(fmt, dpi)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data = records_json(result)
    written = [outdir / n for n in ("draws.csv", "summary.json", "summary.csv", "records.csv")]
    draws = result.draws()
    atomic_write(written[0], csv_text(list(draws[0]), [list(r.values()) for r in draws]))
    atomic_write(written[1], json.dumps(_finite_or_none(data), indent=2))
    rows = data["records"]
    atomic_write(written[2], csv_text(list(rows[0]), [list(r.values()) for r in rows]))
    per_draw = per_draw_rows(result)
    atomic_write(written[3], csv_text(list(per_draw[0]), [list(r.values()) for r in per_draw]))
    figs = [outdir / f"{name}.{fmt}" for name in ("family_front", "family_savings")]
    family_plots.plot_family_front(result, figs[0], dpi=dpi)
    family_plots.plot_family_savings(result, figs[1], dpi=dpi)
    return written + figs


def _finite_or_none(x):
    """Strict JSON: NaN and ±inf as null."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite_or_none(v) for v in x]
    return x
