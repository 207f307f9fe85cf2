"""The per-edge estimates' part of a slot (D38), and nothing on the shared path.

Over a lossy or delayed channel each receiver i keeps its own estimate of each neighbour j, one row per
directed edge (:class:`etc_marl.core.kernel_args.Edges`). The compiled slot (:mod:`etc_marl.core.kernels`)
is written once for both cases: it hands ``edges`` — an Edges, or None when every neighbour of j shares
one estimate of j (eq. (35)) — to the functions below, each of which has two implementations chosen when
numba compiles the slot for the type of ``edges`` (``numba.extending.overload``). With None they are
nothing at all, so the shared path compiles to what it was before channels existed, at its old speed; a
runtime test of a flag cost 4–11 % per agent-slot on the double integrator (measured).

Shapes: M rows of per-edge estimates (the CSR width of the episode's graph), S the state's columns; the
stages of the per-edge estimates are ``estages [6, M, S]`` (x(t₀), the trial state, k₁ … k₄, as the agents'
stages in the kernels module); ``canon [M + 1]`` (the thread's Scratch.edge_canon row) what each edge's estimate
is this slot (:func:`deliver`) and, at ``canon[M]``, how many estimates the edges compute themselves.

Within a slot an estimate is a function of its start (the estimate columns and the θ̄ of its message) alone, so
equal starts give equal estimates bit for bit all slot long. :func:`deliver` therefore sorts the edges: one that
starts the slot bit-equal to its sender's self-estimate q̂_j^j reads row j of the agents' own stages (``SELF``,
no work of its own: over a perfect channel every edge, so the slot's arithmetic is the shared path's), the
first edge of each other start computes it (canonical), the others read that edge's rows; every row of
``Edges.X`` is written once, at the end of the slot (:func:`finish`). The episodes-innermost slot
(:mod:`etc_marl.core.kernels_soa`, D60) takes messages and tests for SELF with the same :func:`take_arrival` and
:func:`holds_self`, and reads neighbours through :func:`neighbour`.
"""

from __future__ import annotations

import math

from numba import njit, types
from numba.extending import overload

from etc_marl.core import layout, vec3
from etc_marl.core.estimators import ACCURATE, accurate_estimator_rhs
from etc_marl.core.reference import agent_target3
from etc_marl.models import n_dim, n_params

# the stages, as kernels.X0 … K4
_X0, _XT = 0, 1


def _none(x) -> bool:
    return isinstance(x, types.NoneType | types.Omitted)


# what canon[e] holds for an edge that starts the slot equal to its sender's self-estimate (deliver)
SELF = -1


# -- where agent i reads its estimate of a neighbour -------------------------------------------------------
def neighbour(est, Xb, rows, e, j):
    """(array, row) holding agent i's estimate of the neighbour j of its CSR entry e: row j of the episode's
    state (or stage) Xb [N, S] on the shared path (est, rows None: eq. (35)) and for an edge whose estimate is
    its sender's self-estimate this slot (rows[e] = SELF, :func:`deliver`), else row rows[e] of the per-edge
    estimates est [M, S]."""
    if rows is None or rows[e] == SELF:
        return Xb, j
    return est, rows[e]


@overload(neighbour, inline="always")
def _neighbour(est, Xb, rows, e, j):
    if _none(rows):
        return lambda est, Xb, rows, e, j: (Xb, j)

    def impl(est, Xb, rows, e, j):
        r = rows[e]
        if r == SELF:
            return Xb, j
        return est, r

    return impl


