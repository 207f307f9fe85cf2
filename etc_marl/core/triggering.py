"""Theorem 1: the communication triggering conditions (CTC), their two sides per agent, c₃ and ξ.

Agent i broadcasts at a slot boundary when either condition holds on its current state:

    (1)  k_s s̄ᵀs̄ + k_p k_g ḡᵀḡ + η  ≤  α_M²(k_e‖e‖² + k_p k_M‖ė‖²) + α_M k_C² k_p ‖e‖² Σ_j k_ji(‖q̂̇_j‖ + η₂)²
                                         + k_g b ‖q̇_i − q̇_i*‖² + k_p‖e‖[α_M²(1 + w²) + w²/(1 + w²)]
         (eq. (33), Theorem 1's condition (1)), k_e = k_s k_p² + k_g k_p + k_g/b, w = ‖ |Y_i| Δθ_i,max ‖,
         Y_i = Y(q_i, q̇_i, p̄̇_i, p̄_i), e = e_i^i = q̂_i − q_i, ė = ė_i^i = q̂̇_i − q̇_i (D10)
    (2)  ‖q̇_i‖ ≥ ‖q̂̇_i‖ + η₂   (eq. (34), Theorem 1's condition (2))

The sides are exposed as ``sides[..., 4] = (lhs1, rhs1, lhs2, rhs2)`` (indices LHS1, RHS1, LHS2, RHS2 of
:mod:`etc_marl.core.layout`, re-exported here) so that policies and observations can use them, not only the
boolean; lhs1 contains the scenario's η.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from etc_marl.core import edges, layout, vec3
from etc_marl.core.layout import LHS1, LHS2, RHS1, RHS2
from etc_marl.models import regressor3

#: A4 bounds: θ_min, θ_max = θ_nominal (1 ∓ THETA_BOUND) (D3).
THETA_BOUND = 0.1


def theta_bounds(theta_nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(θ_min, θ_max) of A4 [p], elementwise ordered for negative nominal entries (D3)."""
    a = theta_nominal * (1.0 - THETA_BOUND)
    b = theta_nominal * (1.0 + THETA_BOUND)
    return np.minimum(a, b), np.maximum(a, b)


@njit(cache=True, _nrt=False, inline="always")
def trigger_sides(
    model, i, Xb, est, rows, n, p, qi, qdi, gb, sb, pb, pbd, qsd, graph, theta_min, theta_max, prm, Y, out, r
):
    """The four sides of Theorem 1's conditions for agent i, written to out[r, LHS1:RHS2 + 1].

    Xb [N, S] is the episode's state (:mod:`etc_marl.core.layout`): e, ė come from agent i's self-estimate
    q̂_i^i, which it resets whenever it sends, whether or not anyone receives (D39); its estimates of its
    neighbours are read as in formation.formation_gradient_bar (Xb when they are shared, eq. (35), est and
    rows None; the per-edge estimates otherwise, D38). qi, qdi, gb, sb, pb, pbd, qsd (q_i, q̇_i,
    ḡ_i, s̄_i, p̄_i, p̄̇_i, q̇_i*) are 3-tuples; graph the episode's Graph (its k_ij and α_M); theta_min/max [p]
    A4's box; prm the kernel's Params (gains, η, η₂); Y [n, p] scratch; model the model id (an integer literal
    in a model-specialised kernel).
    """
    kp, kg, ks, b, kM, kC = prm.kp, prm.kg, prm.ks, prm.b, prm.kM, prm.kC
    alpha_M, eta, eta2 = graph.alpha_M, prm.eta, prm.eta2
    nbr_ptr, nbr_idx, nbr_w = graph.nbr_ptr, graph.nbr_idx, graph.nbr_w
    TH = layout.theta_bar(n, p)
    QH = layout.q_hat(n, p)
    QHD = layout.qd_hat(n, p)
    e = vec3.sub(vec3.load(Xb, i, QH, n), qi)  # e_i^i = q̂_i − q_i
    qhdi = vec3.load(Xb, i, QHD, n)
    ed = vec3.sub(qhdi, qdi)  # ė_i^i = q̂̇_i − q̇_i (D10)
    e2 = vec3.dot(e, e)
    dv = vec3.sub(qdi, qsd)
    # Σ_j k_ji (‖q̂̇_j^i‖ + η₂)²: agent i's estimates of its neighbours' velocities (K symmetric)
    sk = 0.0
    for e_ in range(nbr_ptr[i], nbr_ptr[i + 1]):
        src, r_ = edges.neighbour(est, Xb, rows, e_, nbr_idx[e_])
        a = vec3.norm(vec3.load(src, r_, QHD, n)) + eta2
        sk += nbr_w[e_] * a * a
    # w = ‖ |Y_i| Δθ_i,max ‖ with Y_i = Y(q_i, q̇_i, p̄̇_i, p̄_i) (eq. 30)
    regressor3(model, qi, qdi, pbd, pb, Y)
    w2 = 0.0
    for k in range(n):
        acc = 0.0
        for m in range(p):
            th = Xb[i, TH + m]
            d1 = abs(th - theta_min[m])
            d2 = abs(th - theta_max[m])
            acc += abs(Y[k, m]) * (d1 if d1 > d2 else d2)
        w2 += acc * acc
    ke = ks * kp * kp + kg * kp + kg / b
    aM2 = alpha_M * alpha_M
    out[r, LHS1] = ks * vec3.dot(sb, sb) + kp * kg * vec3.dot(gb, gb) + eta
    out[r, RHS1] = (
        aM2 * (ke * e2 + kp * kM * vec3.dot(ed, ed))
        + alpha_M * kC * kC * kp * e2 * sk
        + kg * b * vec3.dot(dv, dv)
        + kp * math.sqrt(e2) * (aM2 * (1.0 + w2) + w2 / (1.0 + w2))
    )
    out[r, LHS2] = vec3.norm(qdi)
    out[r, RHS2] = vec3.norm(qhdi) + eta2


