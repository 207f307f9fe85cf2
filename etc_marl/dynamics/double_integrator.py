"""Double integrator with Coriolis term (DI), eq:Model simple integrateur-1.

    M_i = θ₁ I₂,   C_i(q̇_i) = θ₂ ‖q̇_i‖ I₂,   θ_nominal = [1, 0.1]

Linear parametrisation (A3, decision 4): Y(q, q̇, x1, x2) = [x1, ‖q̇‖ x2] (n × 2), so that
Y θ = M x1 + C x2. All functions work on one agent: vectors of shape [n] = [2], θ of shape [2].
"""

import numpy as np
from numba import njit

N_DIM = 2
N_PARAMS = 2
THETA_NOMINAL = np.array([1.0, 0.1])


@njit(cache=True, inline="always")
def _norm(v):
    s = 0.0
    for k in range(v.shape[0]):
        s += v[k] * v[k]
    return np.sqrt(s)


@njit(cache=True, inline="always")
def mass_apply(theta, q, x, out):
    """out = M(q) x."""
    for k in range(N_DIM):
        out[k] = theta[0] * x[k]


@njit(cache=True, inline="always")
def coriolis_apply(theta, q, qd, y, out):
    """out = C(q, q̇) y."""
    c = theta[1] * _norm(qd)
    for k in range(N_DIM):
        out[k] = c * y[k]


@njit(cache=True, inline="always")
def mass_solve(theta, q, rhs, out):
    """out = M(q)⁻¹ rhs."""
    for k in range(N_DIM):
        out[k] = rhs[k] / theta[0]


@njit(cache=True, inline="always")
def regressor(q, qd, x1, x2, Y):
    """Y[n, p] = Y(q, q̇, x1, x2) (eq:Prop. Yi)."""
    nv = _norm(qd)
    for k in range(N_DIM):
        Y[k, 0] = x1[k]
        Y[k, 1] = nv * x2[k]
