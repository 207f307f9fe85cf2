"""The observation's symlog, sign(x)·log(1 + |x|) rounded to float32, in loops the compiler vectorises (D74).

The observation fill spent about 80 % of its time in the C library's ``log1p`` (one call per nonzero entry,
6–12 ns each on the 2-core machine; docs/PERFORMANCE.md "The observation's log1p"). Here each block of entries
first gets a fast ``log1p`` written as plain arithmetic that LLVM vectorises — the reduction u = 1 + x = 2ᵏ·m
with m in [√2/2, √2), log m = 2 atanh(s) with s = (m − 1)/(m + 1) by its odd series, and the correction
(x − (u − 1))/u for the rounding of 1 + x — and then the float32 the observation stores is taken from it only
where that is certain:

- the fast value y and the library's value both lie within a relative :data:`TRUST` of log1p(x) (the fast one
  differs from the library's by at most 2⁻⁵⁰·⁴ as measured, and the test bounds it by 2⁻⁴⁸, tests/test_symlog.py;
  the library's own error is below one ulp, 2⁻⁵²);
- so if y·(1 − TRUST) and y·(1 + TRUST) round to the same float32, the library's value rounds to it too
  (rounding is monotonic), and that float32 is stored;
- otherwise (an interval that straddles a float32 rounding boundary: about one entry in 30 000 at TRUST = 2⁻⁴⁰,
  the interval's width over a float32 ulp), and
  for an entry that is not finite or beyond 10³⁰⁰, the library's ``log1p`` is called as before.

The stored float32 is therefore the one the library's ``log1p`` gives, entry for entry (the observation is the
same array, bit for bit); only the float64 intermediate differs, and nothing else reads it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: the relative error trusted for both the fast and the library's log1p (module docstring)
TRUST = 2.0**-40
#: beyond this (and for inf and NaN) the library's log1p is called
LARGE = 1e300
_LN2 = 0.6931471805599453
_SQRT2 = 1.4142135623730951
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)
_ONE_BITS = np.uint64(0x3FF0000000000000)
# 2/(2j + 1), j = 1 … 9: log m = 2s + s·z·Σ_j c_j z^(j−1), z = s² ≤ 0.0295 (|s| ≤ 0.1716); the first term left
# out, z⁹·2/21, is below 2⁻⁵⁰ of log m
_C1, _C2, _C3, _C4, _C5 = 2.0 / 3.0, 2.0 / 5.0, 2.0 / 7.0, 2.0 / 9.0, 2.0 / 11.0
_C6, _C7, _C8, _C9 = 2.0 / 13.0, 2.0 / 15.0, 2.0 / 17.0, 2.0 / 19.0


@njit(cache=True, nogil=True, _nrt=False, error_model="numpy")
def fast_log1p(a, u, w, y):
    """y[j] ≈ log1p(a[j]) for a[j] ≥ 0 (finite, ≤ :data:`LARGE`; other entries give a meaningless y[j]), within
    a relative 2⁻⁵⁰; ``u``, ``w`` float64 scratch of a's length. Each loop has no branch, so LLVM vectorises it.
    a, u, w, y: [K]."""
    K = a.shape[0]
    for j in range(K):
        u[j] = 1.0 + a[j]
    ub = u.view(np.uint64)
    wb = w.view(np.uint64)
    for j in range(K):  # m = u / 2ᵏ in [1, 2): u's mantissa under the exponent of 1.0 (u ≥ 1: no sign, no subnormal)
        wb[j] = (ub[j] & _MANTISSA) | _ONE_BITS
    for j in range(K):
        x = a[j]
        uj = u[j]
        k = float(np.int32(ub[j] >> np.uint64(52))) - 1023.0  # int32: AVX2 converts those four at a time
        m = w[j]
        big = m > _SQRT2
        m = m * 0.5 if big else m
        k = k + 1.0 if big else k
        f = m - 1.0  # exact: m in [√2/2, √2)
        # one division for s = f/(m + 1) and the correction's 1/u: the fast value needs 2⁻⁴⁰, not correct rounding
        mp = m + 1.0
        d = 1.0 / (mp * uj)
        s = f * (uj * d)
        z = s * s
        # Σ_j c_j z^(j−1), j = 1 … 9, by Estrin's scheme (a short dependency chain: the loop is latency-bound)
        z2 = z * z
        z4 = z2 * z2
        q0 = (_C1 + _C2 * z) + (_C3 + _C4 * z) * z2
        q1 = (_C5 + _C6 * z) + (_C7 + _C8 * z) * z2
        p = q0 + (q1 + _C9 * z4) * z4
        logm = 2.0 * s + s * (z * p)
        y[j] = k * _LN2 + logm + (x - (uj - 1.0)) * (mp * d)


@njit(cache=True, nogil=True, _nrt=False, error_model="numpy")
def symlog_f32(raw, scratch, out):
    """out[j] = float32(sign(raw[j])·log1p(|raw[j]|)) as the C library's log1p gives it, and float32(raw[j]) for a
    zero (module docstring). raw: [K] float64; scratch: [4, ≥ K] float64; out: [K] float32."""
    K = raw.shape[0]
    a = scratch[0, :K]
    y = scratch[3, :K]
    for j in range(K):
        a[j] = abs(raw[j])
    fast_log1p(a, scratch[1, :K], scratch[2, :K], y)
    redo = scratch[1, :K]  # 1.0 where the library's log1p decides (fast_log1p is done with its scratch)
    for j in range(K):  # no branch: vectorised
        r = y[j]
        sure = a[j] <= LARGE and np.float32(r * (1.0 - TRUST)) == np.float32(r * (1.0 + TRUST))
        redo[j] = 0.0 if sure else 1.0
        out[j] = np.float32(np.copysign(r, raw[j]))  # ±0 stays ±0 (the fast log1p(0) is 0)
    for j in range(K):
        if redo[j] != 0.0:  # as the fill always did it (NaN and ±inf included)
            x = raw[j]
            out[j] = np.float32(np.log1p(x) if x >= 0.0 else -np.log1p(-x))
