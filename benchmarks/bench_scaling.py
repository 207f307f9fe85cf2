"""Cost as the work grows: agent-slots/s and memory of BatchSimulator for N = 6 … 384 agents and B = 1 … 4096.

Graphs (``etc_marl.scenario.generators.graph_matrix``): ``ring+chords`` with N/2 random chords and at most 3
neighbours per agent (bounded degree: E ≤ 1.5 N), and the ``complete`` graph (E = N(N − 1)/2). The DI
formation of the ``di-formation`` preset otherwise (accurate estimator, 4 RK4 substeps, Theorem 1 deciding
every slot): offsets a regular N-gon of side 2, starts the formation displaced by up to ±1 per axis.

For each (graph, N, B) the simulator is stepped for ``--seconds`` (resets included, not timed) and reports
agent-slots/s (wall), CPU µs per agent-slot (``time.process_time``: steadier than wall on a shared machine),
the kernel used (serial below etc_marl.core.threads.THREADED_MIN_B episodes, else threaded), and memory: the
simulator's arrays (``nbytes``, every ndarray it holds) and the peak traced by ``tracemalloc`` while building
and resetting it (after a first build, so that loading the compiled kernel is not counted). Beside each
figure: its ratio to N = 6 at the same B and graph (the per-agent-slot cost is flat in N for bounded degree;
it grows with N for the complete graph), and bytes per B·(N + E).

Run: ``python benchmarks/bench_scaling.py [--quick] [--json] [--plot docs/figures/scaling.png]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tracemalloc

import numpy as np

import etc_marl
from etc_marl.core import threads
from etc_marl.scenario.generators import formation_offsets, graph_matrix, starts_around

NS = (6, 24, 96, 384)
# fewer B at large N: the run stays short (a slot of 64 episodes × 384 agents is already ~25 k agent-slots)
BS = {6: (1, 16, 256, 1024, 4096), 24: (1, 16, 256, 1024), 96: (1, 16, 256), 384: (1, 16, 64)}
BS_COMPLETE = {6: (1, 16, 256, 1024, 4096), 24: (1, 16, 256), 96: (1, 16), 384: (1, 4)}
GRAPHS = ("ring+chords", "complete")


def scenario(N: int, graph: str) -> etc_marl.Scenario:
    rng = np.random.default_rng(N)
    base = etc_marl.preset("di-formation").replace(estimator="accurate")
    off = formation_offsets("polygon", N, 2, rng)
    if graph == "ring+chords":
        K = graph_matrix("ring+chords", N, rng, chords=N // 2, max_degree=3)
    else:
        K = graph_matrix("complete", N, rng)
    q0 = starts_around(off, 1.0, rng)
    return base.replace(
        name=f"scaling-{graph}-{N}",
        offsets=tuple(map(tuple, off)),
        K=tuple(map(tuple, K)),
        initial_positions=tuple(map(tuple, q0)),
        initial_velocities=None,
        T=0.5,
    )


def array_bytes(obj: object, seen: set[int] | None = None) -> int:
    """The bytes of every distinct ndarray a BatchSimulator holds (its attributes, in tuples, lists, NamedTuples)."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        base = obj if obj.base is None else obj.base
        if isinstance(base, np.ndarray) and base is not obj:
            return array_bytes(base, seen)
        return obj.nbytes
    if isinstance(obj, tuple | list):
        return sum(array_bytes(x, seen) for x in obj)
    if isinstance(obj, etc_marl.BatchSimulator):
        return sum(array_bytes(v, seen) for v in vars(obj).values())
    return 0


