"""The sweep's Ray backend: each batch a Ray task, on a running cluster or on a local one started for the run.

Workers get one numba thread each and the serial kernel (:data:`WORKER_ENV`, through the tasks'
``runtime_env``): two workers with two numba threads each on two cores ran 10–25× slower than one thread each,
and numba's OpenMP layer would reset torch's thread count in a worker (D41). Before the first task the driver
runs one draw of each kind of batch (system × policy class), so numba compiles the kernels once, here, into its
on-disk cache, which every worker on this machine then loads instead of compiling again (≈ 45 s each on a cold
cache). On a cluster of several machines each machine compiles once, in its first worker.

Tasks return their rows; the driver writes each batch's file as its task finishes, so the workers need no
shared file system — only the package (``pip install etc_marl`` on every node) and, for learned or schedule
policies, nothing else: the policy objects travel with the tasks. A worker that cannot import the package (or
one of its dependencies) stops the run with a :class:`WorkerImportError` that names the module and what to
install, not the worker's traceback.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import re
import socket
from collections.abc import Callable, Iterator

from etc_marl.core.simulator import system_key
from etc_marl.sweep.batch import BatchTask, run_batch
from etc_marl.sweep.extras import MissingSweepExtraError, import_ray

__all__ = [
    "WORKER_ENV",
    "WorkerImportError",
    "check_address",
    "ray_session",
    "run_ray",
    "warm_cache",
    "worker_options",
]

#: seconds a cluster's address has to answer a TCP connection (ray.init itself retries for minutes)
CONNECT_TIMEOUT = 5.0


def check_address(address: str) -> None:
    """A ValueError naming ``address`` when it is no Ray address ("auto", "HOST:PORT", "ray://HOST:PORT") or
    nothing answers at it: ray.init would otherwise retry the connection for minutes before failing."""
    if address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(
            f"address: got {address!r}, expected auto, HOST:PORT (the head's GCS, 6379 by default) or "
            "ray://HOST:PORT (Ray Client, 10001)"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT).close()
    except OSError as err:
        raise ValueError(
            f"address: got {address!r}, where no Ray cluster answers ({err.strerror or err}); expected a running "
            "cluster's address (`ray start --head` prints it), or no address to start a local cluster"
        ) from None


class WorkerImportError(MissingSweepExtraError):
    """A Ray worker could not import etc_marl or one of its dependencies (the cluster lacks the package)."""


def worker_import_error(err: BaseException) -> WorkerImportError | None:
    """The clear error for a task that failed because its worker could not import a module (None otherwise):
    Ray reports it as "The remote function failed to import on the worker … No module named 'etc_marl'"."""
    found = re.search(r"No module named '([\w.]+)'", str(err))
    if found is None:
        return None
    from etc_marl import __version__

    module = found.group(1)
    if module.split(".")[0] == "etc_marl":
        what = (
            f"cannot import etc_marl ({module!r}): install the package, the driver's version, in the Python "
            f"environment of every node of the cluster — pip install 'etc_marl[ray]=={__version__}' (or pip "
            "install -e PATH of this checkout) —"
        )
    else:
        what = (
            f"cannot import {module!r}, which the batches need: install it (or the etc_marl extra that brings it) "
            "in the Python environment of every node of the cluster"
        )
    return WorkerImportError(
        f"the Ray workers {what} and restart the cluster (ray stop; ray start ...), or run with backend 'local'"
    )


@contextlib.contextmanager
def ray_session(address: str | None = None, workers: int | None = None) -> Iterator[None]:
    """Ray connected for the block: to the cluster at ``address``, or a local cluster of ``workers`` CPUs (default
    every core) started for it and shut down after it; a session already open in this process is used as it is
    (several :func:`run_ray` calls then share one cluster: a comparison's two rounds of points)."""
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        kwargs = {"include_dashboard": False, "logging_level": "ERROR"}
        if address is None:
            ray.init(num_cpus=workers, **kwargs)
        else:
            check_address(address)
            try:
                ray.init(address=address, **kwargs)
            except ConnectionError as err:  # "auto" and no cluster running, or one that went away
                raise ValueError(f"address: got {address!r}, where no Ray cluster answers ({err})") from None
    try:
        yield
    finally:
        if started:
            ray.shutdown()


#: the environment of the workers: one numba thread, numba's own thread pool (no OpenMP), etc_marl serial
WORKER_ENV = {
    "ETC_MARL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "NUMBA_THREADING_LAYER": "workqueue",
    "OMP_NUM_THREADS": "1",
}


def worker_options() -> dict:
    """The options of every task the sweep sends: one CPU, and :data:`WORKER_ENV` in the worker's environment."""
    return {"num_cpus": 1, "runtime_env": {"env_vars": dict(WORKER_ENV)}}


def warm_cache(tasks: list[BatchTask]) -> int:
    """Run the first draw of one task per (system, policy class) in this process, so that numba's on-disk cache
    holds every kernel the tasks need; returns how many were run."""
    seen = set()
    for t in tasks:
        kind = (system_key(t.scenarios[0]), type(t.policy).__qualname__)
        if kind in seen:
            continue
        seen.add(kind)
        one = dataclasses.replace(t, policy=copy.deepcopy(t.policy), scenarios=t.scenarios[:1], seeds=t.seeds[:1])
        run_batch(one)
    return len(seen)


def run_ray(
    tasks: list[BatchTask],
    done: Callable[[BatchTask, dict], None],
    *,
    address: str | None = None,
    workers: int | None = None,
) -> None:
    """Run ``tasks`` as Ray tasks, calling ``done(task, columns)`` in the driver as each finishes.

    ``address``: a running cluster ("auto", "ray://host:10001", "host:6379"); None starts a local one for the
    run (``workers`` CPUs, default every core) and shuts it down afterwards. ``workers``: tasks at most in
    flight (default: the cluster's CPUs). A Ray session already open in this process is used as it is.
    """
    ray = import_ray()
    warm_cache(tasks)
    own = not ray.is_initialized() and address is None
    with ray_session(address, workers):
        remote = ray.remote(run_batch).options(**worker_options())
        limit = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        # on a cluster of our own its CPUs bound the tasks running, and a second task queued per worker leaves no
        # idle gap between two; on someone else's cluster ``workers`` itself is the bound
        cap = 2 * limit if own or workers is None else workers
        queue = list(tasks)
        queue.reverse()  # pop() from the end: submitted in batch order
        running: dict = {}
        while queue or running:
            while queue and len(running) < cap:
                t = queue.pop()
                running[remote.remote(t)] = t
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                t = running.pop(ref)
                try:
                    cols = ray.get(ref)
                except ray.exceptions.RayError as err:
                    clear = worker_import_error(err)
                    if clear is None:
                        raise
                    for r in running:
                        ray.cancel(r)
                    raise clear from None
                done(t, cols)
