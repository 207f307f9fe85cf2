"""Formation with event-triggered communication (PettingZoo, ``formation_v0``).

| | |
|---|---|
| Import | ``from etc_marl.envs import formation_v0`` |
| Actions | Discrete (``broadcast``) / Box (``eta``) |
| Parallel API | Yes |
| Agents | ``agent_0`` … ``agent_{N-1}`` (N = 6 in the paper's scenarios) |
| Action shape | ``()`` / ``(1,)`` |
| Action values | {0, 1} (1 = broadcast this slot) / [0, eta_max] |
| Observation shape | ``(25,)`` |
| Observation values | [-1000, 1000] (symlog) / [-3.4e38, 3.4e38] (``obs_normalization="none"``) |
| State shape | ``(4·N·n + 1,)`` |

## Description

N Euler-Lagrange agents (the paper's double integrator or surface ship) are driven into a formation — and
along a reference when the scenario has one — by the adaptive distributed control law of arXiv 1709.06652.
Each agent steers with estimates of its neighbours' states that are reset only when a neighbour
broadcasts. The agents' only decision, every slot Δt, is **whether to broadcast** their state (or, in
``action_mode="eta"``, the threshold η of Theorem 1's condition (1), after which the condition decides).

## Action Space

Per agent ``Discrete(2)`` (1 = broadcast this slot) or ``Box(0, eta_max, (1,), float32)``. ``step`` takes a
dict with one action per live agent. An invalid action — an unknown, finished or missing agent, a float,
string, None or out-of-range value for ``Discrete(2)``, a bool, NaN, ±inf or out-of-range η — raises
:class:`etc_marl.envs.actions.ActionError` (a ValueError) naming the agent, the value and the space before
anything changes; the same error as every other form (:mod:`etc_marl.envs.actions`). The AEC form ``env()``
checks each agent's action when it is given.

## Observation Space

``Box(-1000, 1000, (25,), float32)`` per agent with the default symlog normalisation (sign(x)·log(1 + |x|)),
``Box(-3.4e38, 3.4e38, ...)`` with ``obs_normalization="none"``; why the bound holds:
:mod:`etc_marl.envs.spaces`. The 25 entries are the local view of :mod:`etc_marl.core.observation` — only
what agent i itself can compute in the paper's distributed setting, no other agent's true state and no
episode clock. Its fields are ``etc_marl.core.observation.FIELDS`` at ``SLICES``, their meanings
``etc_marl.envs.fields.MEANINGS``; the table in docs/ENVIRONMENT.md is rendered from them. With
``history=True`` the view has 28 entries (layout 3, D64: the slots since the agent last heard a neighbour,
their mean over its neighbours, its degree; a perfect channel only). ``state()``
(``state_space``, for centralised critics) holds every agent's (q, q̇, q̂, q̂̇) and P(q, t).

## Rewards

``reward_mode="team"`` (default), the same for every agent:
r_t = −(w_P·P(q, t+Δt) + w_ε·Σ_i k₀‖ε_i‖²)·Δt − λ·(messages in the slot)/N.
``reward_mode="local"``: agent i gets −(w_P·P_i + w_ε·k₀‖ε_i‖²)·Δt − λ·m_i/N with
P_i = ½Σ_j k_ij‖r_ij − r*_ij‖² (the shares add up to the team reward). The slot an episode diverges in
loses ``divergence_penalty``. Shaping (``w_e``) and the compressed cost (``p_scale``): :mod:`etc_marl.envs.core`.

## Starting State

The scenario's initial positions and velocities (``randomize`` can perturb them and Dmax per episode),
θ̄(0) = θ_nominal ⊙ (1 + level·Ξ) with Ξ drawn from the episode's seed. ``reset`` delivers every agent's
t = 0 broadcast and integrates slot 0. ``reset(seed=s)`` runs the simulator's episode s (seeds: integers
>= 0 of any integral type); later unseeded resets draw from a generator seeded by s
(:mod:`etc_marl.util.seeding`).


**Scenario families.** ``scenario`` may be a family (:class:`etc_marl.scenario.family.Family`, a name of
``etc_marl.scenario.families.FAMILIES`` or a family file): ``reset(seed=s)`` then first draws the episode's
scenario ``family.draw(s)`` and runs it with the same s seeding the episode's noise, so one seed names one
mission and one episode of it; ``env.scenario`` is the drawn scenario. The spaces stay fixed across draws:
the observation is the 25-entry local view whatever N, the eta action's bound 10·max(η, 1) takes the
family's largest η. A family whose N varies is allowed: ``possible_agents`` are the largest team's agents and
each reset's ``agents`` the first N of them (agents ⊂ possible_agents, as PettingZoo's API allows; an action
for an agent outside the drawn team raises ActionError); ``state()`` keeps the largest team's shape, zeros
in the absent agents' blocks. ``max_cycles`` caps each drawn horizon: min(max_cycles, T/Δt − 1). A plain
scenario is a family of one and runs exactly as before.

## Episode End

Truncation after ``max_cycles`` steps (default and maximum T/Δt − 1: slot 0 belongs to ``reset``).
Termination (``infos[a]["diverged"] = True``, −``divergence_penalty``) when the state stops being finite or
leaves ``bound``. Every agent ends together; ``env.agents`` is then empty.

## Arguments

``parallel_env(scenario="di-formation", render_mode=None, **kwargs)``; ``scenario`` is a preset name, a
:class:`etc_marl.Scenario`, a JSON/TOML scenario file, or a scenario family (above); ``render_mode``:
``"rgb_array"`` or ``"human"``; ``kwargs`` are the keyword arguments of :class:`etc_marl.envs.core.FormationBatch`,
described there with their defaults (``action_mode="broadcast"``, ``reward_mode="team"``, ``w_P=1.0``,
``w_eps=1.0``, ``lam=0.01``, ``eta_max=None``, ``obs_normalization="symlog"``, ``divergence_penalty=100.0``,
``max_cycles=None``, ``bound=1e6``, ``w_e=0.0``, ``randomize=None``, ``p_scale=None``, ``history=False``).
Infos per agent: ``broadcast`` (sent this slot), ``P``, ``messages`` (the agent's so far), ``r_com`` (the
team's so far, %), ``margin1``, ``margin2`` (raw), ``diverged``.

## Version History

* v0: initial version. Since: the observation space declares the bound of :mod:`etc_marl.envs.spaces`
  (it was (−inf, inf); the values are unchanged except a raw entry beyond float32, now clipped to it);
  invalid actions raise the one ActionError; ``env()`` checks each action itself instead of PettingZoo's
  ``AssertOutOfBoundsWrapper`` (AssertionError) / ``ClipOutOfBoundsWrapper`` (silently clipped η);
  seeds of any integral type; ``scenario`` may be a scenario family, drawn at every reset; ``history=True``
  gives the 28-entry view of observation layout 3 (off by default: the 25 entries as before).
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers
from pettingzoo.utils.wrappers.base import BaseWrapper

from etc_marl.envs.actions import NO_ACTION, ActionError
from etc_marl.envs.core import FormationBatch
from etc_marl.envs.render import FormationRenderer, render
from etc_marl.envs.spaces import observation_box
from etc_marl.util.seeding import SeedStream

__all__ = ["FormationParallelEnv", "env", "parallel_env", "raw_env"]


class FormationParallelEnv(ParallelEnv, EzPickle):
    """The ParallelEnv over one episode of the batched simulator (see the module docstring)."""

    metadata = {
        "name": "formation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 25,
        "is_parallelizable": True,
    }

    def __init__(self, scenario="di-formation", render_mode: str | None = None, **core_kwargs):
        # the environment's options are FormationBatch's keyword arguments, their defaults its own (one list)
        EzPickle.__init__(self, scenario=scenario, render_mode=render_mode, **core_kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: got {render_mode!r}, expected None or one of {self.metadata['render_modes']}"
            )
        self.core = FormationBatch(scenario, 1, **core_kwargs)
        self.scenario = self.core.scenario
        self.family = self.core.family
        self.render_mode = render_mode
        # a family whose N varies: the largest team, of which each reset draws its first N agents
        self._n_max = max(self.family.team_sizes()) if self.family.random else self.core.N
        self.possible_agents = [f"agent_{i}" for i in range(self._n_max)]
        self.agents: list[str] = []
        self._team: list[str] = self.possible_agents[: self.core.N]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._renderer: FormationRenderer | None = None
        self._seeds = SeedStream()
        self.max_cycles = self.core.max_cycles
        # every agent's (q, q̇, q̂, q̂̇) for the largest team (zeros for agents not drawn), then P
        self._state_dim = 4 * self._n_max * self.core.sim.n + 1
        self.state_space = spaces.Box(-np.inf, np.inf, (self._state_dim,), np.float32)

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo expects
    def observation_space(self, agent: str) -> spaces.Box:
        return observation_box(self.core.obs_normalization, (self.core.obs_dim,))

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return self.core.action_spec.space()

    def reset(self, seed: int | None = None, options: dict | None = None):
        # Without a seed, draw one from a stream seeded by the last seed given: repeated resets differ, yet
        # everything still flows from the first seed (Gymnasium's convention)
        obs = self.core.reset(self._seeds.reset(seed, 1))
        # over a random family the reset drew a new scenario (and simulator): the episode's team and horizon
        self.scenario = self.core.scenario
        self.max_cycles = self.core.max_cycles
        self._team = self.possible_agents[: self.core.N]
        self.agents = self._team[:]
        if self._renderer is not None:
            self._renderer.reset(self.core.sim)
        infos = dict(zip(self.agents, self.core.agent_infos(0), strict=True))
        if self.render_mode == "human":
            self.render()
        return {a: obs[0, i] for i, a in enumerate(self.agents)}, infos

    def check_action(self, agent, action):
        """One agent's action, validated (bool or float η); ActionError for an unknown or finished agent
        or an invalid action."""
        if agent not in self._index:
            raise ActionError(
                repr(agent),
                action,
                f"no action: {agent!r} is not an agent of this env (the agents are {self.possible_agents})",
            )
        if agent not in self._team:
            raise ActionError(
                agent,
                action,
                f"no action: {agent} is not in this episode's team (its scenario {self.scenario.name!r} has "
                f"{self.core.N} agents, agent_0 … agent_{self.core.N - 1})",
            )
        if agent not in self.agents:
            why = "the episode is over: reset() first" if not self.agents else f"the live agents are {self.agents}"
            raise ActionError(agent, action, f"no action: {agent} is done ({why})")
        return self.core.check_agent_action(action, agent)

    def step(self, actions: dict):
        if not isinstance(actions, dict):
            raise ActionError(None, actions, f"a dict agent → action for the live agents {self.agents}")
        if not self.agents and not actions:
            raise ActionError(None, actions, "no step: the episode is over, reset() first")
        checked = {a: self.check_action(a, value) for a, value in actions.items()}
        for a in self.agents:
            if a not in checked:
                raise ActionError(a, NO_ACTION, f"one action in {self.action_space(a)} for each live agent")
        dtype = np.bool_ if self.core.action_mode == "broadcast" else np.float64
        decisions = np.array([[checked[a] for a in self._team]], dtype=dtype)
        obs, rew, term, trunc = self.core.step(decisions)
        infos_list = self.core.agent_infos(0)
        agents = self.agents
        observations = {a: obs[0, i] for i, a in enumerate(agents)}
        rewards = {a: float(rew[0, i]) for i, a in enumerate(agents)}
        terminations = {a: bool(term[0]) for a in agents}
        truncations = {a: bool(trunc[0]) for a in agents}
        infos = dict(zip(agents, infos_list, strict=True))
        if term[0] or trunc[0]:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def render(self):
        return render(self, self.render_mode)

    def state(self) -> np.ndarray:
        state = self.core.state(0)
        if state.size == self._state_dim:
            return state
        # a smaller team than the largest: the absent agents' blocks are zeros, P stays last
        out = np.zeros(self._state_dim, dtype=np.float32)
        out[: state.size - 1] = state[:-1]
        out[-1] = state[-1]
        return out

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class CheckActionsWrapper(BaseWrapper):
    """AEC: each agent's action is checked when it is given (the AEC conversion would store it and report
    it only when the last agent has acted); a done agent takes ``None`` as the AEC API requires."""

    def step(self, action) -> None:
        agent = self.env.agent_selection
        if self.env.terminations.get(agent, False) or self.env.truncations.get(agent, False):
            if action is not None:
                raise ActionError(agent, action, f"None: {agent} is done (step(None) removes it)")
        else:
            self.unwrapped.check_action(agent, action)
        self.env.step(action)


def parallel_env(**kwargs) -> FormationParallelEnv:
    """The ParallelEnv (see the module docstring for the arguments)."""
    return FormationParallelEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC form of the ParallelEnv, without wrappers (an invalid action is reported when the last agent
    of the cycle acts)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC form, each action checked when given (:class:`CheckActionsWrapper`), order enforced."""
    return wrappers.OrderEnforcingWrapper(CheckActionsWrapper(raw_env(**kwargs)))
