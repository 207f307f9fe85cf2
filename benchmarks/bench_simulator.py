"""Throughput of the batched simulator: episode-slots/s at B = 1, agent-slots/s at B = 1024 and 4096.

DI and SS, both estimators, Theorem 1's trigger evaluated every slot (``sim.trigger()`` feeds each step),
default substeps (4 RK4 steps per slot). One "slot" is one Δt of one episode; an agent-slot is one agent
over one slot. Run: ``python benchmarks/bench_simulator.py [--quick] [--json]
[--only {presets,b1,family,channel,soa,edges}]``
(``b1``: B = 1 only, beside the compiled slot function's own time per call).

Mixed missions (D32): B = 4096 episodes of 4096 different draws of ``di-formation-family`` with N fixed to 6
(graphs with 1–3 random chords, T ∈ {2, 4, 6} s, D_max ∈ [2, 10], starts in [−6, 6]²) in one batch, against
single-scenario batches of the same system: the preset and a few of the same draws, each alone in a batch of
4096. Only the slots of running episodes count (a mixed batch's 2 s episodes stop while its 6 s ones go on).
The same for ``di-gusts`` (each draw also its own gust law, D36) and ``di-manoeuvre`` (each its own
Lissajous or legs reference), against their draws alone (``--families`` chooses).

Channels (D37, D38): at N = 6, the per-edge estimates over a perfect channel (``per_edge=True``: the shared
path's numbers at the per-edge cost), 10 % Bernoulli loss and a 2-slot delay, against the shared path, each
configuration in turn, twice (``--only channel``), with the machine's load average beside each row. Target
(issue 13): per-edge at most 2× the per-agent cost per agent-slot (CPU time, so the threaded kernel's waits count).

Episodes innermost (D56, ``--only soa``): the SoA slot of ``etc_marl.core.kernels_soa`` against the present kernel
on the same batches (di-formation, both estimators, B = 256, 1024, 4096, serial and threaded), alternately, with
the ratio of the same run.

The ship's rows (D58) also run the ship's slot before it had its own compiled form
(the generic ``kernels.slot_serial``) and the present one, both serial, one after the other, with the CPU ratio.

Per-edge estimates with the SoA slots (D60, ``--only edges``): DI di-formation, both estimators, B = 1, 64, 4096
serial and 64, 4096 threaded: shared, per-edge over the perfect channel, per-edge over 30 % Bernoulli loss (with the SoA
slot where the batch qualifies) and the last on the present per-edge kernel, in turn, each row's wall-clock and CPU
time per agent-slot as a ratio to shared in the same run, with the load.

Targets (issue 2): DI, accurate estimator, B = 4096: ≥ 5 M agent-slots/s; B = 1: ≥ 20 000 episode-slots/s.
Scenario families: a mixed batch costs at most 10 % more per agent-slot than a single-scenario batch.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numba
import numpy as np

from etc_marl import BatchSimulator, preset
from etc_marl.core import kernels as kn
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family


def measure(
    scenario,
    B: int | None,
    min_seconds: float,
    per_edge: bool | None = None,
    parallel: bool | None = None,
    soa: bool = True,
    kernel=None,
) -> dict:
    """Run whole batches (reset, then Theorem 1's trigger to every episode's end) for at least min_seconds.

    ``scenario``: one scenario (B episodes of it) or a list of scenarios (one episode each, B None). ``soa``
    False: the present kernel even where the SoA slot (kernels_soa, D56) would run; ``kernel`` another serial slot
    entry point to run instead of the simulator's (the old path of a comparison)."""
    sim = BatchSimulator(scenario, B, per_edge=per_edge, parallel=parallel)
    if kernel is not None:
        sim._kernel = kernel
    if not soa:
        sim._soa = sim._soa_edges = None  # the simulator's switches to the SoA slots (None: never tried)
    sim.reset(seed=0)
    sim.step(sim.trigger())  # compile / warm up
    episode_slots = 0  # slots of running episodes only
    start = time.perf_counter()
    cpu = time.process_time()
    while True:
        sim.reset(seed=episode_slots)
        while not sim.done:
            episode_slots += int(np.count_nonzero(~sim.episode_done))
            sim.step(sim.trigger())
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds:
            break
    cpu = time.process_time() - cpu
    return {
        "B": sim.B,
        "episode_slots_per_s": episode_slots / elapsed,
        "agent_slots_per_s": episode_slots * sim.N / elapsed,
        "cpu_us_per_agent_slot": 1e6 * cpu / (episode_slots * sim.N),
        "seconds": elapsed,
        "parallel": sim.parallel,
    }


