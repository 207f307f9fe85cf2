"""Counter-based perturbations: prefix-consistent, bounded by D_max, with the statistics each process claims."""

from __future__ import annotations

import numpy as np
import pytest

from etc_marl.core.disturbances import GUSTS, IID, OU, episode_key, fill, uniform01

DT = 0.01


def _draw(process, slots, *, N=3, n=2, seed=7, dmax=6.0, params=(0.0, 0.0, 0.0, 0.0), chunk=None):
    """d [slots, N, n] of one episode, drawn chunk by chunk (default: one chunk)."""
    chunk = chunk or slots
    state = np.zeros((1, N, n))
    out = []
    for start in range(0, slots, chunk):
        buf = np.zeros((1, min(chunk, slots - start), N, n))
        fill(
            np.array([process], dtype=np.int64),
            np.array([episode_key(seed)]),
            np.array([start]),
            np.full((1, N), dmax),
            DT,
            np.array([params], dtype=np.float64),
            state,
            buf,
        )
        out.append(buf[0])
    return np.concatenate(out)


@pytest.mark.parametrize(("process", "params"), [(IID, ()), (GUSTS, (1.0, 0.3, 0.1)), (OU, (0.5, 0.5))])
def test_a_prefix_does_not_depend_on_the_horizon_nor_on_the_chunking(process, params):
    params = tuple(params) + (0.0,) * (4 - len(params))
    long = _draw(process, 600, params=params)
    short = _draw(process, 200, params=params)
    chunked = _draw(process, 600, params=params, chunk=64)
    np.testing.assert_array_equal(long[:200], short)
    np.testing.assert_array_equal(long, chunked)


def test_uniform01_is_uniform_and_depends_on_every_argument():
    u = np.array([uniform01(np.uint64(3), 1, a, k, 0) for a in range(10) for k in range(20_000)])
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 4 * np.sqrt(1 / 12 / u.size)
    counts = np.histogram(u, bins=50, range=(0, 1))[0]
    chi2 = ((counts - u.size / 50) ** 2 / (u.size / 50)).sum()
    assert chi2 < 100  # 49 degrees of freedom: P(χ² > 100) < 1e-5
    base = uniform01(np.uint64(3), 1, 2, 5, 0)
    for args in ((4, 1, 2, 5, 0), (3, 2, 2, 5, 0), (3, 1, 3, 5, 0), (3, 1, 2, 6, 0), (3, 1, 2, 5, 1)):
        assert uniform01(np.uint64(args[0]), *args[1:]) != base


def test_iid_is_the_papers_uniform_draw():
    d = _draw(IID, 20_000, dmax=6.0)
    h = 6.0 / np.sqrt(3.0)
    assert np.abs(d).max() <= h
    assert np.linalg.norm(d, axis=-1).max() <= 6.0
    np.testing.assert_allclose(d.var(), h**2 / 3, rtol=0.02)
    assert abs(d.mean()) < 0.02


def test_gusts_spend_the_stationary_fraction_of_time_in_a_gust():
    calm, gust = 0.4, 0.1  # gust a fifth of the time, in bursts of 0.1 s on average
    d = _draw(GUSTS, 400_000, N=1, n=2, params=(calm, gust, 0.0, 0.0))
    in_gust = np.abs(d[:, 0, :]).max(axis=-1) > 0  # calm_level 0: no perturbation outside gusts
    frac = in_gust.mean()
    assert abs(frac - gust / (calm + gust)) < 0.02
    starts = np.flatnonzero(np.diff(in_gust.astype(int)) == 1)
    mean_burst = in_gust.sum() / max(1, starts.size) * DT
    assert abs(mean_burst - gust) / gust < 0.1


def test_ou_is_bounded_and_correlated_at_its_time_constant():
    tau = 0.5
    d = _draw(OU, 200_000, N=1, n=1, dmax=10.0, params=(tau, 0.3, 0.0, 0.0))[:, 0, 0]
    h = 10.0 / np.sqrt(3.0)
    assert np.abs(d).max() <= h
    lag = 50  # 0.5 s = τ
    rho = np.corrcoef(d[:-lag], d[lag:])[0, 1]
    assert abs(rho - np.exp(-lag * DT / tau)) < 0.05
    np.testing.assert_allclose(d.std(), 0.3 * h, rtol=0.1)


def test_seeds_and_agents_draw_different_perturbations():
    a = _draw(IID, 50, seed=1)
    b = _draw(IID, 50, seed=2)
    assert not np.array_equal(a, b)
    assert not np.array_equal(a[:, 0], a[:, 1])
