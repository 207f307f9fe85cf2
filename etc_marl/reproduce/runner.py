"""Running the reproduction: every point of an experiment (:mod:`~etc_marl.reproduce.experiments`) over
seeds, into resumable CSVs (:mod:`~etc_marl.reproduce.store`), then its figures
(:mod:`~etc_marl.reproduce.figures`) and the paper's numbers beside ours
(:mod:`~etc_marl.reproduce.paper_values`).

    etc-marl reproduce [--out results/reproduction] [--seeds 10] [--quick] [--only NAME ...] [--fresh]
                       [--backend local|ray] [--address ADDR] [--workers K]
    python examples/reproduce_paper.py ...          (same options)

Each grid point runs ``seeds`` episodes in one batched :func:`~etc_marl.analysis.episodes.run_episodes`
under Theorem 1's trigger (policy ``ctc``): one batch (:mod:`etc_marl.analysis.batches`, D55), run in this
process or as a Ray task (``runner``), its episodes written to ``batches/KEY.parquet`` as it finishes — KEY a
hash of the experiment, the point, its scenario, the seeds and the package version — so that a rerun reads
back the points already run and runs only the others (``--fresh`` deletes the experiments' batch files
first). Output in ``--out``:

* ``<experiment>.csv`` — one row per grid point: the point's parameters, the number of seeds, the fraction
  of diverged episodes and mean/std/min/max over the *non-diverged* episodes of R_com, R_com without the
  t = 0 messages, R_com over the second half of the episode only (``r_com_half2``), N_m, P(q,T), P over
  the last quarter of the episode, ‖ε₀(T)‖, and the point's wall time; written when the experiment's
  points are done.
* ``<experiment>_episodes.csv`` — the same metrics per episode (seed).
* ``<experiment>*.png`` — the figures; ``paper_comparison.csv`` / ``.md`` — every number the paper
  reports beside ours; ``run_info.json`` — wall times and versions.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from etc_marl.analysis.batches import BatchStore, BatchTask, Runner, run_tasks
from etc_marl.analysis.compare import batch_key
from etc_marl.analysis.episodes import Episodes, run_episodes
from etc_marl.reproduce.experiments import EXPERIMENTS, Experiment, point_scenario
from etc_marl.reproduce.figures import FIGURES
from etc_marl.reproduce.paper_values import comparison_markdown, paper_comparison, write_comparison
from etc_marl.reproduce.store import STATS, cell, read_csv
from etc_marl.scenario import Scenario
from etc_marl.util.atomic import atomic_write

__all__ = ["EPISODE_TYPES", "METRICS", "episodes_columns", "run_experiment", "run_reproduction"]

#: the per-episode metrics of the CSVs
METRICS = ("r_com", "r_com_excl_t0", "r_com_half2", "messages", "P_T", "P_tail", "eps0_T")
#: a grid point's batch file: one row per episode; ξ, its reason and the point's wall time on every row
EPISODE_TYPES = {
    "seed": "int64",
    **dict.fromkeys(METRICS, "float64"),
    "diverged": "bool",
    "xi": "float64",
    "xi_reason": "string",
    "wall_s": "float64",
}


def episodes_columns(task: BatchTask) -> dict[str, list]:
    """The job of a grid point (:mod:`etc_marl.analysis.batches`): its episodes under ``task.policy`` ("ctc")
    on ``task.scenarios[0]`` and the seeds, one batch, as the columns :data:`EPISODE_TYPES`."""
    t0 = time.perf_counter()
    roll = run_episodes(task.policy, task.scenarios[0], list(task.seeds))
    ms = [_episode_metrics(roll, b) for b in range(len(task.seeds))]
    n = len(ms)
    cols: dict[str, list] = {"seed": [int(x) for x in task.seeds]}
    cols.update({m: [x[m] for x in ms] for m in METRICS})
    cols["diverged"] = [x["diverged"] for x in ms]
    cols["xi"] = [float(roll.xi)] * n
    cols["xi_reason"] = [roll.xi_reason] * n
    cols["wall_s"] = [round(time.perf_counter() - t0, 3)] * n
    return cols


def _csv_text(rows: list[dict[str, Any]], fieldnames: list[str]) -> str:
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=fieldnames, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: cell(r.get(k)) for k in fieldnames})
    return buf.getvalue()


def _stats(values: np.ndarray) -> dict[str, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return dict.fromkeys(STATS, math.nan)
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
    }


def _point_columns(exp: Experiment, quick: bool) -> list[str]:
    cols: list[str] = []
    for p in exp.points(quick) + exp.points(not quick):
        for k in p:
            if k not in cols:
                cols.append(k)
    return cols


def _scenario_columns(sc: Scenario) -> dict[str, Any]:
    return {
        "model": sc.model,
        "estimator_used": sc.estimator,
        "T": sc.T,
        "dmax_used": sc.perturbation.dmax,
        "eta_used": sc.trigger.eta,
        "eta2": sc.trigger.eta2,
        "k0": sc.gains.k0,
        "substeps": sc.substeps,
        "reference": "none" if sc.reference is None else sc.reference.mode,
    }


_SCENARIO_COLS = ["model", "estimator_used", "T", "dmax_used", "eta_used", "eta2", "k0", "substeps", "reference"]


def run_experiment(
    exp: Experiment,
    out: Path,
    seeds: int = 10,
    *,
    quick: bool = False,
    seed0: int = 0,
    log: TextIO | None = sys.stderr,
    runner: Runner | None = None,
    fresh: bool = False,
) -> dict[str, Any]:
    """Run (or resume) one experiment into ``out``; returns its rows, episodes and wall time. ``runner``: the
    backend its points run on (default this process); ``fresh``: its points' batch files are deleted first."""
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    pcols = _point_columns(exp, quick)
    agg_cols = (
        ["experiment", *pcols, "seeds", "seed0", "n_ok", "diverged_frac", *_SCENARIO_COLS]
        + [f"{m}_{s}" for m in METRICS for s in STATS]
        + ["xi", "xi_reason", "wall_s"]
    )
    ep_cols = ["experiment", *pcols, "seed", *METRICS, "diverged"]
    agg_path, ep_path = out / f"{exp.name}.csv", out / f"{exp.name}_episodes.csv"
    points = exp.points(quick)
    seed_list = list(range(seed0, seed0 + seeds))
    scs = [point_scenario(exp, p) for p in points]
    store = BatchStore(out)
    tasks = []
    for point, sc in zip(points, scs, strict=True):
        what = {"experiment": exp.name, "point": point, "scenario": json.loads(sc.to_json())}
        key = batch_key("reproduce", exp.name, what, seed_list)
        if fresh:
            store.path(key).unlink(missing_ok=True)
        label = " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.items()) or sc.name
        tasks.append(
            BatchTask(key, exp.name, sc.name, {}, label, "ctc", 0, [sc] * seeds, seed_list, job=episodes_columns)
        )
    index = {t.key: i for i, t in enumerate(tasks)}
    todo = sum(not store.path(t.key).exists() for t in tasks)
    rows_of: dict[str, dict[str, Any]] = {}
    ran = []

    def row_of(task: BatchTask, cols: dict[str, list]) -> dict[str, Any]:
        point, sc = points[index[task.key]], task.scenarios[0]
        ok = ~np.array(cols["diverged"], dtype=bool)
        xi = cols["xi"][0]
        row: dict[str, Any] = {
            "experiment": exp.name,
            **point,
            "seeds": seeds,
            "seed0": seed0,
            "n_ok": int(ok.sum()),
            "diverged_frac": float((~ok).mean()),
            **_scenario_columns(sc),
            "xi": "inf" if math.isinf(xi) else xi,
            "xi_reason": cols["xi_reason"][0],
        }
        for m in METRICS:
            for s, v in _stats(np.array(cols[m])[ok]).items():
                row[f"{m}_{s}"] = v
        row["wall_s"] = cols["wall_s"][0]
        return row

    def step(task: BatchTask, cols: dict[str, list], cached: bool) -> None:
        row = rows_of[task.key] = row_of(task, cols)
        if cached:
            return
        ran.append(task)
        if log is not None:
            extra = f" eps0={row['eps0_T_mean']:.3g}" if task.scenarios[0].reference is not None else ""
            div = f" diverged={row['diverged_frac']:.0%}" if row["diverged_frac"] > 0 else ""
            print(
                f"[{exp.name} {len(ran)}/{todo}] {task.label}: R_com={row['r_com_mean']:.2f}"
                f"±{row['r_com_std']:.2f}% P_T={row['P_T_mean']:.3g}{extra}{div} ({row['wall_s']:.1f} s)",
                file=log,
                flush=True,
            )

    results = run_tasks(tasks, store, EPISODE_TYPES, runner=runner, step=step)
    if log is not None and len(ran) < len(points):
        print(
            f"[{exp.name}] {len(points) - len(ran)}/{len(points)} points already run, read back from their batch "
            f"files in {store.dir}",
            file=log,
            flush=True,
        )
    ep_rows = [
        {"experiment": exp.name, **point, **{k: cols[k][b] for k in ("seed", *METRICS, "diverged")}}
        for point, cols in zip(points, results, strict=True)
        for b in range(seeds)
    ]
    atomic_write(agg_path, _csv_text([rows_of[t.key] for t in tasks], agg_cols))
    atomic_write(ep_path, _csv_text(ep_rows, ep_cols))
    rows, ep_all = read_csv(agg_path), read_csv(ep_path)  # the figures read what the CSVs hold
    figures: list[Path] = []
    plot = FIGURES.get(exp.name)
    if plot is not None and rows:
        # the example episodes drawn (their first seed) are run again with their positions, which no file keeps
        rolls = []
        if exp.keep_positions:
            rolls = [run_episodes("ctc", sc, seed_list[:1], keep_positions=True) for sc in scs]
        figures = plot(exp, rows, ep_all, out, rolls)
    wall = time.perf_counter() - t_start
    if log is not None:
        print(
            f"[{exp.name}] done: {len(ran)} points run, {len(rows)} rows, {wall:.1f} s"
            + (f"; figures: {', '.join(p.name for p in figures)}" if figures else ""),
            file=log,
            flush=True,
        )
    return {"rows": rows, "episodes": ep_all, "wall_s": wall, "points_run": len(ran), "figures": figures}


