"""The double integrator's slot with the episodes innermost (structure of arrays), for batches that allow it (D56).

:mod:`etc_marl.core.kernels` steps one episode at a time with its per-agent formulas on 3-tuples: scalar code,
≈ 120 cycles per agent and right-hand-side evaluation (docs/PERFORMANCE.md). Here the same formulas run on
chunks of :data:`LANES` episodes ("lanes") held as ``Z[N, S, LANES]`` (flattened) — agent, state column (the
:mod:`etc_marl.core.layout` columns), then the episode — and every per-agent formula is one loop over the lanes,
which LLVM's loop vectoriser turns into SIMD code (4 doubles per ymm register with numba's default tuning of
this CPU). Agent-major ``[N, S, L]`` rather than ``[S, N, L]``: one agent's twelve columns are one block
(6 KB at L = 64) that its formulas read together. The lane axis has a compile-time length and the indices are
unsigned (:func:`_z`): LLVM then knows every offset between two rows and checks aliasing once per array, where
with run-time strides it emitted hundreds of run-time checks per loop and gained nothing. A chunk past the
batch's end (B not a multiple of LANES) fills its padding lanes with its first episode and never writes them back.

Bit for bit: the lanes do the present kernel's arithmetic, operation for operation and in its order (the same
expressions on 3-tuples with a zero third component, the sums over neighbours in CSR order, nothing summed
across episodes), and IEEE arithmetic on a vector lane equals the scalar one; there is no ``fastmath`` (no
reassociation, no FMA contraction). The only library functions in the lane loops are ``sqrt`` (exact) and
``abs``; ``sin``/``cos`` of the reference are taken once per stage as scalars (the batch's clock is shared) and
the manoeuvres' per-episode references lane by lane with :func:`etc_marl.core.reference.reference3` itself.
``error_model="numpy"``: a division by zero gives ±inf where the present kernel raises ZeroDivisionError
(a zero mass: not a state the simulator reaches) — the check would stop the vectoriser.

Cases: the estimator (accurate or constant) and whether θ̄ adapts (γ ≠ 0) decide, outside the lane loops, which
of four loops runs; :data:`CASE_KERNELS` holds each case's entry points, which compile that case alone (what a
BatchSimulator runs), and :func:`slot_serial` & co. every case (docs/PERFORMANCE.md, "Masked stores").

When (D56): :func:`slot_serial` / :func:`slot_parallel` first check that the batch qualifies — every episode
active, none diverged, all at the same slot, all with episode 0's graph (K, hence α_M) — and return False
without touching anything when it does not, for the caller to run the present kernel. The model must be the
double integrator: the caller checks it. Per-edge estimates (D38): :func:`slot_serial_edges` /
:func:`slot_parallel_edges` run the same slot (the same qualification) with each chunk's per-edge estimates held
``[M, S, LANES]`` beside the agents' (D60; the section "the per-edge estimates of a chunk" below) and equal the
present kernel's ``slot_serial_edges_di`` bit for bit.
Offsets, true θ, starts, perturbations, manoeuvre parameters and D_max remain each episode's own.
An episode that diverges in the slot is restored lane by lane (D21), and its outputs are computed at t₀ by the
present kernel's own observation; the next slot then no longer qualifies (a diverged episode) and runs the
present kernel.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import config, get_thread_id, njit, prange, types
from numba.extending import overload

from etc_marl.core import edges as edge_ops
from etc_marl.core import kernels as kn
from etc_marl.core import threads, vec3
from etc_marl.core.estimators import ACCURATE
from etc_marl.core.formation import Graphs, episode_graph
from etc_marl.core.kernel_args import Edges, Episodes, Missions, Outputs, Params, Perturbations
from etc_marl.core.layout import LHS1, LHS2, RHS1, RHS2
from etc_marl.core.reference import FORMATION_ONLY, MANOEUVRE, OMEGA, POSITION, VELOCITY, reference3
from etc_marl.models import DI

#: Episodes per chunk: the lane axis of the scratch, a compile-time constant so that LLVM knows every offset
#: between two rows of a chunk and checks aliasing once per array, not once per access.
LANES = 64
#: The double integrator's sizes and state columns (etc_marl.core.layout with n = p = 2).
n, p, S = 2, 2, 12
Q, QD, TH, QH, QHD, THH = 0, 2, 4, 6, 8, 10
# the stages of a chunk, SoAScratch.stages[w, N_STAGE, N·S·LANES]
ZC, X0, XT, K1, K2, K3, K4 = range(7)  # the chunk's state, x(t₀), the RK4 trial state, k₁ … k₄
N_STAGE = 7
# Rows of a chunk's lane data SoAScratch.lanes[w, rows · LANES]: first the chunk's own rows — the reference
# (q₁*, q̇₁*, q̈₁*) [9], q₁(0) [2], the neighbour sums ḡ, ḡ̇ [4] and Σ_j k_ij(‖q̂̇_j‖ + η₂)² [1], P [1] — then
# 8 rows per agent i at AG + 8 i: offsets p_i [2], 1/θ_i,1 and θ_i,2 (true), 1/θ̄_i,1 and θ̄_i,2 of the last
# message, the slot's perturbation d_i [2]. The reciprocals are the present kernel's 1.0/θ₁ (mass_div), taken
# once per slot instead of once per evaluation: the same division, so the same bits.
REF, Q0, G, SK, OBS = 0, 9, 11, 15, 16
AG = 17
OFF, TT, THM, D = 0, 2, 4, 6


def lane_rows(N: int) -> int:
    """Rows of SoAScratch.lanes for N agents."""
    return AG + 8 * N


class SoAScratch(NamedTuple):
    """Work space of the SoA slot, one set per thread (W = numba's maximum number of threads)."""

    stages: np.ndarray  # [W, 7, N·S·LANES] float64: the chunk's state, x(t₀), the trial state, k₁ … k₄
    lanes: np.ndarray  # [W, lane_rows(N)·LANES] float64: the chunk's per-episode data and sums (REF …)
    bad: np.ndarray  # [W, LANES] bool: the lanes that left the bound in this slot
    Y: np.ndarray  # [W, n, p] float64: the present kernel's scratch, for a diverged lane's observation


def empty_scratch(N: int) -> SoAScratch:
    """SoA scratch for N agents of the double integrator, one set per thread (sized as kernels.empty_scratch)."""
    W = max(1, config.NUMBA_NUM_THREADS)
    return SoAScratch(
        stages=np.zeros((W, N_STAGE, N * S * LANES)),
        lanes=np.zeros((W, lane_rows(N) * LANES)),
        bad=np.zeros((W, LANES), dtype=np.bool_),
        Y=np.zeros((W, n, p)),
    )


# Flat indices, unsigned: numba then adds no negative-index wrap-around, which would hide from LLVM that the
# lanes of a row are consecutive.
@njit(cache=True, _nrt=False, inline="always")
def _z(i, k, l):
    """Index of agent i's state column k, lane l, in a stage."""
    return np.uint64((i * S + k) * LANES + l)


@njit(cache=True, _nrt=False, inline="always")
def _w(r, l):
    """Index of the chunk's row r, lane l, in the lane data."""
    return np.uint64(r * LANES + l)


@njit(cache=True, _nrt=False, inline="always")
def _a(i, c, l):
    """Index of agent i's row c (OFF, TT, THM, D + 0 or 1), lane l, in the lane data."""
    return np.uint64((AG + 8 * i + c) * LANES + l)


@njit(cache=True, _nrt=False)
def qualifies(ep, active, out, graphs, prm):
    """Whether the batch's episodes share the slot path (module docstring): all active, none diverged, one
    clock, episode 0's graph; and d in the earth frame (the only one a DI scenario has)."""
    if prm.body_frame:
        return False
    B = ep.X.shape[0]
    s0 = ep.slots[0]
    E = graphs.num_edges[0]
    N1 = graphs.nbr_ptr.shape[1]
    M = graphs.nbr_ptr[0, N1 - 1]
    for b in range(B):
        if not active[b] or out.diverged[b] or ep.slots[b] != s0:
            return False
        if graphs.num_edges[b] != E or graphs.alpha_M[b] != graphs.alpha_M[0]:
            return False
        for i in range(N1):
            if graphs.nbr_ptr[b, i] != graphs.nbr_ptr[0, i]:
                return False
        for e in range(M):
            if graphs.nbr_idx[b, e] != graphs.nbr_idx[0, e] or graphs.nbr_w[b, e] != graphs.nbr_w[0, e]:
                return False
        for e in range(E):
            ok = graphs.edge_i[b, e] == graphs.edge_i[0, e] and graphs.edge_j[b, e] == graphs.edge_j[0, e]
            if not ok or graphs.edge_w[b, e] != graphs.edge_w[0, e]:
                return False
    return True


@njit(cache=True, _nrt=False, error_model="numpy")
def _reference_lanes(prm, t, q1s0, b0, L, W):
    """Rows REF … REF + 8 = (q₁*, q̇₁*, q̈₁*)(t) of each lane, as reference.reference3 with n = 2 computes them
    (its expressions, with sin/cos of the shared t taken once); q₁(0) from rows Q0. Lanes past L (the last
    chunk's padding) repeat lane 0's episode."""
    mode = prm.ref_mode
    h = 0.0  # reference3's heading switch, 0 for n = 2
    if mode == VELOCITY:
        s = math.sin(OMEGA * t)
        c = math.cos(OMEGA * t)
        for l in range(LANES):
            W[_w(REF, l)] = W[_w(Q0, l)] + 10.0 * (1.0 - c)
            W[_w(REF + 1, l)] = W[_w(Q0 + 1, l)] + 10.0 * s
            W[_w(REF + 2, l)] = 0.0 + h * 0.2 * t * t
            W[_w(REF + 3, l)] = 4.0 * s
            W[_w(REF + 4, l)] = 4.0 * c
            W[_w(REF + 5, l)] = h * 0.4 * t
            W[_w(REF + 6, l)] = 1.6 * c
            W[_w(REF + 7, l)] = -1.6 * s
            W[_w(REF + 8, l)] = h * 0.4
    elif mode == POSITION:
        s = math.sin(OMEGA * t)
        c = math.cos(OMEGA * t)
        for l in range(LANES):
            W[_w(REF, l)] = 4.0 * s
            W[_w(REF + 1, l)] = 4.0 * c
            W[_w(REF + 2, l)] = h * 0.4 * t
            W[_w(REF + 3, l)] = 1.6 * c
            W[_w(REF + 4, l)] = -1.6 * s
            W[_w(REF + 5, l)] = h * 0.4
            W[_w(REF + 6, l)] = -0.64 * s
            W[_w(REF + 7, l)] = -0.64 * c
            W[_w(REF + 8, l)] = 0.0
    elif mode == MANOEUVRE:  # each episode its own manoeuvre: reference3 itself, lane by lane (not vectorised)
        for l in range(LANES):
            b = b0 + l if l < L else b0
            pos, vel, acc = reference3(mode, prm.ref_params, t, q1s0, b, 2)
            for k in range(3):
                W[_w(REF + k, l)] = pos[k]
                W[_w(REF + 3 + k, l)] = vel[k]
                W[_w(REF + 6 + k, l)] = acc[k]
    else:  # formation only: q₁* = q₁(0), no motion
        for l in range(LANES):
            W[_w(REF, l)] = W[_w(Q0, l)]
            W[_w(REF + 1, l)] = W[_w(Q0 + 1, l)]
            for k in range(2, 9):
                W[_w(REF + k, l)] = 0.0


@njit(cache=True, _nrt=False, inline="always")
def _ref3(W, l):
    """Lane l's (q₁*, q̇₁*, q̈₁*) as 3-tuples."""
    return (
        (W[_w(REF, l)], W[_w(REF + 1, l)], W[_w(REF + 2, l)]),
        (W[_w(REF + 3, l)], W[_w(REF + 4, l)], W[_w(REF + 5, l)]),
        (W[_w(REF + 6, l)], W[_w(REF + 7, l)], W[_w(REF + 8, l)]),
    )


@njit(cache=True, _nrt=False, inline="always")
def _target3(W, i, q1s, l):
    """q_i* = q₁* + (p_i − p₁) (reference.agent_target3, n = 2) of lane l."""
    off = (W[_a(i, OFF, l)] - W[_a(0, OFF, l)], W[_a(i, OFF + 1, l)] - W[_a(0, OFF + 1, l)], 0.0)
    return vec3.add(q1s, off)


@njit(cache=True, _nrt=False, error_model="numpy")
def _gradient_sums(Z, W, i, nbr_ptr, nbr_idx, nbr_w, k0, EZ, rows):
    """Rows G … G + 3 = (ḡ_i, ḡ̇_i) of each lane (formation.formation_gradient_bar, n = 2): k₀ ε_i, then the
    neighbours' terms added in CSR order; each lane its own sums. Agent i's estimate of neighbour j (CSR entry e)
    is agent j's row of Z (shared estimates: EZ, rows None; or an edge of the chunk's SELF, edges.neighbour), else
    row e of the per-edge estimates EZ (the same stage)."""
    for l in range(LANES):
        qi = (Z[_z(i, Q, l)], Z[_z(i, Q + 1, l)], 0.0)
        qdi = (Z[_z(i, QD, l)], Z[_z(i, QD + 1, l)], 0.0)
        q1s, qsd, _ = _ref3(W, l)
        qs = _target3(W, i, q1s, l)
        eps = vec3.sub(qi, qs)
        epsd = vec3.sub(qdi, qsd)
        W[_w(G, l)] = k0 * eps[0]
        W[_w(G + 1, l)] = k0 * eps[1]
        W[_w(G + 2, l)] = k0 * epsd[0]
        W[_w(G + 3, l)] = k0 * epsd[1]
    for e in range(nbr_ptr[i], nbr_ptr[i + 1]):
        j = nbr_idx[e]
        w = nbr_w[e]
        src, r = edge_ops.neighbour(EZ, Z, rows, e, j)
        for l in range(LANES):
            W[_w(G, l)] += w * (Z[_z(i, Q, l)] - src[_z(r, QH, l)] - (W[_a(i, OFF, l)] - W[_a(j, OFF, l)]))
            W[_w(G + 1, l)] += w * (
                Z[_z(i, Q + 1, l)] - src[_z(r, QH + 1, l)] - (W[_a(i, OFF + 1, l)] - W[_a(j, OFF + 1, l)])
            )
            W[_w(G + 2, l)] += w * (Z[_z(i, QD, l)] - src[_z(r, QHD, l)])
            W[_w(G + 3, l)] += w * (Z[_z(i, QD + 1, l)] - src[_z(r, QHD + 1, l)])


@njit(cache=True, _nrt=False, inline="always")
def _agent_terms(Z, W, i, l, k0, kp):
    """Lane l's q_i, q̇_i, q_i*, q̇_i*, q̈_i*, ḡ_i, s̄_i, p̄_i, p̄̇_i (kernels._agent_terms), ḡ and ḡ̇ read from
    the sums of :func:`_gradient_sums` (their third components k₀ ε_i's, as there)."""
    qi = (Z[_z(i, Q, l)], Z[_z(i, Q + 1, l)], 0.0)
    qdi = (Z[_z(i, QD, l)], Z[_z(i, QD + 1, l)], 0.0)
    q1s, qsd, qsdd = _ref3(W, l)
    qs = _target3(W, i, q1s, l)
    gb = (W[_w(G, l)], W[_w(G + 1, l)], k0 * vec3.sub(qi, qs)[2])
    gbd = (W[_w(G + 2, l)], W[_w(G + 3, l)], k0 * vec3.sub(qdi, qsd)[2])
    sb = vec3.axpy(kp, gb, vec3.sub(qdi, qsd))  # control.sliding_terms
    pb = vec3.axpy(kp, gb, vec3.scale(-1.0, qsd))
    pbd = vec3.axpy(kp, gbd, vec3.scale(-1.0, qsdd))
    return qi, qdi, qs, qsd, qsdd, gb, sb, pb, pbd


@njit(cache=True, _nrt=False, inline="always")
def _estimator_rates(Z, dZ, r, l, qs, qsd, qsdd, inv_th1, th2, prm, accurate, adapt):
    """Lane l's rates of the estimate in row r of Z (an agent's self-estimate or an edge's estimate, the same
    columns [QH, S)) into dZ: estimators.accurate_estimator_rhs with the DI's model (M̂ = θ̄₁ I of the message,
    inv_th1 = 1.0/θ̄₁, th2 = θ̄₂) for the estimate of an agent whose target is qs; D10's constant one held.
    ``accurate`` (prm.estimator == ACCURATE) and ``adapt`` (prm.gamma != 0) are literals at the call sites
    (:func:`_rhs`, :func:`_edge_rates`)."""
    if accurate:
        kp, kg, ks, k0, gamma = prm.kp, prm.kg, prm.ks, prm.k0, prm.gamma
        qh = (Z[_z(r, QH, l)], Z[_z(r, QH + 1, l)], 0.0)
        qhd = (Z[_z(r, QHD, l)], Z[_z(r, QHD + 1, l)], 0.0)
        dZ[_z(r, QH, l)] = qhd[0]
        dZ[_z(r, QH + 1, l)] = qhd[1]
        c = kp * k0
        eh = vec3.sub(qh, qs)
        ehd = vec3.sub(qhd, qsd)
        mh = vec3.sub(vec3.scale(c, eh), qsd)
        mhd = vec3.sub(vec3.scale(c, ehd), qsdd)
        nh = vec3.norm(qhd)
        y_theta = vec3.add(vec3.scale(Z[_z(r, THH, l)], mhd), vec3.scale(Z[_z(r, THH + 1, l)] * nh, mh))
        sh = vec3.axpy(c, eh, ehd)
        tau_hat = vec3.sub(vec3.sub(vec3.scale(-ks, sh), vec3.scale(kg * k0, eh)), y_theta)
        cq = vec3.scale(th2 * nh, qhd)
        acc = vec3.scale(inv_th1, vec3.sub(tau_hat, cq))
        dZ[_z(r, QHD, l)] = acc[0]
        dZ[_z(r, QHD + 1, l)] = acc[1]
        if not adapt:
            dZ[_z(r, THH, l)] = 0.0
            dZ[_z(r, THH + 1, l)] = 0.0
        else:
            a0 = 0.0
            a0 += mhd[0] * sh[0]
            a0 += mhd[1] * sh[1]
            a1 = 0.0
            a1 += nh * mh[0] * sh[0]
            a1 += nh * mh[1] * sh[1]
            dZ[_z(r, THH, l)] = gamma * a0
            dZ[_z(r, THH + 1, l)] = gamma * a1
    else:  # constant estimator: q̂, q̂̇, θ̂ held (D10)
        for k in range(QH, S):
            dZ[_z(r, k, l)] = 0.0


@njit(cache=True, _nrt=False, error_model="numpy")
def _edge_rates(EZ, dEZ, EW, rows, W, M, nbr_idx, prm, adapt):
    """dEZ = the rates of the chunk's per-edge estimates EZ that it computes (rows[e] = e: some lane's edge e does
    not hold its sender's self-estimate; edges.rates): receiver i's estimate of sender j runs j's estimator from
    the θ̄ of the last message edge e took (rows EM of the edge data EW). The reference rows are _rhs's."""
    for e in range(M):
        if rows[e] == edge_ops.SELF:
            continue
        j = nbr_idx[e]
        if adapt:
            for l in range(LANES):
                _edge_lane(EZ, dEZ, EW, W, e, j, l, prm, True)
        else:
            for l in range(LANES):
                _edge_lane(EZ, dEZ, EW, W, e, j, l, prm, False)


@njit(cache=True, _nrt=False, inline="always")
def _edge_lane(EZ, dEZ, EW, W, e, j, l, prm, adapt):
    """Lane l of :func:`_edge_rates` for edge e from sender j (the accurate estimator; ``adapt`` a literal)."""
    q1s, qsd, qsdd = _ref3(W, l)
    qs = _target3(W, j, q1s, l)  # the sender's q_j*
    _estimator_rates(EZ, dEZ, e, l, qs, qsd, qsdd, EW[_e(e, 0, l)], EW[_e(e, 1, l)], prm, True, adapt)


@njit(cache=True, _nrt=False, inline="always")
def _agent_lane(Z, dZ, W, i, l, kp, kg, ks, k0, gamma, prm, accurate, adapt):
    """Lane l of agent i's rates in :func:`_rhs`: the closed loop (eqs. (1), (19), (20)) and its self-estimate
    (eq. (21) or D10's constant one); ``accurate`` and ``adapt`` (γ ≠ 0) literals, so that the lane loop has no
    branch."""
    qi, qdi, qs, qsd, qsdd, gb, sb, pb, pbd = _agent_terms(Z, W, i, l, k0, kp)
    # τ_i (control.control_input with the DI's M̄ = θ̄₁ I, C̄ = θ̄₂ ‖q̇‖ I)
    nv = vec3.norm(qdi)
    y_theta = vec3.add(vec3.scale(Z[_z(i, TH, l)], pbd), vec3.scale(Z[_z(i, TH + 1, l)] * nv, pb))
    tau = vec3.sub(vec3.scale(-1.0, vec3.axpy(ks, sb, vec3.scale(kg, gb))), y_theta)
    d = (W[_a(i, D, l)], W[_a(i, D + 1, l)], 0.0)  # earth frame (the DI has no body frame: qualifies)
    # M(q) q̈ = τ + d − C(q, q̇) q̇ with the true θ (eq. 1)
    rhs = vec3.sub(vec3.add(tau, d), vec3.scale(W[_a(i, TT + 1, l)] * nv, qdi))
    acc = vec3.scale(W[_a(i, TT, l)], rhs)  # the row holds 1.0/θ₁
    dZ[_z(i, Q, l)] = qdi[0]
    dZ[_z(i, Q + 1, l)] = qdi[1]
    dZ[_z(i, QD, l)] = acc[0]
    dZ[_z(i, QD + 1, l)] = acc[1]
    if not adapt:  # θ̄̇_i = γ Yᵀ s̄_i (eq. 20), Y = [p̄̇, ‖q̇‖ p̄]
        dZ[_z(i, TH, l)] = 0.0
        dZ[_z(i, TH + 1, l)] = 0.0
    else:
        a0 = 0.0
        a0 += pbd[0] * sb[0]
        a0 += pbd[1] * sb[1]
        a1 = 0.0
        a1 += nv * pb[0] * sb[0]
        a1 += nv * pb[1] * sb[1]
        dZ[_z(i, TH, l)] = gamma * a0
        dZ[_z(i, TH + 1, l)] = gamma * a1
    # the self-estimate q̂_i^i (the row THM holds 1.0/θ̄₁ of i's last message)
    _estimator_rates(Z, dZ, i, l, qs, qsd, qsdd, W[_a(i, THM, l)], W[_a(i, THM + 1, l)], prm, accurate, adapt)


@njit(cache=True, _nrt=False, error_model="numpy")
def _rhs(Z, dZ, W, N, t, q1s0, b0, L, nbr_ptr, nbr_idx, nbr_w, prm, EZ, dEZ, EW, rows, accurate, adapt):
    """dZ = dX/dt of the chunk's lanes at time t (kernels._rhs for the double integrator): the closed loop
    (eqs. (1), (19), (20)) and the estimators (eq. (21) or D10's constant one); with per-edge estimates (D38; EZ,
    dEZ, EW, rows None on the shared path) also the rates dEZ of the edges the chunk computes (_edge_rates)."""
    kp, kg, ks, k0, gamma = prm.kp, prm.kg, prm.ks, prm.k0, prm.gamma
    _reference_lanes(prm, t, q1s0, b0, L, W)
    for i in range(N):
        _gradient_sums(Z, W, i, nbr_ptr, nbr_idx, nbr_w, k0, EZ, rows)
        # one lane loop per case, its branches decided here (at compile time: the flags are literals): left
        # inside, LLVM if-converts them into masked stores (vmaskmovpd), which AMD's cores run microcoded
        # (docs/PERFORMANCE.md, "Masked stores")
        if accurate:
            if adapt:
                for l in range(LANES):
                    _agent_lane(Z, dZ, W, i, l, kp, kg, ks, k0, gamma, prm, True, True)
            else:
                for l in range(LANES):
                    _agent_lane(Z, dZ, W, i, l, kp, kg, ks, k0, gamma, prm, True, False)
        elif adapt:
            for l in range(LANES):
                _agent_lane(Z, dZ, W, i, l, kp, kg, ks, k0, gamma, prm, False, True)
        else:
            for l in range(LANES):
                _agent_lane(Z, dZ, W, i, l, kp, kg, ks, k0, gamma, prm, False, False)
    if rows is not None:
        if accurate:  # the constant estimator's edges are held by _chunk_slot (_edges_hold)
            _edge_rates(EZ, dEZ, EW, rows, W, nbr_ptr[N], nbr_idx, prm, adapt)


@njit(cache=True, _nrt=False, error_model="numpy")
def _observe(Z, W, N, L, t, q1s0, b0, graph, tmin, tmax, prm, out, EZ, rows):
    """P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides of the chunk's lanes at time t into out's rows b0 … b0 + L − 1
    (kernels._observe_episode and triggering.trigger_sides for the double integrator); the neighbours'
    estimates read as in _gradient_sums (EZ, rows None: the shared ones)."""
    kp, kg, ks, k0, b, kM, kC = prm.kp, prm.kg, prm.ks, prm.k0, prm.b, prm.kM, prm.kC
    alpha_M, eta, eta2 = graph.alpha_M, prm.eta, prm.eta2
    nbr_ptr, nbr_idx, nbr_w = graph.nbr_ptr, graph.nbr_idx, graph.nbr_w
    _reference_lanes(prm, t, q1s0, b0, L, W)
    # P(q, t) (formation.potential_energy_episode), edge after edge in each lane
    for l in range(LANES):
        W[_w(OBS, l)] = 0.0
    for m in range(graph.edge_i.shape[0]):
        ia = graph.edge_i[m]
        ja = graph.edge_j[m]
        w = graph.edge_w[m]
        for l in range(LANES):
            s = 0.0
            for k in range(n):
                r = Z[_z(ia, Q + k, l)] - Z[_z(ja, Q + k, l)] - (W[_a(ia, OFF + k, l)] - W[_a(ja, OFF + k, l)])
                s += r * r
            W[_w(OBS, l)] += w * s
    for l in range(L):
        e0 = 0.0
        if prm.ref_mode != FORMATION_ONLY:
            q1s, _, _ = _ref3(W, l)
            e0 = vec3.norm(vec3.sub((Z[_z(0, Q, l)], Z[_z(0, Q + 1, l)], 0.0), q1s))  # ‖q₁ − q₁*‖
        out.P[b0 + l] = W[_w(OBS, l)]
        out.eps0[b0 + l] = e0
    ke = ks * kp * kp + kg * kp + kg / b
    aM2 = alpha_M * alpha_M
    for i in range(N):
        _gradient_sums(Z, W, i, nbr_ptr, nbr_idx, nbr_w, k0, EZ, rows)
        # Σ_j k_ji (‖q̂̇_j^i‖ + η₂)² in CSR order
        for l in range(LANES):
            W[_w(SK, l)] = 0.0
        for e_ in range(nbr_ptr[i], nbr_ptr[i + 1]):
            src, r = edge_ops.neighbour(EZ, Z, rows, e_, nbr_idx[e_])
            w = nbr_w[e_]
            for l in range(LANES):
                av = vec3.norm((src[_z(r, QHD, l)], src[_z(r, QHD + 1, l)], 0.0)) + eta2
                W[_w(SK, l)] += w * av * av
        for l in range(L):
            qi, qdi, qs, qsd, qsdd, gb, sb, pb, pbd = _agent_terms(Z, W, i, l, k0, kp)
            bb = b0 + l
            out.gbar[bb, i, 0] = gb[0]
            out.gbar[bb, i, 1] = gb[1]
            out.sbar[bb, i, 0] = sb[0]
            out.sbar[bb, i, 1] = sb[1]
            ee = vec3.sub((Z[_z(i, QH, l)], Z[_z(i, QH + 1, l)], 0.0), qi)  # e_i^i = q̂_i − q_i
            qhdi = (Z[_z(i, QHD, l)], Z[_z(i, QHD + 1, l)], 0.0)
            ed = vec3.sub(qhdi, qdi)
            e2 = vec3.dot(ee, ee)
            dv = vec3.sub(qdi, qsd)
            sk = W[_w(SK, l)]
            # w = ‖ |Y_i| Δθ_i,max ‖, Y_i = [p̄̇, ‖q̇‖ p̄] (eq. 30)
            nv = vec3.norm(qdi)
            th0 = Z[_z(i, TH, l)]
            th1 = Z[_z(i, TH + 1, l)]
            u1 = abs(th0 - tmin[0])
            u2 = abs(th0 - tmax[0])
            m0 = u1 if u1 > u2 else u2
            u1 = abs(th1 - tmin[1])
            u2 = abs(th1 - tmax[1])
            m1 = u1 if u1 > u2 else u2
            w2 = 0.0
            acc = 0.0
            acc += abs(pbd[0]) * m0
            acc += abs(nv * pb[0]) * m1
            w2 += acc * acc
            acc = 0.0
            acc += abs(pbd[1]) * m0
            acc += abs(nv * pb[1]) * m1
            w2 += acc * acc
            sides = out.sides
            sides[bb, i, LHS1] = ks * vec3.dot(sb, sb) + kp * kg * vec3.dot(gb, gb) + eta
            sides[bb, i, RHS1] = (
                aM2 * (ke * e2 + kp * kM * vec3.dot(ed, ed))
                + alpha_M * kC * kC * kp * e2 * sk
                + kg * b * vec3.dot(dv, dv)
                + kp * math.sqrt(e2) * (aM2 * (1.0 + w2) + w2 / (1.0 + w2))
            )
            sides[bb, i, LHS2] = vec3.norm(qdi)
            sides[bb, i, RHS2] = vec3.norm(qhdi) + eta2


# -- the per-edge estimates of a chunk (D38, D60) ----------------------------------------------------------
# Edge e's estimate in lane l sits at _z(e, k, l) of the edge stages (agent-major layout with M rows; only the
# estimate columns [QH, S) are used), the 1/θ̄₁ and θ̄₂ of its last message at _e(e, 0 or 1, l) of the edge data.
# rows [M] (EdgeSoAScratch.rows) says per chunk which edges it computes: SELF (edges.SELF) when edge e holds its
# sender's self-estimate in every lane (it then reads the agents' rows, as in the present kernel), else e. A
# computed edge computes every lane, also those where it holds the self-estimate: the same start, the same
# arithmetic, so the same bits as the self-estimate (edges module docstring); which is also why the present
# kernel's sharing of one estimate between edges of one message (canonical edges) needs no counterpart here.
@njit(cache=True, _nrt=False, inline="always")
def _e(e, c, l):
    """Index of edge e's row c (0: 1/θ̄₁, 1: θ̄₂ of its last message), lane l, in the edge data."""
    return np.uint64((2 * e + c) * LANES + l)


class EdgeSoAScratch(NamedTuple):
    """Work space of the per-edge SoA slot, one set per thread, beside the SoAScratch (M: the per-edge width)."""

    stages: np.ndarray  # [W, 7, M·S·LANES] float64: the edges' estimates, x(t₀), the trial state, k₁ … k₄
    data: np.ndarray  # [W, 2·M·LANES] float64: 1/θ̄₁ and θ̄₂ of each edge's last message, per lane
    rows: np.ndarray  # [W, M] int64: SELF or e, the chunk's edges (above)


def empty_edge_scratch(M: int) -> EdgeSoAScratch:
    """Per-edge SoA scratch for M rows of per-edge estimates (Edges.X's width), one set per thread."""
    W = max(1, config.NUMBA_NUM_THREADS)
    M = max(1, M)
    return EdgeSoAScratch(
        stages=np.zeros((W, N_STAGE, M * S * LANES)),
        data=np.zeros((W, 2 * M * LANES)),
        rows=np.zeros((W, M), dtype=np.int64),
    )


def _edge_arrays(escr, w):
    """Thread w's per-edge stages (the estimates, x(t₀), the trial state, k₁ … k₄), edge data and rows, or nine
    None on the shared path; chosen at compile time for the type of escr, so that neither path sees an Optional
    (a None assigned in one branch of the slot made every per-edge array Optional, checked at each use)."""


@overload(_edge_arrays, inline="always")
def _edge_arrays_impl(escr, w):
    if isinstance(escr, types.NoneType | types.Omitted):
        return lambda escr, w: (None, None, None, None, None, None, None, None, None)

    def impl(escr, w):
        st = escr.stages[w]
        return st[ZC], st[X0], st[XT], st[K1], st[K2], st[K3], st[K4], escr.data[w], escr.rows[w]

    return impl


@njit(cache=True, _nrt=False, error_model="numpy")
def _edges_in(b0, L, edges, ep, nbr_idx, M, EZ, EW, rows):
    """Deliver the channel's messages of the slot to the chunk's edges (edges.take_arrival, after the agents'
    own resets), find the edges it computes (rows) and take their estimates and messages' θ̄ in."""
    for e in range(M):
        rows[e] = edge_ops.SELF
    for l in range(L):
        b = b0 + l
        XE = edges.X[b]
        thm_e = edges.theta_msg[b]
        for e in range(M):
            edge_ops.take_arrival(edges, b, e, QH, TH, p)
            if rows[e] == edge_ops.SELF:
                if not edge_ops.holds_self(XE, thm_e, e, ep.X[b], ep.theta_msg[b], nbr_idx[e], QH, p):
                    rows[e] = e
    for l in range(LANES):
        b = b0 + l if l < L else b0
        XE = edges.X[b]
        thm_e = edges.theta_msg[b]
        for e in range(M):
            if rows[e] != edge_ops.SELF:
                for k in range(QH, S):
                    EZ[_z(e, k, l)] = XE[e, k]
                EW[_e(e, 0, l)] = 1.0 / thm_e[e, 0]  # the present kernel's mass_div: 1.0/θ̄₁, then the product
                EW[_e(e, 1, l)] = thm_e[e, 1]


@njit(cache=True, _nrt=False, error_model="numpy")
def _edges_combine(dst, a, kk, c, rows, M):
    """dst = a + c·kk over the computed edges' estimate columns (an RK4 trial state, as edges.trial)."""
    for e in range(M):
        if rows[e] != edge_ops.SELF:
            for k in range(QH, S):
                for l in range(LANES):
                    f = _z(e, k, l)
                    dst[f] = a[f] + c * kk[f]


@njit(cache=True, _nrt=False, error_model="numpy")
def _edges_hold(EZ, rows, M):
    """EZ += 0.0 over the computed edges: an RK4 step of the constant estimator (D10), whose rates are +0.0, so
    that each trial state XE + c·0.0 and the step XE + h/6·0.0 are XE + 0.0 (h > 0), −0.0 turned into 0.0 as in
    the present kernel; the three trial states are then this one array."""
    for e in range(M):
        if rows[e] != edge_ops.SELF:
            for k in range(QH, S):
                for l in range(LANES):
                    f = _z(e, k, l)
                    EZ[f] = EZ[f] + 0.0


@njit(cache=True, _nrt=False, error_model="numpy")
def _edges_advance(EZ, k1, k2, k3, k4, h, rows, M):
    """EZ += h/6 (k₁ + 2k₂ + 2k₃ + k₄) over the computed edges (edges.advance: the agents' combination)."""
    for e in range(M):
        if rows[e] != edge_ops.SELF:
            for k in range(QH, S):
                for l in range(LANES):
                    f = _z(e, k, l)
                    EZ[f] += h / 6.0 * (k1[f] + 2.0 * k2[f] + 2.0 * k3[f] + k4[f])


@njit(cache=True, _nrt=False, error_model="numpy")
def _edges_copy(dst, src, rows, M):
    """dst = src over the computed edges' estimate columns (x(t₀) of the slot)."""
    for e in range(M):
        if rows[e] != edge_ops.SELF:
            for k in range(QH, S):
                for l in range(LANES):
                    dst[_z(e, k, l)] = src[_z(e, k, l)]


@njit(cache=True, _nrt=False, error_model="numpy")
def _edges_bad(EZ, rows, M, L, bound, bad):
    """Flag the lanes where a computed edge's estimate is not finite or beyond ``bound`` (edges.out_of_bound)."""
    for e in range(M):
        if rows[e] != edge_ops.SELF:
            for k in range(QH, S):
                for l in range(L):
                    if not (abs(EZ[_z(e, k, l)]) <= bound):  # also catches NaN
                        bad[l] = True


@njit(cache=True, _nrt=False)
def _edges_out(b0, L, edges, Z, EZ, ex0, rows, M, nbr_idx, bad):
    """The slot's end of the chunk's edges: a bad lane's edges go back to x(t₀) (edges.restore); then every edge's
    row of Edges.X takes its estimate, its sender's self-estimate for a SELF edge (edges.finish; in a bad lane Z is
    x(t₀), bit-equal to the edge's start)."""
    for l in range(L):
        if bad[l]:
            for e in range(M):
                if rows[e] != edge_ops.SELF:
                    for k in range(QH, S):
                        EZ[_z(e, k, l)] = ex0[_z(e, k, l)]
    for l in range(L):
        XE = edges.X[b0 + l]
        for e in range(M):
            src, r = edge_ops.neighbour(EZ, Z, rows, e, nbr_idx[e])
            for k in range(QH, S):
                XE[e, k] = src[_z(r, k, l)]


@njit(cache=True, _nrt=False, error_model="numpy")
def _chunk_slot(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr, accurate, adapt):
    """One slot of episodes b0 … b0 + L − 1 (L ≤ LANES) on thread w: kernels._episode_slot, lanes innermost.
    Lanes past L (the last chunk's padding) compute lane 0's episode again and are never written back. edges,
    escr: the Edges and the EdgeSoAScratch of per-edge estimates (D38, D60), or None (shared estimates: every
    per-edge step below is pruned at compile time). ``accurate`` (prm.estimator == ACCURATE) and ``adapt``
    (prm.gamma != 0) literals: each case compiles its own right-hand side, one lane loop (:func:`_case`)."""
    X = ep.X
    N = X.shape[1]
    slot = ep.slots[b0]  # one clock (qualifies)
    t0 = slot * prm.dt
    t1 = (slot + 1) * prm.dt
    st = scr.stages[w]
    Z = st[ZC]
    x0 = st[X0]
    xt = st[XT]
    k1 = st[K1]
    k2 = st[K2]
    k3 = st[K3]
    k4 = st[K4]
    W = scr.lanes[w]
    bad = scr.bad[w]
    M = graph.nbr_ptr[N]
    # deliver the slot's messages (eq. 22) in the episodes' own rows, then take the chunk in: state, the messages'
    # θ̄, offsets, true θ, the slot's perturbation (held over the slot, D6)
    for l in range(L):
        b = b0 + l
        kn.deliver_messages(b, X[b], ep.theta_msg[b], broadcast, out, slot, QH, TH, p)
    EZ, ex0, ext, ek1, ek2, ek3, ek4, EW, rows = _edge_arrays(escr, w)
    if edges is not None:
        _edges_in(b0, L, edges, ep, graph.nbr_idx, M, EZ, EW, rows)
        _edges_copy(ex0, EZ, rows, M)
    for l in range(LANES):
        b = b0 + l if l < L else b0
        Xb = X[b]
        thm = ep.theta_msg[b]
        d_b = dist.d[b, dist.pos[b]]
        for i in range(N):
            for k in range(S):
                Z[_z(i, k, l)] = Xb[i, k]
            for k in range(2):
                W[_a(i, OFF + k, l)] = msn.offsets[b, i, k]
                W[_a(i, D + k, l)] = d_b[i, k]
            W[_a(i, TT, l)] = 1.0 / msn.theta_true[b, i, 0]
            W[_a(i, TT + 1, l)] = msn.theta_true[b, i, 1]
            W[_a(i, THM, l)] = 1.0 / thm[i, 0]
            W[_a(i, THM + 1, l)] = thm[i, 1]
        W[_w(Q0, l)] = ep.q1s0[b, 0]
        W[_w(Q0 + 1, l)] = ep.q1s0[b, 1]
        bad[l] = False
    for l in range(L):
        dist.pos[b0 + l] += dist.stride
    F = N * S * LANES
    for f in range(F):
        x0[f] = Z[f]
    h = (t1 - t0) / prm.substeps
    nbr_ptr, nbr_idx, nbr_w = graph.nbr_ptr, graph.nbr_idx, graph.nbr_w
    # the edges' trial states: their own stage under the accurate estimator, EZ itself under the constant one
    moving = accurate
    etr = ext if moving else EZ
    for s_ in range(prm.substeps):
        t = t0 + s_ * h
        _rhs(Z, k1, W, N, t, ep.q1s0, b0, L, nbr_ptr, nbr_idx, nbr_w, prm, EZ, ek1, EW, rows, accurate, adapt)
        for f in range(F):
            xt[f] = Z[f] + 0.5 * h * k1[f]
        if edges is not None:
            if moving:
                _edges_combine(ext, EZ, ek1, 0.5 * h, rows, M)
            else:  # the step and its trial states at once (_edges_hold)
                _edges_hold(EZ, rows, M)
        tm = t + 0.5 * h
        _rhs(xt, k2, W, N, tm, ep.q1s0, b0, L, nbr_ptr, nbr_idx, nbr_w, prm, etr, ek2, EW, rows, accurate, adapt)
        for f in range(F):
            xt[f] = Z[f] + 0.5 * h * k2[f]
        if edges is not None and moving:
            _edges_combine(ext, EZ, ek2, 0.5 * h, rows, M)
        _rhs(xt, k3, W, N, tm, ep.q1s0, b0, L, nbr_ptr, nbr_idx, nbr_w, prm, etr, ek3, EW, rows, accurate, adapt)
        for f in range(F):
            xt[f] = Z[f] + h * k3[f]
        if edges is not None and moving:
            _edges_combine(ext, EZ, ek3, h, rows, M)
        _rhs(xt, k4, W, N, t + h, ep.q1s0, b0, L, nbr_ptr, nbr_idx, nbr_w, prm, etr, ek4, EW, rows, accurate, adapt)
        for f in range(F):
            Z[f] += h / 6.0 * (k1[f] + 2.0 * k2[f] + 2.0 * k3[f] + k4[f])
        if edges is not None and moving:
            _edges_advance(EZ, ek1, ek2, ek3, ek4, h, rows, M)
        if prm.projection:  # θ̄ kept in A4's box (D28): kernels._project_onto_box
            for i in range(N):
                for m in range(p):
                    lo = msn.theta_min[m]
                    hi = msn.theta_max[m]
                    for l in range(LANES):
                        th = Z[_z(i, TH + m, l)]
                        v = th
                        if th < lo:
                            v = lo
                        elif th > hi:
                            v = hi
                        Z[_z(i, TH + m, l)] = v
    for i in range(N):
        for k in range(S):
            for l in range(L):
                if not (abs(Z[_z(i, k, l)]) <= prm.bound):  # also catches NaN
                    bad[l] = True
    if edges is not None:  # the edges' bound joins the agents' (kernels._episode_slot), before any restore
        _edges_bad(EZ, rows, M, L, prm.bound, bad)
    for l in range(L):
        if bad[l]:  # put back to x(t₀) (D21)
            for i in range(N):
                for k in range(S):
                    Z[_z(i, k, l)] = x0[_z(i, k, l)]
    # the chunk's state back into the episodes' rows
    for l in range(L):
        Xb = X[b0 + l]
        for i in range(N):
            for k in range(S):
                Xb[i, k] = Z[_z(i, k, l)]
    if edges is not None:
        _edges_out(b0, L, edges, Z, EZ, ex0, rows, M, nbr_idx, bad)
    _observe(Z, W, N, L, t1, ep.q1s0, b0, graph, msn.theta_min, msn.theta_max, prm, out, EZ, rows)
    for l in range(L):
        b = b0 + l
        if bad[l]:  # its outputs at t₀, by the present kernel's own observation
            out.diverged[b] = True
            agents = kn._episode_agents(msn, b)
            if edges is None:
                kn._observe_episode(b, X[b], None, None, t0, ep.q1s0, agents, graph, prm, scr.Y[w], out, DI)
            else:
                kn._observe_episode(b, X[b], edges.X[b], edges.rows, t0, ep.q1s0, agents, graph, prm, scr.Y[w], out, DI)
        sides = out.sides[b]
        for i in range(N):
            out.ctc[b, i] = (not bad[l]) and (sides[i, LHS1] <= sides[i, RHS1] or sides[i, LHS2] >= sides[i, RHS2])
        ep.slots[b] += 1


@njit(cache=True, _nrt=False)
def _case(prm):
    """(accurate, adapt) of the parameters: the case whose compiled slot runs them (:func:`_chunk_slot`)."""
    return prm.estimator == ACCURATE, prm.gamma != 0.0


@njit(cache=True, _nrt=False)
def _chunk_any(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr):
    """:func:`_chunk_slot` in the parameters' case, chosen at run time: the generic entry points' (every case
    compiled in)."""
    accurate, adapt = _case(prm)
    if accurate:
        if adapt:
            _chunk_slot(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr, True, True)
        else:
            _chunk_slot(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr, True, False)
    elif adapt:
        _chunk_slot(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr, False, True)
    else:
        _chunk_slot(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr, False, False)


def _chunk_of(case: tuple[bool, bool] | None):
    """The chunk function and the parameter check of one case's entry points (None: the generic ones, every
    case). A case's flags reach :func:`_chunk_slot` as closure constants, which numba passes on as literals, so
    that its entry points compile that case's right-hand side alone (the generic ones compile all four: a DI
    batch's first SoA slot from an empty cache took 22–23 s with one lane loop, 34–38 s with four)."""
    if case is None:
        return _chunk_any, _any_case
    acc, ad = case

    def chunk(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr):
        _chunk_slot(b0, L, w, ep, broadcast, dist, msn, graph, prm, scr, out, edges, escr, acc, ad)

    def matches(prm):
        a, d = _case(prm)
        return a == acc and d == ad

    tag = f"_{'accurate' if acc else 'constant'}{'_adapt' if ad else ''}"
    return (
        kn.compiled_as(chunk, "chunk" + tag, parallel=False),
        kn.compiled_as(matches, "matches" + tag, parallel=False),
    )


@njit(cache=True, _nrt=False)
def _any_case(prm):
    """The generic entry points' parameter check: every case is theirs."""
    return True


# The entry points: the shared estimates' (slot_serial, slot_parallel) and the per-edge ones (D38, D60: with the
# EdgeSoAScratch and the Edges last), two definitions each made serial (range, chunk after chunk) and threaded
# (prange over the chunks) by _slots, each a dispatcher with its own name and cache files (kernels._entry_points
# says why). The two name their arguments again, one statement each: a namedtuple passed into a prange body must
# be built in the same function (kernels' entry points), so no helper can do it; nor can one definition with the
# edges' two arguments optional (None when omitted): numba's parfor array analysis then fails on the
# `None if edges is None else Edges(*edges)` of the threaded one (numba 0.68, "Dimension mismatch" on its phi).
def _slots(loop, parallel: bool, case: tuple[bool, bool] | None = None) -> tuple:
    """The entry points (shared estimates, per-edge ones) looping over the chunks with ``loop`` (range; prange,
    with ``parallel``), for one case (accurate, adapt) of the parameters — False for parameters of another case,
    nothing touched — or, with ``case`` None, for any (:func:`_chunk_of`)."""
    chunk, matches = _chunk_of(case)

    def slot(episodes, broadcast, active, perturbations, missions, graphs, params, scratch, outputs):
        """One slot of every episode, chunk after chunk (slot_serial) or the chunks spread over threads with
        ``prange`` (slot_parallel), if the batch qualifies (module docstring); returns whether it ran (False:
        nothing was touched, run kernels.slot_serial_di). Arguments as kernels.slot_serial, with this module's
        SoAScratch."""
        ep = Episodes(*episodes)
        dist = Perturbations(*perturbations)
        msn = Missions(*missions)
        grs = Graphs(*graphs)
        prm = Params(*params)
        scr = SoAScratch(*scratch)
        out = Outputs(*outputs)
        if not matches(prm) or not qualifies(ep, active, out, grs, prm):
            return False
        graph = episode_graph(grs, 0)
        B = ep.X.shape[0]
        for c in loop((B + LANES - 1) // LANES):
            b0 = c * LANES
            w = get_thread_id() if parallel else 0  # the thread's scratch
            chunk(b0, min(LANES, B - b0), w, ep, broadcast, dist, msn, graph, prm, scr, out, None, None)
        return True

    def slot_edges(
        episodes, broadcast, active, perturbations, missions, graphs, params, scratch, outputs, edge_scratch, edges
    ):
        """:func:`slot_serial` / :func:`slot_parallel` with one estimate per directed edge
        (kernels.slot_serial_edges_di's slot, lanes innermost); ``edge_scratch`` an EdgeSoAScratch of the Edges'
        width, ``edges`` the Edges, as plain tuples."""
        ep = Episodes(*episodes)
        dist = Perturbations(*perturbations)
        msn = Missions(*missions)
        grs = Graphs(*graphs)
        prm = Params(*params)
        scr = SoAScratch(*scratch)
        out = Outputs(*outputs)
        escr = EdgeSoAScratch(*edge_scratch)
        edg = Edges(*edges)
        if not matches(prm) or not qualifies(ep, active, out, grs, prm):
            return False
        graph = episode_graph(grs, 0)
        B = ep.X.shape[0]
        for c in loop((B + LANES - 1) // LANES):
            b0 = c * LANES
            w = get_thread_id() if parallel else 0
            chunk(b0, min(LANES, B - b0), w, ep, broadcast, dist, msn, graph, prm, scr, out, edg, escr)
        return True

    return slot, slot_edges


def _entry_points(case: tuple[bool, bool] | None, tag: str) -> tuple:
    """slot_serial, slot_parallel, slot_serial_edges, slot_parallel_edges of one case (None: any), named with
    ``tag`` for their cache files."""
    serial, serial_edges = _slots(range, False, case)
    threaded, threaded_edges = _slots(prange, True, case)
    return (
        kn.compiled_as(serial, "slot_serial" + tag, parallel=False),
        kn.compiled_as(threaded, "slot_parallel" + tag, parallel=True),
        kn.compiled_as(serial_edges, "slot_serial_edges" + tag, parallel=False),
        kn.compiled_as(threaded_edges, "slot_parallel_edges" + tag, parallel=True),
    )


slot_serial, slot_parallel, slot_serial_edges, slot_parallel_edges = _entry_points(None, "")
#: (accurate, adapt) → that case's four entry points, what a simulator runs (:func:`slot_kernel`)
CASE_KERNELS = {
    (acc, ad): _entry_points((acc, ad), f"_{'accurate' if acc else 'constant'}{'_adapt' if ad else ''}")
    for acc in (True, False)
    for ad in (True, False)
}


#: From this many episodes on a DI batch tries the SoA slot: half a chunk, whose padding lanes cost about what the
#: vector lanes save (measured, docs/PERFORMANCE.md); a smaller batch would be mostly padding.
SOA_MIN_B = LANES // 2


def slot_kernel(
    model: int, num_episodes: int, parallel: bool, per_edge: bool = False, case: tuple[bool, bool] | None = None
):
    """The SoA entry point a batch of ``num_episodes`` episodes of model id ``model`` tries each slot (D56), called
    as :func:`slot_serial` (the threaded one through etc_marl.core.threads), or with per-edge estimates as
    :func:`slot_serial_edges` (D60); None when it never applies (not the double integrator, or fewer than
    :data:`SOA_MIN_B` episodes). ``case`` (accurate estimator, γ ≠ 0) of the batch's parameters: that case's
    entry points, which compile its right-hand side alone (:data:`CASE_KERNELS`); None: the generic ones."""
    if model != DI or num_episodes < SOA_MIN_B:
        return None
    kernels = (slot_serial, slot_parallel, slot_serial_edges, slot_parallel_edges)
    if case is not None:
        kernels = CASE_KERNELS[(bool(case[0]), bool(case[1]))]
    serial, threaded = (kernels[2], kernels[3]) if per_edge else (kernels[0], kernels[1])
    if parallel:
        return functools.partial(threads.run_threaded, threaded)
    return serial
