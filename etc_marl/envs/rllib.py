"""RLlib (the new API stack) on ``formation_v0``: one policy shared by every agent, distinct seeds per env runner.

Needs the ray extra (``pip install 'etc_marl[ray]'``)::

    from etc_marl.envs.rllib import ppo_config

    config = ppo_config("di-formation", num_env_runners=2, seed=0, lam=0.05)
    algo = config.build_algo()
    for _ in range(10):
        result = algo.train()

:class:`FormationMultiAgentEnv` is RLlib's ``MultiAgentEnv`` over the PettingZoo ParallelEnv (the same
observations, actions, rewards and ``ActionError`` as ``formation_v0``; ``terminateds``/``truncateds`` carry
RLlib's ``"__all__"``). :func:`ppo_config` maps every agent onto one RLModule, :data:`SHARED_POLICY` —
parameter sharing, the paper's setting: every agent runs the same trigger on its own local view.

Seeds (D52). RLlib seeds the first reset of sub-env i of env runner w with ``config.seed + w + i`` (and
``+ 1e6`` on evaluation runners); later resets are unseeded. As an episode seed of this project that is
not a distinct stream per sub-env: sub-env 1 of runner 1 and sub-env 0 of runner 2 both get
``config.seed + 2``, so with ``num_envs_per_env_runner > 1`` they would run the same episodes for the whole
run; and a fixed seed shifted by one names the neighbouring episode of the other runner's
(:func:`etc_marl.core.simulator.episode_seeds`). An env built by RLlib (its config an ``EnvContext``) therefore
replaces the seed RLlib gives by :func:`runner_seed` of that seed and its runner's ``worker_index``: a
63-bit hash of both, distinct for every (runner, sub-env) pair, and a function of ``config.seed``, so a run is
reproducible from it. Later resets draw from the stream that seed starts (etc_marl.util.seeding). An env
built by hand (a plain dict config) takes the seeds it is given, as ``formation_v0`` does.

Threads. Building the env does not start numba's threading layer nor change torch's thread count: single
episodes run the serial kernel (D41, etc_marl.core.threads; tests/test_rllib.py checks both inside an
env runner). So RLlib's torch settings stand and no ``NUMBA_THREADING_LAYER`` is needed. Ray gives its env
runners one OpenMP thread each but leaves the driver's torch at its default; on a small machine call
``torch.set_num_threads(1)`` in the driver, where the learner (and, without runners, the sampling) runs
(docs/PERFORMANCE.md, "RLlib and TorchRL": 7× at 0 runners on 2 loaded cores). This module does not set it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from etc_marl.envs import formation_v0

try:  # the ray extra
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.env.env_context import EnvContext
    from ray.rllib.env.multi_agent_env import MultiAgentEnv
except ImportError as err:  # pragma: no cover - exercised only without the extra
    # ModuleNotFoundError (an ImportError): what a missing optional dependency is, and what pytest.importorskip skips
    raise ModuleNotFoundError("etc_marl.envs.rllib needs ray[rllib]: pip install 'etc_marl[ray]'", name="ray") from err

__all__ = ["SHARED_POLICY", "FormationMultiAgentEnv", "ppo_config", "runner_seed"]

#: The one RLModule every agent maps onto.
SHARED_POLICY = "shared"


def runner_seed(seed: int, worker_index: int) -> int:
    """The episode seed in [0, 2**63) of the first reset of an env that RLlib seeded with ``seed`` on env runner
    ``worker_index`` (module docstring, D52)."""
    words = np.random.SeedSequence([int(seed), int(worker_index), 0xE7C]).generate_state(2, np.uint32)
    return (int(words[0]) << 31) ^ int(words[1])


class FormationMultiAgentEnv(MultiAgentEnv):
    """RLlib's MultiAgentEnv over ``formation_v0.parallel_env`` (module docstring).

    Args:
        config: ``scenario`` (a preset name, Scenario, scenario file or family; default ``"di-formation"``)
            and any keyword argument of :class:`etc_marl.envs.core.FormationBatch`. RLlib passes the
            ``env_config`` as an ``EnvContext``, whose ``worker_index`` seeds the runner (:func:`runner_seed`).
    """

    def __init__(self, config: dict | None = None):
        super().__init__()
        kwargs = dict(config or {})
        scenario = kwargs.pop("scenario", "di-formation")
        #: the runner whose seeds this env derives its own from; None: built by hand, seeds taken as given
        self.worker_index: int | None = config.worker_index if isinstance(config, EnvContext) else None
        self.par_env = formation_v0.parallel_env(scenario=scenario, **kwargs)
        self.possible_agents = list(self.par_env.possible_agents)
        self.agents = []
        self.observation_spaces = {a: self.par_env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.par_env.action_space(a) for a in self.possible_agents}
        #: the episode seeds of this env's seeded resets, as given to formation_v0 (a record for tests and logs)
        self.seeds: list[int] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and self.worker_index is not None:
            seed = runner_seed(seed, self.worker_index)
        if seed is not None:
            self.seeds.append(int(seed))
        obs, infos = self.par_env.reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return obs, infos

    def step(self, action_dict: dict[str, Any]):
        obs, rewards, terminateds, truncateds, infos = self.par_env.step(action_dict)
        # every agent ends together (formation_v0), so "__all__" is any agent's flag
        terminateds["__all__"] = any(terminateds.values())
        truncateds["__all__"] = any(truncateds.values())
        self.agents = list(self.par_env.agents)
        return obs, rewards, terminateds, truncateds, infos

    def state(self) -> np.ndarray:
        """The global state for centralised critics (``formation_v0``'s ``state()``)."""
        return self.par_env.state()

    def render(self):
        return self.par_env.render()

    def close(self):
        self.par_env.close()


def ppo_config(
    scenario: Any = "di-formation",
    *,
    num_env_runners: int = 2,
    num_envs_per_env_runner: int = 1,
    seed: int | None = 0,
    train_batch_size: int = 4000,
    minibatch_size: int = 500,
    num_epochs: int = 5,
    lr: float = 3e-4,
    hidden: tuple[int, ...] = (64, 64),
    **env_kwargs: Any,
) -> PPOConfig:
    """PPO on the new API stack with one policy shared by every agent (:data:`SHARED_POLICY`).

    ``train_batch_size`` counts env steps (slots; each holds N agent steps), split evenly over the runners'
    sub-envs as their rollout fragment. ``env_kwargs`` are FormationBatch's keyword arguments. In eta mode
    RLlib's sampled actions are clipped to the Box (a Gaussian sample may leave it, which the env refuses
    with ActionError). ``seed=None``: unseeded, not reproducible.
    """
    if isinstance(seed, bool) or (seed is not None and (not isinstance(seed, int | np.integer) or seed < 0)):
        raise ValueError(f"seed: got {seed!r}, expected None or an integer >= 0")
    for name, value in (
        ("num_env_runners", num_env_runners),
        ("num_envs_per_env_runner", num_envs_per_env_runner),
        ("train_batch_size", train_batch_size),
        ("minibatch_size", minibatch_size),
        ("num_epochs", num_epochs),
    ):
        low = 0 if name == "num_env_runners" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name}: got {value!r}, expected an integer >= {low}")
    env_config = {"scenario": scenario, **env_kwargs}
    fragment = max(1, train_batch_size // (max(num_env_runners, 1) * num_envs_per_env_runner))
    eta = env_kwargs.get("action_mode", "broadcast") == "eta"
    config = (
        PPOConfig()
        .environment(FormationMultiAgentEnv, env_config=env_config, clip_actions=eta)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            rollout_fragment_length=fragment,
        )
        .multi_agent(
            policies={SHARED_POLICY},
            policy_mapping_fn=lambda agent_id, episode, **kwargs: SHARED_POLICY,
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={SHARED_POLICY: RLModuleSpec(model_config={"fcnet_hiddens": list(hidden)})}
            )
        )
        .training(
            train_batch_size_per_learner=train_batch_size,
            minibatch_size=minibatch_size,
            num_epochs=num_epochs,
            lr=lr,
        )
    )
    if seed is not None:
        config = config.debugging(seed=int(seed))
    return config
