"""The hot path: one slot of B independent episodes, compiled with numba.

Composed from the per-agent formulas of :mod:`dynamics`, :mod:`formation`, :mod:`control`,
:mod:`estimators` and :mod:`triggering`, each written once like the paper (a loop over neighbours j).
Episodes are independent, so the slot runs ``prange`` over episodes (``slot_parallel``) or a plain loop
(``slot_serial``, cheaper for small B); the arithmetic of an episode is the same either way, which is what
makes a batch of B episodes equal B single episodes bit for bit.

Per-agent state ``X[B, N, S]`` (S = 4n + 2p), in this order::

    q [n] | q̇ [n] | θ̄ [p] | q̂ [n] | q̂̇ [n] | θ̂ [p]

where (q̂, q̂̇, θ̂) is the one estimate of agent i that all its neighbours hold (eq:synchronization estim).
Inside a slot (DESIGN "Conventions"): deliver the messages of ``broadcast[B, N]`` (reset the estimates),
integrate [t, t + Δt) with RK4 and ``substeps`` steps and the slot's perturbation ``d[B, N, n]`` held
(decision 6, 13), then evaluate P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides at t + Δt. An episode whose state
becomes non-finite or leaves ``bound`` is put back to its state at the start of the slot and flagged
``diverged``; later slots skip it.
"""

import math

import numpy as np
from numba import njit, prange

from .control import adaptation_rate, control_input, sliding_terms
from .dynamics import coriolis_apply, mass_solve
from .estimators import ACCURATE, accurate_estimator_rhs
from .formation import formation_gradient_bar, potential_energy_episode
from .reference import FORMATION_ONLY, reference_eval
from .triggering import trigger_sides

# float parameters prm[...]
KP, KG, KS, K0, GAMMA, BGAIN, KM, KC, ALPHA_M, ETA, ETA2, BOUND = range(12)
N_PRM = 12
# integer parameters iprm[...]
MODEL, ESTIMATOR, REF_MODE, BODY_FRAME, SUBSTEPS = range(5)
N_IPRM = 5
# rows of the per-episode vector scratch V[B, N_VEC, n]
QS, QSD, QSDD, EPS, EPSD, GB, GBD, SB, PB, PBD, TAU, TA, TB, TC, EH, EHD, MH, MHD, DV = range(19)
N_VEC = 19
# stages of the per-episode RK4 scratch W[B, N_STAGE, N, S]
X0, XT, K1, K2, K3, K4 = range(6)
N_STAGE = 6


def state_size(n: int, p: int) -> int:
    return 4 * n + 2 * p


@njit(cache=True, inline="always")
def _agent_terms(i, Xb, ref, offsets, graph, prm, n, p, V):
    """ḡ_i, ḡ̇_i, s̄_i, p̄_i, p̄̇_i and agent i's reference q_i*, q̇*, q̈* into the rows of V [N_VEC, n]."""
    nbr_ptr, nbr_idx, nbr_w = graph[0], graph[1], graph[2]
    q = Xb[:, 0:n]
    qd = Xb[:, n:2 * n]
    qh = Xb[:, 2 * n + p:3 * n + p]
    qhd = Xb[:, 3 * n + p:4 * n + p]
    for k in range(n):
        V[QS, k] = ref[0, k] + offsets[i, k] - offsets[0, k]  # q_i* = q₁* + p_i − p₁
        V[QSD, k] = ref[1, k]
        V[QSDD, k] = ref[2, k]
        V[EPS, k] = q[i, k] - V[QS, k]
        V[EPSD, k] = qd[i, k] - V[QSD, k]
    formation_gradient_bar(i, q, qd, qh, qhd, offsets, nbr_ptr, nbr_idx, nbr_w, prm[K0], V[EPS], V[EPSD],
                           V[GB], V[GBD])
    sliding_terms(V[GB], V[GBD], qd[i], V[QSD], V[QSDD], prm[KP], V[SB], V[PB], V[PBD])


