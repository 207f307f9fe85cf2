"""A native batched TorchRL environment over :class:`etc_marl.envs.core.FormationBatch` (``FormationEnv``).

Needs the torchrl extra (``pip install 'etc_marl[torchrl]'``). One env object steps B episodes in one simulator
call; nothing loops over episodes or agents in Python (the PettingZoo path, ``PettingZooWrapper``, steps one
episode per object)::

    from torchrl.envs.utils import check_env_specs
    from etc_marl.envs.torchrl import FormationEnv

    env = FormationEnv("di-formation", num_envs=64, lam=0.05)
    env.set_seed(0)
    check_env_specs(env)
    rollout = env.rollout(100)            # [64, 100]

Layout (batch size [B], one agent group ``"agents"`` of the N agents, as TorchRL's multi-agent envs have it):

- ``("agents", "observation")`` [B, N, 25] float32: each agent's local view (:mod:`etc_marl.core.observation`;
  26 entries over a channel with acknowledgements), inside the bound of :mod:`etc_marl.envs.spaces`;
- ``("agents", "action")`` [B, N] int64, 1 = broadcast this slot; with ``action_mode="eta"`` [B, N, 1] float32,
  the threshold η in [0, eta_max];
- ``("agents", "reward")`` [B, N, 1] float32: the team or local reward of :mod:`etc_marl.envs.core`;
- ``"done"``, ``"terminated"``, ``"truncated"`` [B, 1] bool: every agent of an episode ends together, divergence
  terminates, ``max_cycles`` truncates;
- ``"state"`` [B, 4·N·n + 1] float32, the global state for centralised critics: every agent's (q, q̇, q̂, q̂̇),
  agent-major, then P(q, t) (``formation_v0``'s ``state()``).

Resets. ``reset()`` starts every episode; a ``"_reset"`` mask [B, 1] starts only the masked ones (what
TorchRL's collectors and ``rollout(break_when_any_done=False)`` do), the others keep their state. A finished
episode that is stepped before it is reset is held as it is (its entries repeat).

Seeds (D53). ``set_seed(s)`` (TorchRL's ``_set_seed``) makes the next reset run episode seeds s, s + 1, …,
s + B − 1 — the seeds ``gym.make_vec`` and ``SharedPolicyVecEnv.seed(s)`` give — and seeds the stream of
:mod:`etc_marl.util.seeding` from s; every later reset, whole or partial, draws its episodes' seeds from that
stream. So a rollout is a function of s: two envs given the same seed and actions run the same episodes bit for
bit. Without ``set_seed`` the first reset draws from fresh entropy, as every other form does.

Families. ``scenario`` may be a family; each reset draws the reset episodes' missions from their seeds (D32,
D33). The agent axis of a TorchRL env is fixed, so a family whose N varies runs at one team size:
``team_size=N`` conditions it on N (:func:`etc_marl.envs.source.conditioned_on_team_size`; the draws are the
family's draws that have N agents). The observation is a local view whatever N, so a policy trained at one N
runs at any other.

BenchMARL: :mod:`etc_marl.envs.benchmarl` makes a task of this env.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from etc_marl.envs.core import FormationBatch
from etc_marl.envs.source import conditioned_on_team_size, resolve_family, team_size_field
from etc_marl.envs.spaces import obs_bound
from etc_marl.scenario import Scenario, ScenarioError
from etc_marl.util.seeding import SeedStream, check_seed

try:  # the torchrl extra
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as err:  # pragma: no cover - exercised only without the extra
    # ModuleNotFoundError (an ImportError): what a missing optional dependency is, and what pytest.importorskip skips
    raise ModuleNotFoundError(
        "etc_marl.envs.torchrl needs torchrl and tensordict: pip install 'etc_marl[torchrl]'", name="torchrl"
    ) from err

__all__ = ["GROUP", "FormationEnv"]

#: The one agent group.
GROUP = "agents"


def _float32_below(x: float) -> float:
    """The largest float32 <= x: a float32 action at the spec's bound stays inside FormationBatch's [0, x]."""
    f = np.float32(x)
    return float(f if float(f) <= x else np.nextafter(f, np.float32(0)))


class FormationEnv(EnvBase):
    """B episodes of formation_v0 as one TorchRL env of batch size [B] (module docstring).

    Args:
        scenario: a preset name, Scenario, scenario file or family (anything FormationBatch takes).
        num_envs: B.
        team_size: over a family whose N varies, the N to run (module docstring); otherwise None.
        seed: if given, :meth:`set_seed` is called with it.
        device: where the tensors go (the simulator runs on the CPU).
        **core_kwargs: FormationBatch's keyword arguments (``action_mode``, ``reward_mode``, ``lam``, …).
    """

    batch_locked = True

    def __init__(
        self,
        scenario: Scenario | str | Path | Any = "di-formation",
        num_envs: int = 1,
        *,
        team_size: int | None = None,
        seed: int | None = None,
        device: Any = "cpu",
        **core_kwargs: Any,
    ):
        fam = resolve_family(scenario)
        sizes = fam.team_sizes()
        if team_size is not None:
            fam = conditioned_on_team_size(fam, team_size)
        elif len(sizes) > 1:
            raise ScenarioError(
                team_size_field(fam),
                sizes,
                "one team size: a TorchRL env's agent axis is fixed, so pass team_size=N with N one of "
                f"{sizes} (the family's draws with N agents)",
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs: got {num_envs!r}, expected an integer >= 1")
        self.core = FormationBatch(fam, int(num_envs), **core_kwargs)
        super().__init__(batch_size=torch.Size([int(num_envs)]), device=device)
        self.B, self.N = self.core.B, self.core.N
        self.family = self.core.family
        self._seeds = SeedStream()
        self._pending: int | None = None  # set_seed's s, for the next reset
        self._done = np.zeros(self.B, dtype=np.bool_)
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # -- specs ----------------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        core, B, N = self.core, self.B, self.N
        bound = obs_bound(core.obs_normalization)
        agents = (B, N)
        if core.action_mode == "broadcast":
            action = Categorical(2, shape=agents, dtype=torch.int64, device=self.device)
        else:
            high = _float32_below(core.eta_max)
            action = Bounded(0.0, high, shape=(*agents, 1), dtype=torch.float32, device=self.device)
        self.full_action_spec = Composite(
            {GROUP: Composite({"action": action}, shape=agents)}, shape=(B,), device=self.device
        )
        self.full_observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Bounded(
                            -bound, bound, shape=(*agents, core.obs_dim), dtype=torch.float32, device=self.device
                        )
                    },
                    shape=agents,
                ),
                "state": Unbounded(shape=(B, core.state_dim), dtype=torch.float32, device=self.device),
            },
            shape=(B,),
            device=self.device,
        )
        self.full_reward_spec = Composite(
            {
                GROUP: Composite(
                    {"reward": Unbounded(shape=(*agents, 1), dtype=torch.float32, device=self.device)}, shape=agents
                )
            },
            shape=(B,),
            device=self.device,
        )
        flag = Categorical(2, shape=(B, 1), dtype=torch.bool, device=self.device)
        self.full_done_spec = Composite(
            {"done": flag.clone(), "terminated": flag.clone(), "truncated": flag.clone()},
            shape=(B,),
            device=self.device,
        )

    @property
    def group_map(self) -> dict[str, list[str]]:
        """The agent group and its agents' names (TorchRL's and BenchMARL's ``group_map``)."""
        return {GROUP: [f"agent_{i}" for i in range(self.N)]}

    @property
    def max_cycles(self) -> int:
        """Decisions per episode (the longest of the current episodes over a family)."""
        return self.core.max_cycles

    # -- seeding --------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        seed = check_seed(seed)
        self._pending = seed
        if seed is not None:
            self._seeds.reset(seed, 1)  # the stream of later resets, from s

    def _episode_seeds(self, idx: np.ndarray) -> list[int]:
        if self._pending is not None:
            s, self._pending = self._pending, None
            return [s + int(b) for b in idx]
        return self._seeds.draw(idx.size)

    # -- the env --------------------------------------------------------------------------------------
    def states(self) -> np.ndarray:
        """The global state of every episode [B, 4·N·n + 1] (float32), episode b's equal to ``core.state(b)``."""
        sim = self.core.sim
        per_agent = np.concatenate([sim.q, sim.qd, sim.q_hat, sim.qd_hat], axis=-1).reshape(self.B, -1)
        return np.concatenate([per_agent, sim.P[:, None]], axis=1).astype(np.float32)

    def _output(self, obs: np.ndarray, rewards: np.ndarray | None, term: np.ndarray, trunc: np.ndarray):
        group = {"observation": torch.from_numpy(obs)}
        if rewards is not None:
            group["reward"] = torch.from_numpy(rewards.astype(np.float32)[:, :, None])
        out = {
            GROUP: TensorDict(group, batch_size=(self.B, self.N)),
            "state": torch.from_numpy(self.states()),
            "done": torch.from_numpy((term | trunc)[:, None]),
            "terminated": torch.from_numpy(term[:, None].copy()),
            "truncated": torch.from_numpy(trunc[:, None].copy()),
        }
        return TensorDict(out, batch_size=self.batch_size).to(self.device)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:
            idx = np.arange(self.B)
        else:
            idx = np.flatnonzero(mask.reshape(self.B).cpu().numpy())
        if idx.size:  # an empty mask resets nothing
            whole = idx.size == self.B
            obs = self.core.reset(self._episode_seeds(idx), episodes=None if whole else idx)
        else:
            obs = self.core.observations()
        self._done[idx] = False
        term = self._done & self.core.sim.diverged  # the episodes not reset keep their flags
        trunc = self._done & ~term
        return self._output(obs, None, term, trunc)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        decisions = self.core.check_actions(action)
        held = self._done.copy()  # finished episodes not reset yet: held as they are, their flags kept, no reward
        if held.all():
            obs, rewards = self.core.observations(), np.zeros((self.B, self.N))
            term, trunc = np.zeros(self.B, dtype=np.bool_), np.zeros(self.B, dtype=np.bool_)
        else:
            obs, rewards, term, trunc = self.core.step(decisions, active=~held if held.any() else None)
        if held.any():
            rewards[held] = 0.0
            term[held] = self.core.sim.diverged[held]
            trunc[held] = ~term[held]
        self._done = term | trunc
        return self._output(obs, rewards, term, trunc)
