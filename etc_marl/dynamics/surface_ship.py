"""Surface ship (SS), eq:dynamics ship, expressed in the earth frame (decision 5).

Body frame: M_b v̇ + C_b(v) v + D_b v = τ_b + d_b with v = (u, v, r) = J(ψ)ᵀ q̇, q = (x, y, ψ). In the earth
frame (J is a rotation, so J⁻ᵀ = J):

    M(q) = J M_b Jᵀ,   C(q, q̇) = J [C_b(Jᵀ q̇) − M_b Jᵀ J̇ + D_b] Jᵀ,   Jᵀ J̇ = ψ̇ S,  S = [[0,−1,0],[1,0,0],[0,0,0]]

Linear parametrisation (A3, decision 4): one parameter per non-zero entry of M_b, C_b and D_b,

    θ = [m11, m22, m23, m32, m33 | c13v, c13r, c23u, c31v, c31r, c32u | d11, d22, d23, d32, d33]

with M_b = [[m11,0,0],[0,m22,m23],[0,m32,m33]], C_b(v) = [[0,0,c13v·v + c13r·r],[0,0,c23u·u],
[c31v·v + c31r·r, c32u·u, 0]], D_b = [[d11,0,0],[0,d22,d23],[0,d32,d33]]. The term −M_b Jᵀ J̇ is written
with the M_b parameters, so an estimate θ̂ gives the estimate Ĉ the paper builds from Y and θ̄
(eq:ModeleLineaire). Vectors are [3], θ is [16].
"""

import numpy as np
from numba import njit

N_DIM = 3
N_PARAMS = 16
THETA_NOMINAL = np.array([
    25.8, 33.8, 1.0115, 1.0115, 2.76,            # M_b
    -33.8, -1.0115, 25.8, 33.8, 1.0115, -25.8,   # C_b(v)
    0.72, 0.86, -0.11, -0.11, -0.5,              # D_b (D_b[3,3] = −0.5 as printed, decision 5)
])
#: For each parameter, the (matrix, row, column) of the paper's Hadamard mismatch Ξ it belongs to
#: (matrix 0 = Ξ^M, 1 = Ξ^C, 2 = Ξ^D). c13v and c13r share C_b's entry (1,3), c31v and c31r share (3,1):
#: (1 + 0.1 Ξ) ⊙ C_b multiplies the whole entry, so θ̄(0) = θ ⊙ (1 + 0.1 Ξ) reproduces it exactly.
HADAMARD_ENTRY = (
    (0, 0, 0), (0, 1, 1), (0, 1, 2), (0, 2, 1), (0, 2, 2),
    (1, 0, 2), (1, 0, 2), (1, 1, 2), (1, 2, 0), (1, 2, 0), (1, 2, 1),
    (2, 0, 0), (2, 1, 1), (2, 1, 2), (2, 2, 1), (2, 2, 2),
)


@njit(cache=True, inline="always")
def _to_body(psi_c, psi_s, x, k):
    """k-th component of Jᵀ x."""
    if k == 0:
        return psi_c * x[0] + psi_s * x[1]
    if k == 1:
        return -psi_s * x[0] + psi_c * x[1]
    return x[2]


@njit(cache=True, inline="always")
def _to_earth(c, s, b0, b1, b2, out):
    """out = J (b0, b1, b2)."""
    out[0] = c * b0 - s * b1
    out[1] = s * b0 + c * b1
    out[2] = b2


@njit(cache=True, inline="always")
def mass_apply(theta, q, x, out):
    """out = M(q) x = J M_b Jᵀ x."""
    c = np.cos(q[2])
    s = np.sin(q[2])
    a0 = _to_body(c, s, x, 0)
    a1 = _to_body(c, s, x, 1)
    a2 = x[2]
    _to_earth(c, s, theta[0] * a0, theta[1] * a1 + theta[2] * a2, theta[3] * a1 + theta[4] * a2, out)


@njit(cache=True, inline="always")
def coriolis_apply(theta, q, qd, y, out):
    """out = C(q, q̇) y = J [C_b(v) − ψ̇ M_b S + D_b] Jᵀ y."""
    c = np.cos(q[2])
    s = np.sin(q[2])
    u = _to_body(c, s, qd, 0)
    v = _to_body(c, s, qd, 1)
    r = qd[2]
    b0 = _to_body(c, s, y, 0)
    b1 = _to_body(c, s, y, 1)
    b2 = y[2]
    # C_b(v) b
    f0 = (theta[5] * v + theta[6] * r) * b2
    f1 = theta[7] * u * b2
    f2 = (theta[8] * v + theta[9] * r) * b0 + theta[10] * u * b1
    # − r M_b S b with S b = (−b1, b0, 0)
    f0 += r * theta[0] * b1
    f1 -= r * theta[1] * b0
    f2 -= r * theta[3] * b0
    # D_b b
    f0 += theta[11] * b0
    f1 += theta[12] * b1 + theta[13] * b2
    f2 += theta[14] * b1 + theta[15] * b2
    _to_earth(c, s, f0, f1, f2, out)


@njit(cache=True, inline="always")
def mass_solve(theta, q, rhs, out):
    """out = M(q)⁻¹ rhs = J M_b⁻¹ Jᵀ rhs (M_b block-diagonal: 1×1 surge, 2×2 sway–yaw)."""
    c = np.cos(q[2])
    s = np.sin(q[2])
    a0 = _to_body(c, s, rhs, 0)
    a1 = _to_body(c, s, rhs, 1)
    a2 = rhs[2]
    det = theta[1] * theta[4] - theta[2] * theta[3]
    _to_earth(c, s, a0 / theta[0], (theta[4] * a1 - theta[2] * a2) / det, (-theta[3] * a1 + theta[1] * a2) / det, out)


@njit(cache=True, inline="always")
def regressor(q, qd, x1, x2, Y):
    """Y[3, 16] = Y(q, q̇, x1, x2): column k is J times the body-frame contribution of θ_k."""
    c = np.cos(q[2])
    s = np.sin(q[2])
    u = _to_body(c, s, qd, 0)
    v = _to_body(c, s, qd, 1)
    r = qd[2]
    a0 = _to_body(c, s, x1, 0)
    a1 = _to_body(c, s, x1, 1)
    a2 = x1[2]
    b0 = _to_body(c, s, x2, 0)
    b1 = _to_body(c, s, x2, 1)
    b2 = x2[2]
    for k in range(N_PARAMS):
        for m in range(N_DIM):
            Y[m, k] = 0.0
    # body-frame columns: (row, value) pairs, rotated by J below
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
    for k in range(N_PARAMS):
        y0 = Y[0, k]
        y1 = Y[1, k]
        Y[0, k] = c * y0 - s * y1
        Y[1, k] = s * y0 + c * y1
