"""A BenchMARL task over :class:`etc_marl.envs.torchrl.FormationEnv`: BenchMARL's algorithms (MAPPO, IPPO, MASAC,
…) on any scenario or family.

Needs the torchrl extra (``pip install 'etc_marl[torchrl]'``)::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from etc_marl.envs.benchmarl import formation_task

    task = formation_task("di-formation", lam=0.05)            # or a family: formation_task("di-gusts", team_size=6)
    experiment = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
                            model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
                            seed=0, config=ExperimentConfig.get_from_yaml())
    experiment.run()

The task's config is FormationEnv's keyword arguments: ``scenario`` (default ``"di-formation"``), ``team_size``
for a family whose N varies, and FormationBatch's options. BenchMARL builds natively batched envs (its
``n_envs_per_worker`` episodes in one FormationEnv) seeded with the experiment's seed (D53). Actions: the
broadcast bit (``action_mode="broadcast"``, :func:`formation_task`'s default) is BenchMARL's discrete action, η
(``action_mode="eta"``) its continuous one; a config without ``action_mode`` follows BenchMARL's choice
(``ExperimentConfig.prefer_continuous_actions``, True by default: η). The
centralised critics (MAPPO, MASAC) read ``state``; IPPO's critics read each agent's own observation.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

from etc_marl.envs.torchrl import FormationEnv

try:  # the torchrl extra
    from benchmarl.environments.common import Task, TaskClass
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
except ImportError as err:  # pragma: no cover - exercised only without the extra
    # ModuleNotFoundError (an ImportError): what a missing optional dependency is, and what pytest.importorskip skips
    raise ModuleNotFoundError(
        "etc_marl.envs.benchmarl needs benchmarl: pip install 'etc_marl[torchrl]'", name="benchmarl"
    ) from err

__all__ = ["FormationTask", "FormationTaskClass", "formation_task"]


class FormationTaskClass(TaskClass):
    """BenchMARL's TaskClass of FormationEnv (module docstring); ``config`` holds FormationEnv's keyword
    arguments."""

    def _mode(self) -> str | None:
        return self.config.get("action_mode")

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        config = copy.deepcopy(self.config)
        mode = config.pop("action_mode", None) or ("eta" if continuous_actions else "broadcast")
        if (mode == "eta") != bool(continuous_actions):
            kind = "continuous" if continuous_actions else "discrete"
            raise ValueError(f"action_mode: got {mode!r}, expected the mode of BenchMARL's {kind} actions")
        scenario = config.pop("scenario", "di-formation")
        return lambda: FormationEnv(scenario, num_envs, seed=seed, device=device, action_mode=mode, **config)

    def supports_continuous_actions(self) -> bool:
        return self._mode() in (None, "eta")

    def supports_discrete_actions(self) -> bool:
        return self._mode() in (None, "broadcast")

    def max_steps(self, env: EnvBase) -> int:
        return int(env.max_cycles)

    def has_render(self, env: EnvBase) -> bool:
        return False  # the frames are drawn one episode at a time (etc_marl.envs.render); not for batches

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "etc_marl"


class FormationTask(Task):
    """BenchMARL's Task enum of this environment: ``FormationTask.FORMATION.get_task(config={...})``."""

    FORMATION = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return FormationTaskClass


def formation_task(
    scenario: Any = "di-formation", *, action_mode: str | None = "broadcast", **kwargs: Any
) -> FormationTaskClass:
    """The BenchMARL task of ``scenario`` (a preset name, Scenario, scenario file or family) with FormationEnv's
    keyword arguments ``kwargs`` (``team_size``, ``lam``, …). ``action_mode``: ``"broadcast"`` (the default, the
    paper's decision: BenchMARL's discrete actions), ``"eta"`` (continuous) or None (BenchMARL's choice)."""
    if action_mode not in (None, "broadcast", "eta"):
        raise ValueError(f"action_mode: got {action_mode!r}, expected 'broadcast', 'eta' or None")
    config = {"scenario": scenario, **kwargs}
    if action_mode is not None:
        config["action_mode"] = action_mode
    return FormationTask.FORMATION.get_task(config=config)