def kernel_alone_us(scenario, calls: int = 20_000, kernel=None) -> float:
    """CPU µs per call of the compiled slot function alone at B = 1 (no dispatcher, no Python around it): the slot
    of one running episode, its clock and perturbation cursor put back before each call (the best of five runs;
    CPU time, as the machine is shared); ``kernel`` as in :func:`measure`."""
    sim = BatchSimulator(scenario, 1)
    if kernel is not None:
        sim._kernel = kernel
    sim.reset(seed=0)
    for _ in range(3):
        sim.step(sim.trigger())
    if sim._bound is None:
        raise RuntimeError("the slot function was not bound (a threaded kernel?)")
    kernel, tail = sim._bound[2], sim._bound[3]
    episodes, bc, active = sim._k_episodes, sim.trigger(), np.ones(1, dtype=np.bool_)
    slots, pos = sim.slots, sim._d_pos
    slot, cursor = int(slots[0]), int(pos[0])
    best = float("inf")
    for _ in range(5):
        start = time.process_time()
        for _ in range(calls):
            slots[0] = slot
            pos[0] = cursor
            kernel(episodes, bc, active, *tail)
        best = min(best, (time.process_time() - start) / calls)
    return 1e6 * best


def ship_peer(row: dict, scenario, B: int, min_s: float) -> str:
    """The ship's own compiled slot (D58, what the simulator runs) against the slot before it
    (the generic ``kernels.slot_serial``: the model a run-time value), both serial, one after the other on the same
    batch; adds the figures and their ratios to ``row`` and returns them as text."""
    got = {}
    for label, kernel in (("old", kn.slot_serial), ("new", kn.slot_serial_ss)):
        got[label] = measure(scenario, B, min_s, parallel=False, kernel=kernel)
        if B == 1:
            got[label]["kernel_us"] = kernel_alone_us(scenario, kernel=kernel)
    old, new = got["old"], got["new"]
    row["serial_old_agent_slots_per_s"] = old["agent_slots_per_s"]
    row["serial_new_agent_slots_per_s"] = new["agent_slots_per_s"]
    row["serial_cpu_ratio"] = old["cpu_us_per_agent_slot"] / new["cpu_us_per_agent_slot"]
    text = (
        f"   serial: old {old['agent_slots_per_s']:,.0f} → own slot {new['agent_slots_per_s']:,.0f} agent-slots/s "
        f"(CPU µs/agent-slot {old['cpu_us_per_agent_slot']:.3f} → {new['cpu_us_per_agent_slot']:.3f}, "
        f"{row['serial_cpu_ratio']:.2f}×)"
    )
    if B == 1:
        row["kernel_old_us"], row["kernel_new_us"] = old["kernel_us"], new["kernel_us"]
        text += f", compiled slot {old['kernel_us']:.2f} → {new['kernel_us']:.2f} µs"
    return text + f", load {os.getloadavg()[0]:.1f}"


def team_family(name: str, N: int) -> Family:
    """A built-in family with its team size fixed to N (everything else still drawn)."""
    spec = family(name).to_dict()
    spec["formation"]["polygon"]["N"] = N
    return Family(spec, name=f"{name}-N{N}")


#: Each family measured, and the preset its "preset alone" row runs (None: no such row).
FAMILY_PRESETS = {"di-formation-family": "di-formation", "di-gusts": None, "di-manoeuvre": None}


def _describe(sc) -> str:
    """A draw's label: its horizon, number of edges and what else the family draws."""
    edges = int(np.count_nonzero(sc.array("K"))) // 2
    extra = ""
    if sc.perturbation.process != "iid":
        extra = f", {sc.perturbation.process} calm={sc.perturbation.calm:.2f} gust={sc.perturbation.gust:.2f}"
    if sc.reference is not None:
        extra += f", {sc.reference.kind}"
    return f"T={sc.T:g}, E={edges}{extra}"


def _representative(draws: list, k: int) -> list[int]:
    """k draws, taken in turn from each reference kind the family draws (di-manoeuvre: lissajous and legs, which
    cost differently per slot), so that the draws alone stand for the mixed batch's share of each kind."""
    kinds: dict[object, list[int]] = {}
    for s, sc in enumerate(draws):
        kinds.setdefault(None if sc.reference is None else sc.reference.kind, []).append(s)
    picked: list[int] = []
    while len(picked) < k and any(kinds.values()):
        for idx in kinds.values():
            if len(picked) < k and idx:
                picked.append(idx.pop(0))
    return sorted(picked)