def measure(sc: etc_marl.Scenario, B: int, seconds: float) -> dict:
    etc_marl.BatchSimulator(sc, B).reset(seed=0)  # the kernel loaded (or compiled) first: not traced
    tracemalloc.start()
    sim = etc_marl.BatchSimulator(sc, B)
    sim.reset(seed=0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    sim.step(sim.trigger())  # warm (compiles on a cold cache)
    slots = 0
    wall = cpu = 0.0
    while wall < seconds or slots < 3:
        if sim.done:
            sim.reset(seed=slots)
        t, c = time.perf_counter(), time.process_time()
        sim.step(sim.trigger())
        wall += time.perf_counter() - t
        cpu += time.process_time() - c
        slots += 1
    E = int(np.count_nonzero(np.triu(sc.array("K"), 1)))
    agent_slots = slots * B * sc.N
    return {
        "N": sc.N,
        "E": E,
        "B": B,
        "kernel": "threaded" if sim.parallel else "serial",
        "agent_slots_per_s": agent_slots / wall,
        "cpu_us_per_agent_slot": 1e6 * cpu / agent_slots,
        "array_bytes": array_bytes(sim),
        "traced_peak_bytes": peak,
        "bytes_per_B_N_E": array_bytes(sim) / (B * (sc.N + E)),
    }


def plot(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for graph, ls in zip(GRAPHS, ("-", "--"), strict=True):
        for N, colour in zip(NS, ("C0", "C1", "C2", "C3"), strict=True):
            rs = [r for r in rows if r["graph"] == graph and r["N"] == N]
            if not rs:
                continue
            B = [r["B"] for r in rs]
            ax1.plot(
                B, [r["agent_slots_per_s"] / 1e6 for r in rs], ls, marker="o", color=colour, label=f"{graph} N={N}"
            )
            ax2.plot(
                [r["B"] * (r["N"] + r["E"]) for r in rs],
                [r["array_bytes"] / 2**20 for r in rs],
                ls,
                marker="o",
                color=colour,
                label=f"{graph} N={N}",
            )
    ax1.set(xscale="log", yscale="log", xlabel="B (episodes)", ylabel="M agent-slots/s (wall)", title="throughput")
    ax2.set(xscale="log", yscale="log", xlabel="B·(N + E)", ylabel="simulator arrays (MiB)", title="memory")
    ax1.grid(alpha=0.3)
    ax2.grid(alpha=0.3)
    ax1.legend(fontsize=7, ncol=2)
    fig.suptitle("BatchSimulator, DI accurate, Theorem 1 every slot, 4 RK4 substeps")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (0.3 s per point)")
    ap.add_argument("--seconds", type=float, default=None, help="timed seconds per point (default 1.0)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--plot", default=None, help="write the figure there (e.g. docs/figures/scaling.png)")
    args = ap.parse_args()
    seconds = args.seconds or (0.3 if args.quick else 1.0)
    say = (lambda *a: None) if args.json else (lambda *a: print(*a, flush=True))
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "threads": threads.get_num_threads(),
        "python": platform.python_version(),
        "loadavg_start": [round(x, 2) for x in os.getloadavg()],
    }
    say(f"load average at start: {meta['loadavg_start']}  ({meta['cpus']} CPUs, threaded kernel {meta['threads']})")
    say(
        f"{'graph':>11} {'N':>4} {'E':>6} {'B':>5} {'kernel':>8} {'agent-slots/s':>14} {'vs N=6':>7} "
        f"{'CPU us/a-s':>10} {'vs N=6':>7} {'arrays MiB':>10} {'B/(B(N+E))':>10} {'traced MiB':>10}"
    )
    rows: list[dict] = []
    for graph in GRAPHS:
        ref: dict[int, dict] = {}
        for N in NS:
            sc = scenario(N, graph)
            for B in (BS if graph == "ring+chords" else BS_COMPLETE)[N]:
                r = measure(sc, B, seconds)
                r["graph"] = graph
                rows.append(r)
                if N == 6:
                    ref[B] = r
                base = ref.get(B)
                rate_vs = f"{r['agent_slots_per_s'] / base['agent_slots_per_s']:.2f}" if base else "-"
                cpu_vs = f"{r['cpu_us_per_agent_slot'] / base['cpu_us_per_agent_slot']:.2f}" if base else "-"
                say(
                    f"{graph:>11} {N:4d} {r['E']:6d} {B:5d} {r['kernel']:>8} {r['agent_slots_per_s']:14,.0f} "
                    f"{rate_vs:>7} {r['cpu_us_per_agent_slot']:10.3f} {cpu_vs:>7} {r['array_bytes'] / 2**20:10.2f} "
                    f"{r['bytes_per_B_N_E']:10.0f} {r['traced_peak_bytes'] / 2**20:10.2f}"
                )
    meta["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    say(f"load average at end: {meta['loadavg_end']}")
    if args.plot:
        plot(rows, args.plot)
        say(f"figure: {args.plot}")
    if args.json:
        print(json.dumps({"meta": meta, "rows": rows}))


if __name__ == "__main__":
    main()