def trigger_condition(sides: np.ndarray, eta_shift: np.ndarray | float = 0.0) -> np.ndarray:
    """Theorem 1's decision from the sides [..., 4] → bool [...]: (1) or (2) holds.

    ``eta_shift`` is added to lhs1: pass η' − η to decide with another threshold η' (the env's eta mode).
    """
    return (sides[..., LHS1] + eta_shift <= sides[..., RHS1]) | (sides[..., LHS2] >= sides[..., RHS2])


@dataclass(frozen=True)
class Bound:
    """Theorem 1's bound: c₃, ξ (eq. 32) and why ξ is infinite when it is."""

    k1: float
    c3: float
    xi: float
    reason: str


def convergence_bound(scenario, delta_max: float = 0.0) -> Bound:
    """c₃ and ξ = N/(k_g c₃)[D_max² + η + c₃ Δ_max] of Theorem 1 (eq. 32).

    With the paper's k_s = 1 + k_p(k_M + 1), k₁ = 0 so c₃ = 0 and ξ = ∞; with k₀ = 0 likewise (D12).
    ``delta_max`` is Δ_max = max_i sup_t Δθ_iᵀ Γ_i⁻¹ Δθ_i (0 when adaptation is off: Γ⁻¹ is undefined, and the
    term is left out).
    """
    g = scenario.gains
    K = scenario.array("K")
    k1 = g.ks - (1.0 + g.kp * (g.kM + 1.0))
    nz = K[K > 0]
    alpha_min = float(K.sum(axis=1).min())
    c3 = min(1.0, k1, g.kp, g.k0, 2 * g.k0 * (2 * g.k0 + alpha_min * nz.min() / nz.max())) / max(1.0, g.kM)
    if abs(k1) <= 1e-9 * max(1.0, g.ks):
        k1 = 0.0
        c3 = 0.0
    if c3 <= 0.0:
        reasons = []
        if k1 <= 0.0:
            reasons.append("k1 = ks - (1 + kp(kM + 1)) = 0 (ks on Theorem 1's lower bound)")
        if g.k0 <= 0.0:
            reasons.append("k0 = 0 (formation only)")
        return Bound(k1, 0.0, math.inf, "c3 = 0 because " + " and ".join(reasons) + ": P(q,T) <= xi is vacuous")
    N = scenario.N
    xi = N / (g.kg * c3) * (scenario.perturbation.dmax**2 + scenario.trigger.eta + c3 * delta_max)
    return Bound(k1, c3, xi, "")
