"""The tables of docs/RESULTS.md, "Lossy and delayed channels": the analytic trigger (Theorem 1, static η), the
dynamic trigger (Girard), periodic schedules, always-broadcast and the shipped family policy (trained on the
perfect channel) over lossy and delayed channels (D37), on held-out draws of a scenario family.

    python examples/channels.py [--draws 50] [--family di-formation-family ss-formation-family] [--json OUT]
    python examples/channels.py --learned POLICY.npz [POLICY.npz ...] [--draws 50] [--family ...]

The second form is the table of learned policies over channels with acknowledgements (D40): each policy and
the points above over the lossy channels with ``ack = true`` (a layout-1 policy reads the first 25 entries and
does as it would without ack; the physics does not depend on ack), with the *resend* rates: of the messages
sent after t = 0 that some (or every) neighbour lost, the fraction followed by another message of the same
agent within RESEND_WINDOWS slots (5, 20, 50), beside the same fraction after a message every neighbour
received.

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
from pathlib import Path

import numpy as np
from scipy import stats

from etc_marl.analysis.family_compare import batches, draw_seeds, run_draws
from etc_marl.baselines import Always, AnalyticTrigger, DynamicTrigger, LearnedPolicy, Periodic
from etc_marl.baselines.shipped import HERE as SHIPPED
from etc_marl.core.observation import local_observations
from etc_marl.core.simulator import BatchSimulator
from etc_marl.envs.spaces import clip_observations
from etc_marl.scenario.families import family

CHANNELS = {
    "perfect": {},
    "10 % loss": {"kind": "bernoulli", "p_loss": 0.1},
    "30 % loss": {"kind": "bernoulli", "p_loss": 0.3},
    "bursty (GE)": {"kind": "gilbert_elliott", "p_gb": 0.05, "p_bg": 0.2, "loss_good": 0.0, "loss_bad": 1.0},
    **{f"delay {d}": {"delay": d} for d in range(1, 6)},
}
#: The lossy channels of the learned table, each with acknowledgements (D40).
ACK_CHANNELS = {k: {**CHANNELS[k], "ack": True} for k in ("10 % loss", "30 % loss", "bursty (GE)")}
#: Slots after a message within which another message of the same agent counts as a resend (one column each).
RESEND_WINDOWS = (5, 20, 50)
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
        ("learned (shipped, perfect channel)", lambda: LearnedPolicy(SHIPPED / "di-formation-family-local.npz")),
    ],
    "ss-formation-family": [
        ("analytic η = 20", lambda: AnalyticTrigger(20.0)),
        ("analytic η = 2", lambda: AnalyticTrigger(2.0)),
        ("dynamic θ = 0.1", lambda: DynamicTrigger(0.1)),
        ("dynamic θ = 1", lambda: DynamicTrigger(1.0)),
        ("periodic 10", lambda: Periodic(10)),
        ("periodic 4", lambda: Periodic(4)),
        ("always", Always),
        ("learned (shipped, perfect channel)", lambda: LearnedPolicy(SHIPPED / "ss-formation-family-local.npz")),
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


def resends(policy, scenarios: list, seeds: list[int], windows: tuple = RESEND_WINDOWS) -> dict[str, list[int]]:
    """How often an agent sends again within w slots of a message (w in ``windows``), by what became of it.

    Each draw d is ``scenarios[d]`` on ``seeds[d]``, one episode, run as :func:`run_draws` runs it. Every
    message sent after t = 0 at least max(``windows``) slots before its episode's end is counted under
    "delivered" (every neighbour received it), "some lost" (at least one, not all) or "all lost"; returns
    {category: [messages, followed by another within w slots for each w]}."""
    out = {c: [0] * (1 + len(windows)) for c in ("delivered", "some lost", "all lost")}
    window = max(windows)
    for idx in batches(scenarios):
        scs = [scenarios[d] for d in idx]
        sim = BatchSimulator(scs, parallel=False)
        B, N = sim.B, sim.N
        S = np.array(sim.episode_num_slots)
        sent = np.zeros((int(S.max()), B, N), dtype=bool)
        lost = np.zeros((int(S.max()), B, N), dtype=np.int64)
        policy.reset(B, scs[0], seeds[idx[0]])
        sim.reset([seeds[d] for d in idx])
        degree = np.diff(sim.graphs.nbr_ptr, axis=1)  # [B, N] neighbours (the graph is undirected)
        for k in range(1, int(S.max())):
            act = np.asarray(policy(clip_observations(local_observations(sim, "symlog"), "symlog"))).reshape(B, N)
            act = act.astype(bool) & (k < S)[:, None]
            sim.step(act)
            sent[k], lost[k] = act, sim.lost_deliveries()
        for b in range(B):
            for k in range(1, int(S[b]) - window):
                for i in np.flatnonzero(sent[k, b]):
                    c = (
                        "delivered"
                        if lost[k, b, i] == 0
                        else "all lost"
                        if lost[k, b, i] == degree[b, i]
                        else "some lost"
                    )
                    out[c][0] += 1
                    for w, width in enumerate(windows, start=1):
                        out[c][w] += int(sent[k + 1 : k + 1 + width, b, i].any())
    return out


def run(
    name: str, draws: int, channels: dict | None = None, points: list | None = None, resend: bool = False
) -> list[dict]:
    """The rows of one family: every point of ``points`` (POINTS[name]) under every channel of ``channels``
    (CHANNELS), P divided by always's over the perfect channel; with ``resend`` each row also gets
    :func:`resends`' counts."""
    fam = family(name)
    seeds = draw_seeds(draws)
    base = fam.draws(seeds)
    rows = []
    ref = run_draws(Always(), base, seeds)  # always over the perfect channel: the reference of every ratio
    for ch_label, ch in (channels or CHANNELS).items():
        scenarios = [sc.replace(channel=ch) if ch else sc for sc in base]
        recs = {label: run_draws(make(), scenarios, seeds) for label, make in (points or POINTS[name])}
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
            if resend:
                make = dict(points or POINTS[name])[label]
                rows[-1]["resends"] = resends(make(), scenarios, seeds)
    return rows