def _episode_metrics(roll: Episodes, b: int) -> dict[str, Any]:
    """The record of episode b plus ``r_com_half2``: R_com over the second half of the episode only
    (the paper's "number of communications obtained once the system has converged")."""
    m = roll.record(b, events=False)
    out: dict[str, Any] = {k: float(getattr(m, k)) for k in METRICS if k != "r_com_half2"}
    S, N = roll.broadcast.shape[0], roll.scenario.N
    half = roll.broadcast[S // 2 :, b]
    out["r_com_half2"] = 100.0 * float(half.sum()) / (N * half.shape[0])
    out["diverged"] = bool(m.diverged)
    return out


def run_reproduction(
    out: str | Path = "results/reproduction",
    seeds: int = 10,
    *,
    quick: bool = False,
    only: Sequence[str] | None = None,
    fresh: bool = False,
    seed0: int = 0,
    log: TextIO | None = None,
    runner: Runner | None = None,
) -> dict[str, Any]:
    """Run every experiment (or ``only`` those), then write the paper comparison and ``run_info.json``.

    ``log``: where progress goes (None: the standard error of the moment of the call). ``fresh``: delete the
    experiments' CSVs and batch files first (no resuming). ``runner``: the backend the points run on
    (:data:`etc_marl.analysis.batches.Runner`; default this process, :func:`etc_marl.sweep.backend_runner`
    gives Ray's).
    """
    log = sys.stderr if log is None else log
    out = Path(out)
    if quick:
        seeds = min(seeds, 2)
    if seeds < 1:
        raise ValueError(f"seeds: got {seeds}, expected >= 1")
    names = list(EXPERIMENTS) if not only else list(only)
    for n in names:
        if n not in EXPERIMENTS:
            raise ValueError(f"experiment: got {n!r}, expected one of {list(EXPERIMENTS)}")
    out.mkdir(parents=True, exist_ok=True)
    if fresh:
        for n in names:
            for p in (out / f"{n}.csv", out / f"{n}_episodes.csv"):
                p.unlink(missing_ok=True)
    t0 = time.perf_counter()
    results = {}
    for n in names:
        results[n] = run_experiment(
            EXPERIMENTS[n], out, seeds, quick=quick, seed0=seed0, log=log, runner=runner, fresh=fresh
        )
    comparison = paper_comparison(out, seeds)
    write_comparison(out, comparison)
    info = {
        "seeds": seeds,
        "seed0": seed0,
        "quick": quick,
        "experiments": names,
        "wall_s": {n: round(r["wall_s"], 2) for n, r in results.items()},
        "points_run": {n: r["points_run"] for n, r in results.items()},
        "total_wall_s": round(time.perf_counter() - t0, 2),
        "versions": _versions(),
    }
    atomic_write(out / "run_info.json", json.dumps(info, indent=2) + "\n")
    if log is not None:
        print(f"reproduction written to {out} in {info['total_wall_s']:.1f} s", file=log, flush=True)
        print(comparison_markdown(comparison), file=log, flush=True)
    return {"results": results, "comparison": comparison, "info": info}


def _versions() -> dict[str, str]:
    import matplotlib
    import numba

    from etc_marl import __version__

    return {
        "etc_marl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "matplotlib": matplotlib.__version__,
    }
