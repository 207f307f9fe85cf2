"""A privileged, model-predictive trigger: try "broadcast now" against "not now" on a copy of the episode.

At every slot and for every agent i, the teacher branches the running episode into copies
(:meth:`etc_marl.core.simulator.BatchSimulator.copy_episodes`): one in which nobody broadcasts in this
slot, and one per agent in which agent i alone does. Every copy then runs ``horizon`` − 1 more slots under
a continuation rule (Theorem 1's condition at the scenario's η, or no broadcast at all), and the teacher
compares the potential energy the copies accumulate over the lookahead,

    J_0 = Σ_{h < H} P(q, t_h) (nobody now),   J_i = the same with agent i broadcasting now,

and agent i broadcasts when its message lowers the lookahead cost by more than the fraction κ:

    J_i < (1 − κ) J_0.

The criterion is relative, so it means the same in the transient (P in the hundreds) and in the steady
state (P in the thousandths): a message is worth sending when it matters *for the error there is*. κ is
the knob swept like η (larger κ, fewer messages).

Privileged: the teacher reads the true state of every agent and the simulator itself, and its copies see
the episode's own future perturbations (the draws are counter-based, D30), so both branches meet the
same noise and their difference is the broadcast's effect alone. It is not a local policy and cannot
run on a real team; it is the near-upper bound a local policy is distilled from
(:mod:`etc_marl.learning.dagger`), and ``etc-marl compare`` marks it as privileged. Drivers that run it
call :meth:`bind` with their simulator before :meth:`reset` (:func:`bind_privileged`).

Cost: per slot, a lookahead of ``horizon`` slots on B·(N + 1) copies — about (N + 1)·H times the
episode's own cost (docs/RESULTS.md gives the measured figure).
"""

from __future__ import annotations

import math

import numpy as np

from etc_marl.baselines.base import BasePolicy
from etc_marl.core.simulator import BatchSimulator
from etc_marl.scenario import Scenario

__all__ = ["CONTINUATIONS", "COSTS", "LookaheadTeacher", "agent_potentials", "bind_privileged"]

#: What the copies do after the branching slot: Theorem 1's condition at the scenario's η, or nothing.
CONTINUATIONS = ("analytic", "never")
#: Whose potential a message is judged on: the team's P, or agent i's own share P_i (its edges' energy).
COSTS = ("team", "local")


def agent_potentials(sim: BatchSimulator) -> np.ndarray:
    """P_i = ½ Σ_j k_ij ‖(q_i − q_j) − (p_i − p_j)‖² [B, N] of every episode (half of each edge's energy to
    each end, so that Σ_i P_i = P, arXiv 1709.06652 eq. (9))."""
    g = sim.graphs
    rows = np.arange(sim.B)[:, None]
    q, off = sim.q, sim.episode_offsets
    dev = (q[rows, g.edge_i] - q[rows, g.edge_j]) - (off[rows, g.edge_i] - off[rows, g.edge_j])
    energy = 0.5 * g.edge_w * np.sum(dev * dev, axis=-1)  # [B, E_max], 0 on the padding (weight 0)
    agents = np.arange(sim.N)
    ends = (g.edge_i[..., None] == agents) | (g.edge_j[..., None] == agents)  # [B, E_max, N]
    return np.einsum("be,ben->bn", energy, ends)


def bind_privileged(policy: object, sim: BatchSimulator) -> None:
    """Give a privileged policy (``policy.privileged`` true) the simulator it decides for; others are untouched."""
    if getattr(policy, "privileged", False):
        policy.bind(sim)  # type: ignore[attr-defined]


