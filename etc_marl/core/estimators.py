"""Estimators of a neighbour's state, reset only when that neighbour broadcasts.

A message from agent j at t_{j,k} carries (t, q_j, q̇_j, θ̄_j) and resets q̂_j ← q_j, q̂̇_j ← q̇_j,
θ̂_j ← θ̄_j (eq. (22), eq. (23), eq. (27)). Every neighbour of j runs the
same estimator from the same message, and j runs it too (q̂_j^j): by eq. (35) all copies
are equal, so the simulator keeps one estimate per agent — exact, not an approximation.

- ``constant`` (eqs. (38)–(39)): q̂ and q̂̇ are both held at the last received values;
  q̂ does not integrate q̂̇ (D10).
- ``accurate`` (eq. 21): M̂ q̂̈ + Ĉ q̂̇ + G = τ̂ with
  τ̂ = −k_s(ε̂̇ + k_p k₀ ε̂) − k_g k₀ ε̂ + G − Y(q̂, q̂̇, m̂̇, m̂) θ̂ (eq. 25),
  m̂ = k_p k₀ ε̂ − q̇*, and θ̂̇ = Γ Yᵀ(ε̂̇ + k_p k₀ ε̂); M̂, Ĉ from Y and θ̂ (eq. 24).
"""

from numba import njit

from etc_marl.core import layout, vec3
from etc_marl.models import coriolis_mul, mass_div, mass_mul, regressor3

CONSTANT, ACCURATE = 0, 1
ESTIMATOR_ID = {"constant": CONSTANT, "accurate": ACCURATE}


@njit(cache=True, _nrt=False, inline="always")
def accurate_estimator_rhs(model, i, Xb, n, p, theta_msg, qh, qhd, qs, qsd, qsdd, prm, Y, dX):
    """Accurate estimator of agent i: writes q̂̈_i and θ̂̇_i to dX[i] at their columns (layout).

    As printed, the estimator's model M̂, Ĉ is built from θ̄_i(t_{i,k}) — the θ̄ of the last message,
    ``theta_msg[i]`` [N, p] (eq. (24), D14) — while τ̂'s compensation term Y θ̂ uses the adapted θ̂
    read from Xb [N, S] (eq. 25). Both are equal when adaptation is off (γ = 0, the
    default). qh, qhd (q̂_i, q̂̇_i) and qs, qsd, qsdd (q_i*, q̇*, q̈*) are 3-tuples; prm the kernel's Params;
    Y [n, p] scratch; model the model id (an integer literal in a model-specialised kernel). With k₀ = 0
    (formation only) q̇* = q̈* = 0 and m̂ = 0, as the paper states.
    """
    kp, kg, ks, k0, gamma = prm.kp, prm.kg, prm.ks, prm.k0, prm.gamma
    QHD = layout.qd_hat(n, p)
    THH = layout.theta_hat(n, p)
    c = kp * k0
    eh = vec3.sub(qh, qs)
    ehd = vec3.sub(qhd, qsd)
    mh = vec3.sub(vec3.scale(c, eh), qsd)
    mhd = vec3.sub(vec3.scale(c, ehd), qsdd)
    y_theta = vec3.add(mass_mul(model, Xb, i, THH, qh, mhd), coriolis_mul(model, Xb, i, THH, qh, qhd, mh))
    sh = vec3.axpy(c, eh, ehd)  # ε̂̇ + k_p k₀ ε̂
    tau_hat = vec3.sub(vec3.sub(vec3.scale(-ks, sh), vec3.scale(kg * k0, eh)), y_theta)
    # M̂ q̂̈ = τ̂ − Ĉ q̂̇ with M̂, Ĉ from the message's θ̄
    acc = mass_div(model, theta_msg, i, 0, qh, vec3.sub(tau_hat, coriolis_mul(model, theta_msg, i, 0, qh, qhd, qhd)))
    for k in range(n):
        dX[i, QHD + k] = acc[k]
    if gamma == 0.0:
        for m in range(p):
            dX[i, THH + m] = 0.0
        return
    regressor3(model, qh, qhd, mhd, mh, Y)
    for m in range(p):
        a = 0.0
        for k in range(n):
            a += Y[k, m] * sh[k]
        dX[i, THH + m] = gamma * a
