"""Threads that behave (D41): how many threads the threaded kernels use, and when they are used at all.

A library must not take over its process's threads (a training loop's torch threads, Ray's workers). So:

- Batches below :data:`THREADED_MIN_B` episodes (a single environment, an SB3 vector env of 64, an evaluation's
  seeds) run the serial kernel, which never starts numba's threading layer. On this project's 2-core machine
  shared with other jobs (load average 5-8), the threaded kernel was slower than the serial one at every B
  up to 4096 (0.04x at B = 64, 0.5x at 1024, 0.8x at 4096) and burned up to 25x the CPU time per agent-slot:
  each slot waits for the second thread to be scheduled (docs/PERFORMANCE.md, "Threads that behave"); on
  idle cores it is about 2x faster from B = 1024 on.
- Larger batches run the threaded kernel with :func:`get_num_threads` threads: the value given to
  :func:`set_num_threads`, else the environment variable ``ETC_MARL_NUM_THREADS``, else numba's maximum
  (``NUMBA_NUM_THREADS``, the number of cores). With 1 the serial kernel is used whatever B.
- numba's thread count is set for the call only and put back after it, so other numba code in the process
  keeps its own.
- Starting numba's OpenMP layer calls ``omp_set_num_threads(NUMBA_NUM_THREADS)``; when torch was imported first
  that lands in torch's libgomp and resets ``torch.get_num_threads()`` (measured: 1 → 2). The layer is therefore
  started here, once, and torch's count put back as it was.

Which kernel runs never changes a result: the serial and threaded kernels agree bit for bit.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import numba
from numba import config

__all__ = ["ENV_VAR", "THREADED_MIN_B", "get_num_threads", "run_threaded", "set_num_threads", "use_threaded"]

#: The environment variable read when :func:`set_num_threads` was not called.
ENV_VAR = "ETC_MARL_NUM_THREADS"
#: From this many episodes on a batch runs the threaded kernel (if more than one thread is allowed).
THREADED_MIN_B = 1024

_count: int | None = None  # set_num_threads' value, or the environment's once read


def max_threads() -> int:
    """numba's maximum number of threads (``NUMBA_NUM_THREADS``), fixed for the process."""
    return max(1, int(config.NUMBA_NUM_THREADS))


def _checked(value: object, name: str) -> int:
    top = max_threads()
    ok = isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= top
    if not ok:
        raise ValueError(f"{name}: got {value!r}, expected an integer from 1 to {top} (numba's NUMBA_NUM_THREADS)")
    return int(value)


def set_num_threads(num_threads: int | None) -> None:
    """Threads for the threaded kernels from now on (1: always the serial kernel); None: back to the default
    (``ETC_MARL_NUM_THREADS``, else numba's maximum). Never changes torch's or numba's own setting."""
    global _count
    _count = None if num_threads is None else _checked(num_threads, "num_threads")


def get_num_threads() -> int:
    """The threads a threaded kernel runs with (module docstring)."""
    global _count
    if _count is None:
        raw = os.environ.get(ENV_VAR)
        if raw is None or raw.strip() == "":
            return max_threads()
        try:
            value: object = int(raw)
        except ValueError:
            value = raw
        _count = _checked(value, ENV_VAR)
    return _count


def use_threaded(num_episodes: int) -> bool:
    """Whether a batch of ``num_episodes`` runs the threaded kernel by default."""
    return num_episodes >= THREADED_MIN_B and get_num_threads() > 1


def _start_layer() -> None:
    """Start numba's threading layer once, leaving torch's thread count as it was (module docstring)."""
    from numba.np.ufunc import parallel

    if getattr(parallel, "_is_initialized", False):  # numba's private flag (0.68); were it gone: checked per call
        return
    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    numba.get_num_threads()  # launches the layer
    if torch is not None and torch.get_num_threads() != before:
        torch.set_num_threads(before)


def run_threaded(kernel: Callable[..., Any], *args: Any) -> Any:
    """``kernel(*args)``, a ``parallel=True`` numba function, with :func:`get_num_threads` threads; numba's
    count for this thread is put back afterwards."""
    _start_layer()
    want = get_num_threads()
    prev = numba.get_num_threads()
    if want == prev:
        return kernel(*args)
    numba.set_num_threads(want)
    try:
        return kernel(*args)
    finally:
        numba.set_num_threads(prev)
