"""The project's main job: every triggering policy, each over its knob, on held-out seeds.

``etc-marl compare [--scenario PRESET|FILE] [--policies analytic,periodic,static,dynamic,relative,random,learned]
[--seeds 20] [--out DIR] [--json] [--no-resume] [--backend local|ray] [--address ADDR]`` prints a table (policy,
knob, n, R_com, P(q,T), P_tail, ‖ε₀‖, dominated-by, and a footer that explains the columns) and writes to DIR
the summaries (``summary.json``, ``summary.csv``), the per-episode records (``records.csv``) and the figures
(``front``, ``P_t``, ``raster`` as png, pdf or svg, :mod:`etc_marl.analysis.plots`). Means are over the
episodes that did not diverge, their count ``n_ok`` beside them (:mod:`etc_marl.analysis.evaluation`).

Each point is one batch (:mod:`etc_marl.analysis.batches`, D55): its episodes run on a backend — this process,
or Ray tasks (``--backend ray``, :func:`etc_marl.sweep.backend_runner`) — and its rows are written to
``DIR/batches/KEY.parquet`` the moment it finishes, KEY a hash of the point, the scenario, the seeds and the
package version; a rerun reads back the points whose file exists and runs the others (``resume``).

Every point has a label that tells it apart in the table, the files and the legends: ``analytic(5)``,
``periodic(20)``, ``random(0.0249)`` … and, for a learned policy, its file (with folders when two files
share a name) and its action mode: ``learned:di-formation-eta-lam0.03 (eta)``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from etc_marl.analysis.batches import BatchStore, BatchTask, Runner, run_tasks
from etc_marl.analysis.evaluation import Summary, dominated_by, evaluate, front_keys, summarize
from etc_marl.analysis.metrics import EpisodeRecord
from etc_marl.analysis.progress import Progress
from etc_marl.baselines import (
    AnalyticTrigger,
    DynamicTrigger,
    Periodic,
    RandomRate,
    RelativeThreshold,
    StaticThreshold,
)
from etc_marl.baselines.base import Policy
from etc_marl.scenario import Scenario, resolve_scenario
from etc_marl.util.atomic import atomic_write

__all__ = [
    "DEFAULT_POLICIES",
    "HELD_OUT_SEED",
    "POLICY_NAMES",
    "SWEPT",
    "batch_key",
    "csv_text",
    "check_policies",
    "distinct_rates",
    "eta_sweep",
    "evaluate_columns",
    "knob_grid",
    "learned_label",
    "learned_tags",
    "point_bar",
    "policy_grid",
    "records_json",
    "row_start",
    "run_compare",
    "run_points",
    "table",
    "write_outputs",
]

POLICY_NAMES = ("analytic", "periodic", "static", "dynamic", "relative", "random", "learned")
DEFAULT_POLICIES = POLICY_NAMES
#: held-out seeds: training and tuning use seeds below this
HELD_OUT_SEED = 1_000_000
PERIODS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 18, 20, 22, 25, 30, 35, 40, 50)
SIGMAS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5)
#: θ of the dynamic trigger (Girard's rule at the scenario's η, β = 1 s⁻¹): θ → ∞ is Theorem 1's static rule
THETAS = (0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0)
#: σ of the relative threshold ‖e_i‖ ≥ σ‖s̄_i‖ + 10⁻³
RELATIVE_SIGMAS = (0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
ETA_FACTORS = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 8.0)
#: digits a random point's rate is rounded to: two analytic points within this share one random point
RANDOM_DIGITS = 6


def eta_sweep(base: float) -> list[float]:
    """η values swept for the analytic trigger: the :data:`ETA_FACTORS` multiples of ``base``."""
    return sorted({round(f * base, 10) for f in ETA_FACTORS})


def eta_grid(scenario: Scenario) -> list[float]:
    """η values swept for the analytic trigger: multiples of the scenario's η (of 1 when it is 0)."""
    return eta_sweep(scenario.trigger.eta if scenario.trigger.eta > 0 else 1.0)


#: the policies swept over a knob, each built from its knob value; random and learned points come later
SWEPT: dict[str, Callable[[float], Policy]] = {
    "analytic": AnalyticTrigger,
    "periodic": Periodic,
    "static": StaticThreshold,
    "dynamic": DynamicTrigger,
    "relative": RelativeThreshold,
}


