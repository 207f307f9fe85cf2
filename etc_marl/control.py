"""The adaptive distributed control law (eq:Control input with tracking) and θ̄ adaptation
(eq:Calcul dot(Theta)-1), per agent, from ḡ_i and its derivative.

    s̄_i = q̇_i − q̇_i* + k_p ḡ_i                     (eq:Sibar)
    p̄_i = k_p ḡ_i − q̇_i*,  p̄̇_i = k_p ḡ̇_i − q̈_i*
    τ_i = −k_s s̄_i − k_g ḡ_i + G − Y_i(q_i, q̇_i, p̄̇_i, p̄_i) θ̄_i,   G = 0
    θ̄̇_i = Γ_i Y_iᵀ s̄_i,  Γ_i = γ I (decision 2)
"""

from numba import njit

from .dynamics import coriolis_apply, mass_apply, regressor


@njit(cache=True, inline="always")
def sliding_terms(gb, gbd, qd_i, qsd, qsdd, kp, sb, pb, pbd):
    """s̄_i, p̄_i, p̄̇_i [n] from ḡ_i, ḡ̇_i, q̇_i and the reference velocity/acceleration."""
    for k in range(gb.shape[0]):
        sb[k] = qd_i[k] - qsd[k] + kp * gb[k]
        pb[k] = kp * gb[k] - qsd[k]
        pbd[k] = kp * gbd[k] - qsdd[k]


@njit(cache=True, inline="always")
def control_input(model, theta_bar, q_i, qd_i, sb, gb, pb, pbd, ks, kg, tmp_m, tmp_c, tau):
    """τ_i [n] of eq:Control input with tracking: Y θ̄ = M̄ p̄̇ + C̄ p̄ with M̄, C̄ built from θ̄ (A3)."""
    mass_apply(model, theta_bar, q_i, pbd, tmp_m)
    coriolis_apply(model, theta_bar, q_i, qd_i, pb, tmp_c)
    for k in range(sb.shape[0]):
        tau[k] = -ks * sb[k] - kg * gb[k] - tmp_m[k] - tmp_c[k]


@njit(cache=True, inline="always")
def adaptation_rate(model, gamma, q_i, qd_i, pbd, pb, sb, Y, theta_dot):
    """θ̄̇_i = γ Yᵀ s̄_i [p] (eq:Calcul dot(Theta)-1); Y [n, p] is scratch."""
    p = theta_dot.shape[0]
    if gamma == 0.0:
        for m in range(p):
            theta_dot[m] = 0.0
        return
    regressor(model, q_i, qd_i, pbd, pb, Y)
    for m in range(p):
        acc = 0.0
        for k in range(sb.shape[0]):
            acc += Y[k, m] * sb[k]
        theta_dot[m] = gamma * acc
