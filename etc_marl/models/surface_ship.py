"""Surface ship (SS), eq. (40), expressed in the earth frame (D5).

Body frame: M_b v̇ + C_b(v) v + D_b v = τ_b + d_b with v = (u, v, r) = J(ψ)ᵀ q̇, q = (x, y, ψ). In the earth
frame (J is a rotation, so J⁻ᵀ = J):

    M(q) = J M_b Jᵀ,   C(q, q̇) = J [C_b(Jᵀ q̇) − M_b Jᵀ J̇ + D_b] Jᵀ,
    Jᵀ J̇ = ψ̇ S,  S = [[0, −1, 0], [1, 0, 0], [0, 0, 0]]

Linear parametrisation (A3, D4): one parameter per non-zero entry of M_b, C_b and D_b,

    θ = [m11, m22, m23, m32, m33 | c13v, c13r, c23u, c31v, c31r, c32u | d11, d22, d23, d32, d33]

with M_b = [[m11,0,0],[0,m22,m23],[0,m32,m33]], C_b(v) = [[0,0,c13v·v + c13r·r],[0,0,c23u·u],
[c31v·v + c31r·r, c32u·u, 0]], D_b = [[d11,0,0],[0,d22,d23],[0,d32,d33]]. The term −M_b Jᵀ J̇ is written
with the M_b parameters, so an estimate θ̂ gives the estimate Ĉ the paper builds from Y and θ̄
(eq. 24). Vectors are 3-tuples; θ is read from ``theta[r, o:o+16]``.
"""

import math

import numpy as np
from numba import njit

N_DIM = 3
N_PARAMS = 16
# fmt: off
THETA_NOMINAL = np.array([
    25.8, 33.8, 1.0115, 1.0115, 2.76,            # M_b
    -33.8, -1.0115, 25.8, 33.8, 1.0115, -25.8,   # C_b(v)
    0.72, 0.86, -0.11, -0.11, -0.5,              # D_b (D_b[3,3] = −0.5 as printed, D5)
])
# fmt: on
#: The mass and inertia parameters of θ, which a per-agent ``theta_scale`` multiplies (D35): M_b's five entries
#: (rigid body and added mass) and C_b's six, which are M_b's entries with signs (c13v = −m22, c13r = −m23,
#: c23u = m11, c31v = m22, c31r = m23, c32u = −m11: the Coriolis–centripetal matrix of M_b, so it scales with
#: it). D_b (the damping) is left as it is.
MASS_INERTIA = tuple(range(11))
#: For each parameter, the (matrix, row, column) of the paper's Hadamard mismatch Ξ it belongs to
#: (matrix 0 = Ξ^M, 1 = Ξ^C, 2 = Ξ^D). c13v and c13r share C_b's entry (1,3), c31v and c31r share (3,1):
#: (1 + 0.1 Ξ) ⊙ C_b multiplies the whole entry, so θ̄(0) = θ ⊙ (1 + 0.1 Ξ) reproduces it exactly.
# fmt: off
HADAMARD_ENTRY = (
    (0, 0, 0), (0, 1, 1), (0, 1, 2), (0, 2, 1), (0, 2, 2),
    (1, 0, 2), (1, 0, 2), (1, 1, 2), (1, 2, 0), (1, 2, 0), (1, 2, 1),
    (2, 0, 0), (2, 1, 1), (2, 1, 2), (2, 2, 1), (2, 2, 2),
)
# fmt: on


@njit(cache=True, _nrt=False, inline="always")
def _body(c, s, x):
    """Jᵀ x."""
    return (c * x[0] + s * x[1], -s * x[0] + c * x[1], x[2])


@njit(cache=True, _nrt=False, inline="always")
def _earth(c, s, b):
    """J b."""
    return (c * b[0] - s * b[1], s * b[0] + c * b[1], b[2])


