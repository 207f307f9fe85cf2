"""Batches: the unit of work of ``etc-marl sweep``, ``compare`` and ``reproduce`` — what a backend runs, the
table it returns, and the folder of Parquet files that makes a run resumable (D55).

A :class:`BatchTask` holds everything its rows depend on — the draws' scenarios, their seeds, the policy
object — and ``job``, the module-level function that turns it into columns ({name: [value per row]}), so
that :func:`run_batch` is a pure function of the task: the local backend (:func:`run_local`) calls it in
this process, the Ray backend (:mod:`etc_marl.sweep.ray_backend`) in a worker (the task is pickled there,
the job by reference), and both give the same rows. The jobs: the draws of a sweep or a family comparison
(:func:`etc_marl.analysis.family_compare.draws_columns`, the table :data:`COLUMNS`), a preset comparison's
point (:func:`etc_marl.analysis.compare.evaluate_columns`), a reproduction's grid point
(:func:`etc_marl.reproduce.runner.episodes_columns`).

A :class:`BatchStore` keeps each finished batch as ``DIR/batches/KEY.parquet``, written atomically the
moment it finishes, KEY a hash of everything its rows depend on; :func:`run_tasks` reads back the batches
whose file exists and sends the others to a backend. Rows always pass through Arrow, run or read back, so
a resumed run gives the values of an uninterrupted one, bit for bit.

A backend is a callable ``runner(tasks, done)`` that runs every task and calls ``done(task, columns)`` in
this process as each finishes: :func:`run_local` (the default, no server), or the Ray one
(:func:`etc_marl.sweep.backend`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from etc_marl.baselines.base import Policy
from etc_marl.scenario import Scenario
from etc_marl.util.atomic import atomic_write

__all__ = [
    "COLUMNS",
    "GRID_TYPES",
    "RECORD_COLUMNS",
    "BatchStore",
    "BatchTask",
    "Runner",
    "arrow_table",
    "grid_value",
    "run_batch",
    "run_local",
    "run_tasks",
]

#: the record's columns and their Arrow types (a sweep's grid columns sit between ``name`` and ``policy``)
RECORD_COLUMNS = {
    "messages": "int64",
    "r_com": "float64",
    "r_com_excl_t0": "float64",
    "P_T": "float64",
    "P_tail": "float64",
    "eps0_T": "float64",
    "diverged": "bool",
}
#: the draws table (docs/SWEEPS.md): one row per episode
COLUMNS = {
    "scenario": "string",
    "name": "string",
    "policy": "string",
    "knob": "float64",
    "label": "string",
    "draw": "int64",
    "seed": "int64",
    "N": "int64",
    "T": "float64",
    "num_slots": "int64",
    "dmax": "float64",
    "eta": "float64",
    **RECORD_COLUMNS,
}
GRID_TYPES = {"float": "float64", "bool": "bool", "str": "string", "json": "string"}


@dataclass
class BatchTask:
    """A batch ready to run: draw ``first_draw + d`` is ``scenarios[d]`` on ``seeds[d]`` under ``policy``
    (an object, or a policy spec such as "ctc"); ``grid`` a sweep variant's grid columns {``grid.FIELD``:
    (value, type)}; ``job(task)`` gives its columns (module docstring)."""

    key: str
    scenario: str
    name: str
    grid: dict[str, tuple[Any, str]]
    label: str
    policy: Policy | str
    first_draw: int
    scenarios: list[Scenario]
    seeds: list[int]
    job: Callable[[BatchTask], dict[str, list]] | None = field(default=None, repr=False)


def grid_value(value: Any, kind: str) -> Any:
    """A grid value as its column holds it (a distribution as JSON text, numbers as floats)."""
    if kind == "json":
        return json.dumps(value, sort_keys=True)
    return float(value) if kind == "float" else value


def run_batch(task: BatchTask) -> dict[str, list]:
    """The batch's rows as columns {name: [value per row]}: ``task.job(task)``."""
    if task.job is None:
        raise ValueError(f"job: got None for batch {task.key}, expected the function that runs it")
    return task.job(task)


