"""etc_marl: learning when to communicate in event-triggered multi-agent formation control.

The simulation core implements Viel, Bertrand, Piet-Lahanier, Kieffer, *Distributed event-triggered
control for multi-agent formation stabilization and trajectory tracking*: N Euler-Lagrange agents, the
adaptive distributed control law, estimators of the neighbours' states reset by broadcasts, and the
communication triggering conditions of Theorem 1.
"""

from .scenario import PRESETS, Scenario, ScenarioError, load_scenario, preset, resolve_scenario
from .simulator import BatchSimulator, StepResult

__all__ = [
    "PRESETS",
    "BatchSimulator",
    "Scenario",
    "ScenarioError",
    "StepResult",
    "load_scenario",
    "preset",
    "resolve_scenario",
]
__version__ = "0.1.0"
