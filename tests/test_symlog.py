"""The observation's symlog (D74): the fast log1p's error, and its float32 equal to the C library's log1p's, bit
for bit, on wide samples, on special values and on entries built to land next to a float32 rounding boundary."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from etc_marl.core.symlog import TRUST, fast_log1p, symlog_f32


@njit(cache=True)
def _library_log1p(a, y):
    for j in range(a.shape[0]):
        y[j] = np.log1p(a[j])


def _symlog_reference(raw: np.ndarray) -> np.ndarray:
    """float32(sign(x)·log1p(|x|)) by Python's math.log1p (the C library's), zeros kept with their sign."""
    return np.array(
        [np.float32(math.log1p(x) if x >= 0.0 else -math.log1p(-x)) if x != 0.0 else np.float32(x) for x in raw],
        dtype=np.float32,
    )


def _symlog(raw: np.ndarray) -> np.ndarray:
    out = np.empty(raw.size, np.float32)
    symlog_f32(np.ascontiguousarray(raw, dtype=np.float64), np.empty((4, raw.size)), out)
    return out


@pytest.mark.parametrize("decades", [(-320, -300), (-40, -10), (-10, -3), (-3, 0), (0, 3), (3, 40), (40, 300)])
def test_the_fast_log1p_is_within_2_to_the_minus_48_of_the_librarys(decades):
    rng = np.random.default_rng(abs(decades[0]) + 7)
    a = 10.0 ** rng.uniform(*decades, 200_000)
    y, ref = np.empty_like(a), np.empty_like(a)
    fast_log1p(a, np.empty_like(a), np.empty_like(a), y)
    _library_log1p(a, ref)
    rel = np.abs(y - ref) / np.maximum(ref, np.finfo(float).tiny)
    assert rel.max() < 2.0**-48  # measured ≤ 2⁻⁵⁰·⁴; TRUST is 2⁻⁴⁰
    assert 2.0**-48 < TRUST


def test_symlog_f32_is_the_librarys_float32_bit_for_bit():
    rng = np.random.default_rng(11)
    raw = 10.0 ** rng.uniform(-12, 12, 100_000) * rng.choice([-1.0, 1.0], 100_000)
    raw[::7] = np.round(raw[::7])  # small integers, as the slots since a broadcast
    special = [0.0, -0.0, np.inf, -np.inf, 5e-324, -5e-324, 1e-310, 2.0**-54, 2.0**-29, math.sqrt(2) - 1]
    special += [math.sqrt(2), 1.0, 2.0**53, 1e300, -1e300, 1.5e300, 1.7e308, -1.7e308]
    raw = np.concatenate([raw, special])
    got, want = _symlog(raw), _symlog_reference(raw)
    assert got.view(np.uint32).tolist() == want.view(np.uint32).tolist()  # zeros' signs included
    nan = _symlog(np.array([np.nan, -np.nan]))
    assert np.isnan(nan).all()


def test_entries_next_to_a_float32_rounding_boundary_take_the_librarys_value():
    """log1p(x) placed within a few float64 ulps of the midpoint between two float32 values: the fast value cannot
    tell the rounding there, so the library's log1p decides (the fallback), and the float32 is still its."""
    rng = np.random.default_rng(5)
    v = (10.0 ** rng.uniform(-6, 2.5, 20_000)).astype(np.float32)
    mid = (v.astype(np.float64) + np.nextafter(v, np.float32(np.inf)).astype(np.float64)) / 2.0
    raw = np.expm1(mid) * np.nextafter(1.0, rng.choice([0.0, 2.0], mid.size))  # one ulp either side
    got, want = _symlog(raw), _symlog_reference(raw)
    assert got.view(np.uint32).tolist() == want.view(np.uint32).tolist()
    # and these are the entries the fast value would not have rounded as the library does, some of them
    y = np.empty_like(raw)
    fast_log1p(np.abs(raw), np.empty_like(raw), np.empty_like(raw), y)
    assert (
        np.count_nonzero(y.astype(np.float32) != want)
        + np.count_nonzero((y * (1 - TRUST)).astype(np.float32) != (y * (1 + TRUST)).astype(np.float32))
        > 1000
    )