def check_policies(names: Sequence[str]) -> list[str]:
    """``names`` as a list, each one of :data:`POLICY_NAMES` (else a ValueError naming it)."""
    for n in names:
        if n not in POLICY_NAMES:
            raise ValueError(f"policies: got {n!r}, expected names from {POLICY_NAMES}")
    return list(names)


def knob_grid(
    names: Sequence[str], etas: Sequence[float], periods: Sequence[int]
) -> list[tuple[str, Callable[[], Policy]]]:
    """(label, factory) per point of each named policy's knob sweep, in the order named: the analytic
    trigger over ``etas``, periodic over ``periods``, the others over their fixed grids (:data:`SIGMAS`,
    :data:`THETAS`, :data:`RELATIVE_SIGMAS`). The preset and the family comparisons share it."""
    knobs = {"analytic": etas, "periodic": periods, "static": SIGMAS, "dynamic": THETAS, "relative": RELATIVE_SIGMAS}
    grid: list[tuple[str, Callable[[], Policy]]] = []
    for name in check_policies(names):
        if name in SWEPT:
            make = SWEPT[name]
            grid += [(f"{name}:{v:g}", lambda v=v, make=make: make(v)) for v in knobs[name]]
    return grid


def policy_grid(names: list[str], scenario: Scenario) -> list[tuple[str, Callable[[], Policy]]]:
    """(label, factory) per point of the knob sweeps; random and learned points are added by run_compare."""
    return knob_grid(names, eta_grid(scenario), [k for k in PERIODS if k < scenario.num_slots])


def learned_tags(policies: Sequence[Policy]) -> list[str]:
    """A name per learned policy that tells it apart: the file's stem, with as many of its folders as it
    takes when two files share a stem (``train`` names every file ``policy.npz``), ``#k`` when even the
    paths agree."""
    parts = []
    for pol in policies:
        path = getattr(pol, "path", None)
        parts.append(
            Path(path).with_suffix("").parts if path is not None else (getattr(pol, "tag", None) or type(pol).__name__,)
        )
    depth = [1] * len(parts)
    while True:
        tags = ["/".join(p[-d:]) for p, d in zip(parts, depth, strict=True)]
        grow = [i for i, t in enumerate(tags) if tags.count(t) > 1 and depth[i] < len(parts[i])]
        if not grow:
            break
        for i in grow:
            depth[i] += 1
    seen: dict[str, int] = {}
    out = []
    for t in tags:
        seen[t] = seen.get(t, 0) + 1
        out.append(t if tags.count(t) == 1 else f"{t}#{seen[t]}")
    return out


def learned_label(pol: Policy, tag: str) -> str:
    """A learned point's label in its batch key: λ, tag and the weights' hash, so that two policies with the
    same λ and file name are different points."""
    path = getattr(pol, "path", None)
    digest = hashlib.sha1(Path(path).read_bytes()).hexdigest()[:12] if path is not None else repr(pol)
    return f"learned:{pol.knob}:{tag}:{digest}"


def distinct_rates(rates: Sequence[float]) -> list[float]:
    """The random points' per-slot rates: each finite rate rounded to :data:`RANDOM_DIGITS`, once, in order
    (two analytic points at the same rate give one random point, not two copies of it)."""
    out: list[float] = []
    for p in rates:
        if np.isfinite(p) and round(p, RANDOM_DIGITS) not in out:
            out.append(round(p, RANDOM_DIGITS))
    return out


def point_bar(log: TextIO | None, total: int, title: str, progress: bool | None) -> Progress:
    """The progress bar of a comparison of ``total`` points (``progress``: None a bar on a terminal and lines
    elsewhere, True the bar, False off), on ``log`` (default stderr)."""
    mode = {None: None, True: "bar", False: "off"}[progress]
    return Progress(total, title, mode=mode, file=log, cache="their batch files")


#: the layout of a comparison's batch files; part of every key, so a change of layout reruns the points
BATCH_FORMAT = 1