#: a backend: runs every task, calling ``done(task, columns)`` in this process as each finishes
Runner = Callable[[Sequence[BatchTask], Callable[[BatchTask, dict], None]], None]


def run_local(tasks: Sequence[BatchTask], done: Callable[[BatchTask, dict], None]) -> None:
    """The local backend: the tasks one after the other in this process."""
    for t in tasks:
        done(t, run_batch(t))


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:  # a core dependency (D55); an environment without it is broken
        raise ImportError(
            "etc_marl writes its batches as Parquet and needs pyarrow, one of its dependencies: pip install pyarrow"
        ) from err
    return pa, pq


def arrow_table(cols: dict[str, list], types: dict[str, str]):
    """The columns as a pyarrow Table of fixed types, in the order of ``types`` ({name: "string", "float64",
    "int64", "bool" or "list<float64>"}), so that every batch's file has the same schema whatever its values."""
    pa, _ = _pyarrow()
    arrow = {
        "string": pa.string(),
        "float64": pa.float64(),
        "int64": pa.int64(),
        "bool": pa.bool_(),
        "list<float64>": pa.list_(pa.float64()),
    }
    missing = [k for k in types if k not in cols] + [k for k in cols if k not in types]
    if missing:
        raise ValueError(f"columns: got {sorted(cols)}, expected {list(types)} (differing: {missing})")
    return pa.table({k: pa.array(cols[k], type=arrow[t]) for k, t in types.items()})


class BatchStore:
    """Finished batches by key in ``folder/batches/KEY.parquet`` (``folder`` None: kept in memory only).

    ``resume`` False deletes the folder's batch files first (the run starts afresh); a ``.tmp`` file, a write
    killed before its rename, is always deleted."""

    def __init__(self, folder: str | Path | None, *, resume: bool = True):
        self.dir = None if folder is None else Path(folder) / "batches"
        if self.dir is None:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        for p in self.dir.glob("*.tmp"):
            p.unlink()
        if not resume:
            for p in self.dir.glob("*.parquet"):
                p.unlink()

    def path(self, key: str) -> Path | None:
        return None if self.dir is None else self.dir / f"{key}.parquet"

    def get(self, key: str) -> dict[str, list] | None:
        """The columns of the batch ``key`` when its file exists (a damaged file: a ValueError saying what to do)."""
        p = self.path(key)
        if p is None or not p.exists():
            return None
        pa, pq = _pyarrow()
        try:
            return pq.read_table(p).to_pydict()
        except (OSError, pa.ArrowInvalid) as err:
            raise ValueError(
                f"batch file {p}: unreadable ({err}); delete it and run again, and the batch is rerun"
            ) from None

    def put(self, key: str, cols: dict[str, list], types: dict[str, str]) -> dict[str, list]:
        """Write the batch's file (atomically) and return its columns as they read back."""
        table = arrow_table(cols, types)
        p = self.path(key)
        if p is not None:
            _, pq = _pyarrow()
            atomic_write(p, lambda f: pq.write_table(table, f))
        return table.to_pydict()


def run_tasks(
    tasks: Sequence[BatchTask],
    store: BatchStore,
    types: dict[str, str],
    *,
    runner: Runner | None = None,
    step: Callable[[BatchTask, dict[str, list], bool], None] | None = None,
) -> list[dict[str, list]]:
    """Every task's columns, in task order: read back from ``store`` when its file exists, else run by
    ``runner`` (default :func:`run_local`) and stored as it finishes; ``step(task, columns, cached)`` after each."""
    out: dict[str, dict[str, list]] = {}
    pending = []
    for t in tasks:
        cols = store.get(t.key)
        if cols is None:
            pending.append(t)
        else:
            out[t.key] = cols
            if step is not None:
                step(t, cols, True)

    def done(task: BatchTask, cols: dict) -> None:
        out[task.key] = store.put(task.key, cols, types)
        if step is not None:
            step(task, out[task.key], False)

    if pending:
        (runner or run_local)(pending, done)
    return [out[t.key] for t in tasks]
