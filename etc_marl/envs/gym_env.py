"""Formation with event-triggered communication, one controller for all agents (Gymnasium, ``Formation-v0``).

## Description

The environment of :mod:`etc_marl.envs.formation_v0` seen by one centralised controller: every slot Δt it
takes the N agents' decisions at once — whether each agent broadcasts its state (or, in
``action_mode="eta"``, the threshold η of Theorem 1's condition (1) for each agent, after which the
condition decides) — while the paper's adaptive distributed control law (arXiv 1709.06652) drives the N
Euler-Lagrange agents into the formation, and along the reference when the scenario has one.
``gym.make("etc_marl/Formation-v0", scenario=..., ...)`` makes :class:`FormationGymEnv`;
``gym.make_vec("etc_marl/Formation-v0", num_envs=B, vectorization_mode="vector_entry_point", ...)`` makes
:class:`FormationVectorEnv`, B such episodes in one batched simulator.

## Action Space

``MultiBinary(N)`` in ``"broadcast"`` mode (entry i = 1: agent i broadcasts this slot) or
``Box(0, eta_max, (N,), float32)`` in ``"eta"`` mode; the vector env batches them to ``(B, N)``. An invalid
action raises :class:`etc_marl.envs.actions.ActionError` naming the agent (``agent 3``, ``agent 3 of
episode 1``), the value and the expected space, before anything changes (:mod:`etc_marl.envs.actions`).

## Observation Space

``Box(-1000, 1000, (N·25,), float32)`` with symlog normalisation, ``Box(±3.4e38, ...)`` with
``obs_normalization="none"`` (the bound and why it holds: :mod:`etc_marl.envs.spaces`): the N agents'
local views, agent-major. Each view's fields are ``etc_marl.core.observation.FIELDS`` at ``SLICES``; their
meanings are ``etc_marl.envs.fields.MEANINGS`` (the table in docs/ENVIRONMENT.md is rendered from them).
With ``history=True``, (N·28,): each view in observation layout 3 (D64).

## Rewards

The team reward of :mod:`etc_marl.envs.core` (``reward_mode="local"``: the sum of the agents' shares, which
is the same value): −(w_P·P(q, t+Δt) + w_ε·Σ_i k₀‖ε_i‖²)·Δt − λ·(messages in the slot)/N, and
−``divergence_penalty`` in the slot an episode diverges.

## Starting State

The scenario's initial positions and velocities (optionally randomised, ``randomize``), θ̄(0) drawn from
the episode's seed; ``reset`` delivers every agent's t = 0 broadcast and integrates slot 0.
``reset(seed=s)`` runs episode seed s (the same episode as ``formation_v0`` and ``BatchSimulator``); the
vector env's sub-env b runs s + b (or the b-th seed of a list). Seeds are integers >= 0 of any integral
type; unseeded resets draw from a generator seeded by the last seed given (:mod:`etc_marl.util.seeding`).


**Scenario families.** ``scenario`` may be a family (:class:`etc_marl.scenario.family.Family`, a built-in
family name or a family file) whose draws all have one team size N: every reset then draws the episode's
scenario ``family.draw(s)`` from the episode's seed s, which also seeds its noise (the vector env: from each
sub-env's seed, autoresets included, all in one batched simulator, D32). A family whose N varies is refused
with a :class:`etc_marl.ScenarioError` naming its team-size field (``formation.<shape>.N``): the observation
``Box(N·25)`` and the action space ``MultiBinary(N)`` are fixed when the env is made, and padding them would
hand the controller phantom agents whose decisions nothing checks; ``formation_v0`` and
:class:`etc_marl.envs.sb3.SharedPolicyVecEnv` take such a family. The vector env with B > 1 also refuses a
family that draws a field the episodes of one simulator share (gains, trigger, reference, the perturbation's
law, …; the error names it).

## Episode End

Termination when the episode diverges (its state stops being finite or leaves ``bound``;
``info["diverged"]``); truncation after ``max_cycles`` steps (default T/Δt − 1: slot 0 belongs to
``reset``). The vector env autoresets as Gymnasium 1.x documents (``AutoresetMode.NEXT_STEP``): the step
after an episode ends resets that sub-environment, ignores its (still validated) action and returns its
first observation with reward 0 and both flags False.

## Arguments

Those of ``formation_v0.parallel_env`` (:class:`etc_marl.envs.core.FormationBatch`: ``scenario``,
``action_mode``, ``reward_mode``, ``w_P``, ``w_eps``, ``lam``, ``eta_max``, ``obs_normalization``,
``divergence_penalty``, ``max_cycles``, ``bound``, ``w_e``, ``randomize``, ``p_scale``) and
``render_mode`` (``"human"`` or ``"rgb_array"``; the vector env: ``"rgb_array"`` of its sub-env 0).
``info`` holds ``P``, ``messages`` (the team's so far), ``r_com``, ``broadcast`` [N] and ``diverged``; the
vector env's infos are arrays [B] of ``P``, ``messages`` and ``diverged``.

## Version History

* v0: initial version. Since: the observation bound is the one of :mod:`etc_marl.envs.spaces` (values
  unchanged; raw entries beyond float32 are clipped to it in every form); every invalid action raises the
  one ActionError; seeds of any integral type; the vector env validates an autoresetting sub-env's
  action too.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from etc_marl.core.metrics import r_com
from etc_marl.envs.actions import agent_namer, validate
from etc_marl.envs.core import FormationBatch
from etc_marl.envs.render import FormationRenderer, render
from etc_marl.envs.source import require_one_team_size, resolve_family
from etc_marl.envs.spaces import observation_box
from etc_marl.util.seeding import SeedStream, check_seed, draw_seeds

__all__ = ["FormationGymEnv", "FormationVectorEnv"]


#: Why the Gymnasium forms refuse a family whose N varies.
_FIXED_N = "its observation Box(N·25) and action space MultiBinary(N) / Box(N) are fixed when it is made"


def _action_space(core: FormationBatch) -> spaces.Space:
    """All N agents' actions: MultiBinary(N) or Box(0, eta_max, (N,))."""
    if core.action_mode == "broadcast":
        return spaces.MultiBinary(core.N)
    return core.action_spec.space((core.N,))