def batch_key(job: str, label: str, what: dict, seeds: Sequence[int]) -> str:
    """The name of a point's batch file: a hash of the job, the point's label, ``what`` it runs on (the
    scenario's or family's fields), the seeds, the package version and :data:`BATCH_FORMAT`."""
    from etc_marl import __version__

    ident = {"format": BATCH_FORMAT, "version": __version__, "job": job, "label": label, "on": what}
    text = json.dumps(ident, sort_keys=True, default=str) + json.dumps([int(x) for x in seeds])
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def run_points(
    points: Sequence[tuple[str, Callable[[], Policy], str | None]],
    task_of: Callable[[str, Policy], BatchTask],
    summary_of: Callable[[dict[str, list], Policy], Summary],
    store: BatchStore,
    types: dict[str, str],
    bar: Progress,
    runner: Runner | None = None,
) -> list[Summary]:
    """The summaries of ``points`` ((label, factory, tag) each), in order: each point one batch
    (``task_of(label, policy)``), read back from ``store`` or run by ``runner`` (default this process), its
    columns turned into its Summary by ``summary_of(columns, policy)`` and tagged; one step of ``bar`` each."""
    pols = [make() for _, make, _ in points]
    tasks = [task_of(label, pol) for (label, _, _), pol in zip(points, pols, strict=True)]
    cols = run_tasks(tasks, store, types, runner=runner, step=lambda t, _, cached: bar.step(t.label, cached=cached))
    out = []
    for c, pol, (_, _, tag) in zip(cols, pols, points, strict=True):
        s = summary_of(c, pol)
        s.tag = tag
        out.append(s)
    return out


#: a preset comparison's batch file: one row per episode, the point's mean curves on every row
EVALUATE_TYPES = {
    "label": "string",
    "policy": "string",
    "seed": "int64",
    "messages": "int64",
    "r_com": "float64",
    "r_com_excl_t0": "float64",
    "P_T": "float64",
    "P_tail": "float64",
    "eps0_T": "float64",
    "episode_return": "float64",
    "diverged": "bool",
    "P_mean": "list<float64>",
    "eps0_mean": "list<float64>",
}


def evaluate_columns(task: BatchTask) -> dict[str, list]:
    """The job of a preset comparison's point (:mod:`etc_marl.analysis.batches`): :func:`evaluate` of the
    task's policy on its scenario and seeds, as the columns :data:`EVALUATE_TYPES`."""
    s = evaluate(task.policy, task.scenarios[0], task.seeds)
    n = len(s.records)
    cols: dict[str, list] = {"label": [task.label] * n, "policy": [s.policy] * n}
    for k in EpisodeRecord.SCALARS:
        cols[k] = [getattr(r, k) for r in s.records]
    cols["P_mean"] = [s.P_mean.tolist()] * n
    cols["eps0_mean"] = [s.eps0_mean.tolist()] * n
    return cols


def _evaluated(cols: dict[str, list], pol: Policy, scenario: str) -> Summary:
    """The Summary of a preset point's batch: :func:`evaluate`'s, rebuilt from its columns."""
    records = [EpisodeRecord(**{k: cols[k][i] for k in EpisodeRecord.SCALARS}) for i in range(len(cols["seed"]))]
    s = summarize(records, cols["policy"][0], pol.knob, scenario)
    s.action_mode = pol.action_mode
    s.P_mean = np.array(cols["P_mean"][0], dtype=np.float64)
    s.eps0_mean = np.array(cols["eps0_mean"][0], dtype=np.float64)
    return s