@njit(cache=True, inline="always")
def _rhs(Xb, thm_b, t, out, d_b, q1s0_b, offsets, theta_true, graph, prm, iprm, n, p, V, Y, ref):
    """out[N, S] = dX/dt of one episode at time t (closed loop with the estimators)."""
    model = iprm[MODEL]
    N = Xb.shape[0]
    reference_eval(iprm[REF_MODE], t, q1s0_b, ref)
    TH = 2 * n
    QH = 2 * n + p
    QHD = 3 * n + p
    THH = 4 * n + p
    for i in range(N):
        _agent_terms(i, Xb, ref, offsets, graph, prm, n, p, V)
        qi = Xb[i, 0:n]
        qdi = Xb[i, n:2 * n]
        thb = Xb[i, TH:TH + p]
        control_input(model, thb, qi, qdi, V[SB], V[GB], V[PB], V[PBD], prm[KS], prm[KG], V[TA], V[TB], V[TAU])
        # true dynamics: M(q) q̈ = τ + d − C(q, q̇) q̇ with the true θ (eq: System dynamique Lagrange)
        coriolis_apply(model, theta_true, qi, qdi, qdi, V[TA])
        if iprm[BODY_FRAME] == 1:
            c = math.cos(qi[2])
            s = math.sin(qi[2])
            V[DV, 0] = c * d_b[i, 0] - s * d_b[i, 1]
            V[DV, 1] = s * d_b[i, 0] + c * d_b[i, 1]
            V[DV, 2] = d_b[i, 2]
        else:
            for k in range(n):
                V[DV, k] = d_b[i, k]
        for k in range(n):
            V[TB, k] = V[TAU, k] + V[DV, k] - V[TA, k]
            out[i, k] = qdi[k]
        mass_solve(model, theta_true, qi, V[TB], out[i, n:2 * n])
        adaptation_rate(model, prm[GAMMA], qi, qdi, V[PBD], V[PB], V[SB], Y, out[i, TH:TH + p])
        if iprm[ESTIMATOR] == ACCURATE:
            qh = Xb[i, QH:QH + n]
            qhd = Xb[i, QHD:QHD + n]
            for k in range(n):
                out[i, QH + k] = qhd[k]
            accurate_estimator_rhs(model, Xb[i, THH:THH + p], thm_b[i], qh, qhd, V[QS], V[QSD], V[QSDD],
                                   prm[KP], prm[KG], prm[KS], prm[K0], prm[GAMMA], V[EH], V[EHD], V[MH], V[MHD],
                                   V[TA], V[TB], V[TC], Y, out[i, QHD:QHD + n], out[i, THH:THH + p])
        else:
            for k in range(QH, 4 * n + 2 * p):
                out[i, k] = 0.0


@njit(cache=True)
def _observe_episode(b, X, t, q1s0, offsets, theta_min, theta_max, graph, prm, iprm, n, p, V, YS, REF,
                     P, eps0, gbar, sbar, sides):
    """P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides of episode b at time t (no integration)."""
    Xb = X[b]
    N = Xb.shape[0]
    ref = REF[b]
    reference_eval(iprm[REF_MODE], t, q1s0[b], ref)
    P[b] = potential_energy_episode(Xb[:, 0:n], offsets, graph[3], graph[4], graph[5])
    e0 = 0.0
    if iprm[REF_MODE] != FORMATION_ONLY:
        for k in range(n):
            e = Xb[0, k] - ref[0, k]
            e0 += e * e
    eps0[b] = math.sqrt(e0)
    Vb = V[b]
    for i in range(N):
        _agent_terms(i, Xb, ref, offsets, graph, prm, n, p, Vb)
        for k in range(n):
            gbar[b, i, k] = Vb[GB, k]
            sbar[b, i, k] = Vb[SB, k]
        trigger_sides(iprm[MODEL], i, Xb[:, 0:n], Xb[:, n:2 * n], Xb[:, 2 * n:2 * n + p],
                      Xb[:, 2 * n + p:3 * n + p], Xb[:, 3 * n + p:4 * n + p], Vb[GB], Vb[SB], Vb[PB], Vb[PBD],
                      Vb[QSD], graph[0], graph[1], graph[2], theta_min, theta_max, prm[KP], prm[KG], prm[KS],
                      prm[BGAIN], prm[KM], prm[KC], prm[ALPHA_M], prm[ETA], prm[ETA2], YS[b], sides[b, i])


