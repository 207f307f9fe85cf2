"""The local view: what agent i itself can compute in the paper's distributed setting.

One place that the environments, the baselines and exported learned policies all read. Vectors are
padded to 3 components (the DI's third is 0) so that one layout — and one policy — serves both models.

The fields, their widths and positions are :data:`FIELDS` and :data:`SLICES`, and what each means is
:data:`MEANINGS`: the one table, which docs/ENVIRONMENT.md shows (rendered by
``etc_marl.envs.fields.observation_table``, and checked against it by ``tests/test_docs_observation.py``).

Layout 2 (D40) is layout 1 with :data:`ACK_FIELDS` appended — ``acked``, what the agent learns of its last
message over a channel with acknowledgements (``channel.ack``) — and is what such a scenario observes; layout 1
(no channel acknowledgements, the default) is unchanged, so a layout-1 policy reads the first :data:`OBS_DIM`
entries of either.

Layout 3 (D64) is layout 1 with :data:`HISTORY_FIELDS` appended — what agent i knows of its neighbours' recent
messages (the slots since it last heard one, least and mean over its neighbours) and its degree — and is what a
policy trained with ``history`` observes: the policy chooses it, not the scenario, so a layout-1 policy reads the
first :data:`OBS_DIM` entries of a layout-3 view as before. Defined on a perfect channel without delay (there a
message of j reaches every neighbour in its slot, so i heard j exactly at j's last broadcast).

Nothing here comes from another agent's true state, and there is no episode clock (a trigger that
knows when the episode ends could game P(q,T); a real radio has no episode end).

Normalisation ``"symlog"`` maps each entry x to sign(x)·log(1 + |x|), so one policy can learn on both
the DI's and the ship's scales; it is odd and increasing, so the margins keep their sign and Theorem 1
can still be decided from the normalised observation exactly. ``"none"`` leaves the raw values.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit, prange

from etc_marl.core import layout as state_layout  # this module's own layout() is the observation's
from etc_marl.core import threads
from etc_marl.core.action_maps import inverse_symlog
from etc_marl.core.layout import LHS1, LHS2, RHS1, RHS2
from etc_marl.core.symlog import symlog_f32

# fmt: off
FIELDS: tuple[tuple[str, int], ...] = (
    ("e", 3), ("e_dot", 3), ("g_bar", 3), ("s_bar", 3), ("v_err", 3), ("eps", 3),
    ("lhs1", 1), ("rhs1", 1), ("lhs2", 1), ("rhs2", 1), ("margin1", 1), ("margin2", 1), ("since", 1),
)
# fmt: on
#: field name → meaning, in the order of FIELDS (paper notation; vectors padded to 3 components).
MEANINGS: dict[str, str] = {
    "e": "e_i^i = q̂_i − q_i, own estimation error (eq. 28)",
    "e_dot": "ė_i^i = q̂̇_i − q̇_i",
    "g_bar": "ḡ_i (eq. 14)",
    "s_bar": "s̄_i (eq. 17)",
    "v_err": "q̇_i − q̇_i*",
    "eps": "ε_i = q_i − q_i* (0 without a reference)",
    "lhs1": "k_s s̄ᵀs̄ + k_p k_g ḡᵀḡ + η, left side of Theorem 1's condition (1)",
    "rhs1": "right side of condition (1)",
    "lhs2": "‖q̇_i‖, left side of condition (2)",
    "rhs2": "‖q̂̇_i‖ + η₂, right side of condition (2)",
    "margin1": "rhs1 − lhs1: condition (1) holds iff ≥ 0",
    "margin2": "lhs2 − rhs2: condition (2) holds iff ≥ 0",
    "since": "slots since the agent's last broadcast (0 right after one)",
}
SLICES: dict[str, slice] = {}
_o = 0
for _name, _w in FIELDS:
    SLICES[_name] = slice(_o, _o + _w)
    _o += _w
OBS_DIM: int = _o
NORMALIZATIONS = ("symlog", "none")
#: Layout version written into exported policies: a policy trained on another layout is refused.
LAYOUT_VERSION = 1
#: Layout 2 (D40): the fields appended to layout 1 when the scenario's channel acknowledges messages.
ACK_FIELDS: tuple[tuple[str, int], ...] = (("acked", 1),)
ACK_MEANINGS: dict[str, str] = {
    "acked": "fraction of the agent's neighbours holding its latest message, learnt one slot after delivery (D40)",
}
ACK_LAYOUT_VERSION = 2
OBS_DIM_ACK: int = OBS_DIM + sum(w for _, w in ACK_FIELDS)
_ACKED = OBS_DIM
#: Layout 3 (D64): the fields appended to layout 1 when the policy asks for agent i's history (``history``).
HISTORY_FIELDS: tuple[tuple[str, int], ...] = (("heard_min", 1), ("heard_mean", 1), ("degree", 1))
HISTORY_MEANINGS: dict[str, str] = {
    "heard_min": "slots since the agent last received a message from any neighbour (0: one arrived this slot)",
    "heard_mean": "mean over its neighbours j of the slots since it last received j's message",
    "degree": "the number of its neighbours (its degree in the graph of K)",
}
HISTORY_LAYOUT_VERSION = 3
OBS_DIM_HISTORY: int = OBS_DIM + sum(w for _, w in HISTORY_FIELDS)
_HEARD_MIN = OBS_DIM
# first index of each field, as plain ints (compile-time constants in the numba pass below)
_E, _E_DOT, _G_BAR, _S_BAR, _V_ERR, _EPS = (SLICES[k].start for k in ("e", "e_dot", "g_bar", "s_bar", "v_err", "eps"))
_LHS1, _RHS1, _LHS2, _RHS2 = (SLICES[k].start for k in ("lhs1", "rhs1", "lhs2", "rhs2"))
_MARGIN1, _MARGIN2, _SINCE = (SLICES[k].start for k in ("margin1", "margin2", "since"))


def layout(ack: bool = False, history: bool = False) -> dict:
    """The layout as plain data (for sidecars and docs): field → [start, stop]; layout 2 with ``ack`` (D40),
    layout 3 with ``history`` (D64)."""
    _check_history(ack, history)
    fields = {k: [s.start, s.stop] for k, s in SLICES.items()}
    if history:
        o = OBS_DIM
        for name, w in HISTORY_FIELDS:
            fields[name] = [o, o + w]
            o += w
        return {"version": HISTORY_LAYOUT_VERSION, "dim": OBS_DIM_HISTORY, "fields": fields}
    if not ack:
        return {"version": LAYOUT_VERSION, "dim": OBS_DIM, "fields": fields}
    o = OBS_DIM
    for name, w in ACK_FIELDS:
        fields[name] = [o, o + w]
        o += w
    return {"version": ACK_LAYOUT_VERSION, "dim": OBS_DIM_ACK, "fields": fields}


def obs_dim(ack: bool = False, history: bool = False) -> int:
    """The width of an agent's view: OBS_DIM, OBS_DIM_ACK over a channel with acknowledgements, OBS_DIM_HISTORY
    with the history fields (layout 3, D64)."""
    _check_history(ack, history)
    if history:
        return OBS_DIM_HISTORY
    return OBS_DIM_ACK if ack else OBS_DIM


def _check_history(ack: bool, history: bool) -> None:
    if history and ack:
        raise ValueError(
            "history: got True over a channel with acknowledgements (channel.ack = true), expected a channel "
            "without them: layout 3 (D64) appends its fields to layout 1 only"
        )


def check_history(sim) -> None:
    """Refuse the history fields (layout 3, D64) on a batch whose channel loses or delays messages: there what
    agent i received is not its neighbours' last broadcast, which is what the fields are computed from."""
    for sc in sim.scenarios:
        ch = sc.channel
        if ch.kind != "perfect" or ch.delay != 0 or ch.delay_probs is not None:
            raise ValueError(
                f"history: scenario {sc.name!r} has channel kind {ch.kind!r}, delay {ch.delay}, delay_probs "
                f"{ch.delay_probs}, expected a perfect channel without delay (layout 3, D64)"
            )
    _check_history(bool(getattr(sim, "ack", False)), True)