def family_rows(
    min_s: float, repeats: int, B: int = 4096, alone: int = 4, name: str = "di-formation-family"
) -> list[dict]:
    """The mixed batch of B draws of ``name`` (N = 6), the preset alone (if the family has one in
    :data:`FAMILY_PRESETS`) and ``alone`` of the same draws each alone in a batch of B, measured in turn
    ``repeats`` times (the machine's load drifts: alternating keeps it out of the ratios); each row holds the
    mean rate and CPU time over the repeats and the runs' spread."""
    draws = team_family(name, 6).draws(range(B))
    runs: list[tuple[str, object, int | None]] = [(f"{name} N=6 mixed", draws, None)]
    if any(sc.reference is not None for sc in draws):  # the same batch with its episodes in order of kind
        by_kind = sorted(draws, key=lambda sc: sc.reference.kind)
        runs.append((f"{name} N=6 mixed, in order of kind", by_kind, None))
    if FAMILY_PRESETS[name] is not None:
        runs.append(("preset alone", preset(FAMILY_PRESETS[name]), B))
    for s in _representative(draws, alone):
        runs.append((f"draw {s} alone ({_describe(draws[s])})", draws[s], B))
    got: dict[str, list[dict]] = {label: [] for label, _, _ in runs}
    for _ in range(repeats):
        for label, sc, b in runs:
            got[label].append(measure(sc, b, min_s))
    rows = []
    for label, rs in got.items():
        rate = [r["agent_slots_per_s"] for r in rs]
        rows.append(
            dict(
                rs[0],
                label=label,
                agent_slots_per_s=float(np.mean(rate)),
                agent_slots_per_s_runs=rate,
                cpu_us_per_agent_slot=float(np.mean([r["cpu_us_per_agent_slot"] for r in rs])),
                seconds=sum(r["seconds"] for r in rs),
            )
        )
    if name != "di-formation-family":
        return rows
    sim = BatchSimulator(draws)
    others = team_family(name, 6).draws(range(B, 2 * B))
    start = time.perf_counter()
    sim.reset(seed=0, scenarios=others)
    install = time.perf_counter() - start
    start = time.perf_counter()
    sim.reset(seed=0)
    plain = time.perf_counter() - start
    rows.append({"label": "reset with B new missions", "B": B, "seconds": install, "plain_reset_seconds": plain})
    return rows


def channel_rows(min_s: float, repeats: int) -> list[dict]:
    """Shared estimates against per-edge ones (perfect, 10 % loss, 2-slot delay) at N = 6, B = 1 and 4096, DI and
    SS with the accurate estimator and DI with the constant one, measured in turn ``repeats`` times."""
    rows = []
    for name, est in (("di-formation", "accurate"), ("di-formation", "constant"), ("ss-formation", "accurate")):
        base = preset(name).replace(estimator=est)
        runs = [
            ("shared (perfect)", base, None),
            ("per-edge (perfect)", base, True),
            ("per-edge (10 % loss)", base.replace(channel={"kind": "bernoulli", "p_loss": 0.1}), None),
            ("per-edge (2-slot delay)", base.replace(channel={"delay": 2}), None),
        ]
        for B in (1, 4096):
            got: dict[str, list[dict]] = {label: [] for label, _, _ in runs}
            for _ in range(repeats):
                for label, sc, pe in runs:
                    got[label].append(dict(measure(sc, B, min_s, per_edge=pe), load=os.getloadavg()[0]))
            ref = float(np.mean([r["cpu_us_per_agent_slot"] for r in got["shared (perfect)"]]))
            for label, rs in got.items():
                cpu = float(np.mean([r["cpu_us_per_agent_slot"] for r in rs]))
                rows.append(
                    dict(
                        rs[0],
                        label=label,
                        model=base.model,
                        estimator=est,
                        agent_slots_per_s=float(np.mean([r["agent_slots_per_s"] for r in rs])),
                        cpu_us_per_agent_slot=cpu,
                        cpu_ratio_vs_shared=cpu / ref,
                        load=float(np.mean([r["load"] for r in rs])),
                    )
                )
    return rows


