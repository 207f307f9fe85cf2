"""The environment's options as one dataclass: the keyword arguments of
:class:`etc_marl.envs.core.FormationBatch` (and ``unit_eta`` of :class:`etc_marl.envs.sb3.SharedPolicyVecEnv`),
each with its default and a one-line documentation.

The defaults are FormationBatch's own (a test holds them equal); training starts from other ones
(:class:`etc_marl.learning.config.TrainConfig`), and ``etc-marl train`` derives its environment flags from
these fields. Validation stays where the values are used, in FormationBatch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from etc_marl.core.simulator import DEFAULT_BOUND


@dataclass(frozen=True)
class EnvConfig:
    """What the policy decides, what it observes and what it is rewarded for (envs/core.py's docstring)."""

    action_mode: Literal["broadcast", "eta"] = "broadcast"
    """what the policy decides: broadcast (0/1 per agent and slot) or eta (η of Theorem 1's condition (1))"""
    reward_mode: Literal["team", "local"] = "team"
    """team: each agent gets the team reward; local: agent i gets its own share (the shares add up to it)"""
    lam: float = 0.01
    """message penalty λ: each slot's reward loses λ·(messages in the slot)/N"""
    w_P: float = 1.0
    """weight w_P of the formation cost P(q, t) in the reward"""
    w_eps: float = 1.0
    """weight w_ε of the tracking term Σ_i k₀‖ε_i‖² in the reward"""
    w_e: float = 0.0
    """shaping weight of α_i‖e_i‖², the harm of agent i's stale estimate to its neighbours (0: off)"""
    p_scale: float | None = None
    """reward the compressed cost C·log(1 + P/C) with C = p_scale instead of P (default: P itself)"""
    eta_max: float | None = None
    """upper bound of the eta action (default: 10·max(η, 1) with the scenario's η)"""
    unit_eta: bool = True
    """eta mode's action: [-1, 1] mapped onto [0, eta_max] (unit) or [0, eta_max] itself (raw)"""
    obs_normalization: Literal["symlog", "none"] = "symlog"
    """observations as sign(x)·log(1 + |x|) (symlog, what the comparison uses) or raw (none)"""
    divergence_penalty: float = 100.0
    """subtracted from the reward of the slot in which an episode diverges"""
    max_cycles: int | None = None
    """decisions per episode (default and maximum: T/Δt − 1; slot 0 belongs to reset)"""
    bound: float = DEFAULT_BOUND
    """|state| beyond which an episode counts as diverged and stops"""
    randomize: dict | None = None
    """domain randomisation per episode: {"dmax": [lo, hi]}, {"position_noise": σ} or both (default: none)"""
    history: bool = False
    """each agent also observes its neighbours' messages as it counted them: observation layout 3 (D64)"""

    def kwargs(self) -> dict:
        """The keyword arguments of SharedPolicyVecEnv (FormationBatch's and ``unit_eta``)."""
        return dataclasses.asdict(self)
