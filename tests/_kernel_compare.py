"""What the bit-for-bit kernel comparisons (test_kernels_soa, test_kernels_soa_edges, test_ship_kernel) share: the
arrays they compare, how, and the decisions both simulators of a pair are stepped with.

A plain module beside the tests, imported as ``import _kernel_compare`` like paper_reference: tests/ has no
__init__.py and pytest's default import mode (prepend; pyproject.toml sets none) puts the folder on sys.path.
"""

from __future__ import annotations

import numpy as np

#: The state and output arrays of a BatchSimulator that must hold the same bits on both sides of a pair.
ARRAYS = (
    "X", "theta_msg", "slots", "P", "eps0", "gbar", "sbar", "sides", "_ctc", "diverged", "messages",
    "last_broadcast", "delivered", "_d_pos",
)  # fmt: skip
#: With per-edge estimates, also the edges' estimates and the channel's state.
EDGE_ARRAYS = ARRAYS + ("_XE", "_thm_e", "_version", "_ch_acked", "_ch_lost")


def bits(a: np.ndarray) -> np.ndarray:
    """The array's raw bits (−0.0 ≠ 0.0, NaN payloads compared), for an exact comparison."""
    a = np.ascontiguousarray(a)
    return a.view(np.int64) if a.dtype == np.float64 else a


def assert_same(ref, fast, where: str, names: tuple[str, ...] = ARRAYS) -> None:
    """Raise naming the first array of ``names`` whose bits differ between the two simulators (and where)."""
    for name in names:
        a, b = bits(getattr(ref, name)), bits(getattr(fast, name))
        if not np.array_equal(a, b):
            raise AssertionError(f"{where}: {name} differs (first entries {np.argwhere(a != b)[:3].tolist()})")


def theorem1(sim, k: int) -> np.ndarray:
    """Theorem 1's decisions [B, N] for slot k."""
    return sim.trigger()


def random_decisions(seed: int):
    """Random decisions (each agent sends with probability 0.3), the same draw for both simulators at slot k."""
    rng = np.random.default_rng(seed)
    cache = {}

    def decide(sim, k):
        if k not in cache:
            cache[k] = rng.random((sim.B, sim.N)) < 0.3
        return cache[k]

    return decide


class CountedRuns:
    """Wraps an SoA entry point: how many slots it ran (returned True)."""

    def __init__(self, fn):
        self.fn, self.ran = fn, 0

    def __call__(self, *args):
        ok = self.fn(*args)
        self.ran += bool(ok)
        return ok
