"""Estimators of a neighbour's state, reset only when that neighbour broadcasts.

A message from agent j at t_{j,k} carries (t, q_j, q̇_j, θ̄_j) and resets q̂_j ← q_j, q̂̇_j ← q̇_j,
θ̂_j ← θ̄_j (eq: Init_hat(q)_ij, eq: Init_hat(dq)_ij, eq:Mise à jour theta). Every neighbour of j runs the
same estimator from the same message, and j runs it too (q̂_j^j): by eq:synchronization estim all copies
are equal, so the simulator keeps one estimate per agent — exact, not an approximation.

- ``constant`` (eq:Basic_estimator_formation_1/2): q̂ and q̂̇ are both held at the last received values;
  q̂ does not integrate q̂̇ (decision 10).
- ``accurate`` (eq:estimation des coordonnes des voisins- avance): M̂ q̂̈ + Ĉ q̂̇ + G = τ̂ with
  τ̂ = −k_s(ε̂̇ + k_p k₀ ε̂) − k_g k₀ ε̂ + G − Y(q̂, q̂̇, m̂̇, m̂) θ̂ (eq:Accurate estim. command-1),
  m̂ = k_p k₀ ε̂ − q̇*, and θ̂̇ = Γ Yᵀ(ε̂̇ + k_p k₀ ε̂); M̂, Ĉ from Y and θ̂ (eq:ModeleLineaire).
"""

from numba import njit

from .dynamics import coriolis_apply, mass_apply, mass_solve, regressor

CONSTANT, ACCURATE = 0, 1
ESTIMATOR_ID = {"constant": CONSTANT, "accurate": ACCURATE}


@njit(cache=True, inline="always")
def accurate_estimator_rhs(model, theta_hat, theta_msg, qh, qhd, qs, qsd, qsdd, kp, kg, ks, k0, gamma,
                           eh, ehd, mh, mhd, tmp_a, tmp_b, tmp_c, Y, qhdd, theta_hat_dot):
    """q̂̈_j [n] and θ̂̇_j [p] of the accurate estimator of agent j (q̂, q̂̇ [n]; q_j*, q̇*, q̈* [n]).

    As printed, the estimator's model M̂, Ĉ is built from θ̄_j(t_{j,k}) — the θ̄ of the last message,
    ``theta_msg`` (eq:ModeleLineaire) — while τ̂'s compensation term Y θ̂ uses the adapted θ̂
    (eq:Accurate estim. command-1). Both are equal when adaptation is off (γ = 0, the default).
    eh, ehd, mh, mhd, tmp_a, tmp_b, tmp_c [n] and Y [n, p] are scratch. With k₀ = 0 (formation only)
    q̇* = q̈* = 0 and m̂ = 0, as the paper states.
    """
    n = qh.shape[0]
    c = kp * k0
    for k in range(n):
        eh[k] = qh[k] - qs[k]
        ehd[k] = qhd[k] - qsd[k]
        mh[k] = c * eh[k] - qsd[k]
        mhd[k] = c * ehd[k] - qsdd[k]
    mass_apply(model, theta_hat, qh, mhd, tmp_a)            # Y θ̂ = M̂(θ̂) m̂̇ + Ĉ(θ̂) m̂ ...
    coriolis_apply(model, theta_hat, qh, qhd, mh, tmp_b)    # ...
    coriolis_apply(model, theta_msg, qh, qhd, qhd, tmp_c)   # Ĉ q̂̇ of the estimator's own dynamics
    for k in range(n):
        tmp_c[k] = -ks * (ehd[k] + c * eh[k]) - kg * k0 * eh[k] - tmp_a[k] - tmp_b[k] - tmp_c[k]
    mass_solve(model, theta_msg, qh, tmp_c, qhdd)           # M̂ q̂̈ = τ̂ − Ĉ q̂̇
    p = theta_hat_dot.shape[0]
    if gamma == 0.0:
        for m in range(p):
            theta_hat_dot[m] = 0.0
        return
    regressor(model, qh, qhd, mhd, mh, Y)
    for m in range(p):
        acc = 0.0
        for k in range(n):
            acc += Y[k, m] * (ehd[k] + c * eh[k])
        theta_hat_dot[m] = gamma * acc