def edge_soa_rows(min_s: float, repeats: int) -> list[dict]:
    """Per-edge estimates against the shared ones at N = 6 with the SoA slots where they run (D56, D60): DI
    di-formation with both estimators, B = 1, 64, 4096 serial and 64, 4096 threaded; shared, per-edge over the perfect
    channel (``per_edge=True``), per-edge over 30 % Bernoulli loss, and the latter on the present per-edge kernel
    (no SoA), measured in turn ``repeats`` times; the ratios are per agent-slot, wall clock and CPU, to shared."""
    rows = []
    for est in ("accurate", "constant"):
        base = preset("di-formation").replace(estimator=est)
        lossy = base.replace(channel={"kind": "bernoulli", "p_loss": 0.3})
        runs = [
            ("shared", base, None, True),
            ("per-edge (perfect)", base, True, True),
            ("per-edge (30 % loss)", lossy, None, True),
            ("per-edge (30 % loss) present", lossy, None, False),
        ]
        for parallel in (False, True):
            # B = 1 threaded is left out: a batch below threads.THREADED_MIN_B runs the serial kernel by default,
            # and a forced threaded one-episode slot measures libgomp's wake-ups, not the estimates
            for B in (1, 64, 4096) if not parallel else (64, 4096):
                got: dict[str, list[dict]] = {label: [] for label, *_ in runs}
                for _ in range(repeats):
                    for label, sc, pe, use in runs:
                        r = measure(sc, B, min_s, per_edge=pe, parallel=parallel, soa=use)
                        got[label].append(dict(r, load=os.getloadavg()[0]))
                wall = {k: float(np.mean([1.0 / r["agent_slots_per_s"] for r in rs])) for k, rs in got.items()}
                cpu = {k: float(np.mean([r["cpu_us_per_agent_slot"] for r in rs])) for k, rs in got.items()}
                for label, rs in got.items():
                    rows.append(
                        dict(
                            label=label,
                            B=B,
                            model="DI",
                            estimator=est,
                            parallel=parallel,
                            agent_slots_per_s=1.0 / wall[label],
                            cpu_us_per_agent_slot=cpu[label],
                            wall_ratio_vs_shared=wall[label] / wall["shared"],
                            cpu_ratio_vs_shared=cpu[label] / cpu["shared"],
                            load=float(np.mean([r["load"] for r in rs])),
                        )
                    )
    return rows


def soa_rows(min_s: float, repeats: int) -> list[dict]:
    """The SoA slot (episodes innermost, kernels_soa, D56) against the present kernel on the same batches, DI
    di-formation with both estimators at B = 256, 1024, 4096, serial and threaded, alternately ``repeats`` times."""
    rows = []
    for est in ("accurate", "constant"):
        sc = preset("di-formation").replace(estimator=est)
        for parallel in (False, True):
            for B in (256, 1024, 4096):
                got: dict[bool, list[dict]] = {False: [], True: []}
                for _ in range(repeats):
                    for use in (False, True):
                        got[use].append(measure(sc, B, min_s, parallel=parallel, soa=use))
                mean = {use: float(np.mean([r["agent_slots_per_s"] for r in rs])) for use, rs in got.items()}
                cpu = {use: float(np.mean([r["cpu_us_per_agent_slot"] for r in rs])) for use, rs in got.items()}
                rows.append(
                    dict(
                        B=B,
                        model="DI",
                        estimator=est,
                        parallel=parallel,
                        present_agent_slots_per_s=mean[False],
                        soa_agent_slots_per_s=mean[True],
                        present_cpu_us_per_agent_slot=cpu[False],
                        soa_cpu_us_per_agent_slot=cpu[True],
                        ratio=mean[True] / mean[False],
                        cpu_ratio=cpu[False] / cpu[True],
                        runs=[[r["agent_slots_per_s"] for r in got[u]] for u in (False, True)],
                    )
                )
    return rows


def _soa_line(r: dict) -> str:
    """A row of soa_rows as printed."""
    kind = "threaded" if r["parallel"] else "serial  "
    return (
        f"DI {r['estimator']:9s} B={r['B']:5d} {kind} agent-slots/s present "
        f"{r['present_agent_slots_per_s']:>12,.0f}  SoA {r['soa_agent_slots_per_s']:>12,.0f}  "
        f"({r['ratio']:.2f}×; CPU µs/agent-slot {r['present_cpu_us_per_agent_slot']:.3f} → "
        f"{r['soa_cpu_us_per_agent_slot']:.3f}, {r['cpu_ratio']:.2f}×)"
    )


def _edge_line(r: dict) -> str:
    """A row of edge_soa_rows as printed."""
    kind = "threaded" if r["parallel"] else "serial  "
    return (
        f"DI {r['estimator']:9s} B={r['B']:5d} {kind} {r['label']:29s} agent-slots/s "
        f"{r['agent_slots_per_s']:>12,.0f}  ({r['wall_ratio_vs_shared']:.2f}× shared wall, "
        f"{r['cpu_ratio_vs_shared']:.2f}× CPU)  load {r['load']:.1f}"
    )


