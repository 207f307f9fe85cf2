"""The one episode driver: a policy runs one whole episode per seed on the batched simulator.

    run(policy, scenario, seeds)            → [EpisodeRecord, …], one per seed
    run_episodes(policy, scenario, seeds)   → Episodes (the trajectories, and the records from them)

``policy`` is a :class:`~etc_marl.baselines.base.Policy` or a spec string (``"ctc"``, ``"periodic:5"``, …,
:func:`etc_marl.baselines.spec.policy_from_spec`). Every seed's episode runs at once (B = len(seeds)) in a
:class:`~etc_marl.envs.core.FormationBatch`: the policy decides from the local observations, the
environment validates its actions and steps the :class:`~etc_marl.core.simulator.BatchSimulator`. Slot 0
belongs to ``reset`` (every agent broadcasts at t = 0, D8), so an episode has T/Δt − 1 decisions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from etc_marl.analysis.metrics import EpisodeRecord
from etc_marl.baselines.base import Policy
from etc_marl.baselines.spec import policy_from_spec
from etc_marl.baselines.teacher import bind_privileged
from etc_marl.core.metrics import event_times, p_tail, r_com, r_com_excl_t0
from etc_marl.core.simulator import episode_seeds
from etc_marl.envs.core import FormationBatch
from etc_marl.scenario import Scenario, resolve_scenario

__all__ = ["Episodes", "as_policy", "run", "run_episodes"]


@dataclass
class Episodes:
    """B episodes of one policy: arrays over the S slot ends (t = Δt … T)."""

    scenario: Scenario
    policy: str  # the policy's name
    seeds: list[int]
    t: np.ndarray  # [S]
    P: np.ndarray  # [S, B] P(q,t)
    eps0: np.ndarray  # [S, B] ‖ε₀(t)‖
    q: np.ndarray  # [S + 1, B, N, n], q[0] at t = 0; [0, B, N, n] when the positions were not kept
    broadcast: np.ndarray  # [S, B, N] bool, slot k's messages (row 0: the t = 0 broadcast)
    diverged: np.ndarray  # [B] bool
    episode_return: np.ndarray  # [B] the environment's team reward summed over the decisions
    xi: float  # Theorem 1's bound ξ (inf when c₃ = 0)
    xi_reason: str  # why ξ is infinite ("" when finite)
    #: [S, B, N] int, how many neighbours lost slot k's message of each agent (a lossy channel, D37; zeros else)
    lost: np.ndarray | None = None

    @property
    def B(self) -> int:
        return len(self.seeds)

    def record(self, b: int = 0, *, events: bool = True) -> EpisodeRecord:
        """Episode ``b``'s record (``events``: with its per-agent broadcast times)."""
        sc = self.scenario
        msgs = int(self.broadcast[:, b].sum())
        return EpisodeRecord(
            seed=int(self.seeds[b]),
            messages=msgs,
            r_com=float(r_com(msgs, sc.N, sc.num_slots)),
            r_com_excl_t0=float(r_com_excl_t0(msgs, sc.N, sc.num_slots)),
            P_T=float(self.P[-1, b]),
            P_tail=float(p_tail(self.P[:, b])),
            eps0_T=float(self.eps0[-1, b]),
            episode_return=float(self.episode_return[b]),
            diverged=bool(self.diverged[b]),
            event_times=event_times(self.broadcast[:, b], sc.dt) if events else None,
        )

    #: the name ``etc-marl simulate`` reads the record by
    metrics = record

    def records(self, *, events: bool = False) -> list[EpisodeRecord]:
        """Every episode's record, in seed order."""
        return [self.record(b, events=events) for b in range(self.B)]


def as_policy(policy: Policy | str) -> Policy:
    """A policy object from a policy or a spec string."""
    return policy_from_spec(policy) if isinstance(policy, str) else policy


def run_episodes(
    policy: Policy | str,
    scenario: Scenario | str | Path,
    seeds: int | Sequence[int],
    num_episodes: int | None = None,
    *,
    keep_positions: bool = False,
    w_P: float = 1.0,
    w_eps: float = 1.0,
    lam: float = 0.01,
    obs_normalization: str = "symlog",
    eta_max: float | None = None,
) -> Episodes:
    """Run ``policy`` for one episode per seed, all at once; returns the trajectories.

    ``seeds``: a list (one episode each) or one int s (``num_episodes`` episodes s, s + 1, …; default 1).
    ``w_P``, ``w_eps``, ``lam``, ``eta_max``: the environment's reward weights and η bound
    (:class:`~etc_marl.envs.core.FormationBatch`), which only ``episode_return`` and an eta-mode policy's
    action space depend on. ``keep_positions`` keeps q [S + 1, B, N, n] (for figures).
    """
    sc = resolve_scenario(scenario)
    pol = as_policy(policy)
    if isinstance(seeds, int | np.integer):
        seed_list = episode_seeds(int(seeds), 1 if num_episodes is None else int(num_episodes))
    else:
        seed_list = [int(s) for s in seeds]
        if num_episodes is not None and num_episodes != len(seed_list):
            raise ValueError(f"num_episodes: got {num_episodes}, expected {len(seed_list)} (one per seed given)")
    if not seed_list:
        raise ValueError("seeds: got an empty list, expected at least one seed")
    normalization = getattr(pol, "normalization", obs_normalization)
    if normalization != obs_normalization:
        raise ValueError(
            f"policy {pol!r} reads {normalization!r} observations, the run makes {obs_normalization!r} ones"
        )
    B = len(seed_list)
    core = FormationBatch(
        sc,
        B,
        action_mode=pol.action_mode,
        w_P=w_P,
        w_eps=w_eps,
        lam=lam,
        obs_normalization=obs_normalization,
        eta_max=eta_max,
        history=bool(getattr(pol, "history", False)),  # a layout-3 policy reads the history fields (D64)
    )
    sim = core.sim
    S = sc.num_slots
    P = np.empty((S, B))
    eps0 = np.empty((S, B))
    bc = np.zeros((S, B, sim.N), dtype=np.bool_)
    lost = np.zeros((S, B, sim.N), dtype=np.int64)
    q = np.empty((S + 1 if keep_positions else 0, B, sim.N, sim.n))
    ret = np.zeros(B)
    bind_privileged(pol, sim)
    pol.reset(B, sc, seed_list[0])
    obs = core.reset(seed_list)
    if keep_positions:
        q[0] = sc.array("initial_positions")
    for k in range(S):
        if k > 0:
            obs, rew, _, _ = core.step(core.check_actions(pol(obs)))
            ret += rew[:, 0]  # the team reward: the same for every agent
        bc[k] = sim.delivered
        lost[k] = sim.lost_deliveries()
        P[k] = sim.P
        eps0[k] = sim.eps0
        if keep_positions:
            q[k + 1] = sim.q
    return Episodes(
        sc,
        getattr(pol, "name", type(pol).__name__),
        seed_list,
        (np.arange(S) + 1) * sc.dt,
        P,
        eps0,
        q,
        bc,
        sim.diverged.copy(),
        ret,
        sim.bound.xi,
        sim.bound.reason,
        lost,
    )


def run(
    policy: Policy | str, scenario: Scenario | str | Path, seeds: int | Sequence[int], **kwargs
) -> list[EpisodeRecord]:
    """One :class:`EpisodeRecord` per seed of ``policy`` on ``scenario`` (``kwargs``: :func:`run_episodes`'s)."""
    return run_episodes(policy, scenario, seeds, **kwargs).records()
