"""The logic every environment form shares: B episodes of the batched simulator seen as N agents each.

Actions, observations, rewards, termination and infos are computed here once, on arrays ``[B, N]`` and
``[B, N, OBS_DIM]``; the PettingZoo ParallelEnv (B = 1), the Gymnasium env and vector env, and the
stable-baselines3 VecEnv are thin adapters around :class:`FormationBatch`.

Reward (default, ``reward_mode="team"``, the same for every agent):

    r_t = −(w_P·P(q, t+Δt) + w_ε·Σ_i k₀‖ε_i‖²)·Δt − λ·(messages in the slot)/N

``reward_mode="local"`` gives agent i its share −(w_P·P_i + w_ε·k₀‖ε_i‖²)·Δt − λ·m_i/N with
P_i = ½ Σ_j k_ij‖r_ij − r*_ij‖², so the shares add up to the team reward. An episode that diverges ends
with ``terminated`` and ``−divergence_penalty`` added to its last reward.

Shaping (off by default, ``w_e = 0``): ``w_e`` adds −w_e·α_i‖e_i^i‖²·Δt per agent (summed in the team
reward) — the harm agent i's stale estimate does to its neighbours' ḡ_j (Σ_j k_ji‖e_i‖²), a term that
agent i's own decision controls; it helps credit assignment when training, while evaluations judge
messages and P alone.

Compressed formation cost (off by default, ``p_scale = None``): with ``p_scale = c > 0`` the P term
becomes c·log(1 + P/c) (and c/N·log(1 + N·P_i/c) per agent in the local reward), equal to P while
P ≪ c and logarithmic above. The paper's P falls by three to four decades in an episode (24 → 0.008 on
``di-formation``), so the linear reward is decided by the first few tenths of a second, which messages
barely change, while P(q, T) and its tail — what evaluations judge — weigh nothing in it; the
compression gives the late phase its weight back. A training option; evaluations judge P itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from etc_marl.core.layout import LHS1, LHS2, RHS1, RHS2
from etc_marl.core.metrics import r_com
from etc_marl.core.observation import Observer, check_history, check_normalization, obs_dim
from etc_marl.core.reference import agent_targets
from etc_marl.core.simulator import DEFAULT_BOUND, BatchSimulator, episode_seeds
from etc_marl.envs.actions import ActionSpec, agent_namer, validate, validate_one
from etc_marl.envs.source import drawn_shared_field, eta_upper, resolve_family, team_size_field
from etc_marl.envs.spaces import clip_observations
from etc_marl.scenario import Scenario, ScenarioError

ACTION_MODES = ("broadcast", "eta")
REWARD_MODES = ("team", "local")


def _family_mode(fam, B: int) -> str:
    """How a FormationBatch runs ``fam`` over B episodes: ``"plain"`` (a family of one: its scenario, as before
    families existed), ``"missions"`` (each reset installs the drawn scenarios in the one simulator, D32) or
    ``"rebuild"`` (one episode, a new simulator per draw: the draws change N or a field one batch shares).
    A batch of B > 1 episodes that would need rebuilding is refused with a ScenarioError naming the field."""
    if not fam.random:
        return "plain"
    sizes = fam.team_sizes()
    shared = drawn_shared_field(fam)
    if len(sizes) == 1 and shared is None:
        return "missions"
    if B == 1:
        return "rebuild"
    if len(sizes) > 1:
        raise ScenarioError(
            team_size_field(fam),
            sizes,
            f"one team size in a batch of {B} episodes (one simulator holds one N, D32): fix N, run one episode "
            "per simulator (num_envs = 1), or use SharedPolicyVecEnv, which runs one sub-batch per team size",
        )
    path, value = shared
    raise ScenarioError(
        path,
        value,
        f"a fixed value in a batch of {B} episodes: the episodes of one simulator share the model, N, dt, "
        "substeps, estimator, gains, trigger, the reference's mode and the perturbation's frame (D32, D36; T, "
        "starts, offsets, K, θ, D_max, the mismatch, the perturbation's process and levels and a manoeuvre may "
        "be drawn); fix it, or run one episode per simulator (num_envs = 1; "
        "SharedPolicyVecEnv: one episode per team size)",
    )


def _compressed(P: np.ndarray, c: float) -> np.ndarray:
    """The compressed formation cost c·log(1 + P/c) (module docstring)."""
    return c * np.log1p(P / c)


class FormationBatch:
    """B episodes × N agents: validated actions in, observations/rewards/flags out.

    Args:
        scenario: preset name, Scenario or scenario file — or a scenario family (a
            :class:`~etc_marl.scenario.family.Family`, a built-in family name, a family file), which draws
            each episode's scenario from the episode's seed at every reset (:meth:`reset`); anything
            :func:`etc_marl.envs.source.resolve_family` takes. The B episodes' draws share one simulator
            when the family fixes N and every field a batch shares (D32); otherwise B must be 1 and each
            draw gets a new simulator (``mode``).
        num_envs: B.
        action_mode: ``"broadcast"`` (0/1 per agent) or ``"eta"`` (η of Theorem 1's condition (1) in
            [0, eta_max] per agent, after which the condition decides).
        reward_mode: ``"team"`` or ``"local"``.
        w_P, w_eps, lam: reward weights (see the module docstring).
        eta_max: upper bound of the eta action (default 10·max(η, 1), with a family's largest η).
        obs_normalization: ``"symlog"`` or ``"none"``.
        divergence_penalty: subtracted from the reward of the slot an episode diverges in.
        max_cycles: decisions per episode (default and maximum T/Δt − 1: slot 0 belongs to reset); over a
            random family, whose T/Δt changes with the draw, a cap: min(max_cycles, T/Δt − 1) per episode.
        bound: |state| beyond which an episode diverges.
        w_e: reward shaping weight (module docstring).
        randomize: domain randomisation per episode, drawn from a generator seeded by the episode's seed:
            ``{"dmax": [lo, hi]}`` (uniform Dmax), ``{"position_noise": σ}`` (Gaussian noise added to the
            scenario's initial positions, heading excluded), or both.
        p_scale: ``None`` (the paper's P in the reward) or c > 0 for the compressed cost c·log(1 + P/c)
            (module docstring).
        history: ``False`` (layout 1, or 2 over a channel with acknowledgements) or ``True``: each agent's view
            also holds what it can count of its neighbours' messages — the slots since it last heard any of
            them, their mean over its neighbours, and its degree (observation layout 3, D64) —, [B, N, 28].
            Only over a perfect channel without delay (a ValueError names the channel otherwise).
    """

    def __init__(
        self,
        scenario: Scenario | str | Path = "di-formation",
        num_envs: int = 1,
        *,
        action_mode: str = "broadcast",
        reward_mode: str = "team",
        w_P: float = 1.0,
        w_eps: float = 1.0,
        lam: float = 0.01,
        eta_max: float | None = None,
        obs_normalization: str = "symlog",
        divergence_penalty: float = 100.0,
        max_cycles: int | None = None,
        bound: float = DEFAULT_BOUND,
        w_e: float = 0.0,
        randomize: dict | None = None,
        p_scale: float | None = None,
        history: bool = False,
    ):
        fam = resolve_family(scenario)
        B = num_envs
        #: "plain", "missions" or "rebuild" (:func:`_family_mode`)
        self.mode = _family_mode(fam, B)
        # a family of one is its scenario; a random family holds its draw 0 until the first reset draws
        sc = fam.draw(0)
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: got {action_mode!r}, expected one of {ACTION_MODES}")
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode: got {reward_mode!r}, expected one of {REWARD_MODES}")
        for name, value in (
            ("w_P", w_P),
            ("w_eps", w_eps),
            ("lam", lam),
            ("divergence_penalty", divergence_penalty),
            ("w_e", w_e),
        ):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name}: got {value!r}, expected a finite number >= 0")
        if p_scale is not None and (isinstance(p_scale, bool) or not np.isfinite(p_scale) or p_scale <= 0):
            raise ValueError(f"p_scale: got {p_scale!r}, expected None or a finite number > 0")
        self.p_scale = None if p_scale is None else float(p_scale)
        if max_cycles is not None or not fam.random:
            # a family's horizon T/Δt − 1 changes with the draw: max_cycles caps it (any integer >= 1)
            limit = sc.num_slots - 1 if not fam.random else None
            if max_cycles is None:
                max_cycles = limit
            if (
                isinstance(max_cycles, bool)
                or not isinstance(max_cycles, int | np.integer)
                or not 1 <= max_cycles <= (limit or max_cycles)
            ):
                expected = "an integer >= 1" if limit is None else f"an integer in [1, T/dt - 1 = {limit}]"
                raise ValueError(f"max_cycles: got {max_cycles!r}, expected {expected}")
        if (
            isinstance(bound, bool)
            or not isinstance(bound, int | float | np.integer | np.floating)
            or not np.isfinite(bound)
            or bound <= 0
        ):
            raise ValueError(f"bound: got {bound!r}, expected a finite number > 0")
        self.family = fam
        self.bound = bound
        self._cap = None if max_cycles is None else int(max_cycles)
        self.action_mode = action_mode
        self.reward_mode = reward_mode
        self.w_P, self.w_eps, self.lam, self.w_e = float(w_P), float(w_eps), float(lam), float(w_e)
        # the eta action's bound is the family's (its largest η), so the action space stays across draws
        self.eta_max = float(eta_max if eta_max is not None else 10.0 * max(eta_upper(fam), 1.0))
        if not np.isfinite(self.eta_max) or self.eta_max <= 0:
            raise ValueError(f"eta_max: got {eta_max!r}, expected a finite number > 0")
        #: one agent's action space, checked by :func:`etc_marl.envs.actions.validate` in every form
        self.action_spec = ActionSpec.for_mode(action_mode, self.eta_max)
        self.obs_normalization = check_normalization(obs_normalization)
        self.divergence_penalty = float(divergence_penalty)
        self.steps = np.zeros(B, dtype=np.int64)
        self._penalized = np.zeros(B, dtype=np.bool_)
        self._all = np.ones(B, dtype=np.bool_)
        #: decisions per episode [B]: T/Δt − 1 of its scenario, capped by max_cycles
        self.limits = np.zeros(B, dtype=np.int64)
        self._shares = np.zeros((B, 0, 0))  # per-episode shares of P (missions: _installed)
        if not isinstance(history, bool | np.bool_):
            raise ValueError(f"history: got {history!r}, expected True or False")
        #: each agent's view holds layout 3's history fields (D64)
        self.history = bool(history)
        # layout 2 over a channel with acknowledgements (D40), layout 3 with the history fields (D64)
        self.obs_dim = obs_dim(sc.channel.ack, self.history)
        self.randomize = self._check_randomize(randomize)
        self._observer: Observer | None = None  # local_observations of self.sim, its arguments gathered once
        self._bind(sc)

    def _bind(self, sc: Scenario) -> None:
        """Run ``sc`` in every episode from now on: a new simulator and what the rewards read from the scenario
        (its graph's shares of P, α_i, the horizon)."""
        self.sim = BatchSimulator(sc, len(self.steps), bound=self.bound)
        if self.history:  # refused over a lossy or delayed channel, here rather than at the first observation
            check_history(self.sim)
        self.B, self.N = self.sim.B, self.sim.N
        self.alpha = sc.alpha  # α_i = Σ_j k_ij [N]
        limit = sc.num_slots - 1
        self.limits[:] = limit if self._cap is None else min(self._cap, limit)
        g = self.sim.graph
        # P_i = ½ Σ_j k_ij ‖·‖²: half of each edge's energy to each end
        self._share = np.zeros((g.num_edges, self.N))
        self._share[np.arange(g.num_edges), g.edge_i] = 0.5
        self._share[np.arange(g.num_edges), g.edge_j] = 0.5

    @property
    def scenario(self) -> Scenario:
        """The scenario of episode 0 (the only one of a plain scenario; over a family, the latest draw of the
        PettingZoo and Gymnasium single envs); ``scenarios`` holds every episode's."""
        return self.sim.scenarios[0]

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        """Each episode's scenario [B]."""
        return self.sim.scenarios

    @property
    def max_cycles(self) -> int:
        """Decisions per episode: the scenario's T/Δt − 1 or the max_cycles given; over a random family, the
        longest of the current episodes (``limits`` [B] holds each one's)."""
        return int(self.limits.max())

    @staticmethod
    def _check_randomize(randomize: dict | None) -> dict:
        out: dict = {}
        for key, value in (randomize or {}).items():
            if key == "dmax":
                lo, hi = (float(v) for v in value)
                if not (0.0 <= lo <= hi and np.isfinite(hi)):
                    raise ValueError(f"randomize.dmax: got {value!r}, expected [lo, hi] with 0 <= lo <= hi")
                out[key] = (lo, hi)
            elif key == "position_noise":
                if not (np.isfinite(value) and value >= 0):
                    raise ValueError(f"randomize.position_noise: got {value!r}, expected a number >= 0")
                out[key] = float(value)
            else:
                raise ValueError(f"randomize.{key}: no such option, expected 'dmax' or 'position_noise'")
        return out

    # -- actions ---------------------------------------------------------------------------------------
    def check_actions(self, actions: np.ndarray, names: list[str] | None = None) -> np.ndarray:
        """Validate actions [B, N] (eta mode also [B, N, 1]); return them as bool (broadcast) or float η.

        Raises :class:`etc_marl.envs.actions.ActionError` (a ValueError) naming the agent, the value and the
        expected space.
        """
        return validate(
            actions,
            self.action_spec,
            (self.B, self.N),
            agent_namer(self.N, self.B, names),
            f"{self.action_spec.text()} per agent",
        )

    def check_agent_action(self, value, agent: str):
        """Validate one agent's action; returns it as a bool (broadcast) or a float η.

        Raises :class:`etc_marl.envs.actions.ActionError` naming the agent, the value and the expected space.
        """
        return validate_one(value, self.action_spec, agent)

    # -- episode control -------------------------------------------------------------------------------
    def reset(self, seed: int | list[int] | None = None, episodes: np.ndarray | None = None) -> np.ndarray:
        """Start episodes (all, or the indices ``episodes``); returns observations [B, N, OBS_DIM].

        Over a random family, episode seed s first draws the episode's scenario ``family.draw(s)``, then
        runs it with the same s seeding the episode's own draws (θ̄(0), perturbations, ``randomize``).
        """
        if self.family.random or self.randomize:
            # sorted like the simulator's reset, so the drawn scenarios, Dmax and positions land on the right
            # episodes
            idx = np.arange(self.B) if episodes is None else np.unique(np.asarray(episodes, dtype=np.int64))
            seeds = episode_seeds(seed, idx.size)
            drawn = None
            if self.mode == "rebuild":
                (seed_0,) = seeds  # one episode (_family_mode)
                self._bind(self.family.draw(seed_0))
            elif self.mode == "missions":
                drawn = self.family.draws(seeds)
            kwargs = {} if drawn is None else {"scenarios": drawn}
            if self.randomize:
                kwargs.update(self._randomized(seeds, drawn))
            self.sim.reset(seeds, episodes=idx, **kwargs)
            if drawn is not None:
                self._installed(idx, drawn)
                if self.history:  # a family may draw the channel: each draw's is checked (D64)
                    check_history(self.sim)
        else:
            self.sim.reset(seed, episodes=episodes)
        if episodes is None:
            self.steps[:] = 0
            self._penalized[:] = False
        else:
            self.steps[episodes] = 0
            self._penalized[episodes] = False
        return self.observations()

    def _installed(self, idx: np.ndarray, drawn: list[Scenario]) -> None:
        """What the rewards read per episode, for the episodes ``idx`` that now run ``drawn``: α_i [B, N] and
        the horizon; their graphs are the simulator's (``sim.graphs``)."""
        if self.alpha.ndim == 1:
            self.alpha = np.repeat(self.alpha[None], self.B, axis=0)
        self.alpha[idx] = np.array([sc.alpha for sc in drawn])
        g = self.sim.graphs
        if self._shares.shape[1] < g.width:  # the simulator's edge lists widened: the other episodes' stay
            wider = np.zeros((self.B, g.width, self.N))
            wider[:, : self._shares.shape[1], : self._shares.shape[2]] = self._shares
            self._shares = wider
        # episode b's P_i = ½ Σ_j k_ij ‖·‖²: half of each of its edges' energy to each end (padding: no share)
        self._shares[idx] = 0.0
        for b in idx.tolist():
            E = int(g.num_edges[b])
            self._shares[b, np.arange(E), g.edge_i[b, :E]] = 0.5
            self._shares[b, np.arange(E), g.edge_j[b, :E]] = 0.5
        limits = np.array([sc.num_slots - 1 for sc in drawn], dtype=np.int64)
        self.limits[idx] = limits if self._cap is None else np.minimum(limits, self._cap)

    def _randomized(self, seeds: list[int], drawn: list[Scenario] | None) -> dict:
        """Domain randomisation (``randomize``) of the reset episodes: their Dmax and initial positions."""
        scenarios = drawn if drawn is not None else [self.scenario] * len(seeds)
        q0 = np.array([sc.array("initial_positions") for sc in scenarios])
        dmax = np.array([sc.perturbation.dmax for sc in scenarios])
        for j, s in enumerate(seeds):
            rng = np.random.default_rng([s, 0xD0])  # its own stream: the simulator's draws are unchanged
            if "dmax" in self.randomize:
                dmax[j] = rng.uniform(*self.randomize["dmax"])
            if "position_noise" in self.randomize:
                q0[j, :, :2] += rng.normal(0.0, self.randomize["position_noise"], size=(self.N, 2))
        return {"initial_positions": q0, "dmax": dmax}

    def step(
        self, decisions: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One slot for every episode with already validated ``decisions`` (from :meth:`check_actions`).

        ``active`` [B] (bool, default all): the episodes to step; the others are left as they are (an
        autoresetting vector env holds its finished episodes this way until it restarts them). Returns
        observations [B, N, D], rewards [B, N], terminated [B], truncated [B]; the entries of inactive
        episodes are not meaningful.
        """
        sim = self.sim
        if self.action_mode == "eta":
            bc = sim.trigger(eta=decisions)
        else:
            bc = decisions
        if active is None:
            sim.step(bc)
            self.steps += 1
            active = self._all
        else:
            sim.step(bc, active=active)
            self.steps[active] += 1
        rewards = self.rewards()
        # the penalty once per episode, also when it diverged in reset's slot 0 (then on its first step)
        newly = sim.diverged & ~self._penalized & active
        rewards[newly] -= self.divergence_penalty
        self._penalized |= sim.diverged & active
        terminated = sim.diverged.copy()
        truncated = (self.steps >= self.limits) & ~terminated
        return self.observations(), rewards, terminated, truncated

    # -- outputs ---------------------------------------------------------------------------------------
    def observations(self) -> np.ndarray:
        """Every agent's local view [B, N, obs_dim] (float32), inside the declared bound of
        :mod:`etc_marl.envs.spaces`."""
        observe = self._observer
        if observe is None or observe.sim is not self.sim or observe.normalization != self.obs_normalization:
            observe = self._observer = Observer(self.sim, self.obs_normalization, history=self.history)
        return clip_observations(observe(), self.obs_normalization)

    def tracking_errors(self) -> np.ndarray:
        """ε_i = q_i − q_i* [B, N, n] (zeros without a reference)."""
        sim = self.sim
        if self.scenario.reference is None:
            return np.zeros_like(sim.q)
        # each episode's own reference (D36: a batch's manoeuvres may differ) and offsets
        q1s, _ = sim.leader_reference()
        offsets = sim.episode_offsets if self.mode == "missions" else sim.offsets
        return sim.q - agent_targets(q1s, offsets)

    def rewards(self) -> np.ndarray:
        """This slot's rewards [B, N] (team or local, without the divergence penalty)."""
        sim = self.sim
        k0 = self.scenario.gains.k0
        # per-agent cost rates [B, N]: w_ε k₀‖ε_i‖² and the optional shaping w_e α_i‖e_i‖²
        cost = 0.0
        if k0 > 0 and self.w_eps > 0:
            cost = cost + self.w_eps * k0 * np.sum(self.tracking_errors() ** 2, axis=-1)
        if self.w_e > 0:
            e, _ = sim.estimation_errors()
            cost = cost + self.w_e * self.alpha * np.sum(e * e, axis=-1)
        msgs = sim.delivered
        if self.reward_mode == "team":
            P = sim.P if self.p_scale is None else _compressed(sim.P, self.p_scale)
            total = self.w_P * P if np.isscalar(cost) else self.w_P * P + cost.sum(axis=1)
            r = -total * sim.dt - self.lam * np.count_nonzero(msgs, axis=1) / self.N
            return np.broadcast_to(r[:, None], (self.B, self.N)).copy()
        if self.mode == "missions":
            Pi = self._local_P()
        else:
            g = sim.graph
            dev = (sim.q[:, g.edge_i] - sim.q[:, g.edge_j]) - (sim.offsets[g.edge_i] - sim.offsets[g.edge_j])
            Pi = (g.edge_w * np.sum(dev * dev, axis=-1)) @ self._share
        if self.p_scale is not None:
            Pi = _compressed(Pi, self.p_scale / self.N)
        return -(self.w_P * Pi + cost) * sim.dt - self.lam * msgs / self.N

    def _local_P(self) -> np.ndarray:
        """P_i [B, N] when each episode has its own graph: each edge's energy k_ij‖·‖² shared half to each end
        (``_shares`` [B, E_max, N], built at reset), the plain path's product episode by episode."""
        sim = self.sim
        g = sim.graphs
        rows = np.arange(self.B)[:, None]
        q, off = sim.q, sim.episode_offsets
        dev = (q[rows, g.edge_i] - q[rows, g.edge_j]) - (off[rows, g.edge_i] - off[rows, g.edge_j])
        energy = g.edge_w * np.sum(dev * dev, axis=-1)  # [B, E_max], 0 on the padding
        return np.matmul(energy[:, None, :], self._shares[:, : energy.shape[1]])[:, 0]

    def agent_infos(self, b: int) -> list[dict]:
        """The infos of episode b's agents."""
        sim = self.sim
        sides = sim.sides[b]
        rc = float(r_com(sim.messages[b].sum(), self.N, int(sim.episode_num_slots[b])))
        P = float(sim.P[b])
        div = bool(sim.diverged[b])
        sent = sim.delivered[b].tolist()
        msgs = sim.messages[b].tolist()
        m1 = (sides[:, RHS1] - sides[:, LHS1]).tolist()
        m2 = (sides[:, LHS2] - sides[:, RHS2]).tolist()
        return [
            {
                "broadcast": sent[i],
                "P": P,
                "messages": msgs[i],
                "r_com": rc,
                "margin1": m1[i],
                "margin2": m2[i],
                "diverged": div,
            }
            for i in range(self.N)
        ]

    def state(self, b: int = 0) -> np.ndarray:
        """Global state of episode b for centralised critics: every agent's (q, q̇, q̂, q̂̇), P (float32)."""
        sim = self.sim
        parts = [sim.q[b], sim.qd[b], sim.q_hat[b], sim.qd_hat[b]]
        return np.concatenate([np.concatenate(parts, axis=-1).ravel(), [sim.P[b]]]).astype(np.float32)

    @property
    def state_dim(self) -> int:
        return self.N * 4 * self.sim.n + 1