def _check_render_mode(render_mode: str | None, modes: list[str]) -> None:
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode: got {render_mode!r}, expected None or one of {modes}")


class FormationGymEnv(gym.Env):
    """One episode, all agents decided by one policy (see the module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(self, scenario="di-formation", render_mode: str | None = None, **kwargs):
        _check_render_mode(render_mode, self.metadata["render_modes"])
        family = resolve_family(scenario)
        require_one_team_size(family, "Formation-v0", _FIXED_N)
        self.core = FormationBatch(family, 1, **kwargs)
        self.render_mode = render_mode
        self.observation_space = observation_box(self.core.obs_normalization, (self.core.N * self.core.obs_dim,))
        self.action_space = _action_space(self.core)
        self._name = agent_namer(self.core.N)
        self._renderer: FormationRenderer | None = None
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        # reset(seed=s) runs the episode of seed s — the same as formation_v0 and the vector env's first
        # episode; later unseeded resets draw their seeds from np_random, seeded by s
        episode_seed = seed if seed is not None else draw_seeds(self.np_random, 1)[0]
        obs = self.core.reset(episode_seed)
        self._started = True
        if self._renderer is not None:
            self._renderer.reset(self.core.sim)
        return self._flat(obs), self._info()

    def step(self, action):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        core = self.core
        decisions = validate(action, core.action_spec, (core.N,), self._name, str(self.action_space))
        obs, rew, term, trunc = core.step(decisions[None])
        if term[0] or trunc[0]:
            self._started = False
        if self.render_mode == "human":
            self.render()
        reward = float(rew[0].sum() if core.reward_mode == "local" else rew[0, 0])
        return self._flat(obs), reward, bool(term[0]), bool(trunc[0]), self._info()

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return obs[0].reshape(-1)

    def _info(self) -> dict:
        sim = self.core.sim
        return {
            "P": float(sim.P[0]),
            "messages": int(sim.messages[0].sum()),
            "r_com": float(r_com(sim.messages[0].sum(), sim.N, int(sim.episode_num_slots[0]))),
            "broadcast": sim.delivered[0].copy(),
            "diverged": bool(sim.diverged[0]),
        }

    def render(self):
        return render(self, self.render_mode)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class FormationVectorEnv(VectorEnv):
    """B episodes of :class:`FormationGymEnv` in one batched simulator, autoresetting (NEXT_STEP)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario="di-formation", render_mode: str | None = None, **kwargs):
        _check_render_mode(render_mode, self.metadata["render_modes"])
        family = resolve_family(scenario)
        require_one_team_size(family, "the Formation-v0 vector env", _FIXED_N)
        self.core = FormationBatch(family, num_envs, **kwargs)
        self.num_envs = self.core.B
        self.render_mode = render_mode
        self.single_observation_space = observation_box(self.core.obs_normalization, (self.core.N * self.core.obs_dim,))
        self.single_action_space = _action_space(self.core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._name = agent_namer(self.core.N, self.num_envs)
        self._needs_reset = np.zeros(self.num_envs, dtype=np.bool_)
        self._seeds = SeedStream()
        self._renderer: FormationRenderer | None = None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        # later autoresets draw their seeds from a stream seeded here: the run stays reproducible
        seeds = self._seeds.reset(seed, self.num_envs)
        self.action_space.seed(seeds[0] if seed is not None else None)
        obs = self.core.reset(seeds)
        self._needs_reset[:] = False
        return self._flat(obs), self._infos()

    def step(self, actions):
        core = self.core
        # every sub-env's action is validated, also the ignored one of a sub-env that autoresets now
        decisions = validate(actions, core.action_spec, (self.num_envs, core.N), self._name, str(self.action_space))
        restart = np.flatnonzero(self._needs_reset)
        running = ~self._needs_reset
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=np.bool_)
        truncated = np.zeros(self.num_envs, dtype=np.bool_)
        if running.any():
            # the finished episodes are held as they are (active mask) while the others step
            _, rew, term, trunc = core.step(decisions, active=None if restart.size == 0 else running)
            step_r = rew.sum(axis=1) if core.reward_mode == "local" else rew[:, 0]
            rewards[running] = step_r[running]
            terminated[running] = term[running]
            truncated[running] = trunc[running]
        if restart.size:
            core.reset(self._seeds.draw(restart.size), episodes=restart)
        self._needs_reset = terminated | truncated
        return self._flat(core.observations()), rewards, terminated, truncated, self._infos()

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, -1)

    def _infos(self) -> dict:
        sim = self.core.sim
        return {"P": sim.P.copy(), "messages": sim.messages.sum(axis=1), "diverged": sim.diverged.copy()}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = FormationRenderer(self.core.sim)
        elif self._renderer.sim is not self.core.sim:  # a random family's reset built a new simulator
            self._renderer.reset(self.core.sim)
        return self._renderer.frame(0)