def run_compare(
    scenario: Scenario | str | Path = "di-formation",
    policies: list[str] | None = None,
    num_seeds: int = 20,
    out: str | Path | None = None,
    progress: bool | None = None,
    learned: list[Policy] | None = None,
    first_seed: int = HELD_OUT_SEED,
    *,
    resume: bool = True,
    fmt: str = "png",
    dpi: int = 110,
    log: TextIO | None = None,
    runner: Runner | None = None,
) -> tuple[list[Summary], list[list[int]]]:
    """Evaluate every policy point on seeds ``first_seed`` … ``first_seed + num_seeds − 1``; returns the
    summaries and, per point, the indices that dominate it.

    ``out``: the output folder (None: nothing written). ``resume``: read back the points whose batch file is
    in ``out/batches`` (False: delete those files first). ``progress``: None shows a bar on a terminal and
    a line every 10 % elsewhere, True the bar, False nothing; both end with a summary line, on ``log``
    (default stderr). ``fmt``, ``dpi``: the figures' format (png, pdf, svg) and resolution. ``runner``: the
    backend the points run on (:data:`etc_marl.analysis.batches.Runner`; default this process,
    :func:`etc_marl.sweep.backend_runner` gives Ray's); every backend gives the same numbers.
    """
    from etc_marl.analysis.plots import check_format

    sc = resolve_scenario(scenario)
    names = check_policies(policies or DEFAULT_POLICIES)
    if num_seeds < 1:
        raise ValueError(f"seeds: got {num_seeds}, expected at least 1")
    check_format(fmt, dpi)
    seeds = list(range(int(first_seed), int(first_seed) + num_seeds))
    outdir = Path(out) if out is not None else None
    grid = policy_grid(names, sc)
    learned = list(learned or [])
    tags = learned_tags(learned)
    n_random = len([g for g in grid if g[0].startswith("analytic")]) if "random" in names else 0
    store = BatchStore(outdir, resume=resume)
    bar = point_bar(log, len(grid) + n_random + len(learned), f"compare {sc.name}", progress)
    what = json.loads(sc.to_json())

    def task_of(label: str, pol: Policy) -> BatchTask:
        key = batch_key("evaluate", label, what, seeds)
        return BatchTask(key, sc.name, sc.name, {}, label, pol, 0, [sc] * len(seeds), seeds, job=evaluate_columns)

    def points(pts: list) -> list[Summary]:
        summary_of = lambda cols, pol: _evaluated(cols, pol, sc.name)  # noqa: E731
        return run_points(pts, task_of, summary_of, store, EVALUATE_TYPES, bar, runner)

    first = [(label, make, None) for label, make in grid]
    first += [(learned_label(pol, tag), lambda pol=pol: pol, tag) for pol, tag in zip(learned, tags, strict=True)]
    summaries = points(first)
    if "random" in names:
        # Bernoulli at the per-slot rate each analytic point reached (t = 0 excluded): what timing is worth
        S = sc.num_slots
        rates = distinct_rates(
            [
                float(np.clip(s.mean["r_com_excl_t0"] * S / (100.0 * (S - 1)), 0.0, 1.0))
                for s in summaries
                if s.policy == "analytic"
            ]
        )
        bar.set_total(bar.total - (n_random - len(rates)))
        summaries += points([(f"random:{p!r}", lambda p=p: RandomRate(p), None) for p in rates])
    keys = front_keys(sc)
    dom = dominated_by([s.mean for s in summaries], keys)
    if outdir is not None:
        write_outputs(summaries, dom, sc, outdir, fmt=fmt, dpi=dpi)
    bar.close("" if outdir is None else f"outputs in {outdir}")
    return summaries, dom


# ---------------------------------------------------------------------------------------------------
# The table
# ---------------------------------------------------------------------------------------------------
KNOBS = {
    "analytic": "η of Theorem 1's condition (1)",
    "periodic": "the period K [slots]",
    "static": "the threshold σ on ‖e_i^i‖ and ‖ė_i^i‖",
    "dynamic": "θ of the dynamic condition (1), χ + θρ ≤ 0 (β = 1/s, the scenario's η)",
    "relative": "σ of ‖e_i^i‖ ≥ σ‖s̄_i‖ + 10⁻³",
    "random": "the broadcast probability per slot",
    "learned": "[k]: the policy listed below the table",
}


def row_start(s: Summary, notes: list[str]) -> str:
    """A table row's first columns: policy, knob and n (n_ok/n when some episodes diverged). A tagged (learned)
    point's knob is λ and its file tells it apart: the knob column says [k] and the k-th note, appended to
    ``notes``, names it (listed below the table)."""
    knob = "" if s.knob is None else f"{s.knob:g}"
    if s.tag:
        notes.append(f"{s.label}, λ = {s.knob:g}" if s.knob is not None else s.label)
        knob = f"[{len(notes)}]"
    n = f"{s.n_ok}" if not s.diverged else f"{s.n_ok}/{s.n}"
    return f"{s.policy:<10s} {knob:>9s} {n:>7s}"


def _footer(summaries: list[Summary], tracking: bool) -> list[str]:
    present = [p for p in KNOBS if any(s.policy == p for s in summaries)]
    lines = [
        "knob: " + "; ".join(f"{p}: {KNOBS[p]}" for p in present) + ".",
        "n: the episodes the means are over (the non-diverged ones) / the episodes run; every column is the "
        "mean ± the 95 % t-interval half-width over those n.",
        "R_com %: messages sent, t = 0 included, as a percentage of N·T/Δt. P(q,T): the formation's potential "
        "energy (eq. 3) at T; P_tail: its mean over the last quarter of the episode.",
    ]
    if tracking:
        lines.append("‖ε₀(T)‖: the distance between agent 1 and its reference q₁*(T).")
    lines.append(
        "dominated by: the points with no more messages, P(q,T) and P_tail"
        + (" and ‖ε₀(T)‖" if tracking else "")
        + " and less of at least one (the first three; … for more)."
    )
    return lines


