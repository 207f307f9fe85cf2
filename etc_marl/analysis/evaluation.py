"""Triggering policies on held-out seeds: per-episode records, their summary, and fronts.

``evaluate(policy, scenario, seeds)`` runs one episode per seed (:func:`etc_marl.analysis.episodes.run_episodes`,
all seeds at once) and returns a :class:`Summary`: the records and, for each metric, the mean and 95 %
t-interval over the episodes that did **not** diverge, with their count ``n_ok`` beside them (a diverged
episode's P is that of its last finite state: averaged in, one such episode would decide the mean). The
messages-vs-formation-error front of a policy comes from sweeping its knob; a point dominates another
when it has no more messages, no more P(q,T), no more P_tail (the mean of P(q,t) over the episode's last
quarter) — and, for tracking, no more ‖ε₀(T)‖ — and less of at least one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import stdtrit

from etc_marl.analysis.episodes import run_episodes
from etc_marl.analysis.metrics import EpisodeRecord
from etc_marl.baselines.base import Policy
from etc_marl.scenario import Scenario, resolve_scenario

__all__ = [
    "FRONT_KEYS",
    "METRIC_KEYS",
    "EpisodeRecord",
    "Summary",
    "dominated_by",
    "dominates",
    "evaluate",
    "front_keys",
    "message_saving",
    "pareto_front",
    "summarize",
]

#: the fields a front is judged on (ε₀ only when the scenario tracks a reference)
FRONT_KEYS = ("messages", "P_T", "P_tail")
#: the record fields a summary averages
METRIC_KEYS = ("messages", "r_com", "r_com_excl_t0", "P_T", "P_tail", "eps0_T", "episode_return")


@dataclass
class Summary:
    """Mean and 95 % interval half-width of each metric over the ``n_ok`` non-diverged episodes of ``n``.

    ``tag`` and ``action_mode`` tell learned policies apart (their knob λ alone does not): ``tag`` is the
    file's name (with its folders when two files share a name), set by the comparison.
    """

    policy: str
    knob: float | None
    scenario: str
    n: int
    mean: dict[str, float]
    ci95: dict[str, float]
    diverged: int
    records: list[EpisodeRecord] = field(default_factory=list)
    P_mean: np.ndarray | None = None  # [S] mean P(q,t) over the non-diverged episodes, at the slot ends
    eps0_mean: np.ndarray | None = None  # [S] mean ‖ε₀(t)‖ over the non-diverged episodes, at the slot ends
    tag: str | None = None
    action_mode: str = "broadcast"

    @property
    def n_ok(self) -> int:
        """Episodes the means are over: those that did not diverge."""
        return self.n - self.diverged

    @property
    def label(self) -> str:
        """The point's name in tables, files and legends: ``analytic(5)``; ``learned:FILE (MODE)`` when tagged."""
        if self.tag:
            return f"{self.policy}:{self.tag} ({self.action_mode})"
        return self.policy if self.knob is None else f"{self.policy}({self.knob:g})"

    def row(self) -> dict:
        """A flat record: policy, knob, n, n_ok, diverged, the means (``r_com``, ``P_T`` …) and their ``*_ci95``."""
        out: dict = {
            "policy": self.policy,
            "knob": self.knob,
            "tag": self.tag,
            "action_mode": self.action_mode,
            "scenario": self.scenario,
            "n": self.n,
            "n_ok": self.n_ok,
            "diverged": self.diverged,
        }
        for k, v in self.mean.items():
            out[k] = v
            out[f"{k}_ci95"] = self.ci95[k]
        return out


