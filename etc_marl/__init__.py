"""etc_marl: learning when to communicate in event-triggered multi-agent formation control.

The simulation core implements Viel, Bertrand, Piet-Lahanier, Kieffer, *Distributed event-triggered
control for multi-agent formation stabilization and trajectory tracking*: N Euler-Lagrange agents, the
adaptive distributed control law, estimators of the neighbours' states reset by broadcasts, and the
communication triggering conditions of Theorem 1.
"""

from etc_marl.core.simulator import BatchSimulator, StepResult
from etc_marl.core.threads import get_num_threads, set_num_threads
from etc_marl.scenario import PRESETS, Scenario, ScenarioError, load_scenario, preset, resolve_scenario

__all__ = [
    "PRESETS",
    "BatchSimulator",
    "Scenario",
    "ScenarioError",
    "StepResult",
    "get_num_threads",
    "load_scenario",
    "preset",
    "resolve_scenario",
    "set_num_threads",
]
__version__ = "0.1.0"


def _register() -> None:
    """Register the Gymnasium id (and the PettingZoo one where PettingZoo has a registry)."""
    import gymnasium

    if "etc_marl/Formation-v0" not in gymnasium.registry:
        gymnasium.register(
            id="etc_marl/Formation-v0",
            entry_point="etc_marl.envs.gym_env:FormationGymEnv",
            vector_entry_point="etc_marl.envs.gym_env:FormationVectorEnv",
        )
    try:
        import pettingzoo
    except ImportError:  # pragma: no cover
        return
    register = getattr(pettingzoo, "register", None)
    if register is not None:
        for kind, fn in (("parallel", "parallel_env"), ("aec", "env")):
            try:
                register(kind, "etc_marl/formation_v0", entry_point=f"etc_marl.envs.formation_v0:{fn}")
            except Exception:  # already registered, or another registry signature: the module import still works
                pass


_register()