def check_normalization(value: str) -> str:
    if value not in NORMALIZATIONS:
        raise ValueError(f"obs_normalization: got {value!r}, expected one of {NORMALIZATIONS}")
    return value


#: episodes per block of the fill: their entries go through symlog_f32 together (≈ 100 KB of scratch at N = 6)
FILL_BLOCK = 16


@njit(cache=True, nogil=True)
def _fill_block(b0, b1, X, gbar, sbar, sides, slots, last_bc, qs, qsd, n, p, symlog_on, out, raw, scratch, vals):
    """Episodes b0 … b1 − 1 of :func:`local_observations`: their raw entries into ``raw`` [(b1 − b0)·N·OBS_DIM]
    float64, then the symlog to float32 of them all at once (:func:`etc_marl.core.symlog.symlog_f32`, D74: the
    library's log1p's float32, entry for entry) into ``vals``, then into ``out``. scratch: [4, ≥ len(raw)]."""
    N = X.shape[1]
    D = OBS_DIM
    Q = state_layout.q(n, p)
    QD = state_layout.qd(n, p)
    QH = state_layout.q_hat(n, p)
    QHD = state_layout.qd_hat(n, p)
    K = (b1 - b0) * N * D
    for j in range(K):
        raw[j] = 0.0
    for b in range(b0, b1):
        for i in range(N):
            r = ((b - b0) * N + i) * D
            for k in range(n):
                raw[r + _E + k] = X[b, i, QH + k] - X[b, i, Q + k]  # e_i^i = q̂_i − q_i
                raw[r + _E_DOT + k] = X[b, i, QHD + k] - X[b, i, QD + k]  # ė_i^i = q̂̇_i − q̇_i
                raw[r + _G_BAR + k] = gbar[b, i, k]
                raw[r + _S_BAR + k] = sbar[b, i, k]
                raw[r + _V_ERR + k] = X[b, i, QD + k] - qsd[b, k]  # q̇_i − q̇_i*
                raw[r + _EPS + k] = X[b, i, Q + k] - qs[b, i, k]  # ε_i = q_i − q_i*
            raw[r + _LHS1] = sides[b, i, LHS1]
            raw[r + _RHS1] = sides[b, i, RHS1]
            raw[r + _LHS2] = sides[b, i, LHS2]
            raw[r + _RHS2] = sides[b, i, RHS2]
            raw[r + _MARGIN1] = sides[b, i, RHS1] - sides[b, i, LHS1]
            raw[r + _MARGIN2] = sides[b, i, LHS2] - sides[b, i, RHS2]
            raw[r + _SINCE] = slots[b] - 1 - last_bc[b, i]  # slots since the last broadcast (0 right after one)
    if symlog_on:
        symlog_f32(raw[:K], scratch, vals[:K])
    else:
        for j in range(K):
            vals[j] = np.float32(raw[j])
    for b in range(b0, b1):
        for i in range(N):
            r = ((b - b0) * N + i) * D
            for k in range(D):
                v = vals[r + k]
                # a negative margin too small for float32 would become −0.0, which compares ≥ 0: keep it
                # negative so that Theorem 1 decided from the observation is exactly the simulator's decision
                if (k == _MARGIN1 or k == _MARGIN2) and raw[r + k] < 0.0 and v == 0.0:
                    v = np.float32(-1e-45)
                out[b, i, k] = v