@njit(cache=True)
def _episode_slot(b, X, theta_msg, broadcast, d, t0, t1, q1s0, offsets, theta_true, theta_min, theta_max, graph, prm, iprm,
                  W, V, YS, REF, P, eps0, gbar, sbar, sides, diverged):
    if diverged[b]:
        return
    N = X.shape[1]
    S = X.shape[2]
    n = offsets.shape[1]
    p = theta_true.shape[0]
    Xb = X[b]
    # deliver this slot's messages: (q, q̇, θ̄) of the sender resets its estimate (eq: Init_hat(q)_ij)
    for i in range(N):
        if broadcast[b, i]:
            for k in range(2 * n + p):
                Xb[i, 2 * n + p + k] = Xb[i, k]
            for k in range(p):
                theta_msg[b, i, k] = Xb[i, 2 * n + k]
    Wb = W[b]
    x0 = Wb[X0]
    xt = Wb[XT]
    k1 = Wb[K1]
    k2 = Wb[K2]
    k3 = Wb[K3]
    k4 = Wb[K4]
    for i in range(N):
        for k in range(S):
            x0[i, k] = Xb[i, k]
    substeps = iprm[SUBSTEPS]
    h = (t1 - t0) / substeps
    Vb = V[b]
    Yb = YS[b]
    ref = REF[b]
    db = d[b]
    qb = q1s0[b]
    thm = theta_msg[b]
    for st in range(substeps):
        t = t0 + st * h
        _rhs(Xb, thm, t, k1, db, qb, offsets, theta_true, graph, prm, iprm, n, p, Vb, Yb, ref)
        for i in range(N):
            for k in range(S):
                xt[i, k] = Xb[i, k] + 0.5 * h * k1[i, k]
        _rhs(xt, thm, t + 0.5 * h, k2, db, qb, offsets, theta_true, graph, prm, iprm, n, p, Vb, Yb, ref)
        for i in range(N):
            for k in range(S):
                xt[i, k] = Xb[i, k] + 0.5 * h * k2[i, k]
        _rhs(xt, thm, t + 0.5 * h, k3, db, qb, offsets, theta_true, graph, prm, iprm, n, p, Vb, Yb, ref)
        for i in range(N):
            for k in range(S):
                xt[i, k] = Xb[i, k] + h * k3[i, k]
        _rhs(xt, thm, t + h, k4, db, qb, offsets, theta_true, graph, prm, iprm, n, p, Vb, Yb, ref)
        for i in range(N):
            for k in range(S):
                Xb[i, k] += h / 6.0 * (k1[i, k] + 2.0 * k2[i, k] + 2.0 * k3[i, k] + k4[i, k])
    bound = prm[BOUND]
    bad = False
    for i in range(N):
        for k in range(S):
            v = Xb[i, k]
            if not (abs(v) <= bound):  # also catches NaN
                bad = True
    if bad:
        for i in range(N):
            for k in range(S):
                Xb[i, k] = x0[i, k]
        diverged[b] = True
        _observe_episode(b, X, t0, q1s0, offsets, theta_min, theta_max, graph, prm, iprm, n, p, V, YS, REF,
                         P, eps0, gbar, sbar, sides)
        return
    _observe_episode(b, X, t1, q1s0, offsets, theta_min, theta_max, graph, prm, iprm, n, p, V, YS, REF,
                     P, eps0, gbar, sbar, sides)


@njit(cache=True)
def slot_serial(X, theta_msg, broadcast, d, t0, t1, q1s0, offsets, theta_true, theta_min, theta_max, graph, prm, iprm,
                W, V, YS, REF, P, eps0, gbar, sbar, sides, diverged):
    """One slot of every episode, one after the other. Shapes: X [B, N, S], theta_msg [B, N, p] (θ̄ of
    each agent's last message), broadcast [B, N] (bool),
    d [B, N, n], q1s0 [B, n]; outputs P, eps0 [B], gbar, sbar [B, N, n], sides [B, N, 4], diverged [B]."""
    for b in range(X.shape[0]):
        _episode_slot(b, X, theta_msg, broadcast, d, t0, t1, q1s0, offsets, theta_true, theta_min, theta_max, graph, prm,
                      iprm, W, V, YS, REF, P, eps0, gbar, sbar, sides, diverged)


@njit(cache=True, parallel=True)
def slot_parallel(X, theta_msg, broadcast, d, t0, t1, q1s0, offsets, theta_true, theta_min, theta_max, graph, prm, iprm,
                  W, V, YS, REF, P, eps0, gbar, sbar, sides, diverged):
    """As :func:`slot_serial`, episodes spread over threads with ``prange``."""
    for b in prange(X.shape[0]):
        _episode_slot(b, X, theta_msg, broadcast, d, t0, t1, q1s0, offsets, theta_true, theta_min, theta_max, graph, prm,
                      iprm, W, V, YS, REF, P, eps0, gbar, sbar, sides, diverged)


@njit(cache=True)
def observe(X, t, q1s0, offsets, theta_min, theta_max, graph, prm, iprm, V, YS, REF, P, eps0, gbar, sbar, sides):
    """P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides of every episode at time t, without integrating."""
    n = offsets.shape[1]
    p = theta_min.shape[0]
    for b in range(X.shape[0]):
        _observe_episode(b, X, t, q1s0, offsets, theta_min, theta_max, graph, prm, iprm, n, p, V, YS, REF,
                         P, eps0, gbar, sbar, sides)


def empty_scratch(B: int, N: int, n: int, p: int) -> tuple[np.ndarray, ...]:
    """Scratch buffers (W, V, YS, REF) of the kernels for B episodes."""
    S = state_size(n, p)
    return (np.zeros((B, N_STAGE, N, S)), np.zeros((B, N_VEC, n)), np.zeros((B, n, p)), np.zeros((B, 3, n)))
