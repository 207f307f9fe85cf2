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
stages in the kernels module).
"""

from __future__ import annotations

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


# -- where agent i reads its estimate of a neighbour -------------------------------------------------------
def estimates(est, Xb):
    """The array holding agent i's estimates of its neighbours: ``est`` (the per-edge rows), or the episode's
    state Xb [N, S] when est is None (the shared estimates, eq. (35))."""
    return Xb if est is None else est


@overload(estimates, inline="always")
def _estimates(est, Xb):
    if _none(est):
        return lambda est, Xb: Xb
    return lambda est, Xb: est


def neighbour_row(rows, e, j):
    """The row of :func:`estimates` holding agent i's estimate of the neighbour j of its CSR entry e: j on
    the shared path (rows None), rows[e] over per-edge rows."""
    return j if rows is None else rows[e]


@overload(neighbour_row, inline="always")
def _neighbour_row(rows, e, j):
    if _none(rows):
        return lambda rows, e, j: j
    return lambda rows, e, j: rows[e]


# -- the slot's steps --------------------------------------------------------------------------------------
def deliver(edges, b, estages, canon, graph, QH, TH, p):
    """Reset the per-edge estimates the channel delivers to in this slot (Edges.arrive, Edges.content), keep
    x(t₀) of them in estages[X0], and set canon [M]: the first edge of the same sender that took the same
    message at the same slot (Edges.version), whose estimate this edge's therefore equals, bit for bit, all
    slot long — its rates are computed once and copied (:func:`rates`). Over a perfect channel, or wherever
    every neighbour received, that is one estimate per sender, as on the shared path."""


@overload(deliver, inline="always")
def _deliver(edges, b, estages, canon, graph, QH, TH, p):
    if _none(edges):
        return lambda edges, b, estages, canon, graph, QH, TH, p: None

    def impl(edges, b, estages, canon, graph, QH, TH, p):
        XE = edges.X[b]
        thm_e = edges.theta_msg[b]
        x0 = estages[_X0]
        S = XE.shape[1]
        nbr_idx = graph.nbr_idx
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            if edges.arrive[b, e]:
                for k in range(QH):
                    XE[e, QH + k] = edges.content[b, e, k]
                for k in range(p):
                    thm_e[e, k] = edges.content[b, e, TH + k]
            for k in range(QH, S):
                x0[e, k] = XE[e, k]
            c = e
            for f in range(e):
                if nbr_idx[f] == nbr_idx[e] and edges.version[b, f] == edges.version[b, e]:
                    c = f
                    break
            canon[e] = c

    return impl


def stage(edges, b, estages, canon, k):
    """(est, rows, rate_args) for the first right-hand side of an RK4 step: the per-edge estimates it reads
    (the current ones), the row each edge reads — its canonical edge's (canon, :func:`deliver`), the only rows
    the stages compute — and (estimates, θ̄ of their messages, estages[k], canon) for their rates;
    (None, None, None) on the shared path."""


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
    canonical edges only (the others' rows are never read: :func:`stage`); nothing on the shared path."""


@overload(rates, inline="always")
def _rates(rate_args, t, ref, agents, graph, prm, Y, model):
    if _none(rate_args):
        return lambda rate_args, t, ref, agents, graph, prm, Y, model: None
    return lambda rate_args, t, ref, agents, graph, prm, Y, model: _edge_rhs(
        rate_args, ref, agents, graph, prm, Y, model
    )


@njit(cache=True, _nrt=False)
def _edge_rhs(rate_args, ref, agents, graph, prm, Y, model):
    XE, thm_e, dXE, canon = rate_args
    N = agents.offsets.shape[0]
    n = n_dim(model, agents.offsets.shape[1])
    p = n_params(model, agents.theta_true.shape[1])
    QH = layout.q_hat(n, p)
    QHD = layout.qd_hat(n, p)
    q1s, qsd, qsdd = ref
    for i in range(N):
        for e in range(graph.nbr_ptr[i], graph.nbr_ptr[i + 1]):
            if canon[e] != e:  # the same estimate as edge canon[e] < e: its rates are the ones read (advance)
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
    agents' entry for entry (so a perfect channel gives the shared numbers bit for bit), computed for the
    canonical edges and copied to the others (each equals its canonical edge's, bit for bit: :func:`deliver`),
    so that every row of XE holds its estimate at the step's end."""


@overload(advance, inline="always")
def _advance(edges, b, estages, canon, graph, QH, h):
    if _none(edges):
        return lambda edges, b, estages, canon, graph, QH, h: None

    def impl(edges, b, estages, canon, graph, QH, h):
        XE = edges.X[b]
        k1, k2, k3, k4 = estages[2], estages[3], estages[4], estages[5]
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            f = canon[e]  # f ≤ e: done already when f < e
            if f == e:
                for c in range(QH, XE.shape[1]):
                    XE[e, c] += h / 6.0 * (k1[e, c] + 2.0 * k2[e, c] + 2.0 * k3[e, c] + k4[e, c])
            else:
                for c in range(QH, XE.shape[1]):
                    XE[e, c] = XE[f, c]

    return impl


def out_of_bound(edges, b, graph, QH, bound):
    """Whether a per-edge estimate is non-finite or beyond ``bound`` (False on the shared path)."""


@overload(out_of_bound, inline="always")
def _out_of_bound(edges, b, graph, QH, bound):
    if _none(edges):
        return lambda edges, b, graph, QH, bound: False

    def impl(edges, b, graph, QH, bound):
        XE = edges.X[b]
        bad = False
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            for c in range(QH, XE.shape[1]):
                if not (abs(XE[e, c]) <= bound):  # also catches NaN
                    bad = True
        return bad

    return impl


def restore(edges, b, estages, graph, QH):
    """Put the per-edge estimates back to x(t₀) (a diverged slot, D21); nothing on the shared path."""


@overload(restore, inline="always")
def _restore(edges, b, estages, graph, QH):
    if _none(edges):
        return lambda edges, b, estages, graph, QH: None

    def impl(edges, b, estages, graph, QH):
        XE = edges.X[b]
        x0 = estages[_X0]
        for e in range(graph.nbr_ptr[graph.nbr_ptr.shape[0] - 1]):
            for c in range(QH, XE.shape[1]):
                XE[e, c] = x0[e, c]

    return impl


def observed(edges, b):
    """(est, rows) for observing episode b: its per-edge estimates and their rows, or (None, None)."""


@overload(observed, inline="always")
def _observed(edges, b):
    if _none(edges):
        return lambda edges, b: (None, None)
    return lambda edges, b: (edges.X[b], edges.rows)