def table(summaries: list[Summary], dom: list[list[int]], scenario: Scenario) -> str:
    """The comparison as aligned text, with a footer explaining the columns."""
    head = f"{'policy':<10s} {'knob':>9s} {'n':>7s} {'R_com %':>15s} {'P(q,T)':>20s} {'P_tail':>20s}"
    tracking = scenario.reference is not None
    if tracking:
        head += f" {'‖ε₀(T)‖':>18s}"
    head += "  dominated by"
    lines = [head, "-" * len(head)]
    notes = []
    for s, d in zip(summaries, dom, strict=True):
        m, c = s.mean, s.ci95
        line = (
            f"{row_start(s, notes)} {m['r_com']:7.2f} ± {c['r_com']:5.2f} "
            f"{m['P_T']:10.3e} ± {c['P_T']:7.1e} {m['P_tail']:10.3e} ± {c['P_tail']:7.1e}"
        )
        if tracking:
            line += f" {m['eps0_T']:8.3g} ± {c['eps0_T']:6.1g}"
        by = ", ".join(summaries[j].label for j in d[:3]) + (" …" if len(d) > 3 else "")
        line += f"  {by if d else '—'}"
        if s.diverged:
            line += f"  [{s.diverged} of {s.n} diverged, left out of the means]"
        lines.append(line)
    lines += [f"[{k}] {t}" for k, t in enumerate(notes, 1)]
    lines += ["", *(w for f in _footer(summaries, tracking) for w in textwrap.wrap(f, 110, subsequent_indent="  "))]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------
# JSON and CSV
# ---------------------------------------------------------------------------------------------------
def records_json(summaries: list[Summary], dom: list[list[int]], scenario: Scenario, seeds: int) -> dict:
    """``{"scenario", "seeds", "front_keys", "records": [row + "label", "dominated_by"]}``."""
    recs = []
    for s, d in zip(summaries, dom, strict=True):
        row = {"label": s.label, **s.row()}
        row["dominated_by"] = [summaries[j].label for j in d]
        recs.append(row)
    return {"scenario": scenario.name, "seeds": seeds, "front_keys": list(front_keys(scenario)), "records": recs}


def csv_text(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


RECORD_COLUMNS = ["label", "policy", "knob", *EpisodeRecord.SCALARS]


def write_outputs(
    summaries: list[Summary],
    dom: list[list[int]],
    scenario: Scenario,
    outdir: Path,
    *,
    fmt: str = "png",
    dpi: int = 110,
) -> list[Path]:
    """summary.json, summary.csv, records.csv and the figures front, P_t, raster (``fmt``: png, pdf or svg)
    into ``outdir``; returns the paths written."""
    from etc_marl.analysis import plots

    plots.check_format(fmt, dpi)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data = records_json(summaries, dom, scenario, summaries[0].n if summaries else 0)
    written = [outdir / "summary.json", outdir / "summary.csv", outdir / "records.csv"]
    atomic_write(written[0], json.dumps(data, indent=2))
    rows = data["records"]
    cols = [k for k in rows[0] if k != "dominated_by"] + ["dominated_by"] if rows else []
    atomic_write(
        written[1], csv_text(cols, [[";".join(r[k]) if k == "dominated_by" else r[k] for k in cols] for r in rows])
    )
    atomic_write(
        written[2],
        csv_text(
            RECORD_COLUMNS, [[s.label, s.policy, s.knob, *r.scalars().values()] for s in summaries for r in s.records]
        ),
    )
    if summaries:
        seed = summaries[0].records[0].seed if summaries[0].records else HELD_OUT_SEED
        figs = [outdir / f"{name}.{fmt}" for name in ("front", "P_t", "raster")]
        plots.plot_front(summaries, scenario, figs[0], dpi=dpi)
        plots.plot_P_t(summaries, scenario, figs[1], dpi=dpi)
        plots.plot_raster(scenario, figs[2], seed=seed, dpi=dpi)
        written += figs
    return written