def learned_points(name: str, files: list[str]) -> list:
    """The points of the learned table: the family's analytic, dynamic and sparser periodic points, always, the
    shipped perfect-channel policy, and one learned point per policy file (labelled by its stem)."""
    keep = [pt for pt in POINTS[name] if not pt[0].endswith(("η = 0.5", "η = 2", "θ = 1", "periodic 10", "periodic 4"))]
    # a run folder's policy is OUT/policy.npz: name it by its folder
    labels = [Path(f).parent.name if Path(f).stem == "policy" else Path(f).stem for f in files]
    return keep + [(lab, lambda f=f: LearnedPolicy(f)) for lab, f in zip(labels, files, strict=True)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--family", nargs="+", default=None, help="default: both (the learned table: di-formation-family)")
    ap.add_argument("--learned", nargs="+", metavar="POLICY.npz", help="the learned table over ACK_CHANNELS instead")
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args()
    rows = []
    for name in args.family or (["di-formation-family"] if args.learned else list(POINTS)):
        start, cpu = time.perf_counter(), time.process_time()
        if args.learned:
            rows += run(name, args.draws, ACK_CHANNELS, learned_points(name, args.learned), resend=True)
        else:
            rows += run(name, args.draws)
        print(f"# {name}: {time.perf_counter() - start:.0f} s wall, {time.process_time() - cpu:.0f} s CPU", flush=True)
    print(
        "| family | channel | point | R_com % | P(q,T)/always | P_tail/always | diverged "
        f"| resent within {RESEND_WINDOWS} slots: delivered / some / all lost |"
    )
    print("|---|---|---|---:|---:|---:|---:|---|")
    for r in rows:
        g, lo, hi = r["P_T"]
        t = r["P_tail"][0]
        rs = r.get("resends")
        cell = " / ".join(
            ", ".join(f"{f / n:.2f}" for f in fs) + f" ({n})" if n else "— (0)" for n, *fs in (rs or {}).values()
        )
        print(
            f"| {r['family']} | {r['channel']} | {r['point']} | {r['r_com']:.2f} | {g:.3g} [{lo:.3g}, {hi:.3g}] "
            f"| {t:.3g} | {r['diverged']} | {cell} |"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
