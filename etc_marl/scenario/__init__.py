"""Scenarios: what one simulated system is (:mod:`.schema`), how it is read from files (:mod:`.io`), and the
paper's presets (:mod:`.presets`). The field reference is the docstring of :mod:`etc_marl.scenario.schema`."""

from etc_marl.scenario.io import load_scenario, resolve_scenario
from etc_marl.scenario.presets import PRESETS, preset
from etc_marl.scenario.schema import (
    MODEL_BOUNDS,
    MODEL_DIMS,
    Channel,
    Gains,
    Perturbation,
    Reference,
    Scenario,
    ScenarioError,
    Trigger,
)

__all__ = [
    "MODEL_BOUNDS",
    "MODEL_DIMS",
    "PRESETS",
    "Channel",
    "Gains",
    "Perturbation",
    "Reference",
    "Scenario",
    "ScenarioError",
    "Trigger",
    "load_scenario",
    "preset",
    "resolve_scenario",
]