@njit(cache=True, _nrt=False, inline="always")
def _same(a, b):
    """a and b are the same float64, bit for bit (−0.0 and 0.0 apart; a NaN equals nothing)."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


@njit(cache=True, _nrt=False)
def take_arrival(edges, b, e, QH, TH, p):
    """Edge e of episode b takes the message the channel delivers to it in this slot, if any (Edges.arrive): its
    estimate columns [QH, S) and the θ̄ of its message from Edges.content (eq. 22 on one edge)."""
    if edges.arrive[b, e]:
        XE = edges.X[b]
        thm_e = edges.theta_msg[b]
        for k in range(QH):
            XE[e, QH + k] = edges.content[b, e, k]
        for k in range(p):
            thm_e[e, k] = edges.content[b, e, TH + k]


@njit(cache=True, _nrt=False)
def holds_self(XE, thm_e, e, Xb, thm, j, QH, p):
    """Whether edge e's estimate (XE [M, S], thm_e [M, p]) is bit-equal to its sender j's self-estimate (Xb
    [N, S], thm [N, p]): the same start, hence the same estimate all slot long."""
    for k in range(QH, XE.shape[1]):
        if not _same(XE[e, k], Xb[j, k]):
            return False
    for k in range(p):
        if not _same(thm_e[e, k], thm[j, k]):
            return False
    return True


# -- the slot's steps --------------------------------------------------------------------------------------
def deliver(edges, b, Xb, thm, estages, canon, graph, QH, TH, p):
    """Reset the per-edge estimates the channel delivers to in this slot (Edges.arrive, Edges.content), then
    say in canon [M + 1] what each edge's estimate is this slot: SELF when it is bit-equal to its sender's
    self-estimate (Xb [N, S] and thm [N, p] after this slot's own resets: the same start, so the same slot); else
    the first edge of the same sender that took the same message at the same slot (Edges.version, hence the same
    estimate) — itself for the first, a canonical edge, whose x(t₀) is kept in estages[X0] and whose rates the
    stages compute (:func:`rates`). canon[M] counts the canonical edges. Over a perfect channel every edge is
    SELF; elsewhere an edge is SELF whenever it holds its sender's latest message, delivered without delay (or
    any message, under the constant estimator, when nothing has moved since)."""


@overload(deliver, inline="always")
def _deliver(edges, b, Xb, thm, estages, canon, graph, QH, TH, p):
    if _none(edges):
        return lambda edges, b, Xb, thm, estages, canon, graph, QH, TH, p: None

    def impl(edges, b, Xb, thm, estages, canon, graph, QH, TH, p):
        XE = edges.X[b]
        thm_e = edges.theta_msg[b]
        version = edges.version[b]
        x0 = estages[_X0]
        S = XE.shape[1]
        nbr_idx = graph.nbr_idx
        count = 0
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            take_arrival(edges, b, e, QH, TH, p)
            j = nbr_idx[e]
            if holds_self(XE, thm_e, e, Xb, thm, j, QH, p):
                canon[e] = SELF
                continue
            c = e
            for f in range(e):
                if canon[f] == f and nbr_idx[f] == j and version[f] == version[e]:
                    c = f
                    break
            canon[e] = c
            if c == e:
                count += 1
                for k in range(QH, S):
                    x0[e, k] = XE[e, k]
        canon[XE.shape[0]] = count

    return impl


def stage(edges, b, estages, canon, k):
    """(est, rows, rate_args) for the first right-hand side of an RK4 step: the per-edge estimates it reads
    (the current ones), the row each edge reads — its canonical edge's, or SELF (canon, :func:`deliver`); the
    canonical rows are the only ones the stages compute — and (estimates, θ̄ of their messages, estages[k],
    canon) for their rates; (None, None, None) on the shared path."""


@overload(stage, inline="always")
def _stage(edges, b, estages, canon, k):
    if _none(edges):
        return lambda edges, b, estages, canon, k: (None, None, None)
    return lambda edges, b, estages, canon, k: (
        edges.X[b],
        canon,
        (edges.X[b], edges.theta_msg[b], estages[k], canon),
    )


def trial_stage(edges, b, estages, canon, k):
    """As :func:`stage` for the other right-hand sides: they read the trial state estages[XT]."""


@overload(trial_stage, inline="always")
def _trial_stage(edges, b, estages, canon, k):
    if _none(edges):
        return lambda edges, b, estages, canon, k: (None, None, None)
    return lambda edges, b, estages, canon, k: (
        estages[_XT],
        canon,
        (estages[_XT], edges.theta_msg[b], estages[k], canon),
    )


def rates(rate_args, t, ref, agents, graph, prm, Y, model):
    """The per-edge estimates' rates into rate_args[2] [M, S] (receiver i's estimate of sender j runs the
    estimator j's self-estimate runs, on its own copy, from the θ̄ of the last message it received), for the
    canonical edges only (the others' rows are never read: :func:`stage`), not called at all when there are
    none (a SELF edge's rates are its sender's own, in the agents' stages); nothing on the shared path."""


@overload(rates, inline="always")
def _rates(rate_args, t, ref, agents, graph, prm, Y, model):
    if _none(rate_args):
        return lambda rate_args, t, ref, agents, graph, prm, Y, model: None

    def impl(rate_args, t, ref, agents, graph, prm, Y, model):
        canon = rate_args[3]
        if canon[canon.shape[0] - 1] > 0:
            _edge_rhs(rate_args, ref, agents, graph, prm, Y, model)

    return impl


@njit(cache=True, _nrt=False)
def _edge_rhs(rate_args, ref, agents, graph, prm, Y, model):
    XE, thm_e, dXE, canon = rate_args
    N = agents.offsets.shape[0]
    n = n_dim(model, agents.offsets.shape[1])
    p = n_params(model, agents.theta_true.shape[1])
    QH = layout.q_hat(n, p)
    QHD = layout.qd_hat(n, p)
    q1s, qsd, qsdd = ref
    for e in range(graph.nbr_ptr[N]):
        if canon[e] != e:  # SELF, or the same estimate as edge canon[e] < e: not read (stage)
            continue
        if prm.estimator == ACCURATE:
            qs = agent_target3(graph.nbr_idx[e], q1s, agents.offsets, n)  # the sender's q_j*
            qh = vec3.load(XE, e, QH, n)
            qhd = vec3.load(XE, e, QHD, n)
            vec3.store(dXE, e, QH, n, qhd)
            accurate_estimator_rhs(model, e, XE, n, p, thm_e, qh, qhd, qs, qsd, qsdd, prm, Y, dXE)
        else:  # constant estimator: held (D10)
            for k in range(QH, layout.state_size(n, p)):
                dXE[e, k] = 0.0


def trial(edges, b, estages, canon, graph, QH, h, k):
    """The per-edge trial state estages[XT] = XE + h·estages[k] (an RK4 stage) of the canonical edges (the rows
    :func:`stage` reads); nothing on the shared path."""


@overload(trial, inline="always")
def _trial(edges, b, estages, canon, graph, QH, h, k):
    if _none(edges):
        return lambda edges, b, estages, canon, graph, QH, h, k: None

    def impl(edges, b, estages, canon, graph, QH, h, k):
        if canon[canon.shape[0] - 1] == 0:
            return
        XE = edges.X[b]
        xt = estages[_XT]
        kk = estages[k]
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            if canon[e] == e:
                for c in range(QH, XE.shape[1]):
                    xt[e, c] = XE[e, c] + h * kk[e, c]

    return impl


def advance(edges, b, estages, canon, graph, QH, h):
    """XE += h/6 (k₁ + 2k₂ + 2k₃ + k₄), the RK4 step of the per-edge estimates, the same combination as the
    agents' entry for entry (so a perfect channel gives the shared numbers bit for bit), for the canonical
    edges; the others' rows of XE keep their start until :func:`finish`."""


@overload(advance, inline="always")
def _advance(edges, b, estages, canon, graph, QH, h):
    if _none(edges):
        return lambda edges, b, estages, canon, graph, QH, h: None

    def impl(edges, b, estages, canon, graph, QH, h):
        if canon[canon.shape[0] - 1] == 0:
            return
        XE = edges.X[b]
        k1, k2, k3, k4 = estages[2], estages[3], estages[4], estages[5]
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            if canon[e] == e:
                for c in range(QH, XE.shape[1]):
                    XE[e, c] += h / 6.0 * (k1[e, c] + 2.0 * k2[e, c] + 2.0 * k3[e, c] + k4[e, c])

    return impl


def out_of_bound(edges, b, canon, graph, QH, bound):
    """Whether a per-edge estimate is non-finite or beyond ``bound`` (False on the shared path): the canonical
    edges' (every other edge's estimate is one of theirs or a self-estimate, which the agents' test covers)."""


@overload(out_of_bound, inline="always")
def _out_of_bound(edges, b, canon, graph, QH, bound):
    if _none(edges):
        return lambda edges, b, canon, graph, QH, bound: False

    def impl(edges, b, canon, graph, QH, bound):
        XE = edges.X[b]
        bad = False
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            if canon[e] == e:
                for c in range(QH, XE.shape[1]):
                    if not (abs(XE[e, c]) <= bound):  # also catches NaN
                        bad = True
        return bad

    return impl


def restore(edges, b, estages, canon, graph, QH):
    """Put the per-edge estimates back to x(t₀) (a diverged slot, D21): the canonical edges' rows, the only ones
    the slot moved; nothing on the shared path."""


@overload(restore, inline="always")
def _restore(edges, b, estages, canon, graph, QH):
    if _none(edges):
        return lambda edges, b, estages, canon, graph, QH: None

    def impl(edges, b, estages, canon, graph, QH):
        XE = edges.X[b]
        x0 = estages[_X0]
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            if canon[e] == e:
                for c in range(QH, XE.shape[1]):
                    XE[e, c] = x0[e, c]

    return impl


def finish(edges, b, Xb, canon, graph, QH):
    """The slot's end, when it did not diverge: every edge's row of XE takes its estimate — its sender's
    self-estimate from Xb [N, S] (SELF) or its canonical edge's row; nothing on the shared path."""


@overload(finish, inline="always")
def _finish(edges, b, Xb, canon, graph, QH):
    if _none(edges):
        return lambda edges, b, Xb, canon, graph, QH: None

    def impl(edges, b, Xb, canon, graph, QH):
        XE = edges.X[b]
        nbr_idx = graph.nbr_idx
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            f = canon[e]
            if f == SELF:
                j = nbr_idx[e]
                for c in range(QH, XE.shape[1]):
                    XE[e, c] = Xb[j, c]
            elif f != e:
                for c in range(QH, XE.shape[1]):
                    XE[e, c] = XE[f, c]

    return impl


def observed(edges, b):
    """(est, rows) for observing episode b: its per-edge estimates and their rows, or (None, None)."""


@overload(observed, inline="always")
def _observed(edges, b):
    if _none(edges):
        return lambda edges, b: (None, None)
    return lambda edges, b: (edges.X[b], edges.rows)