class LookaheadTeacher(BasePolicy):
    """The model-predictive teacher of the module docstring.

    Args:
        kappa: κ ∈ [0, 1), the relative lookahead-cost reduction a message must bring.
        horizon: H ≥ 1, the lookahead in slots (the branching slot included).
        continuation: "analytic" (Theorem 1's condition at the scenario's η in the copies) or "never".
        cost: "team" (J sums the team's P) or "local" (agent i's J sums its own share P_i).
    """

    name = "teacher"
    action_mode = "broadcast"
    privileged = True

    def __init__(self, kappa: float = 0.05, horizon: int = 20, continuation: str = "analytic", cost: str = "team"):
        super().__init__("symlog")
        ok = not isinstance(kappa, bool) and isinstance(kappa, int | float) and math.isfinite(kappa)
        if not ok or not 0.0 <= kappa < 1.0:
            raise ValueError(f"kappa: got {kappa!r}, expected a number in [0, 1)")
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise ValueError(f"horizon: got {horizon!r}, expected an integer >= 1")
        if continuation not in CONTINUATIONS:
            raise ValueError(f"continuation: got {continuation!r}, expected one of {CONTINUATIONS}")
        if cost not in COSTS:
            raise ValueError(f"cost: got {cost!r}, expected one of {COSTS}")
        self.cost = cost
        self.kappa = float(kappa)
        self.horizon = int(horizon)
        self.continuation = continuation
        self._sim: BatchSimulator | None = None
        self._look: BatchSimulator | None = None
        self.last_gain: np.ndarray | None = None  # [B, N] 1 − J_i/J_0 of the last decision (NaN: not decided)

    @property
    def knob(self) -> float:
        return self.kappa

    def bind(self, sim: BatchSimulator) -> None:
        """Decide for ``sim``'s episodes from now on (its batch of copies is built at the first decision)."""
        self._sim = sim
        self._look = None

    def reset(self, num_episodes: int, scenario: Scenario, seed: int | None = None) -> None:
        super().reset(num_episodes, scenario, seed)
        if self._sim is None or self._sim.B != num_episodes:
            raise RuntimeError(
                "the teacher is privileged: bind(sim) it to the simulator of the episodes it decides for "
                "(etc_marl.baselines.teacher.bind_privileged) before reset"
            )

    def _copies(self) -> BatchSimulator:
        sim = self._sim
        R = sim.B * (sim.N + 1)
        if self._look is None or self._look.B != R:
            # copy b·(N + 1) + 0: nobody broadcasts now; b·(N + 1) + 1 + i: agent i alone does (the kernel: D41's rule)
            self._look = BatchSimulator([sc for sc in sim.scenarios for _ in range(sim.N + 1)])
            self._look.reset(0)
        return self._look

    def gains(self) -> np.ndarray:
        """1 − J_i/J_0 [B, N] at the current slot (NaN for episodes that are over or diverged)."""
        sim = self._sim
        if sim is None:
            raise RuntimeError("bind(sim) the teacher before asking it")
        B, N, H = sim.B, sim.N, self.horizon
        gain = np.full((B, N), np.nan)
        live = np.flatnonzero(~sim.episode_done & ~sim.diverged)
        if live.size == 0:
            return gain
        look = self._copies()
        rows = (live[:, None] * (N + 1) + np.arange(N + 1)).reshape(-1)  # [L·(N + 1)]
        look.copy_episodes(rows, sim, np.repeat(live, N + 1))
        active = np.zeros(look.B, dtype=np.bool_)
        active[rows] = True
        bc = np.zeros((look.B, N), dtype=np.bool_)
        sub = bc[rows].reshape(live.size, N + 1, N)
        sub[:, 1:, :] = np.eye(N, dtype=np.bool_)  # copy 1 + i: agent i broadcasts
        bc[rows] = sub.reshape(-1, N)
        local = self.cost == "local"
        J = np.zeros((look.B, N) if local else look.B)
        for h in range(H):
            run = active & ~look.episode_done
            if not run.any():
                break
            if h > 0:
                bc = look.trigger() if self.continuation == "analytic" else np.zeros_like(bc)
            look.step(bc, active=run)
            cost = agent_potentials(look)[run] if local else look.P[run]
            J[run] += np.where(np.isfinite(cost), cost, np.inf)
        with np.errstate(invalid="ignore", divide="ignore"):
            if local:  # agent i's share with its message (copy 1 + i) against without (copy 0)
                Jl = J[rows].reshape(live.size, N + 1, N)
                g = 1.0 - np.einsum("lii->li", Jl[:, 1:, :]) / Jl[:, 0, :]
            else:
                Jt = J[rows].reshape(live.size, N + 1)
                g = 1.0 - Jt[:, 1:] / Jt[:, :1]
        gain[live] = np.where(np.isfinite(g), g, -np.inf)
        return gain

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.last_gain = self.gains()
        return np.nan_to_num(self.last_gain, nan=-np.inf) > self.kappa
