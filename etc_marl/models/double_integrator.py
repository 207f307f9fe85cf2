"""Double integrator with Coriolis term (DI), eq. (37).

    M_i = θ₁ I₂,   C_i(q̇_i) = θ₂ ‖q̇_i‖ I₂,   θ_nominal = [1, 0.1]

Linear parametrisation (A3, D4): Y(q, q̇, x1, x2) = [x1, ‖q̇‖ x2] (n × 2), so that
Y θ = M x1 + C x2. Vectors are 3-tuples (third component 0); θ is read from row r, offset o, of a 2-D
array (``theta[r, o:o+2]``), so that θ̄, θ̂ and the true θ are all read in place.
"""

import numpy as np
from numba import njit

from etc_marl.core import vec3

N_DIM = 2
N_PARAMS = 2
THETA_NOMINAL = np.array([1.0, 0.1])
#: The mass parameter(s) of θ, which a per-agent ``theta_scale`` multiplies (D35): θ₁, the mass. θ₂ is a
#: quadratic drag coefficient (C = θ₂‖q̇‖I, not a Coriolis matrix built from the mass), left as it is.
MASS_INERTIA = (0,)


@njit(cache=True, _nrt=False, inline="always")
def mass_mul(theta, r, o, q, x):
    """M(q) x."""
    return vec3.scale(theta[r, o], x)


@njit(cache=True, _nrt=False, inline="always")
def coriolis_mul(theta, r, o, q, qd, y):
    """C(q, q̇) y."""
    return vec3.scale(theta[r, o + 1] * vec3.norm(qd), y)


@njit(cache=True, _nrt=False, inline="always")
def mass_div(theta, r, o, q, rhs):
    """M(q)⁻¹ rhs."""
    return vec3.scale(1.0 / theta[r, o], rhs)


@njit(cache=True, _nrt=False, inline="always")
def regressor(q, qd, x1, x2, Y):
    """Y[n, p] = Y(q, q̇, x1, x2) (eq. 2)."""
    nv = vec3.norm(qd)
    for k in range(N_DIM):
        Y[k, 0] = x1[k]
        Y[k, 1] = nv * x2[k]
