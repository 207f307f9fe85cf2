"""Triggering policies over the local observation: the paper's analytic trigger and simple baselines.

Every policy follows :class:`Policy`: batched observations [B, N, OBS_DIM] in, actions [B, N] out.
"""

from .analytic import AnalyticTrigger
from .base import BasePolicy, Policy
from .learned import LearnedPolicy
from .simple import Always, Never, Periodic, RandomRate, StaticThreshold

__all__ = ["Always", "AnalyticTrigger", "BasePolicy", "LearnedPolicy", "Never", "Periodic", "Policy", "RandomRate",
           "StaticThreshold"]
