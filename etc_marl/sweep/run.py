"""``etc-marl sweep``: run a sweep's batches on a backend, one Parquet file per batch as each finishes, then
the merged table.

Files in ``OUT`` (default ``results/sweep-NAME``):

* ``sweep.json`` — the spec as read and the batches (index, key, variant, policy, seeds), written first;
* ``batches/KEY.parquet`` — one per batch, written atomically (:func:`etc_marl.util.atomic.atomic_write`)
  the moment the batch finishes, so that a sweep killed at any point leaves whole files only;
* ``table.parquet`` — every batch's rows in batch order, with a first column ``batch`` (its index);
* ``summary.csv`` — per variant and policy point: n, n_ok and the means and 95 % intervals over the
  non-diverged episodes (:func:`etc_marl.analysis.evaluation.summarize`).

``resume``: the batches whose file exists are read back, the others run; as a file's name is the hash of
everything its rows depend on (:meth:`~etc_marl.sweep.spec.SweepSpec.batches`), a resumed sweep ends with
the table an uninterrupted one writes, and a spec extended by a grid value or a policy runs only the new
batches. Without ``resume`` a folder that holds a sweep is refused (``force`` starts it afresh).

Backends: ``local`` runs the batches one after the other in this process; ``ray`` sends them as Ray tasks
(:mod:`etc_marl.sweep.ray_backend`). Both call :func:`etc_marl.sweep.batch.run_batch` on the same tasks:
the same spec gives the same table on either.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from etc_marl.analysis.batches import Runner, run_local
from etc_marl.analysis.compare import csv_text
from etc_marl.analysis.evaluation import EpisodeRecord, summarize
from etc_marl.analysis.progress import Progress
from etc_marl.sweep.batch import RECORD_COLUMNS, BatchTask, draws_columns, to_arrow
from etc_marl.sweep.extras import import_pyarrow
from etc_marl.sweep.spec import Batch, SweepSpec, load_spec, variant_columns
from etc_marl.util.atomic import atomic_write
from etc_marl.util.paths import path_component

__all__ = [
    "BACKENDS",
    "SweepResult",
    "backend_runner",
    "check_backend",
    "run_sweep",
    "summary_rows",
    "summary_text",
    "tasks_of",
]

BACKENDS = ("local", "ray")


def check_backend(backend: str, address: str | None = None, workers: int | None = None) -> None:
    """A ValueError naming the option when ``backend``, ``address`` or ``workers`` is not one a run accepts."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: got {backend!r}, expected one of {BACKENDS}")
    if address is not None and (not isinstance(address, str) or not address.strip()):
        raise ValueError(
            f"address: got {address!r}, expected a Ray cluster's address (auto, HOST:6379, ray://HOST:10001)"
        )
    if address is not None and backend != "ray":
        raise ValueError(f"address: got {address!r}, but the backend is {backend!r}: an address needs backend 'ray'")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: got {workers!r}, expected an integer >= 1")
    if workers is not None and backend != "ray":
        raise ValueError(f"workers: got {workers!r}, but the backend is {backend!r}: workers need backend 'ray'")


def backend_runner(backend: str = "local", address: str | None = None, workers: int | None = None) -> Runner:
    """The backend of a run (:data:`etc_marl.analysis.batches.Runner`): "local" runs the batches in this process
    (:func:`~etc_marl.analysis.batches.run_local`), "ray" as Ray tasks (:func:`~etc_marl.sweep.ray_backend.run_ray`
    on the cluster at ``address``, or a local one of ``workers`` CPUs). Bad options: a ValueError naming them."""
    check_backend(backend, address, workers)
    if backend == "local":
        return run_local
    from etc_marl.sweep.ray_backend import run_ray

    def runner(tasks, done):
        run_ray(tasks, done, address=address, workers=workers)

    return runner


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns: the merged table (a pyarrow Table), the folder, the batches run and
    reused, and the summary rows."""

    table: object
    out: Path
    ran: int
    reused: int
    summary: list[dict]


def _grid_columns(spec: SweepSpec) -> dict[str, str]:
    return {f"grid.{k}": t for k, t in variant_columns(spec).items()}


def tasks_of(spec: SweepSpec, batches: list[Batch]) -> list[BatchTask]:
    """The runnable tasks of ``batches``: each variant's draws drawn once, a fresh policy object per batch."""
    types = variant_columns(spec)
    draws: dict[int, list] = {}
    out = []
    for b in batches:
        v = b.variant
        if v.index not in draws:
            draws[v.index] = v.draws()
        lo, hi = b.first_draw, b.first_draw + len(b.seeds)
        grid = {f"grid.{k}": (val, types[k]) for k, val in v.values.items()}
        pol, scs = b.point.build(), draws[v.index][lo:hi]
        out.append(
            BatchTask(b.key, v.scenario, v.family.name, grid, b.point.label, pol, lo, scs, b.seeds, job=draws_columns)
        )
    return out


def _refuse_or_clear(out: Path, resume: bool, force: bool) -> None:
    held = (out / "sweep.json").exists() or any((out / "batches").glob("*.parquet"))
    if held and not resume and not force:
        raise ValueError(
            f"out: got {str(out)!r}, which holds a sweep (sweep.json, batches/), expected resume (--resume) to "
            "finish it, force (--force) to start it afresh, or another folder"
        )
    if force:
        for p in [*(out / "batches").glob("*.parquet"), out / "table.parquet", out / "summary.csv", out / "sweep.json"]:
            p.unlink(missing_ok=True)
    for p in (out / "batches").glob("*.tmp"):  # a write killed before its rename
        p.unlink()