def _channel_line(r: dict) -> str:
    """A row of channel_rows as printed."""
    return (
        f"{r['model']} {r['estimator']:9s} B={r['B']:5d}  {r['label']:24s} agent-slots/s "
        f"{r['agent_slots_per_s']:>12,.0f}   CPU µs/agent-slot {r['cpu_us_per_agent_slot']:.3f} "
        f"({r['cpu_ratio_vs_shared']:.2f}× shared)  load {r['load']:.1f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument(
        "--only",
        choices=("presets", "b1", "family", "channel", "soa", "edges"),
        help="run one of the parts (b1: the presets at B = 1 only, with the compiled slot function's own time)",
    )
    ap.add_argument(
        "--families",
        default=",".join(FAMILY_PRESETS),
        help=f"the families of the family part ({', '.join(FAMILY_PRESETS)})",
    )
    args = ap.parse_args()
    min_s = 0.5 if args.quick else 3.0
    rows = []
    for name in ("di-formation", "ss-formation") if args.only in (None, "presets", "b1") else ():
        for est in ("accurate", "constant"):
            sc = preset(name).replace(estimator=est)
            for B in (1,) if args.only == "b1" else (1, 1024, 4096):
                r = measure(sc, B, min_s)
                r.update(model=sc.model, estimator=est)
                extra = ""
                if B == 1:  # the slot's own arithmetic against the whole slot (issue 16's goal: 60 000 slots/s)
                    r["kernel_us"] = kernel_alone_us(sc)
                    r["slot_cpu_us"] = r["cpu_us_per_agent_slot"] * sc.N
                    extra = (
                        f"   CPU per slot {r['slot_cpu_us']:.2f} µs ({1e6 / r['slot_cpu_us']:,.0f} per CPU second), "
                        f"of which the compiled slot {r['kernel_us']:.2f} µs"
                    )
                if sc.model == "SS":  # the ship's own compiled slot (D58) against the old any-model one, both serial
                    extra += ship_peer(r, sc, B, min_s)
                rows.append(r)
                if not args.json:
                    print(
                        f"{sc.model} {est:9s} B={B:5d}  episode-slots/s {r['episode_slots_per_s']:>12,.0f}   "
                        f"agent-slots/s {r['agent_slots_per_s']:>12,.0f}{extra}",
                        flush=True,
                    )
    for part, part_rows, line in (
        ("soa", soa_rows, _soa_line),
        ("edges", edge_soa_rows, _edge_line),
        ("channel", channel_rows, _channel_line),
    ):
        got = part_rows(min_s, 1 if args.quick else 2) if args.only in (None, part) else []
        for r in got if not args.json else ():
            print(line(r), flush=True)
        rows += got
    for name in args.families.split(",") if args.only in (None, "family") else ():
        if name not in FAMILY_PRESETS:
            ap.error(f"--families: got {name!r}, expected names from {list(FAMILY_PRESETS)}")
        fam = family_rows(min_s, 1 if args.quick else 2, name=name)
        for r in fam:
            r.update(model="DI", estimator="constant", family=name)
            if not args.json and "agent_slots_per_s" in r:
                spread = "/".join(f"{x / 1e6:.2f}" for x in r["agent_slots_per_s_runs"])
                print(
                    f"DI constant B={r['B']:5d}  {r['label']:60s} agent-slots/s {r['agent_slots_per_s']:>12,.0f} "
                    f"(runs {spread} M)   CPU µs/agent-slot {r['cpu_us_per_agent_slot']:.3f}",
                    flush=True,
                )
            elif not args.json:
                print(f"{r['label']}: {r['seconds']:.3f} s (a reset keeping them: {r['plain_reset_seconds']:.3f} s)")
        mixed = fam[0]
        alone = [r for r in fam if r["label"].startswith("draw ")]
        refs = [("draws", alone)] + [("preset", [r]) for r in fam if r["label"] == "preset alone"]
        for against, ref in refs:
            for key, per_slot in (
                ("wall", lambda r: 1.0 / r["agent_slots_per_s"]),
                ("cpu", lambda r: r["cpu_us_per_agent_slot"]),
            ):
                extra = 100 * (per_slot(mixed) / np.mean([per_slot(r) for r in ref]) - 1.0)
                mixed[f"extra_{key}_percent_vs_{against}"] = float(extra)
                if not args.json:
                    print(
                        f"{name} mixed batch: {extra:+.1f} % {key} time per agent-slot against the {against} "
                        "alone (mean)"
                    )
        rows += fam
    meta = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
        "python": platform.python_version(),
        "numba": numba.__version__,
    }
    if args.json:
        print(json.dumps({"meta": meta, "rows": rows}, indent=2))
    else:
        print(meta)


if __name__ == "__main__":
    main()