def evaluate(
    policy: Policy,
    scenario: Scenario | str | Path,
    seeds: Sequence[int],
    **env_options: Any,
) -> Summary:
    """Run ``policy`` for one episode per seed on the batched simulator (all seeds at once) and summarise.

    ``env_options``: the environment's reward weights, observation normalisation and η bound, the keyword
    arguments of :func:`~etc_marl.analysis.episodes.run_episodes` (``w_P``, ``w_eps``, ``lam``,
    ``obs_normalization``, ``eta_max``; its defaults)."""
    sc = resolve_scenario(scenario)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: got an empty list, expected at least one seed")
    ep = run_episodes(policy, sc, seeds, **env_options)
    out = summarize(ep.records(), ep.policy, policy.knob, sc.name)
    out.action_mode = policy.action_mode
    ok = ~ep.diverged
    out.P_mean = _mean_over(ep.P, ok)
    out.eps0_mean = _mean_over(ep.eps0, ok)
    return out


def _mean_over(x: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """[S, B] → [S]: the mean over the episodes ``ok`` [B] (NaN when there are none)."""
    if ok.all():
        return x.mean(axis=1)
    if not ok.any():
        return np.full(x.shape[0], math.nan)
    return x[:, ok].mean(axis=1)


def t_quantile(q: float, df: int) -> float:
    """Student's t quantile: ``scipy.stats.t.ppf(q, df)`` to the bit (its ppf is ``stdtrit(df, q)`` times the
    scale 1 plus the loc 0), without importing ``scipy.stats`` (≈ 1–3 s, most of the family comparison's
    imports; scipy.special alone is a third of it)."""
    return float(stdtrit(df, q))


def summarize(records: list[EpisodeRecord], policy: str, knob: float | None, scenario: str) -> Summary:
    """Means and 95 % t-intervals over the records that did not diverge (NaN when fewer than 1 / 2)."""
    ok = [r for r in records if not r.diverged]
    n = len(ok)
    mean, ci = {}, {}
    for k in METRIC_KEYS:
        x = np.array([getattr(r, k) for r in ok], dtype=np.float64)
        mean[k] = float(x.mean()) if n else math.nan
        ci[k] = float(t_quantile(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return Summary(policy, knob, scenario, len(records), mean, ci, len(records) - n, list(records))


def dominates(a: dict, b: dict, keys: Iterable[str] = FRONT_KEYS) -> bool:
    """a dominates b: no worse on every key and better on at least one."""
    keys = tuple(keys)
    return all(a[k] <= b[k] for k in keys) and any(a[k] < b[k] for k in keys)


def dominated_by(points: list[dict], keys: Iterable[str] = FRONT_KEYS) -> list[list[int]]:
    """For each point, the indices of the points that dominate it."""
    keys = tuple(keys)
    return [[j for j, q in enumerate(points) if j != i and dominates(q, p, keys)] for i, p in enumerate(points)]


def pareto_front(points: list[dict], keys: Iterable[str] = FRONT_KEYS) -> list[int]:
    """Indices of the non-dominated points."""
    return [i for i, d in enumerate(dominated_by(points, keys)) if not d]


def front_keys(scenario: Scenario) -> tuple[str, ...]:
    return FRONT_KEYS + (("eps0_T",) if scenario.reference is not None else ())


def message_saving(
    point: dict, baselines: list[dict], keys: Iterable[str] = FRONT_KEYS, rtol: float = 0.0
) -> tuple[float | None, int | None]:
    """How many fewer messages ``point`` sends than the cheapest baseline that is at least as good on every
    error key (``keys`` other than "messages"): (1 − N_m/N_m,baseline, index of that baseline), or
    (None, None) when no baseline reaches the point's errors. N_m counts the t = 0 messages.

    ``rtol`` counts a baseline as good enough when its error is within (1 + rtol) of the point's: with
    rtol = 0 a difference far inside the seeds' spread (4e-6 of P) can decide the comparison."""
    errs = [k for k in keys if k != "messages"]
    ok = [i for i, b in enumerate(baselines) if all(b[k] <= point[k] * (1.0 + rtol) for k in errs)]
    if not ok:
        return None, None
    best = min(ok, key=lambda i: baselines[i]["messages"])
    return 1.0 - point["messages"] / baselines[best]["messages"], best
