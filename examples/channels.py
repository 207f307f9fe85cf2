"""The table of docs/RESULTS.md, "Lossy and delayed channels": the analytic trigger (Theorem 1, static η), the
dynamic trigger (Girard), periodic schedules and always-broadcast over lossy and delayed channels (D37), on
held-out draws of a scenario family.

    python examples/channels.py [--draws 50] [--family di-formation-family ss-formation-family] [--json OUT]

Each channel is set on every draw of the family (the draws' missions do not change: every field has its own
stream). Each point meets the same draws under every channel. P(q,T) and P_tail are divided by
always-broadcast's over the perfect channel on the same draw and averaged geometrically, with the 95 %
interval of the log ratio; a diverged episode is counted apart and left out of the ratios.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
from scipy import stats

from etc_marl.analysis.family_compare import draw_seeds, run_draws
from etc_marl.baselines import Always, AnalyticTrigger, DynamicTrigger, Periodic
from etc_marl.scenario.families import family

CHANNELS = {
    "perfect": {},
    "10 % loss": {"kind": "bernoulli", "p_loss": 0.1},
    "30 % loss": {"kind": "bernoulli", "p_loss": 0.3},
    "bursty (GE)": {"kind": "gilbert_elliott", "p_gb": 0.05, "p_bg": 0.2, "loss_good": 0.0, "loss_bad": 1.0},
    **{f"delay {d}": {"delay": d} for d in range(1, 6)},
}
#: (label, policy factory) per family: the family's η and a tenth of it, two dynamic θ, two periods, always.
POINTS = {
    "di-formation-family": [
        ("analytic η = 5", lambda: AnalyticTrigger(5.0)),
        ("analytic η = 0.5", lambda: AnalyticTrigger(0.5)),
        ("dynamic θ = 0.1", lambda: DynamicTrigger(0.1)),
        ("dynamic θ = 1", lambda: DynamicTrigger(1.0)),
        ("periodic 40", lambda: Periodic(40)),
        ("periodic 10", lambda: Periodic(10)),
        ("always", Always),
    ],
    "ss-formation-family": [
        ("analytic η = 20", lambda: AnalyticTrigger(20.0)),
        ("analytic η = 2", lambda: AnalyticTrigger(2.0)),
        ("dynamic θ = 0.1", lambda: DynamicTrigger(0.1)),
        ("dynamic θ = 1", lambda: DynamicTrigger(1.0)),
        ("periodic 10", lambda: Periodic(10)),
        ("periodic 4", lambda: Periodic(4)),
        ("always", Always),
    ],
}


def geo(ratios: np.ndarray) -> tuple[float, float, float]:
    """Geometric mean of ``ratios`` and the 95 % t-interval of the mean log ratio."""
    x = np.log(ratios)
    if x.size < 2:
        return math.nan, math.nan, math.nan
    m, s = float(x.mean()), float(x.std(ddof=1))
    h = stats.t.ppf(0.975, x.size - 1) * s / math.sqrt(x.size)
    return math.exp(m), math.exp(m - h), math.exp(m + h)


def run(name: str, draws: int) -> list[dict]:
    fam = family(name)
    seeds = draw_seeds(draws)
    base = fam.draws(seeds)
    rows = []
    ref = None
    for ch_label, ch in CHANNELS.items():
        scenarios = [sc.replace(channel=ch) if ch else sc for sc in base]
        recs = {label: run_draws(make(), scenarios, seeds) for label, make in POINTS[name]}
        if ref is None:  # always over the perfect channel: the reference of every ratio
            ref = recs["always"]
        for label, rs in recs.items():
            ok = np.array([not r.diverged and not q.diverged for r, q in zip(rs, ref, strict=True)])
            pt = np.array([r.P_T / q.P_T for r, q in zip(rs, ref, strict=True)])[ok]
            tail = np.array([r.P_tail / q.P_tail for r, q in zip(rs, ref, strict=True)])[ok]
            rows.append(
                dict(
                    family=name,
                    channel=ch_label,
                    point=label,
                    r_com=float(np.mean([r.r_com for r, o in zip(rs, ok, strict=True) if o])),  # a percentage
                    P_T=geo(pt),
                    P_tail=geo(tail),
                    diverged=int((~ok).sum()),
                )
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--family", nargs="+", default=list(POINTS))
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args()
    rows = []
    for name in args.family:
        start, cpu = time.perf_counter(), time.process_time()
        rows += run(name, args.draws)
        print(f"# {name}: {time.perf_counter() - start:.0f} s wall, {time.process_time() - cpu:.0f} s CPU", flush=True)
    print("| family | channel | point | R_com % | P(q,T)/always | P_tail/always | diverged |")
    print("|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        g, lo, hi = r["P_T"]
        t = r["P_tail"][0]
        print(
            f"| {r['family']} | {r['channel']} | {r['point']} | {r['r_com']:.2f} | {g:.3g} [{lo:.3g}, {hi:.3g}] "
            f"| {t:.3g} | {r['diverged']} |"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
