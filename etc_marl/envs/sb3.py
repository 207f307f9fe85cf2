"""A stable-baselines3 ``VecEnv`` with parameter sharing: the (episode, agent) pairs are the sub-envs.

## Description

``SharedPolicyVecEnv(scenario, num_envs=B, **kwargs)`` exposes B×N sub-environments — entry b·N + i is
agent i of episode b — and steps the batched simulator once per ``step``, without a Python loop over
episodes or agents. One policy acting on every entry is the paper's setting (arXiv 1709.06652): every
agent runs the same trigger on its own local view. The environment itself is that of
:mod:`etc_marl.envs.formation_v0`.

## Action Space

Per sub-env ``Discrete(2)`` (1 = broadcast this slot), so ``step`` takes an array [B·N]; in eta mode
``Box(-1, 1, (1,), float32)`` mapped affinely onto η ∈ [0, eta_max] (SB3's Gaussian policies start at mean
0 with unit spread, so an unnormalised [0, eta_max] would pin η near 0 on the ship's scale; pass
``unit_eta=False`` for the raw ``Box(0, eta_max, (1,))``), an array [B·N, 1] (or [B·N]). An invalid action
raises :class:`etc_marl.envs.actions.ActionError` naming the agent (``agent 1 of episode 1 (sub-env 7)``),
the value and the space before anything changes — the one error of every form (:mod:`etc_marl.envs.actions`).

## Observation Space

``Box(-1000, 1000, (25,), float32)`` per sub-env with symlog normalisation (±3.4e38 with
``obs_normalization="none"``; the bound: :mod:`etc_marl.envs.spaces`): agent i's local view, whose fields
are ``etc_marl.core.observation.FIELDS`` at ``SLICES`` with the meanings of ``etc_marl.envs.fields.MEANINGS``
(rendered as the table of docs/ENVIRONMENT.md); (28,) with ``history=True`` (layout 3, D64).

## Rewards

Each entry gets its episode's team reward (:mod:`etc_marl.envs.core`), or with ``reward_mode="local"`` the
agent's own share; −``divergence_penalty`` in the slot an episode diverges. float32.

## Starting State

As :mod:`etc_marl.envs.formation_v0`. ``seed(s)`` makes the next ``reset()`` run episode b on seed s + b and
seeds the stream the autoresets draw from (:mod:`etc_marl.util.seeding`), so ``PPO(..., seed=0)`` is
reproducible; seeds are integers >= 0 of any integral type.


**Scenario families.** ``scenario`` may be a family (a :class:`etc_marl.scenario.family.Family`, a built-in
family name or a family file): every reset and autoreset draws the scenario of an episode of seed s as
``family.draw(s)``, the same s seeding its noise. A family whose N varies runs as one sub-batch per team size
(:func:`episode_groups`): each size gets one episode and the other ``num_envs`` − G (G sizes) are shared in
proportion to P(N), so the number of sub-envs Σ_g B_g·N_g stays constant. Entries follow sub-batch after
sub-batch, the smallest N first, and episodes are numbered across them (``seed(s)``: episode k runs s + k).
A sub-batch's draws are the family's *given* its N (:func:`etc_marl.envs.source.conditioned_on_team_size`:
draw s of the conditioned family is draw s of the family whenever that has N agents). ``team_sizes`` lists
the sub-batches' N, ``cores`` their FormationBatch. A family that draws a field one simulator's episodes
share (gains, trigger, reference, the perturbation's law, …) is refused with a sub-batch of more than one
episode, naming the field.

## Episode End

SB3 semantics: an episode that ends (divergence, or ``max_cycles`` steps) is reset at once; its N entries
get ``done``, ``infos[k]["terminal_observation"]``, ``"TimeLimit.truncated"`` (True for the time limit, so
PPO bootstraps), ``"episode_P_T"``, ``"episode_messages"`` and ``"diverged"``; every other entry's info is an
empty dict. The infos come as a :class:`etc_marl.envs.infos.StepInfos`, a sequence of these dicts built when first
read (D62): a loop that does not read them does not pay for B·N dicts a step.

## Arguments

``scenario``, ``num_envs`` (B), ``unit_eta`` (default True) and the keyword arguments of
``formation_v0.parallel_env`` (:class:`etc_marl.envs.core.FormationBatch`; ``reward_mode="local"`` gives
each agent its own share). No rendering.

## Version History

* v0: initial version. Since: actions of the wrong shape, dtype or value (±inf, strings, complex, out of
  range, which were accepted or met a numpy reshape error) raise the one ActionError; an out-of-range unit
  η is refused instead of clipped; seeds of any integral type.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from etc_marl.envs.actions import ActionSpec, agent_namer, validate
from etc_marl.envs.core import FormationBatch
from etc_marl.envs.infos import StepInfos
from etc_marl.envs.source import conditioned_on_team_size, resolve_family, team_size_field, team_weights
from etc_marl.envs.spaces import observation_box
from etc_marl.scenario.family import Family
from etc_marl.util.seeding import SeedStream, check_seed

try:  # the rl extra
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as err:  # pragma: no cover - exercised only without the extra
    # ModuleNotFoundError (an ImportError): what a missing optional dependency is, and what pytest.importorskip skips
    raise ModuleNotFoundError(
        "etc_marl.envs.sb3 needs stable-baselines3: pip install 'etc_marl[rl]'", name="stable_baselines3"
    ) from err

__all__ = ["SharedPolicyVecEnv", "episode_groups", "unit_to_eta"]


def unit_to_eta(a: np.ndarray, eta_max: float) -> np.ndarray:
    """[-1, 1] → [0, eta_max], affinely (values outside are clipped)."""
    return ActionSpec.for_mode("eta", eta_max, unit=True).decisions(np.asarray(a, dtype=np.float64))


def episode_groups(family: Family, num_envs: int) -> list[tuple[Family, int]]:
    """The sub-batches of a SharedPolicyVecEnv over ``family``: (family given N, episodes) per team size N.

    One team size: the family itself with all ``num_envs`` episodes. Several: every team size gets one
    episode, and the other num_envs − G (G team sizes) are shared in proportion to P(N) by largest
    remainder (ties to the smaller N), so num_envs = 7·k over N ∈ [4, 10] gives k episodes to each size.
    """
    weights = team_weights(family)
    if len(weights) == 1:
        return [(family, num_envs)]
    sizes = list(weights)
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < len(sizes):
        raise ValueError(
            f"num_envs: got {num_envs!r}, expected an integer >= {len(sizes)}: one episode at least for each "
            f"team size {sizes} of the family's {team_size_field(family)}"
        )
    spare = int(num_envs) - len(sizes)
    quota = [spare * weights[k] for k in sizes]
    counts = [1 + int(np.floor(q)) for q in quota]
    order = sorted(range(len(sizes)), key=lambda g: (-(quota[g] - np.floor(quota[g])), g))
    for g in order[: int(num_envs) - sum(counts)]:
        counts[g] += 1
    return [(conditioned_on_team_size(family, k), c) for k, c in zip(sizes, counts, strict=True)]


class SharedPolicyVecEnv(VecEnv):
    """B episodes × N agents as B·N SB3 sub-environments (see the module docstring); over a family whose N
    varies, one sub-batch of episodes per team size (:func:`episode_groups`)."""

    def __init__(self, scenario="di-formation", num_envs: int = 1, unit_eta: bool = True, **kwargs):
        family = resolve_family(scenario)
        self.family = family
        #: one FormationBatch per team size (one in all, unless the family's N varies)
        self.cores = [FormationBatch(f, b, **kwargs) for f, b in episode_groups(family, num_envs)]
        #: the first sub-batch (the only one unless N varies): action mode, eta_max, … are the same in all
        self.core = self.cores[0]
        self.unit_eta = bool(unit_eta) and self.core.action_mode == "eta"
        self.B = sum(c.B for c in self.cores)
        #: the team size (None when it varies: ``team_sizes`` then lists each sub-batch's)
        self.team_sizes = [c.N for c in self.cores]
        self.N = self.core.N if len(self.cores) == 1 else None
        self.spec = ActionSpec.for_mode(self.core.action_mode, self.core.eta_max, unit=self.unit_eta)
        self.render_mode = None
        sizes = [c.B * c.N for c in self.cores]
        self._bounds = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        super().__init__(
            int(self._bounds[-1]), observation_box(self.core.obs_normalization, (self.core.obs_dim,)), self.spec.space()
        )
        if len(self.cores) == 1:
            self._name = agent_namer(self.N, self.B, flat=True)
        else:
            self._name = self._group_namer()
        self._actions: np.ndarray | None = None
        self._pending: int | None = None
        self._seed_stream = SeedStream()

    def _group_namer(self):
        """Names of the flat entries over several sub-batches: episodes numbered across them."""
        firsts = np.concatenate([[0], np.cumsum([c.B for c in self.cores])])

        def name(idx: tuple) -> str:
            k = int(idx[0])
            g = int(np.searchsorted(self._bounds, k, side="right")) - 1
            b, i = divmod(k - int(self._bounds[g]), self.cores[g].N)
            return f"agent {i} of episode {int(firsts[g]) + b} (sub-env {k}, N = {self.cores[g].N})"

        return name

    # -- VecEnv API ------------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        # seed(s) before: episodes s, s + 1, …; otherwise drawn from the stream seeded by the last seed
        seeds = self._seed_stream.reset(self._pending, self.B)
        self._pending = None
        obs = []
        start = 0
        for core in self.cores:
            obs.append(core.reset(seeds[start : start + core.B]))
            start += core.B
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._flat(obs)

    def seed(self, seed: int | None = None) -> list[int | None]:
        seed = check_seed(seed)
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._pending = seed
        out: list[int | None] = []
        first = 0
        for core in self.cores:
            out += [seed + first + b for b in range(core.B) for _ in range(core.N)]
            first += core.B
        return out

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        values = validate(
            self._actions,
            self.spec,
            (self.num_envs,),
            self._name,
            f"{self.action_space} for each of the {self.num_envs} sub-envs",
        )
        ended_infos: dict[int, dict[str, Any]] = {}  # the entries of ended episodes; the others are built if read
        obs_all, rew_all, done_all = [], [], []
        for g, core in enumerate(self.cores):
            lo, hi = int(self._bounds[g]), int(self._bounds[g + 1])
            N = core.N
            decisions = values[lo:hi].reshape(core.B, N)
            obs, rew, term, trunc = core.step(decisions)
            done_ep = term | trunc
            if done_ep.any():
                ended = np.flatnonzero(done_ep)
                # what an ended episode's N entries report, gathered once per episode (not per entry): its last
                # observations (one copy, each entry its own row of it), the flags and the episode's figures
                last = obs[ended].copy()  # [E, N, D]
                time_limit = (trunc[ended] & ~term[ended]).tolist()
                P_T = core.sim.P[ended].tolist()
                messages = core.sim.messages[ended].sum(axis=1).tolist()
                diverged = term[ended].tolist()
                for j, b in enumerate(ended.tolist()):
                    for i in range(N):
                        ended_infos[lo + b * N + i] = {
                            "terminal_observation": last[j, i],
                            "TimeLimit.truncated": time_limit[j],
                            "episode_P_T": P_T[j],
                            "episode_messages": messages[j],
                            "diverged": diverged[j],
                        }
                obs = core.reset(self._seed_stream.draw(ended.size), episodes=ended)
            obs_all.append(obs)
            rew_all.append(rew.reshape(-1))
            done_all.append(np.repeat(done_ep, N))
        rewards = rew_all[0] if len(rew_all) == 1 else np.concatenate(rew_all)
        dones = done_all[0] if len(done_all) == 1 else np.concatenate(done_all)
        infos = StepInfos(size=self.num_envs, ended=ended_infos)
        return self._flat(obs_all), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def _flat(self, obs: list[np.ndarray]) -> np.ndarray:
        """The sub-batches' observations [B_g, N_g, D] as one array [num_envs, D], sub-batch after sub-batch."""
        if len(obs) == 1:
            return obs[0].reshape(self.num_envs, self.core.obs_dim)
        return np.concatenate([o.reshape(-1, self.core.obs_dim) for o in obs])
