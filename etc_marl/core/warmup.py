"""A first run's second core: compile the observation's entry points in a helper process while this one compiles
the slot (D67).

On an empty numba cache a simulator's first slot compiles, one function after the other on one core, the slot
(``kernels.slot_serial_di`` → ``_episode_slot`` → ``_rhs``, ≈ 60 % of the compilation), then the agents'
observation inside it (``kernels._observe_episode``, ≈ 25 %), then the policies' observation fill
(``observation._fill``, ≈ 7 %) (docs/PERFORMANCE.md "The first run again"). :func:`compile_helper` starts
``python -m etc_marl.core.warmup`` on the batch's scenario: it builds a one-episode simulator of that scenario
and calls :meth:`BatchSimulator.observe_now` (``kernels.observe_*`` → ``_observe_episode``) and an
:class:`~etc_marl.core.observation.Observer` (``observation._fill``) — no reset, no slot: nothing the main process
compiles at the same moment — and exits; numba writes each compiled function to its on-disk cache as it finishes,
and the main process, reaching ``_observe_episode`` inside the slot's compilation, loads it from there instead of
compiling it (numba looks in the cache before compiling every function).

Safe: the helper compiles with the signatures the main process uses (the same simulator's arrays; kernel
arguments do not depend on B or on the mission's values), so both processes write the same cache keys, and
numba writes each index and data file to a temporary name and renames it; a file not yet written is compiled by
the main process as before. Results cannot change: the cache holds the same compiled functions either way.
Never in the way: no helper when the cache already holds those functions (a warm run), when
``ETC_MARL_COMPILE_HELPER=0``, or when it cannot start; it writes nothing to the terminal, and leaving the
``with`` block ends it if it is still running. A cache directory it cannot write leaves the main process
compiling as before.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from etc_marl.scenario import Scenario

#: ``ETC_MARL_COMPILE_HELPER=0`` never starts a helper
ENV = "ETC_MARL_COMPILE_HELPER"


def observation_dispatchers() -> list:
    """The compiled functions the helper warms (numba dispatchers), whatever the scenario."""
    from etc_marl.core import kernels as kn
    from etc_marl.core import observation

    return [kn._observe_episode, observation._fill]


def cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds an index for ``dispatcher`` (some signature of it, compiled by this
    version of its source file). Reads numba's cache object; False where that is not available."""
    try:
        impl = dispatcher._cache._cache_file
        return bool(impl._load_index())
    except Exception:  # noqa: BLE001 — any numba without these internals: treat as not cached
        return False


def wanted(scenario: Scenario) -> bool:
    """Whether :func:`compile_helper` would start a helper for ``scenario`` (not disabled, a function not cached)."""
    if os.environ.get(ENV, "1").strip() == "0":
        return False
    return not all(cached(d) for d in observation_dispatchers())


def helper_command() -> list[str]:
    """The helper's command line. ``-P``: the working directory is not put first on the helper's ``sys.path``, so
    that run from a clone of the repository (the README's first command) the helper imports the installed package
    whose cache the main process reads, not the clone's source tree beside it (whose cache nobody reads)."""
    return [sys.executable, "-P", "-m", "etc_marl.core.warmup"]


def helper_env() -> dict[str, str]:
    """The helper's environment: this process's, with the folder this process imported ``etc_marl`` from first on
    ``PYTHONPATH`` (the same package, so the same cache files, whatever else the helper's path holds)."""
    import etc_marl

    root = str(Path(etc_marl.__file__).resolve().parents[1])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    return env


@contextmanager
def compile_helper(scenario: Scenario, normalization: str = "symlog", history: bool = False) -> Iterator[bool]:
    """Within the block, a helper process compiles ``scenario``'s observation entry points (module docstring);
    yields whether one was started. Ends it on leaving the block if it has not finished."""
    proc = None
    if wanted(scenario):
        job = {"scenario": scenario.to_dict(), "normalization": normalization, "history": bool(history)}
        try:
            proc = subprocess.Popen(
                helper_command(),
                env=helper_env(),
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            proc.stdin.write(json.dumps(job).encode())
            proc.stdin.close()
        except (OSError, ValueError):
            if proc is not None:
                _end(proc)
            proc = None
    try:
        yield proc is not None
    finally:
        if proc is not None:
            _end(proc)


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def warm(scenario: Scenario, normalization: str = "symlog", history: bool = False) -> None:
    """The helper's work, in this process: compile (or load) ``scenario``'s observation entry points."""
    from etc_marl.core.observation import Observer
    from etc_marl.core.simulator import BatchSimulator

    sim = BatchSimulator(scenario)
    sim.observe_now()  # kernels.observe_* → _observe_episode, with the slot's argument types
    Observer(sim, normalization, history=history)()  # observation._fill


def main() -> int:
    job = json.loads(sys.stdin.read())
    warm(Scenario.from_dict(job["scenario"]), job["normalization"], job["history"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