@njit(cache=True, _nrt=False, inline="always")
def mass_mul(theta, r, o, q, x):
    """M(q) x = J M_b Jᵀ x."""
    c = math.cos(q[2])
    s = math.sin(q[2])
    a = _body(c, s, x)
    m11, m22, m23, m32, m33 = theta[r, o], theta[r, o + 1], theta[r, o + 2], theta[r, o + 3], theta[r, o + 4]
    return _earth(c, s, (m11 * a[0], m22 * a[1] + m23 * a[2], m32 * a[1] + m33 * a[2]))  # J M_b a


@njit(cache=True, _nrt=False, inline="always")
def coriolis_mul(theta, r, o, q, qd, y):
    """C(q, q̇) y = J [C_b(v) − ψ̇ M_b S + D_b] Jᵀ y."""
    c = math.cos(q[2])
    s = math.sin(q[2])
    v = _body(c, s, qd)
    u, vv, rr = v[0], v[1], v[2]
    b = _body(c, s, y)
    # C_b(v) b
    f0 = (theta[r, o + 5] * vv + theta[r, o + 6] * rr) * b[2]
    f1 = theta[r, o + 7] * u * b[2]
    f2 = (theta[r, o + 8] * vv + theta[r, o + 9] * rr) * b[0] + theta[r, o + 10] * u * b[1]
    # − r M_b S b with S b = (−b1, b0, 0)
    f0 += rr * theta[r, o] * b[1]
    f1 -= rr * theta[r, o + 1] * b[0]
    f2 -= rr * theta[r, o + 3] * b[0]
    # D_b b
    f0 += theta[r, o + 11] * b[0]
    f1 += theta[r, o + 12] * b[1] + theta[r, o + 13] * b[2]
    f2 += theta[r, o + 14] * b[1] + theta[r, o + 15] * b[2]
    return _earth(c, s, (f0, f1, f2))


@njit(cache=True, _nrt=False, inline="always")
def mass_div(theta, r, o, q, rhs):
    """M(q)⁻¹ rhs = J M_b⁻¹ Jᵀ rhs (M_b block-diagonal: 1×1 surge, 2×2 sway–yaw)."""
    c = math.cos(q[2])
    s = math.sin(q[2])
    a = _body(c, s, rhs)
    m22, m23, m32, m33 = theta[r, o + 1], theta[r, o + 2], theta[r, o + 3], theta[r, o + 4]
    det = m22 * m33 - m23 * m32
    return _earth(c, s, (a[0] / theta[r, o], (m33 * a[1] - m23 * a[2]) / det, (-m32 * a[1] + m22 * a[2]) / det))


@njit(cache=True, _nrt=False, inline="always")
def regressor(q, qd, x1, x2, Y):
    """Y[3, 16] = Y(q, q̇, x1, x2): column k is J times the body-frame contribution of θ_k."""
    c = math.cos(q[2])
    s = math.sin(q[2])
    u, v, r = _body(c, s, qd)
    a0, a1, a2 = _body(c, s, x1)
    b0, b1, b2 = _body(c, s, x2)
    for k in range(N_PARAMS):
        for m in range(N_DIM):
            Y[m, k] = 0.0
    # fmt: off
    Y[0, 0] = a0 + r * b1          # m11: M_b a and −r M_b S b
    Y[1, 1] = a1 - r * b0          # m22
    Y[1, 2] = a2                   # m23
    Y[2, 3] = a1 - r * b0          # m32
    Y[2, 4] = a2                   # m33
    Y[0, 5] = v * b2               # c13v
    Y[0, 6] = r * b2               # c13r
    Y[1, 7] = u * b2               # c23u
    Y[2, 8] = v * b0               # c31v
    Y[2, 9] = r * b0               # c31r
    Y[2, 10] = u * b1              # c32u
    Y[0, 11] = b0                  # d11
    Y[1, 12] = b1                  # d22
    Y[1, 13] = b2                  # d23
    Y[2, 14] = b1                  # d32
    Y[2, 15] = b2                  # d33
    # fmt: on
    for k in range(N_PARAMS):  # rotate each body-frame column to the earth frame
        y0 = Y[0, k]
        y1 = Y[1, k]
        Y[0, k] = c * y0 - s * y1
        Y[1, k] = s * y0 + c * y1