@njit(cache=True, nogil=True)
def _fill(X, gbar, sbar, sides, slots, last_bc, qs, qsd, n, p, symlog_on, out):
    """The compiled body of :func:`local_observations`; blocks of :data:`FILL_BLOCK` episodes one after the
    other."""
    B, N = X.shape[0], X.shape[1]
    K = min(B, FILL_BLOCK) * N * OBS_DIM
    raw = np.empty(K)
    scratch = np.empty((4, K))
    vals = np.empty(K, dtype=np.float32)
    for b0 in range(0, B, FILL_BLOCK):
        b1 = min(B, b0 + FILL_BLOCK)
        _fill_block(b0, b1, X, gbar, sbar, sides, slots, last_bc, qs, qsd, n, p, symlog_on, out, raw, scratch, vals)


@njit(cache=True, parallel=True)
def _fill_parallel(X, gbar, sbar, sides, slots, last_bc, qs, qsd, n, p, symlog_on, out):
    """As :func:`_fill`, the blocks spread over threads (large batches), each with scratch of its own."""
    B, N = X.shape[0], X.shape[1]
    K = FILL_BLOCK * N * OBS_DIM
    for c in prange((B + FILL_BLOCK - 1) // FILL_BLOCK):
        b0 = c * FILL_BLOCK
        b1 = min(B, b0 + FILL_BLOCK)
        raw = np.empty(K)
        scratch = np.empty((4, K))
        vals = np.empty(K, dtype=np.float32)
        _fill_block(b0, b1, X, gbar, sbar, sides, slots, last_bc, qs, qsd, n, p, symlog_on, out, raw, scratch, vals)


def threaded_fill(sim) -> bool:
    """Whether the observation of ``sim`` is filled on numba's threads: a batch large enough for them
    (:func:`etc_marl.core.threads.use_threaded`) whose simulator itself runs threaded. A simulator made serial
    (``parallel=False``) keeps its fill serial too, so that several may run at once in Python threads (D73): a
    threaded fill entered from two threads at once is what numba's workqueue layer aborts on."""
    return bool(getattr(sim, "parallel", True)) and threads.use_threaded(sim.B)


@njit(cache=True, nogil=True)
def _fill_history(slots, last_bc, nbr_ptr, nbr_idx, symlog_on, out):
    """Layout 3's fields (D64) into out[:, :, OBS_DIM:OBS_DIM_HISTORY] from each episode's CSR neighbour lists.

    On a perfect channel without delay agent i receives j's message in the slot j sends it, so the slots since
    i heard j are j's ``since`` (slots − 1 − last broadcast): what i itself counts, no other agent's state."""
    B, N = last_bc.shape
    for b in range(B):
        for i in range(N):
            lo = nbr_ptr[b, i]
            hi = nbr_ptr[b, i + 1]
            deg = hi - lo
            least = 0.0
            mean = 0.0
            if deg > 0:
                least = np.inf
                for e in range(lo, hi):
                    s = float(slots[b] - 1 - last_bc[b, nbr_idx[b, e]])
                    least = min(least, s)
                    mean += s
                mean /= deg
            vals = (least, mean, float(deg))
            for k in range(3):
                x = vals[k]
                if symlog_on:
                    x = np.log1p(x) if x >= 0.0 else -np.log1p(-x)
                out[b, i, _HEARD_MIN + k] = np.float32(x)


def history_observations(sim, normalization: str, out: np.ndarray) -> np.ndarray:
    """Write layout 3's fields (D64) of BatchSimulator ``sim`` into ``out`` [B, N, OBS_DIM_HISTORY] (the layout-1
    entries are left as they are); returns ``out``."""
    g = sim.graphs
    _fill_history(sim.slots, sim.last_broadcast, g.nbr_ptr, g.nbr_idx, normalization == "symlog", out)
    return out


def local_observations(
    sim, normalization: str = "symlog", out: np.ndarray | None = None, history: bool = False
) -> np.ndarray:
    """Every agent's local view [B, N, OBS_DIM] (float32) from a BatchSimulator at its current time
    ([B, N, OBS_DIM_ACK], layout 2, when its channel acknowledges messages: ``sim.ack``; [B, N, OBS_DIM_HISTORY],
    layout 3, with ``history``: D64)."""
    ack = bool(getattr(sim, "ack", False))
    if history:
        check_history(sim)
    if out is None:
        out = np.empty((sim.B, sim.N, obs_dim(ack, history)), dtype=np.float32)
    # whether there is a reference is shared by a batch's episodes (D32, D36); sim.reference() is each one's own
    if sim.scenarios[0].reference is None:
        qs = sim.q  # ε_i is reported as 0 without a reference: q itself stands for q_i*
        qsd = np.zeros((sim.B, sim.n))
    else:
        qs, qsd_full = sim.reference()
        qsd = qsd_full[:, 0]
    fill = functools.partial(threads.run_threaded, _fill_parallel) if threaded_fill(sim) else _fill
    fill(
        sim.X,
        sim.gbar,
        sim.sbar,
        sim.sides,
        sim.slots,
        sim.last_broadcast,
        qs,
        qsd,
        sim.n,
        sim.p,
        normalization == "symlog",
        out,
    )
    if ack:  # what each sender has learnt of its last message (D40), in [0, 1]
        acked = sim.acked
        out[:, :, _ACKED] = np.log1p(acked) if normalization == "symlog" else acked
    if history:
        history_observations(sim, normalization, out)
    return out


class Observer:
    """:func:`local_observations` of one BatchSimulator, called every slot: ``observe()`` → [B, N, D] float32, the
    same values (a fresh array each call, or ``out``).

    What does not change between slots is gathered once: the simulator's arrays (it updates them in place and
    never rebinds them), its batch-wide layout (``ack``, n, p; whether there is a reference, D32) and, without a
    reference, q standing for q_i* and the zero q̇_i*. The serial fill is then called through its compiled function
    for these argument types, found at the first call: numba's dispatcher re-derives the types of the twelve
    arguments at every call, which on a small batch costs as much as the fill. An ``out`` that could type
    differently (not C-contiguous, aligned and writable), a reference (its targets are new arrays each slot) or a
    batch large enough for the threaded fill go through the dispatcher.
    """

    def __init__(self, sim, normalization: str = "symlog", history: bool = False):
        self.sim = sim
        self.ack = bool(getattr(sim, "ack", False))
        self.history = bool(history)  # layout 3's fields appended (D64), after the fill below
        if self.history:
            check_history(sim)
        self.shape = (sim.B, sim.N, obs_dim(self.ack, self.history))
        self.normalization = check_normalization(normalization)
        self.symlog = normalization == "symlog"
        self.tracking = sim.scenarios[0].reference is not None  # shared by a batch's episodes (D32, D36)
        self._head = (sim.X, sim.gbar, sim.sbar, sim.sides, sim.slots, sim.last_broadcast)
        # without a reference ε_i is reported as 0: q itself stands for q_i* (a view of X, as X never moves)
        self._free = None if self.tracking else (sim.q, np.zeros((sim.B, sim.n)))
        self._entry = None  # the compiled serial fill of the no-reference arguments (bound at the first call)
        # with it, every argument but ``out`` when nothing follows the fill (no acknowledgements): a slot loop's call
        # into a fresh array then only allocates and calls (2.6 µs of a 21 µs call at B = 3, N = 7, 2026-12-22)
        self._bound: tuple | None = None

    def __call__(self, out: np.ndarray | None = None) -> np.ndarray:
        sim = self.sim
        if out is None and self._bound is not None and not threaded_fill(sim):
            out = np.empty(self.shape, dtype=np.float32)
            self._entry(*self._bound, out)
            return out
        if out is None:
            out = np.empty(self.shape, dtype=np.float32)
        if self.tracking:
            qs, qsd_full = sim.reference()
            targets = (qs, qsd_full[:, 0])
        else:
            targets = self._free
        tail = (*targets, sim.n, sim.p, self.symlog, out)
        if threaded_fill(sim):
            threads.run_threaded(_fill_parallel, *self._head, *tail)
        elif self._entry is not None and out.flags.carray:
            self._entry(*self._head, *tail)
        else:
            args = (*self._head, *tail)
            _fill(*args)
            if not self.tracking and out.flags.carray:
                compiled = _fill.overloads.get(tuple(_fill.typeof_pyval(a) for a in args))
                self._entry = None if compiled is None else compiled.entry_point
                # (nor the history fields, layout 3, D64: they are filled after the layout-1 fill)
                if self._entry is not None and not self.ack and not self.history:
                    self._bound = args[:-1]
        if self.ack:  # what each sender has learnt of its last message (D40), in [0, 1]
            acked = sim.acked
            out[:, :, _ACKED] = np.log1p(acked) if self.symlog else acked
        if self.history:
            history_observations(sim, self.normalization, out)
        return out


def trigger_from_observation(
    obs: np.ndarray, eta_shift: np.ndarray | float = 0.0, normalization: str = "symlog"
) -> np.ndarray:
    """Theorem 1's decision from observations [..., OBS_DIM] → bool [...].

    ``eta_shift`` (raw units, η' − η) moves condition (1)'s threshold; with a shift the margin is first
    mapped back to raw units.
    """
    m1 = obs[..., SLICES["margin1"].start].astype(np.float64)
    m2 = obs[..., SLICES["margin2"].start]
    if np.any(np.asarray(eta_shift) != 0.0):
        if normalization == "symlog":
            m1 = inverse_symlog(m1)
        m1 = m1 - eta_shift
    return (m1 >= 0.0) | (m2 >= 0.0)
