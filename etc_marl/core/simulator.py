"""BatchSimulator: B independent episodes, stepped one slot at a time, each of its own scenario if asked.

    sim = BatchSimulator("di-formation", num_episodes=B)
    sim.reset(seed=0)                      # t = 0: every agent broadcasts, slot 0 is integrated
    while not sim.done:
        sim.step(sim.trigger())            # broadcast decisions [B, N] for the slot starting at sim.t

    sim = BatchSimulator(family.draws(range(B)))       # one batch of B different missions (same N)
    sim.reset(seed=0, scenarios=family.draws(range(B, 2 * B)))   # new missions at the next reset

Conventions (docs/DECISIONS.md D29): one slot = Δt; inside a step the decisions are read, the messages
delivered, the slot's perturbation drawn and everything integrated over [t, t + Δt); P, ‖ε₀‖, ḡ, s̄ and
Theorem 1's sides are then available at t + Δt. ``reset`` owns the t = 0 broadcast (D8): it delivers and counts the
N initial messages and integrates slot 0, so an episode has T/Δt − 1 decisions.

Each episode keeps its own clock (``slots`` [B]), so ``reset(episodes=...)`` restarts some episodes while
the others go on, as an autoresetting vector environment needs.

Missions (D32, D36): the episodes of one batch may hold different scenarios of one system. They share what the
compiled kernel takes as constants and the state's layout — :data:`SHARED_FIELDS` (model, hence n; N; Δt; substeps;
estimator; gains; trigger), the reference's mode (formation only, the paper's circle in velocity or position mode,
or a manoeuvre) and :data:`SHARED_PERTURBATION` (the frame); :func:`system_key` — and each has its own starts,
velocities, offsets, K (weights and graph: the kernel holds one padded CSR graph per episode,
:class:`~etc_marl.core.formation.Graphs`, and α_M of each K), true θ ([B, N, p]: θ_nominal with each agent's
``theta_scale``, D35), horizon T, D_max, mismatch level, perturbation law (process id [B], parameters [B, 4],
levels [B, N]) and manoeuvre (kind, mode and parameters: one row per episode).
``BatchSimulator(list_of_scenarios)`` starts with one per episode, ``reset(scenarios=...)`` installs others; a
scenario that differs from the batch in a shared field is refused with a ScenarioError naming the field and both
values. An episode's arithmetic depends only on its own scenario and seed, so a mixed batch equals its episodes run
one at a time, bit for bit, and a batch of one scenario is what it was before missions could differ. Per-episode
views: ``scenarios``, ``episode_num_slots``, ``episode_offsets``, ``graphs``, ``alpha_M``, ``bounds``; the
single-valued ``scenario``, ``num_slots``, ``offsets``, ``graph`` and ``bound`` answer when all episodes hold one
scenario (``num_slots``: one horizon) and raise otherwise. :func:`group_by_team` splits a family's draws by N, one
batch per team size.

Random draws: episode b has its own seed (``seed + b`` when one int is given, as Gymnasium's vector envs do).
The mismatch Ξ (θ̄(0) = θ_nominal ⊙ (1 + level·Ξ)) is drawn from a ``numpy.random.Generator`` seeded with it.
The perturbations d_i are counter-based (etc_marl.core.disturbances, D30): the value of agent i at slot k is a
function of (seed, i, k) — and of the process's state, carried from slot to slot — never of the horizon, so the
first 2 s of a 2 s and of a 6 s episode with the same seed are the same. They are drawn outside the compiled
kernel in chunks of slots, one ``fill`` call for all the episodes that need a refill. The draws of an episode
depend only on its seed, so a batch equals B single episodes bit for bit.

Channels (D37, D38): each episode's scenario has a ``channel``. Under the paper's A6 (``perfect``, no delay: the
default) every neighbour of agent j holds the same estimate of j (eq. (35)) and the batch keeps one per agent,
the fast path. As soon as one episode's channel loses or delays messages the batch keeps one estimate per
directed edge instead (``edge_estimates``; ``q_hat`` is then each agent's self-estimate q̂_i^i, which drives its
trigger, D39) and :mod:`etc_marl.core.channel` routes every slot's messages, from counter-based draws of the
episode's seed, before the kernel integrates the slot; eq. (35) then no longer holds. ``per_edge=True`` runs
the per-edge estimates over a perfect channel too, which gives the shared path's numbers bit for bit.
``lost`` and ``received`` [B, M] say what each directed edge lost or received in the last slot, ``acked``
[B, N] what each sender learns of its last message (D40).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from etc_marl.core import channel as ch
from etc_marl.core import disturbances, layout, threads
from etc_marl.core import kernels as kn
from etc_marl.core import kernels_soa as soa
from etc_marl.core.estimators import ACCURATE, ESTIMATOR_ID
from etc_marl.core.formation import Graph, Graphs
from etc_marl.core.kernel_args import Edges, Episodes, Missions, Outputs, Params, Perturbations
from etc_marl.core.reference import agent_targets, reference_at, reference_params, reference_rows
from etc_marl.core.triggering import Bound, convergence_bound, theta_bounds, trigger_condition
from etc_marl.models import MODEL_ID, MODELS, surface_ship, true_theta
from etc_marl.scenario import Scenario, ScenarioError, resolve_scenario

__all__ = [
    "SHARED_FIELDS",
    "SHARED_PERTURBATION",
    "BatchSimulator",
    "StepResult",
    "check_same_system",
    "episode_seeds",
    "group_by_team",
    "reference_mode",
    "system_key",
]

#: |state| above this ends the episode as diverged.
DEFAULT_BOUND = 1e6
#: Slots of perturbations drawn per episode at a time (any value gives the same draws).
_CHUNK = 64
#: The scenario fields the episodes of one batch share (D32), besides the two parts below.
SHARED_FIELDS = ("model", "N", "dt", "substeps", "estimator", "gains", "trigger")
#: The ``perturbation`` fields they share: the frame (a kernel constant). D_max, the process and its parameters,
#: and the levels are each episode's (D36).
SHARED_PERTURBATION = ("frame",)
_UNKNOWN = object()  # BatchSimulator._uniform before the episodes' scenarios were compared
_BOOL = np.dtype(np.bool_)
_SIGNS = np.array([-1.0, 1.0])  # the values of Ξ's entries (_draw_theta_bar0)
_HADAMARD = np.array(surface_ship.HADAMARD_ENTRY)  # the ship's 16 parameters' entries of Ξ^M, Ξ^C, Ξ^D
_SIGNS.flags.writeable = _HADAMARD.flags.writeable = False


@dataclass
class StepResult:
    """What one slot produced, at its end time ``t`` (arrays are views: copy to keep them)."""

    t: float
    P: np.ndarray  # [B] P(q, t)
    eps0: np.ndarray  # [B] ‖q₁ − q₁*‖ (0 without a reference)
    messages: np.ndarray  # [B] messages sent in this slot
    diverged: np.ndarray  # [B] bool, episode ended by divergence (at or before this slot)


def reference_mode(sc: Scenario) -> int:
    """The id of the scenario's reference mode (etc_marl.core.reference): formation only, the paper's circle in
    velocity or in position mode, or a manoeuvre — the part of the reference the episodes of a batch share
    (the kernel's constant); a manoeuvre's kind, mode and parameters are each episode's (D36)."""
    return reference_params(sc.reference)[0]


def system_key(sc: Scenario) -> tuple:
    """What the episodes of one simulator must agree on (D32, D36), as a hashable key: two scenarios with
    the same key can run in one batch (:func:`check_same_system` passes)."""
    return (
        *(getattr(sc, f) for f in SHARED_FIELDS),
        reference_mode(sc),
        *(getattr(sc.perturbation, f) for f in SHARED_PERTURBATION),
    )


def check_same_system(batch: Scenario, other: Scenario, where: str = "scenario") -> None:
    """Raise a ScenarioError naming the first field in which ``other`` differs from the batch's scenario
    ``batch`` among those one batch shares (:data:`SHARED_FIELDS`, the reference's mode and
    :data:`SHARED_PERTURBATION`), with both values.

    ``where`` prefixes the field's name in the message (``"scenarios[3]"`` → ``scenarios[3].gains.kp``).
    """
    pairs: list[tuple[str, object, object]] = [(f, getattr(batch, f), getattr(other, f)) for f in SHARED_FIELDS]
    if reference_mode(batch) != reference_mode(other):  # else two manoeuvres, or the same paper mode, or none
        pairs.append(("reference", batch.reference, other.reference))
    for f in SHARED_PERTURBATION:
        pairs.append((f"perturbation.{f}", getattr(batch.perturbation, f), getattr(other.perturbation, f)))
    for name, mine, theirs in pairs:
        if mine == theirs:
            continue
        if dataclasses.is_dataclass(mine) and type(mine) is type(theirs):
            for f in dataclasses.fields(mine):
                a, b = getattr(mine, f.name), getattr(theirs, f.name)
                if a != b:
                    raise ScenarioError(f"{where}.{name}.{f.name}", b, f"{a!r} as the batch's (D32: {_SHARED_NOTE})")
        raise ScenarioError(f"{where}.{name}", theirs, f"{mine!r} as the batch's (D32: {_SHARED_NOTE})")
    if batch.channel.ack != other.channel.ack:  # the observation's layout (D40); the rest of a channel may differ
        raise ScenarioError(f"{where}.channel.ack", other.channel.ack, f"{batch.channel.ack!r} as the batch's (D40)")


_SHARED_NOTE = (
    "one batch holds one model, N, dt, substeps, estimator, gains, trigger, reference mode and perturbation frame; "
    "T, starts, offsets, K, true θ, D_max, mismatch, the perturbation's process and levels and a manoeuvre's "
    "parameters may differ; group_by_team splits scenarios by N"
)


def group_by_team(scenarios: Sequence[Scenario]) -> dict[int, list[int]]:
    """The indices of ``scenarios`` by team size N, ascending in N and in index (one batch per N)."""
    groups: dict[int, list[int]] = {}
    for j, sc in enumerate(scenarios):
        groups.setdefault(sc.N, []).append(j)
    return dict(sorted(groups.items()))


def episode_seeds(seed: int | Sequence[int] | None, k: int) -> list[int]:
    """The seeds of k episodes: one int gives seed, seed + 1, …; a sequence must hold k ints; None draws
    fresh entropy."""
    if seed is None:
        return np.random.SeedSequence().generate_state(k).tolist()
    if isinstance(seed, int | np.integer):
        return [int(seed) + j for j in range(k)]
    seeds = [int(s) for s in seed]
    if len(seeds) != k:
        raise ValueError(f"seed: got {len(seeds)} seeds, expected {k} (one per episode) or one int")
    return seeds


class BatchSimulator:
    """B episodes at once, of one scenario or each of its own (module docstring); state arrays are ``[B, N, n]``.

    Args:
        scenario: a Scenario, preset name or scenario file; or a sequence of them, one per episode (B = its
            length), which must agree in the fields one batch shares (:func:`check_same_system`).
        num_episodes: B (default: 1, or the sequence's length).
        parallel: use the threaded kernel (default: when B ≥ 1024 and more than one thread is allowed,
            etc_marl.core.threads).
        bound: |state| beyond which an episode is ended as diverged.
        per_edge: keep one estimate per directed edge even when every channel is perfect (the shared path's
            numbers, bit for bit, at the per-edge cost); default: when a channel loses or delays (D38).
        soa_slot: let a double-integrator batch of ≥ kernels_soa.SOA_MIN_B episodes try the episodes-innermost slot
            (D56; the same numbers bit for bit); False: the present kernel only, so the SoA slot is never compiled
            for it — for a batch too small or short to repay that compilation on a first run (D67).
    """

    def __init__(
        self,
        scenario: Scenario | str | Path | Sequence[Scenario | str | Path],
        num_episodes: int | None = None,
        *,
        parallel: bool | None = None,
        bound: float = DEFAULT_BOUND,
        per_edge: bool | None = None,
        soa_slot: bool = True,
    ):
        if isinstance(scenario, Sequence) and not isinstance(scenario, str):
            missions = [resolve_scenario(s) for s in scenario]
            if not missions:
                raise ValueError("scenario: got an empty sequence, expected a scenario or one per episode")
            if num_episodes is not None and num_episodes != len(missions):
                raise ValueError(
                    f"num_episodes: got {num_episodes!r}, expected {len(missions)} (one episode per scenario) or None"
                )
            num_episodes = len(missions)
        else:
            missions = [resolve_scenario(scenario)]
        num_episodes = 1 if num_episodes is None else num_episodes
        if isinstance(num_episodes, bool) or not isinstance(num_episodes, int | np.integer) or num_episodes < 1:
            raise ValueError(f"num_episodes: got {num_episodes!r}, expected an integer >= 1")
        # the batch's system: what its episodes share (SHARED_FIELDS) is read from here
        self._system = sc = missions[0]
        self.B = B = int(num_episodes)
        self.N = N = sc.N
        self.n = n = sc.n
        mod = MODELS[sc.model]
        self.p = p = mod.N_PARAMS
        self.theta_nominal = mod.THETA_NOMINAL.copy()
        self.theta_min, self.theta_max = theta_bounds(self.theta_nominal)
        # each episode's mission (filled by _install): starts, offsets, true θ (θ_nominal, D4), K, horizon, …
        self._scenarios: list[Scenario] = [sc] * B
        self._uniform: object = sc  # the one scenario of every episode, None when they differ, or _UNKNOWN
        self._q0 = np.zeros((B, N, n))
        self._qd0 = np.zeros((B, N, n))
        self._offsets = np.zeros((B, N, n))
        self._theta_true = np.zeros((B, N, p))
        self._num_slots = np.zeros(B, dtype=np.int64)
        self._mismatch = np.zeros(B)
        self._scenario_dmax = np.zeros(B)
        self.graphs = Graphs.empty(B, N)
        g = sc.gains
        # the reference's mode id is the batch's; a manoeuvre's kind and parameters are each episode's row (D36)
        ref_mode, ref_params = reference_rows(sc.reference, B)
        self._ref_mode = ref_mode
        self._ref_params = ref_params = np.array(ref_params)  # [B, N_PARAMS], in Params: _install fills it in place
        # float()/int()/bool(): one numba signature whatever types the scenario's numbers came in
        self._params = Params(
            kp=float(g.kp),
            kg=float(g.kg),
            ks=float(g.ks),
            k0=float(g.k0),
            gamma=float(g.gamma),
            b=float(g.b),
            kM=float(g.kM),
            kC=float(g.kC),
            eta=float(sc.trigger.eta),
            eta2=float(sc.trigger.eta2),
            model=MODEL_ID[sc.model],
            estimator=ESTIMATOR_ID[sc.estimator],
            ref_mode=ref_mode,
            ref_params=ref_params,
            body_frame=sc.perturbation.frame == "body",
            projection=bool(g.projection),
            dt=float(sc.dt),
            substeps=int(sc.substeps),
            bound=float(bound),
        )
        self.parallel = threads.use_threaded(B) if parallel is None else bool(parallel)
        # the threaded kernel runs with etc_marl.set_num_threads' count and leaves torch's alone (core.threads)
        model_id = MODEL_ID[sc.model]  # the DI's own kernels for the DI (kernels.for_model)
        self._kernel = (
            functools.partial(threads.run_threaded, kn.for_model(kn.slot_parallel, model_id))
            if self.parallel
            else kn.for_model(kn.slot_serial, model_id)
        )
        # episodes innermost (D56): the double integrator's SoA slot for the batches that qualify (kernels_soa)
        # (soa_slot False: never, D67)
        # the entry points of this batch's case (accurate estimator, γ ≠ 0), which compile that case alone
        case = (self._params.estimator == ACCURATE, self._params.gamma != 0.0)
        self._soa = soa.slot_kernel(model_id, B, self.parallel, case=case) if soa_slot else None
        self._soa_scratch = tuple(soa.empty_scratch(N)) if self._soa is not None else ()
        self._soa_edges = soa.slot_kernel(model_id, B, self.parallel, per_edge=True, case=case) if soa_slot else None
        self._soa_escratch: tuple = ()  # sized to the Edges' width on first use (_soa_slot)
        self._soa_kept: tuple | None = None  # the SoA slot's arguments after the perturbations (_soa_tail)
        self.dt = sc.dt
        # each agent's D_max [B, N]: the episode's level (the scenario's unless reset(dmax=...) gives another, e.g.
        # domain randomisation) times its scenario's per-agent factors perturbation.levels [B, N]; each episode's
        # perturbation law, process id [B] and parameters [B, 4] (D36; filled by _install)
        self._levels = np.ones((B, N))
        self.dmax = np.zeros((B, N))
        self._process = np.zeros(B, dtype=np.int64)
        self._process_params = np.zeros((B, 4))
        # state and outputs
        self._cols = layout.state_slices(n, p)  # the blocks of X's last axis
        self.X = np.zeros((B, N, layout.state_size(n, p)))
        self.theta_msg = np.zeros((B, N, p))  # θ̄ carried by each agent's last message
        self.q1s0 = np.zeros((B, n))
        self._scratch = kn.empty_scratch(N, n, p)
        self.P = np.zeros(B)
        self.eps0 = np.zeros(B)
        self.gbar = np.zeros((B, N, n))
        self.sbar = np.zeros((B, N, n))
        self.sides = np.zeros((B, N, layout.N_SIDES))
        self.diverged = np.zeros(B, dtype=np.bool_)
        self.messages = np.zeros((B, N), dtype=np.int64)
        self.last_broadcast = np.zeros((B, N), dtype=np.int64)
        self.slots = np.zeros(B, dtype=np.int64)  # each episode's clock, in slots
        self.seeds: list[int] = [0] * B
        self._rngs: list[np.random.Generator | None] = [None] * B
        self._d = np.zeros((B, _CHUNK, N, n))
        self._d_pos = np.full(B, _CHUNK, dtype=np.int64)
        self._d_keys = np.zeros(B, dtype=np.uint64)  # each episode's hash key (its seed)
        self._d_start = np.zeros(B, dtype=np.int64)  # the slot of the next chunk's first row
        self._d_state = np.zeros((B, N, n))  # the process's state between chunks (gusts: in a gust; OU: x)
        self._arange = np.arange(B)
        self._started = np.zeros(B, dtype=np.bool_)
        self._all_started = False
        # slots every episode can still take before one of them may need a refill of its perturbations (_advance)
        self._refill_in = 0
        self._running = np.zeros(B, dtype=np.bool_)  # scratch of `done` (the episodes still running)
        # B = 1 (issue 16: a slot's Python is most of its time): `step` and `done` read the one clock as a Python
        # int and pass this constant [True] as the active mask (no kernel or router writes it); False for B > 1
        self._single = B == 1
        self._one_active = np.ones(1, dtype=np.bool_)
        self._shape = (B, N)
        # the compiled slot function of the kernel's arguments, found once (_bind): (kernel, perturbations, entry,
        # the arguments after the first three)
        self._bound: tuple | None = None
        self._ctc = np.zeros((B, N), dtype=np.bool_)
        self.delivered = np.zeros((B, N), dtype=np.bool_)  # the messages actually sent in the last slot
        self._zero_dbuf = np.zeros((B, 1, N, n))
        self._d_pos_zero = np.zeros(B, dtype=np.int64)
        # channels (D37, D38): each episode's law; the per-edge estimates and the channel's queues, placeholders of
        # width 1 until a channel needs them (_fit_channel), which also switches the kernels to their *_edges forms
        self._force_per_edge = bool(per_edge)
        self._per_edge = False
        self.ack = bool(sc.channel.ack)  # shared by the batch (check_same_system): the observation's layout
        self._msg_width = layout.q_hat(n, p)
        S = layout.state_size(n, p)
        self._ch_kind = np.zeros(B, dtype=np.int64)
        self._ch_loss = np.zeros((B, 4))
        self._ch_delay = np.zeros(B, dtype=np.int64)
        self._ch_cdf = np.ones((B, 1))
        self._XE = np.zeros((B, 1, S))
        self._thm_e = np.zeros((B, 1, p))
        self._arrive = np.zeros((B, 1), dtype=np.bool_)
        self._content = np.zeros((B, 1, self._msg_width))
        self._version = np.zeros((B, 1), dtype=np.int64)
        for name, arr in zip(ch.ChannelState._fields, ch.empty_state(B, N, 1, 1, self._msg_width), strict=True):
            setattr(self, "_ch_" + name, arr)
        self._edge_rows = np.zeros(1, dtype=np.int64)
        # The kernels' arguments (etc_marl.core.kernel_args), built once as plain tuples (the kernels module
        # docstring says why). They hold the arrays above, which every slot updates in place: never rebind them.
        self._k_episodes = tuple(Episodes(X=self.X, theta_msg=self.theta_msg, slots=self.slots, q1s0=self.q1s0))
        self._k_missions = tuple(
            Missions(
                offsets=self._offsets, theta_true=self._theta_true, theta_min=self.theta_min, theta_max=self.theta_max
            )
        )
        self._k_graphs = tuple(self.graphs)  # rebuilt by _install when a wider graph arrives
        self._k_params = tuple(self._params)
        self._k_scratch = tuple(self._scratch)
        self._k_outputs = tuple(
            Outputs(
                P=self.P,
                eps0=self.eps0,
                gbar=self.gbar,
                sbar=self.sbar,
                sides=self.sides,
                ctc=self._ctc,
                diverged=self.diverged,
                delivered=self.delivered,
                messages=self.messages,
                last_broadcast=self.last_broadcast,
            )
        )
        # drawn perturbations, or every episode reading row 0 of zeros with its cursor held at 0
        self._k_drawn = tuple(Perturbations(d=self._d, pos=self._d_pos, stride=1))
        self._k_unperturbed = tuple(Perturbations(d=self._zero_dbuf, pos=self._d_pos_zero, stride=0))
        self._k_channel_tuples()
        listed = len(missions) > 1 or not isinstance(scenario, Scenario | str | Path)
        self._install(self._arange, missions if listed else missions * B, "scenario", listed)

    # -- the episodes' missions ------------------------------------------------------------------------
    def _install(self, idx: np.ndarray, missions: list[Scenario], where: str, listed: bool) -> None:
        """Episodes ``idx`` [k] take the scenarios ``missions`` (k of them), each checked against the batch's
        system; errors name them ``where`` (``where[j]`` when they were ``listed`` one per episode). Each
        distinct scenario object is converted once."""
        slot_of: dict[int, int] = {}
        distinct: list[Scenario] = []
        inv = np.empty(len(missions), dtype=np.int64)
        for j, sc in enumerate(missions):
            u = slot_of.setdefault(id(sc), len(distinct))
            if u == len(distinct):
                check_same_system(self._system, sc, f"{where}[{j}]" if listed else where)
                distinct.append(sc)
            inv[j] = u
        self._q0[idx] = np.array([sc.array("initial_positions") for sc in distinct])[inv]
        self._qd0[idx] = np.array([sc.array("initial_velocities") for sc in distinct])[inv]
        self._offsets[idx] = np.array([sc.array("offsets") for sc in distinct])[inv]
        # the true θ_i: θ_nominal (D4), its mass/inertia entries scaled per agent by theta_scale (D35)
        self._theta_true[idx] = np.array([true_theta(sc.model, sc.theta_scale, sc.N) for sc in distinct])[inv]
        self._ref_params[idx] = np.array([reference_params(sc.reference)[1] for sc in distinct])[inv]
        laws = [disturbances.law(sc.perturbation) for sc in distinct]
        self._process[idx] = np.array([law[0] for law in laws], dtype=np.int64)[inv]
        self._process_params[idx] = np.array([law[1] for law in laws])[inv]
        self._levels[idx] = np.array(
            [np.ones(self.N) if sc.perturbation.levels is None else sc.perturbation.levels for sc in distinct]
        )[inv]
        self._num_slots[idx] = np.array([sc.num_slots for sc in distinct], dtype=np.int64)[inv]
        self._mismatch[idx] = np.array([sc.mismatch for sc in distinct])[inv]
        self._scenario_dmax[idx] = np.array([sc.perturbation.dmax for sc in distinct])[inv]
        new = Graphs.from_K(np.array([sc.array("K") for sc in distinct]))
        graphs = self.graphs.put(idx, Graphs(*(a[inv] for a in new)))
        if graphs is not self.graphs:  # widened: the kernel's tuple must hold the new arrays
            self.graphs = graphs
            self._k_graphs = tuple(graphs)
            self._bound = None
        for j, b in enumerate(idx.tolist()):
            self._scenarios[b] = missions[j]
        self._uniform = _UNKNOWN  # found out when asked (_one): an autoreset need not compare B scenarios
        law = ch.law_rows([sc.channel for sc in distinct])
        if law.delay_cdf.shape[1] > self._ch_cdf.shape[1]:
            self._ch_cdf = _grown(self._ch_cdf, (self.B, law.delay_cdf.shape[1]), 1.0)
        self._ch_kind[idx] = law.kind[inv]
        self._ch_loss[idx] = law.loss[inv]
        self._ch_delay[idx] = law.delay[inv]
        self._ch_cdf[idx] = 1.0
        self._ch_cdf[idx, : law.delay_cdf.shape[1]] = law.delay_cdf[inv]
        self._fit_channel()

    # -- channels (D37, D38) ---------------------------------------------------------------------------
    @property
    def per_edge(self) -> bool:
        """Whether the batch keeps one estimate per directed edge (D38) rather than one per agent (eq. (35))."""
        return self._per_edge

    def _fit_channel(self, at_least: BatchSimulator | None = None) -> None:
        """Size the per-edge estimates and the channel's queues for the episodes' channels and graphs (and for
        ``at_least``'s, before copying its episodes), switching the per-edge estimates on when one needs them.

        They are only ever widened (a running episode keeps its rows) and never switched off. Switched on mid-run,
        each edge takes the shared estimate of its sender, which is what it would hold over a perfect channel."""
        need = self._per_edge or self._force_per_edge or any(not sc.channel.ideal for sc in self._scenarios)
        if at_least is not None:
            need = need or at_least._per_edge
        if not need:
            return
        B, N = self.B, self.N
        M = self.graphs.nbr_idx.shape[1]
        H = max(1 + sc.channel.delay + sc.channel.max_extra_delay for sc in self._scenarios)
        H = max(H, self._ch_pending.shape[2])
        if at_least is not None:
            M = max(M, at_least._XE.shape[1])
            H = max(H, at_least._ch_pending.shape[2])
        switch_on = not self._per_edge
        if switch_on or M > self._XE.shape[1] or H > self._ch_pending.shape[2]:
            S, p, w = self.X.shape[2], self.p, self._msg_width
            self._XE = _grown(self._XE, (B, M, S), 0.0)
            self._thm_e = _grown(self._thm_e, (B, M, p), 0.0)
            self._arrive = _grown(self._arrive, (B, M), False)
            self._content = _grown(self._content, (B, M, w), 0.0)
            self._version = _grown(self._version, (B, M), 0)
            self._ch_bad = _grown(self._ch_bad, (B, M), False)
            self._ch_history = _grown(self._ch_history, (B, N, H, w), 0.0)
            self._ch_pending = _grown(self._ch_pending, (B, M, H), ch.NONE)
            self._ch_last_arrival = _grown(self._ch_last_arrival, (B, M), ch.NONE)
            self._ch_holds_latest = _grown(self._ch_holds_latest, (B, M), False)
            self._ch_lost = _grown(self._ch_lost, (B, M), False)
            self._edge_rows = np.arange(M, dtype=np.int64)
            self._scratch = kn.empty_scratch(N, self.n, p, M)
        if switch_on:
            self._share_to_edges(np.flatnonzero(self._started))
            self._per_edge = True
            self._kernel = (
                functools.partial(threads.run_threaded, kn.for_model(kn.slot_parallel_edges, self._params.model))
                if self.parallel
                else kn.for_model(kn.slot_serial_edges, self._params.model)
            )
        self._k_channel_tuples()

    def _share_to_edges(self, idx: np.ndarray) -> None:
        """Episodes idx take per-edge estimates equal to the shared ones (each edge: its sender's estimate), as a
        perfect channel would have left them; their queues empty, every neighbour holding the latest message."""
        for b in idx.tolist():
            M = int(self.graphs.nbr_ptr[b, -1])
            senders = self.graphs.nbr_idx[b, :M]
            self._XE[b, :M] = self.X[b, senders]
            self._thm_e[b, :M] = self.theta_msg[b, senders]
            self._version[b] = 0  # every neighbour of j holds j's one estimate
            self._ch_latest[b] = self.last_broadcast[b]
            self._ch_holds_latest[b] = True

    def _k_channel_tuples(self) -> None:
        """The kernel's and the router's argument tuples of the channel's arrays (rebuilt when they are)."""
        self._k_edges = tuple(
            Edges(
                X=self._XE,
                theta_msg=self._thm_e,
                arrive=self._arrive,
                content=self._content,
                version=self._version,
                rows=self._edge_rows,
            )
        )
        self._k_law = tuple(ch.ChannelLaw(self._ch_kind, self._ch_loss, self._ch_delay, self._ch_cdf))
        self._k_chstate = tuple(getattr(self, "_ch_" + name) for name in ch.ChannelState._fields)
        self._k_scratch = tuple(self._scratch)
        self._bound = None  # the kernel's argument tuples were rebuilt (and the kernel may have changed)

    @property
    def edge_estimates(self) -> np.ndarray:
        """The per-edge estimates [B, M, 2n + p] (q̂_j^i, q̂̇_j^i, θ̂_j^i) of receiver i (CSR row) of sender j =
        ``graphs.nbr_idx[b, e]`` (D38); only with ``per_edge`` (a RuntimeError otherwise)."""
        if not self._per_edge:
            raise RuntimeError("the batch shares one estimate per agent (a perfect channel): read sim.q_hat")
        return self._XE[:, :, self._cols.estimate]

    @property
    def received(self) -> np.ndarray:
        """[B, M] bool: directed edge e (receiver i ← sender nbr_idx[b, e]) delivered a message in the last slot
        (all False on the shared path: read ``delivered``, every message reaches every neighbour)."""
        return self._arrive

    @property
    def lost(self) -> np.ndarray:
        """[B, M] bool: directed edge e lost the message its sender sent in the last slot."""
        return self._ch_lost

    def lost_deliveries(self) -> np.ndarray:
        """[B, N] int: how many of its neighbours lost each agent's message of the last slot."""
        out = np.zeros((self.B, self.N), dtype=np.int64)
        if self._per_edge:
            b, e = np.nonzero(self._ch_lost)
            np.add.at(out, (b, self.graphs.nbr_idx[b, e]), 1)
        return out

    @property
    def acked(self) -> np.ndarray:
        """[B, N]: the fraction of each agent's neighbours that hold its latest message, as it learns at its next
        decision (D40; 1 on the shared path, where every message is delivered at once)."""
        return self._ch_acked

    def _missions_arg(self, scenarios: object, idx: np.ndarray, episodes: object) -> tuple[list[Scenario], bool]:
        """reset's ``scenarios`` as one Scenario per reset episode, and whether they were listed one each."""
        k = idx.size
        if isinstance(scenarios, Scenario | str | Path):
            return [resolve_scenario(scenarios)] * k, False
        if not isinstance(scenarios, Sequence):
            raise ValueError(f"scenarios: got {type(scenarios).__name__}, expected a Scenario or one per episode")
        if len(scenarios) != k:
            raise ValueError(f"scenarios: got {len(scenarios)}, expected {k} (one per reset episode) or one Scenario")
        if episodes is not None and k > 1 and np.any(np.diff(np.asarray(episodes, dtype=np.int64)) <= 0):
            # seeds and scenarios follow the reset episodes in ascending order: refuse an order they would not
            raise ValueError(f"episodes: got {episodes!r}, expected increasing indices when scenarios lists one each")
        return [resolve_scenario(s) for s in scenarios], True

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        """Each episode's scenario [B]."""
        return tuple(self._scenarios)

    def _one(self, what: str, instead: str) -> Scenario:
        if self._uniform is _UNKNOWN:
            first = self._scenarios[0]
            self._uniform = first if all(sc is first or sc == first for sc in self._scenarios) else None
        if self._uniform is None:
            raise RuntimeError(f"the episodes hold different scenarios, so there is no one {what}: read sim.{instead}")
        return self._uniform

    @property
    def scenario(self) -> Scenario:
        """The scenario of every episode (RuntimeError when they differ: read ``scenarios``)."""
        return self._one("scenario", "scenarios")

    @property
    def episode_num_slots(self) -> np.ndarray:
        """T_b/Δt, each episode's number of slots [B] int64 (read only)."""
        v = self._num_slots.view()
        v.flags.writeable = False
        return v

    @property
    def num_slots(self) -> int:
        """T/Δt, the episodes' common number of slots (RuntimeError when horizons differ: ``episode_num_slots``)."""
        if self._num_slots.min() != self._num_slots.max():
            raise RuntimeError(
                "the episodes have different horizons, so there is no one num_slots: read sim.episode_num_slots"
            )
        return int(self._num_slots[0])

    @property
    def episode_offsets(self) -> np.ndarray:
        """Each episode's offsets p_i [B, N, n] (read only)."""
        v = self._offsets.view()
        v.flags.writeable = False
        return v

    @property
    def offsets(self) -> np.ndarray:
        """The offsets p_i [N, n] of the batch's scenario (RuntimeError when the episodes' scenarios differ)."""
        self._one("offsets", "episode_offsets")
        return self.episode_offsets[0]

    @property
    def graph(self) -> Graph:
        """The Graph of the batch's scenario (RuntimeError when the episodes' scenarios differ: ``graphs``)."""
        self._one("graph", "graphs.episode(b)")
        return self.graphs.episode(0)

    @property
    def alpha_M(self) -> np.ndarray:
        """α_M = max_i Σ_j k_ij of each episode's K [B] (D17)."""
        return self.graphs.alpha_M

    @property
    def bounds(self) -> list[Bound]:
        """Theorem 1's c₃, ξ of each episode's scenario (and why ξ is infinite when it is) [B]."""
        of: dict[int, Bound] = {}
        for sc in self._scenarios:
            if id(sc) not in of:
                of[id(sc)] = convergence_bound(sc)
        return [of[id(sc)] for sc in self._scenarios]

    @property
    def bound(self) -> Bound:
        """Theorem 1's c₃, ξ of the batch's scenario (RuntimeError when the episodes' differ: ``bounds``)."""
        return convergence_bound(self._one("bound", "bounds"))

    # -- views of the state ----------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Positions q [B, N, n]."""
        return self.X[:, :, self._cols.q]

    @property
    def qd(self) -> np.ndarray:
        """Velocities q̇ [B, N, n]."""
        return self.X[:, :, self._cols.qd]

    @property
    def theta_bar(self) -> np.ndarray:
        """θ̄ [B, N, p]."""
        return self.X[:, :, self._cols.theta_bar]

    @property
    def q_hat(self) -> np.ndarray:
        """q̂_i [B, N, n]: the estimate of agent i its neighbours (and i itself) hold; with per-edge estimates
        (a lossy or delayed channel, D38) agent i's self-estimate q̂_i^i only (theirs: ``edge_estimates``)."""
        return self.X[:, :, self._cols.q_hat]

    @property
    def qd_hat(self) -> np.ndarray:
        """q̂̇_i [B, N, n]."""
        return self.X[:, :, self._cols.qd_hat]

    @property
    def theta_hat(self) -> np.ndarray:
        """θ̂_i [B, N, p]."""
        return self.X[:, :, self._cols.theta_hat]

    @property
    def slot(self) -> int:
        """The common slot of the episodes (they move in lockstep unless reset one by one: see ``slots``)."""
        if self.slots.min() != self.slots.max():
            raise RuntimeError("the episodes are at different slots (partial resets): read sim.slots")
        return int(self.slots[0])

    @property
    def t(self) -> float:
        """Time of the next slot's start (= time of the latest outputs), common to the episodes."""
        return self.slot * self.dt

    @property
    def episode_done(self) -> np.ndarray:
        """[B] bool: the episode has reached its T (diverged episodes are flagged in ``diverged``)."""
        return self.slots >= self._num_slots

    @property
    def done(self) -> bool:
        """Every episode has reached its T."""
        if self._single:
            return self.slots.item(0) >= self._num_slots.item(0)
        return not np.count_nonzero(np.less(self.slots, self._num_slots, out=self._running))

    def estimation_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(e_i^i, ė_i^i) = (q̂_i − q_i, q̂̇_i − q̇_i), each [B, N, n]."""
        return self.q_hat - self.q, self.qd_hat - self.qd

    def leader_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """(q₁*, q̇₁*) of each episode's own reference (D36) at its current time, each [B, n]."""
        return reference_at(self._ref_mode, self._ref_params, self.slots * self.dt, self.q1s0)

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """(q_i*, q̇_i*) at the current time, each [B, N, n] (zeros and q1s0-based for formation only)."""
        q1s, q1sd = self.leader_reference()
        qs = agent_targets(q1s, self._offsets)
        qsd = np.broadcast_to(q1sd[:, None, :], qs.shape).copy()
        return qs, qsd

    # -- episode control -------------------------------------------------------------------------------
    def reset(
        self,
        seed: int | Sequence[int] | None = None,
        *,
        episodes: Sequence[int] | np.ndarray | None = None,
        scenarios: Scenario | str | Path | Sequence[Scenario | str | Path] | None = None,
        initial_positions: np.ndarray | None = None,
        initial_velocities: np.ndarray | None = None,
        dmax: float | np.ndarray | None = None,
    ) -> StepResult:
        """Start new episodes: draw θ̄(0), broadcast from every agent at t = 0 and integrate slot 0.

        Per-episode arguments follow the reset episodes in ascending order of their index.

        Args:
            seed: one int (the k-th reset episode gets seed + k), one int per reset episode, or None
                (fresh entropy).
            episodes: indices of the episodes to restart (default all); the others keep their state and
                clock (an autoresetting vector env restarts finished episodes this way).
            scenarios: the reset episodes' new missions: one Scenario for all, or one per reset episode, each
                agreeing with the batch in the fields it shares (:func:`check_same_system`; ScenarioError
                otherwise). Default: each episode restarts its own scenario.
            initial_positions / initial_velocities: optional [N, n] or [len(episodes), N, n] overriding the
                scenarios'.
            dmax: optional Dmax (scalar or one per reset episode) overriding the scenario's; agent i gets it
                times ``perturbation.levels[i]`` (1 by default).
        """
        N, n = self.N, self.n
        idx = self._arange if episodes is None else np.unique(np.asarray(episodes, dtype=np.int64))
        if idx.size == 0 or idx.min() < 0 or idx.max() >= self.B:
            raise ValueError(f"episodes: got {episodes!r}, expected indices in [0, {self.B})")
        k = idx.size
        seeds = episode_seeds(seed, k)
        if scenarios is not None:
            new, listed = self._missions_arg(scenarios, idx, episodes)
            self._install(idx, new, "scenarios", listed)
        # every episode (the default): basic slices, cheaper than the fancy index of each array (≈ 1 µs apiece)
        rows = slice(None) if episodes is None else idx
        q0 = self._q0[rows] if initial_positions is None else np.asarray(initial_positions, float)
        qd0 = self._qd0[rows] if initial_velocities is None else np.asarray(initial_velocities, float)
        for name, arr in (("initial_positions", q0), ("initial_velocities", qd0)):
            if arr.shape not in ((N, n), (k, N, n)) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: got shape {arr.shape}, expected finite [{N}, {n}] or [{k}, {N}, {n}]")
        if dmax is not None:
            dm = np.broadcast_to(np.asarray(dmax, dtype=np.float64), (k,))
            if not np.all(np.isfinite(dm)) or np.any(dm < 0):
                raise ValueError(f"dmax: got {dmax!r}, expected finite values >= 0")
        else:
            dm = self._scenario_dmax[rows]
        self.dmax[rows] = dm[:, None] * self._levels[rows]
        for b, s in zip(idx.tolist(), seeds, strict=True):
            self.seeds[b] = s
            self._rngs[b] = np.random.default_rng(s)
            self._d_keys[b] = disturbances.episode_key(s)
        X = self.X
        cols = self._cols
        X[rows] = 0.0
        X[rows, :, cols.q] = q0
        X[rows, :, cols.qd] = qd0
        X[rows, :, cols.theta_bar] = self._draw_theta_bar0(idx)
        # D7: q₁*(0) = q₁(0) in velocity mode
        self.q1s0[rows] = X[rows, 0, cols.q]
        self.diverged[rows] = False
        self.messages[rows] = 0
        self.last_broadcast[rows] = 0
        self.slots[rows] = 0
        self._d_pos[rows] = _CHUNK
        self._d_start[rows] = 0
        self._refill_in = 0  # the reset episodes refill at their first slot
        if self._per_edge:  # empty queues (slot 0 delivers every message and fills the per-edge estimates)
            self._ch_bad[rows] = False
            self._ch_pending[rows] = ch.NONE
            self._ch_last_arrival[rows] = ch.NONE
            self._ch_latest[rows] = ch.NONE
            self._ch_holds_latest[rows] = False
            self._ch_lost[rows] = False
            self._ch_acked[rows] = 1.0
        self._started[rows] = True
        self._all_started = episodes is None or bool(self._started.all())
        self._perturbed = bool(self.dmax.any())
        bc = np.zeros((self.B, N), dtype=np.bool_)
        bc[rows] = True
        active = np.zeros(self.B, dtype=np.bool_)
        active[rows] = True
        return self._advance(bc, active)

    def _draw_theta_bar0(self, idx: np.ndarray) -> np.ndarray:
        """θ̄_i(0) = θ_nominal ⊙ (1 + level·Ξ_i), Ξ iid ±1 from each episode's generator [len(idx), N, p],
        level its scenario's mismatch (no draw at level 0)."""
        theta = np.empty((idx.size, self.N, self.p))
        theta[...] = self.theta_nominal
        for b, e in enumerate(idx.tolist()):
            level = self._mismatch[e]
            if level == 0.0:
                continue
            rng = self._rngs[e]
            if self._system.model == "SS":
                # the paper's Ξ^M, Ξ^C, Ξ^D: three 3×3 matrices per agent, mapped onto the 16 parameters
                xi = rng.choice(_SIGNS, size=(self.N, 3, 3, 3))
                signs = xi[:, _HADAMARD[:, 0], _HADAMARD[:, 1], _HADAMARD[:, 2]]
            else:
                signs = rng.choice(_SIGNS, size=(self.N, self.p))
            theta[b] *= 1.0 + level * signs
        return theta

    def _refill_perturbations(self, active: np.ndarray) -> None:
        """Draw the next _CHUNK slots of d [_CHUNK, N, n] for the active episodes that used theirs up, in one
        counter-based ``fill`` (D30; iid is D6's U(−D_max/√3, D_max/√3)): a slot's value depends on the
        episode's seed, the agent and the slot only, so skipping or restarting others changes nothing and the
        chunk size changes no value."""
        pos = self._d_pos
        refill = np.flatnonzero(active & (pos >= _CHUNK))
        # all of them (B = 1, a batch in lockstep): filled in place through views, without gathering rows
        full = refill.size == self.B
        rows = slice(None) if full else refill
        state = self._d_state[rows]
        out = self._d if full else np.empty((refill.size, _CHUNK, self.N, self.n))
        disturbances.fill(
            self._process[rows],
            self._d_keys[rows],
            self._d_start[rows],
            self.dmax[rows],
            float(self.dt),
            self._process_params[rows],
            state,
            out,
        )
        if not full:
            self._d[refill] = out
            self._d_state[refill] = state
        self._d_start[rows] += _CHUNK
        pos[rows] = 0

    @property
    def last_perturbation(self) -> np.ndarray:
        """The d [B, N, n] of each episode's last slot (zeros without perturbation)."""
        if not self.dmax.any():
            return self._zero_dbuf[:, 0]
        return self._d[self._arange, np.maximum(self._d_pos - 1, 0)]

    def step(self, broadcast: np.ndarray, *, active: np.ndarray | None = None) -> StepResult:
        """Advance every running episode by one slot with the broadcast decisions ``broadcast`` [B, N].

        Episodes that reached T are left as they are (reset them); a diverged episode does not move and
        sends nothing. ``active`` [B] (bool, optional) steps only those episodes: the others are left
        exactly as they are, clock included (an autoresetting vector env holds its finished episodes so).
        """
        if not self._all_started:
            raise RuntimeError("call reset() before step()")
        # the checks are the few cheapest numpy calls: at B = 1 this method's Python is half of a slot
        if active is None and self._single:  # one clock, read as an int: np.less and count_nonzero cost ≈ 1 µs
            if self.slots.item(0) >= self._num_slots.item(0):
                raise RuntimeError("the episodes to step are over (each reached its T): reset() them")
            bc = broadcast  # the usual decisions (trigger()'s, a policy's) need no conversion: checked inline
            if type(bc) is not np.ndarray or bc.dtype is not _BOOL or bc.shape != self._shape:
                bc = self._checked(bc)
            return self._advance(bc, self._one_active)
        running = np.less(self.slots, self._num_slots)
        if active is not None:
            act = np.asarray(active)
            if act.shape != (self.B,) or act.dtype != np.bool_:
                raise ValueError(f"active: got shape {act.shape} and dtype {act.dtype}, expected [{self.B}] booleans")
            if not np.count_nonzero(act):
                raise ValueError("active: got no active episode, expected at least one episode to step")
            running &= act
        if not np.count_nonzero(running):
            raise RuntimeError("the episodes to step are over (each reached its T): reset() them")
        return self._advance(self._checked(broadcast), running)

    def _checked(self, broadcast: np.ndarray) -> np.ndarray:
        """``step``'s decisions [B, N] as booleans (the caller's array itself when it is one), or a ValueError."""
        bc = broadcast if type(broadcast) is np.ndarray else np.asarray(broadcast)
        if bc.shape != self._shape:
            raise ValueError(f"broadcast: got shape {bc.shape}, expected [{self.B}, {self.N}] booleans")
        if bc.dtype is not _BOOL and bc.dtype != np.bool_:
            if not np.all((bc == 0) | (bc == 1)):
                raise ValueError(f"broadcast: got values {np.unique(bc)[:5]}, expected 0/1 or booleans")
            bc = bc.astype(np.bool_)
        return bc

    def _advance(self, bc: np.ndarray, active: np.ndarray) -> StepResult:
        if self._perturbed:
            if self._refill_in <= 0:
                if (self._d_pos[active] >= _CHUNK).any():
                    self._refill_perturbations(active)
                # each slot moves an episode's cursor by one at most: none needs a refill before this many slots
                self._refill_in = _CHUNK - int(self._d_pos.max())
            self._refill_in -= 1
            perturbations = self._k_drawn
        else:
            perturbations = self._k_unperturbed
        if self._per_edge:
            self._route(bc, active)
        if not self._soa_slot(bc, active, perturbations):  # episodes innermost (D56), when the batch qualifies
            bound = self._bound
            if bound is not None and bound[0] is self._kernel and bound[1] is perturbations and bc.flags.carray:
                bound[2](self._k_episodes, bc, active, *bound[3])
            else:
                self._bind(bc, active, perturbations)
        # t from the clock of the latest episode, as a Python int (a numpy integer times a float costs ≈ 1.5 µs);
        # messages [B] sent per episode, a fresh array (the caller's): at B = 1 one count (np.add.reduce's cast of
        # the booleans costs ≈ 1.5 µs), the same int64 values
        if self._single:
            sent = np.array((np.count_nonzero(self.delivered),))  # numpy's default integer, as np.add.reduce's
            return StepResult(float(self.slots.item(0) * self.dt), self.P, self.eps0, sent, self.diverged)
        last = np.maximum.reduce(self.slots).item()
        return StepResult(float(last * self.dt), self.P, self.eps0, np.add.reduce(self.delivered, 1), self.diverged)

    def _soa_slot(self, bc: np.ndarray, active: np.ndarray, perturbations: tuple) -> bool:
        """Run the slot with the episodes innermost (D56; with per-edge estimates D60) if the batch qualifies: the
        DI, every episode active, none diverged, one clock, one graph (kernels_soa checks the last four); False:
        not run."""
        if self._per_edge:
            if self._soa_edges is None:
                return False
            if not self._soa_escratch or self._soa_escratch[2].shape[1] < self._XE.shape[1]:
                self._soa_escratch = tuple(soa.empty_edge_scratch(self._XE.shape[1]))
            tail = self._soa_tail()
            return self._soa_edges(
                self._k_episodes, bc, active, perturbations, *tail, self._soa_escratch, self._k_edges
            )
        if self._soa is None:
            return False
        return self._soa(self._k_episodes, bc, active, perturbations, *self._soa_tail())

    def _soa_tail(self) -> tuple:
        """The SoA slot's arguments after the perturbations, one tuple built once and again only when the graphs'
        tuple is rebuilt (a wider graph: _install, copy_episodes); the others are never rebound."""
        tail = self._soa_kept
        if tail is None or tail[1] is not self._k_graphs:
            tail = self._soa_kept = (
                self._k_missions,
                self._k_graphs,
                self._k_params,
                self._soa_scratch,
                self._k_outputs,
            )
        return tail

    def _bind(self, bc: np.ndarray, active: np.ndarray, perturbations: tuple) -> None:
        """Run the slot through numba's dispatcher (which compiles on first use) and keep the compiled function
        of these argument types in ``_bound``: numba's dispatcher re-derives the types of the nine arguments,
        about 60 arrays, at every call (≈ 2 µs, a tenth of a B = 1 slot). ``_bound`` holds the kernel and the
        tuples it was found for; every rebuild of a tuple or of the kernel sets it to None, and a call whose own
        arrays (``bc``, ``active``) could type differently (not C-contiguous, aligned and writable) goes through
        the dispatcher again."""
        kernel = self._kernel
        tail = (
            perturbations,
            self._k_missions,
            self._k_graphs,
            self._k_params,
            self._k_scratch,
            self._k_outputs,
            *((self._k_edges,) if self._per_edge else ()),  # the *_edges entry points take the Edges last
        )
        args = (self._k_episodes, bc, active, *tail)
        self._bound = None
        overloads = getattr(kernel, "overloads", None)  # a numba dispatcher (the threaded kernel is a partial)
        if overloads is None or not (bc.flags.carray and active.flags.carray):
            kernel(*args)
            return
        # the types once: a family comparison builds a simulator per batch (714 for 20 draws), and typing the
        # ~60 arrays is most of a bind; the dispatcher (which types them again) runs only to compile
        sig = tuple(kernel.typeof_pyval(a) for a in args)
        compiled = overloads.get(sig)
        if compiled is None:
            kernel(*args)
            compiled = overloads.get(sig)
        else:
            compiled.entry_point(*args)
        if compiled is not None:
            self._bound = (kernel, perturbations, compiled.entry_point, tail)

    def _route(self, bc: np.ndarray, active: np.ndarray) -> None:
        """Per-edge estimates (D38): the channel routes the slot's messages (D37) before the kernel runs. The
        compiled function of these argument types is found once (as _bind does for the kernel; D61): the
        dispatcher's typing of its ~20 arrays was half of the router's time at B = 1."""
        args = (
            self._d_keys,
            self.slots,
            active,
            bc,
            self.X,
            self._msg_width,
            self.graphs.nbr_ptr,
            self.graphs.nbr_idx,
            self._k_law,
            self._k_chstate,
            self._arrive,
            self._content,
            self._version,
        )
        bound = getattr(self, "_route_bound", None)  # (the channel's state tuple it was found for, entry point)
        if bound is not None and bound[0] is self._k_chstate and bc.flags.carray and active.flags.carray:
            bound[1](*args)
            return
        ch.route(*args)
        compiled = ch.route.overloads.get(tuple(ch.route.typeof_pyval(a) for a in args))
        self._route_bound = (self._k_chstate, compiled.entry_point) if compiled is not None else None

    # -- branching: a lookahead from the episodes' current state ----------------------------------------
    #: Every array whose rows are the episodes' state, mission or outputs ([B, …]): what copy_episodes copies.
    #: Per-episode state added to the simulator must be listed here (tests/test_copy_episodes.py checks that
    #: every [B, …] array attribute is listed or in _NOT_EPISODE_STATE).
    _EPISODE_ARRAYS = (
        "X", "theta_msg", "q1s0", "slots", "messages", "last_broadcast", "diverged", "delivered",
        "P", "eps0", "gbar", "sbar", "sides", "_ctc",
        "_q0", "_qd0", "_offsets", "_theta_true", "_num_slots", "_mismatch", "_scenario_dmax", "dmax",
        "_levels", "_process", "_process_params", "_ref_params",
        "_d", "_d_pos", "_d_keys", "_d_start", "_d_state", "_started",
        "_ch_kind", "_ch_loss", "_ch_delay", "_ch_cdf", "_XE", "_thm_e", "_arrive", "_content", "_version",
        "_ch_bad", "_ch_history", "_ch_pending", "_ch_last_arrival", "_ch_latest", "_ch_holds_latest", "_ch_lost",
        "_ch_acked",
    )  # fmt: skip
    #: [B, …] arrays that are not an episode's state: constants and scratch.
    _NOT_EPISODE_STATE = ("_arange", "_zero_dbuf", "_d_pos_zero", "_edge_rows", "_running")
    #: The channel's arrays, sized by the batch's graphs and delays: copied into their leading block.
    _CHANNEL_FILL = {"_ch_cdf": 1.0, "_ch_pending": -1, "_ch_last_arrival": -1}

    def copy_episodes(
        self, dst: Sequence[int] | np.ndarray, source: BatchSimulator, src: Sequence[int] | np.ndarray
    ) -> None:
        """Episodes ``dst`` [k] become exact copies of ``source``'s episodes ``src`` [k] — state, clock, mission,
        seed, perturbation stream and outputs — so that stepping them with the same decisions gives the same
        bits as stepping the originals. ``source`` may be this simulator; it must run the same system
        (:func:`check_same_system`). A lookahead (a teacher that tries "broadcast now" against "not now")
        branches the running episodes into a second simulator this way."""
        dst = np.asarray(dst, dtype=np.int64).reshape(-1)
        src = np.asarray(src, dtype=np.int64).reshape(-1)
        if dst.size != src.size:
            raise ValueError(f"dst: got {dst.size} episodes, expected one per src episode ({src.size})")
        for name, idx, B in (("dst", dst, self.B), ("src", src, source.B)):
            if idx.size and (idx.min() < 0 or idx.max() >= B):
                raise ValueError(f"{name}: got {idx.tolist()[:8]}, expected episode indices in [0, {B})")
        if source is not self:
            check_same_system(self._system, source._system, "source")
        if not source._started[src].all():
            raise RuntimeError("src: an episode to copy was never reset")
        graphs = self.graphs.put(dst, Graphs(*(a[src] for a in source.graphs)))
        if graphs is not self.graphs:
            self.graphs = graphs
            self._k_graphs = tuple(graphs)
            self._bound = None
        self._fit_channel(at_least=source)
        if source._ch_cdf.shape[1] > self._ch_cdf.shape[1]:
            self._ch_cdf = _grown(self._ch_cdf, (self.B, source._ch_cdf.shape[1]), 1.0)
            self._k_channel_tuples()
        for name in self._EPISODE_ARRAYS:
            mine, theirs = getattr(self, name), getattr(source, name)
            if mine.shape[1:] == theirs.shape[1:]:
                mine[dst] = theirs[src]
                continue
            block = tuple(slice(0, k) for k in theirs.shape[1:])  # a narrower batch's channel array (_fit_channel)
            for d, s_ in zip(dst.tolist(), src.tolist(), strict=True):
                mine[d] = self._CHANNEL_FILL.get(name, 0)
                mine[d][block] = theirs[s_]
        if self._per_edge and not source._per_edge:
            self._share_to_edges(dst)
        for d, s in zip(dst.tolist(), src.tolist(), strict=True):
            self._scenarios[d] = source._scenarios[s]
            self.seeds[d] = source.seeds[s]
            self._rngs[d] = None if source._rngs[s] is None else copy.deepcopy(source._rngs[s])
        self._uniform = _UNKNOWN
        self._all_started = bool(self._started.all())
        self._perturbed = bool(self.dmax.any())
        self._refill_in = 0  # the copied episodes' perturbation cursors are the source's

    # -- Theorem 1 -------------------------------------------------------------------------------------
    def trigger(self, eta: np.ndarray | float | None = None) -> np.ndarray:
        """Theorem 1's decision [B, N] for the slot starting now, from the sides at the current time.

        ``eta`` (scalar or [B, N]) replaces the scenario's η in condition (1).
        """
        if eta is None:
            return self._ctc.copy()  # computed by the kernel at the end of the slot
        shift = np.asarray(eta, dtype=np.float64) - self._system.trigger.eta
        return trigger_condition(self.sides, shift) & ~self.diverged[:, None]

    def observe_now(self) -> None:
        """Recompute P, ‖ε₀‖, ḡ, s̄ and the sides at the current time from X (after editing X by hand)."""
        args = (
            self._k_episodes,
            self.slots * self.dt,
            self._k_missions,
            self._k_graphs,
            self._k_params,
            self._k_scratch,
            self._k_outputs,
        )
        if self._per_edge:
            kn.for_model(kn.observe_edges, self._params.model)(*args, self._k_edges)
        else:
            kn.for_model(kn.observe, self._params.model)(*args)
        self._ctc[:] = trigger_condition(self.sides) & ~self.diverged[:, None]


def _grown(a: np.ndarray, shape: tuple[int, ...], fill: object) -> np.ndarray:
    """``a`` in the leading block of a new array of ``shape`` (each axis at least a's), the rest ``fill``."""
    if a.shape == shape:
        return a
    out = np.full(shape, fill, dtype=a.dtype)
    out[tuple(slice(0, k) for k in a.shape)] = a
    return out
