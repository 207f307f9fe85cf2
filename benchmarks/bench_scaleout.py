"""Scale-out: beyond one process (docs/PERFORMANCE.md, "Scale-out").

Sections (``--sections``, comma-separated; each a function ``section_NAME(args) -> dict`` in :data:`SECTIONS`,
so that other sections — RLlib, TorchRL — sit beside these):

* ``rllib`` and ``torchrl`` — in ``bench_scaleout_rl.py`` (its docstring): RLlib PPO env-steps/s at 0 and 2
  env runners; TorchRL's native batched env against its PettingZoo wrapper, and BenchMARL's MAPPO on it.
* ``sweep`` — one sweep (:data:`SWEEP_SPEC`: the DI formation family, 6 policy points × 40 draws in batches of
  10) run by ``etc-marl sweep``'s local backend and by its Ray backend on a local cluster of 1 and 2 workers,
  in one run, each into a fresh folder; episodes/s over the sweep's wall time (cluster start apart), the
  ratios to local, and whether the three tables are equal. The local sweep runs twice: first in a process that
  has not run a kernel yet (it loads them from numba's cache, or compiles them), then warm, the figure the
  ratios use. Each Ray worker loads the kernels from the cache on its first task (the driver has warmed it,
  as it does on every run, one draw per kind of batch): that is in Ray's figures.

CPU seconds are given beside the wall times: Ray's workers run in a session of their own, which Linux's
autogroup scheduler shares the cores with as one more group, so on a loaded machine their wall time says as
much about the scheduler as about Ray.

Run: ``python benchmarks/bench_scaleout.py [--sections sweep,rllib,torchrl] [--draws 40] [--quick] [--json]``
(sweep and rllib need the ray extra, torchrl the torchrl extra; a section whose library is missing says so).
The machine's load average is printed before and after each section: other jobs lower every figure, and two
workers cannot beat one by more than the cores left free.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from bench_scaleout_rl import load, rllib_section, torchrl_section  # beside this file (run as a script)

SWEEP_SPEC = """
name = "bench-scaleout"
scenario = "di-formation-family"
[seeds]
count = {draws}
per_batch = 10
[policies]
analytic = [1.0, 5.0]
periodic = [5, 10, 20]
relative = [0.1]
"""


def descendants_cpu() -> dict[str, float]:
    """CPU seconds (user + sys) of this process's living descendants, read from /proc: Ray's workers (named
    ``ray::…``) and its other processes (GCS, raylet, dashboard …). {} where /proc is not there."""
    tick = os.sysconf("SC_CLK_TCK")
    parent: dict[int, int] = {}
    stat: dict[int, tuple[str, float]] = {}
    for d in Path("/proc").glob("[0-9]*"):
        try:
            text = (d / "stat").read_text()
        except OSError:
            continue
        name = text[text.index("(") + 1 : text.rindex(")")]
        fields = text[text.rindex(")") + 2 :].split()
        parent[int(d.name)] = int(fields[1])
        stat[int(d.name)] = (name, (int(fields[11]) + int(fields[12])) / tick)
    me, out = os.getpid(), {"workers": 0.0, "other": 0.0}
    for pid, (name, cpu) in stat.items():
        p = pid
        while p > 1 and p != me:
            p = parent.get(p, 1)
        if p == me and pid != me:
            out["workers" if name.startswith("ray::") else "other"] += cpu
    return out


def section_sweep(args: argparse.Namespace) -> dict:
    """Local against Ray with 1 and 2 workers, on one sweep (module docstring)."""
    if importlib.util.find_spec("ray") is None or importlib.util.find_spec("pyarrow") is None:
        return {"skipped": "ray or pyarrow is not installed: pip install 'etc_marl[ray]'"}
    import ray

    from etc_marl.sweep import run_sweep

    out: dict = {"draws": args.draws, "load_before": load()}
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "bench.toml"
        spec.write_text(SWEEP_SPEC.format(draws=args.draws))
        t0 = time.perf_counter()
        run_sweep(spec, Path(tmp) / "first", progress=False)  # this process loads (or compiles) the kernels
        first = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        local = run_sweep(spec, Path(tmp) / "local", progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        episodes = local.table.num_rows
        out["episodes"], out["batches"] = episodes, local.ran
        out["local_first"] = {"wall_s": first, "episodes_per_s": episodes / first}
        out["local"] = {"wall_s": wall, "episodes_per_s": episodes / wall, "cpu_s": cpu, "load": load()}
        tables = {"local": local.table}
        for k in (1, 2):
            t0 = time.perf_counter()
            ray.init(num_cpus=k, include_dashboard=False, logging_level="ERROR")
            start = time.perf_counter() - t0
            try:
                before = descendants_cpu()
                t0, c0 = time.perf_counter(), time.process_time()
                res = run_sweep(spec, Path(tmp) / f"ray{k}", backend="ray", workers=k, progress=False)
                wall, driver = time.perf_counter() - t0, time.process_time() - c0
                after = descendants_cpu()  # the workers live until shutdown
            finally:
                ray.shutdown()
            cpu = {k2: after.get(k2, math.nan) - before.get(k2, math.nan) for k2 in ("workers", "other")}
            tables[f"ray{k}"] = res.table
            out[f"ray_{k}"] = {
                "cluster_start_s": start,
                "wall_s": wall,
                "episodes_per_s": episodes / wall,
                "vs_local": out["local"]["wall_s"] / wall,
                "cpu_s": {"driver": driver, **cpu},
                "load": load(),
            }
        out["tables_equal"] = all(t.equals(tables["local"]) for t in tables.values())
    out["load_after"] = load()
    lines = [
        f"sweep: {episodes} episodes in {out['batches']} batches (DI formation family, 6 policy points × "
        f"{args.draws} draws), load before {out['load_before']}",
        f"  local, first    {first:7.1f} s  {episodes / first:7.1f} episodes/s  (the process loads the kernels)",
        f"  local           {out['local']['wall_s']:7.1f} s  {out['local']['episodes_per_s']:7.1f} episodes/s        "
        f"CPU {out['local']['cpu_s']:.1f} s",
    ]
    for k in (1, 2):
        r = out[f"ray_{k}"]
        c = r["cpu_s"]
        lines.append(
            f"  ray, {k} worker{'s' if k > 1 else ' '}  {r['wall_s']:7.1f} s  {r['episodes_per_s']:7.1f} episodes/s  "
            f"{r['vs_local']:.2f}× local  CPU workers {c['workers']:.1f} s + driver {c['driver']:.1f} s + Ray's "
            f"other processes {c['other']:.1f} s  (cluster start {r['cluster_start_s']:.1f} s, load {r['load']})"
        )
    lines.append(f"  tables equal: {out['tables_equal']}; load after {out['load_after']}")
    print("\n".join(lines), flush=True)
    return out


#: the sections, in the order they run; add yours here
SECTIONS: dict[str, Callable[[argparse.Namespace], dict]] = {
    "sweep": section_sweep,
    "rllib": rllib_section,  # bench_scaleout_rl.py: RLlib PPO at 0 and 2 env runners
    "torchrl": torchrl_section,  # bench_scaleout_rl.py: the native TorchRL env against the wrapper, MAPPO
}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated, from {', '.join(SECTIONS)}")
    p.add_argument("--draws", type=int, default=40, help="sweep: draws per policy point")
    p.add_argument("--quick", action="store_true", help="rllib, torchrl: fewer timed iterations and repeats")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object at the end")
    args = p.parse_args(argv)
    names = [s for s in args.sections.split(",") if s]
    bad = [s for s in names if s not in SECTIONS]
    if bad:
        p.error(f"--sections: got {bad[0]!r}, expected names from {list(SECTIONS)}")
    print(f"{platform.machine()}, nproc {os.cpu_count()}, Python {platform.python_version()}, load {load()}")
    results = {}
    for name in names:
        results[name] = SECTIONS[name](args)
        if "skipped" in results[name]:
            print(f"{name}: skipped ({results[name]['skipped']})")
    if args.json:
        print(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()