def _manifest(spec: SweepSpec, batches: list[Batch]) -> str:
    rows = [
        {
            "batch": b.index,
            "key": b.key,
            "scenario": b.variant.scenario,
            "grid": b.variant.values,
            "policy": b.point.label,
            "first_draw": b.first_draw,
            "draws": len(b.seeds),
        }
        for b in batches
    ]
    return json.dumps({"format": 1, "spec": spec.to_dict(), "batches": rows}, indent=1, default=str)


def run_sweep(
    spec: SweepSpec | str | Path,
    out: str | Path | None = None,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool | None = None,
    log: TextIO | None = None,
    on_batch: Callable[[Batch], None] | None = None,
) -> SweepResult:
    """Run ``spec`` (a :class:`~etc_marl.sweep.spec.SweepSpec` or a TOML file) into ``out`` (module docstring).

    ``backend``: "local" or "ray"; ``address``: the Ray cluster to connect to (None: start a local one);
    ``workers``: Ray tasks at most in flight (a local cluster of that many CPUs; None: every CPU).
    ``progress``: None a bar on a terminal and lines elsewhere, True the bar, False nothing (on ``log``,
    default stderr). ``on_batch``: called after each batch's file is written (tests).
    """
    check_backend(backend, address, workers)
    if resume and force:
        raise ValueError("force: given with resume, expected one of them (resume finishes a sweep, force restarts it)")
    pa, pq = import_pyarrow()
    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out = Path(out) if out is not None else Path("results") / f"sweep-{path_component(spec.name)}"
    batches = spec.batches()
    grid_types = _grid_columns(spec)
    out.mkdir(parents=True, exist_ok=True)
    (out / "batches").mkdir(exist_ok=True)
    _refuse_or_clear(out, resume, force)
    atomic_write(out / "sweep.json", _manifest(spec, batches))

    def path(key: str) -> Path:
        return out / "batches" / f"{key}.parquet"

    pending = [b for b in batches if not path(b.key).exists()]
    bar = Progress(
        len(batches),
        f"sweep {spec.name}",
        mode={None: None, True: "bar", False: "off"}[progress],
        file=log,
        unit="batch",
        cache="their files",
    )
    for b in batches:
        if path(b.key).exists():
            bar.step(b.point.label, cached=True)
    by_key = {b.key: b for b in pending}

    def done(task: BatchTask, cols: dict[str, list]) -> None:
        table = to_arrow(cols, grid_types)
        atomic_write(path(task.key), lambda f: pq.write_table(table, f))
        bar.step(task.label)
        if on_batch is not None:
            on_batch(by_key[task.key])

    tasks = tasks_of(spec, pending)
    if tasks:
        backend_runner(backend, address, workers)(tasks, done)
    table = merge(batches, path, pa, pq)
    atomic_write(out / "table.parquet", lambda f: pq.write_table(table, f))
    rows = summary_rows(table, list(grid_types))
    if rows:
        atomic_write(out / "summary.csv", csv_text(list(rows[0]), [list(r.values()) for r in rows]))
    bar.close(f"table in {out / 'table.parquet'}")
    return SweepResult(table, out, len(pending), len(batches) - len(pending), rows)


def merge(batches: list[Batch], path: Callable[[str], Path], pa, pq):
    """Every batch's table in batch order, a first column ``batch`` its index."""
    parts = []
    for b in batches:
        p = path(b.key)
        try:
            t = pq.read_table(p)
        except (OSError, pa.ArrowInvalid) as err:
            raise ValueError(
                f"batch file {p}: unreadable ({err}); delete it and run again with resume, and the batch is rerun"
            ) from None
        parts.append(t.add_column(0, "batch", pa.array([b.index] * t.num_rows, type=pa.int64())))
    return pa.concat_tables(parts)


def summary_rows(table, grid_columns: list[str]) -> list[dict]:
    """Per variant and policy point (in table order): the variant's columns, the policy, n, n_ok, diverged
    and each metric's mean and 95 % interval over the non-diverged episodes."""
    rows = table.to_pylist()
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (r["scenario"], *(r[c] for c in grid_columns), r["label"])
        groups.setdefault(key, []).append(r)
    out = []
    for group in groups.values():
        r0 = group[0]
        recs = [
            EpisodeRecord(seed=r["seed"], episode_return=float("nan"), **{k: r[k] for k in RECORD_COLUMNS})
            for r in group
        ]
        s = summarize(recs, r0["policy"], r0["knob"], r0["name"])
        row = {"scenario": r0["scenario"], **{c: r0[c] for c in grid_columns}, "label": r0["label"]}
        row.update({k: v for k, v in s.row().items() if k not in ("tag", "action_mode", "scenario")})
        row.pop("episode_return", None)
        row.pop("episode_return_ci95", None)
        out.append(row)
    return out


def summary_text(rows: list[dict], grid_columns: list[str]) -> str:
    """The summary as aligned text: one line per variant and policy point."""
    head = ["scenario", *grid_columns, "policy", "n", "R_com %", "P(q,T)", "P_tail"]
    lines = []
    for r in rows:
        n = f"{r['n_ok']}" if not r["diverged"] else f"{r['n_ok']}/{r['n']}"
        lines.append(
            [
                Path(r["scenario"]).name,
                *(f"{r[c]:g}" if isinstance(r[c], float) else str(r[c]) for c in grid_columns),
                r["label"],
                n,
                f"{r['r_com']:.2f} ± {r['r_com_ci95']:.2f}",
                f"{r['P_T']:.3e}",
                f"{r['P_tail']:.3e}",
            ]
        )
    widths = [max(len(h), *(len(x[i]) for x in lines)) if lines else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i < len(grid_columns) + 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    text = [fmt.format(*head), "-" * (sum(widths) + 2 * (len(widths) - 1)), *(fmt.format(*x) for x in lines)]
    return "\n".join(text)
