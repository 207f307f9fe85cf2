"""The numbers the paper (arXiv 1709.06652, "Simulation results") reports, beside ours.

:func:`paper_comparison` reads the experiments' CSVs (:mod:`~etc_marl.reproduce.store`) and pairs every
number the paper gives — R_com, P(q,T), ‖ε₀(T)‖ of the single runs, the threshold R̄_com and the R_com
floors of the grids — with ours (mean ± std [min, max] over the seeds); :func:`write_comparison` writes
``paper_comparison.csv`` and ``paper_comparison.md``.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from etc_marl.reproduce.store import STATS, read_csv
from etc_marl.util.atomic import atomic_write

__all__ = ["COMPARISON_COLUMNS", "PAPER_DI_THRESHOLD", "comparison_markdown", "paper_comparison", "write_comparison"]

#: The paper's R̄_com (Fig. "Simple integrateur estim constant" (c)): below it P(q,T) rises.
PAPER_DI_THRESHOLD = 2.25
COMPARISON_COLUMNS = ["experiment", "quantity", "paper", "ours", "seeds", "note"]


def _f(r: dict[str, str], col: str) -> float:
    try:
        return float(r[col])
    except (KeyError, ValueError):
        return math.nan


def _pm(r: dict[str, str], m: str) -> str:
    mean, std, lo, hi = (_f(r, f"{m}_{s}") for s in STATS)
    if math.isnan(mean):
        return "n/a"
    return f"{_num(mean)} ± {_num(std)} [{_num(lo)}, {_num(hi)}]"


def _num(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if v == 0.0:
        return "0"
    if abs(v) >= 0.1:
        return f"{v:.2f}"
    return f"{v:.2g}"


def _at(r: dict[str, str]) -> str:
    """A grid point's R_com and where it lies: ``1.53 at Dmax=0.5, η=2``."""
    return f"{_num(_f(r, 'r_com_mean'))} at Dmax={_f(r, 'dmax'):g}, η={_f(r, 'eta'):g}"


def _lowest_r_com(rows: list[dict[str, str]]) -> str:
    """The grid point with the smallest mean R_com (:func:`_at`)."""
    return _at(min(rows, key=lambda r: _f(r, "r_com_mean")))


def paper_comparison(out: str | Path, seeds: int) -> list[dict[str, str]]:
    """Every number the paper's "Simulation results" reports, beside ours, from the CSVs in ``out``."""
    out = Path(out)
    rows: list[dict[str, str]] = []

    def add(exp, quantity, paper, ours, n="", note=""):
        rows.append(
            {"experiment": exp, "quantity": quantity, "paper": paper, "ours": ours, "seeds": str(n), "note": note}
        )

    def load(name):
        return [r for r in read_csv(out / f"{name}.csv") if int(r["seeds"]) == seeds]

    ssf = {r["estimator"]: r for r in load("ss_formation")}
    for est, rc, pt in (("accurate", "10.75", "0.001"), ("constant", "40.25", "0.001")):
        r = ssf.get(est)
        if r is None:
            continue
        n = f"{r['n_ok']}/{r['seeds']}"
        add("ss_formation", f"R_com [%], {est}", rc, _pm(r, "r_com"), n)
        add("ss_formation", f"R_com excl. t=0 [%], {est}", "—", _pm(r, "r_com_excl_t0"), n)
        add("ss_formation", f"P(q,T), {est}", pt, _pm(r, "P_T"), n)
    ex = load("ss_tracking_example")
    if ex:
        r = ex[0]
        n = f"{r['n_ok']}/{r['seeds']}"
        add("ss_tracking_example", "R_com [%]", "7.63", _pm(r, "r_com"), n, "T = 6 s")
        add("ss_tracking_example", "R_com excl. t=0 [%]", "—", _pm(r, "r_com_excl_t0"), n)
        add("ss_tracking_example", "P(q,T)", "0.001", _pm(r, "P_T"), n)
        add("ss_tracking_example", "‖ε₀(T)‖", "0.1", _pm(r, "eps0_T"), n)
    di = load("di_formation_grid")
    if di:
        ext_di = [r for r in load("eta_extension") if r["grid"] == "di_formation_grid"]
        both = di + ext_di
        below = [r for r in both if _f(r, "r_com_mean") < PAPER_DI_THRESHOLD]
        above = [r for r in both if _f(r, "r_com_mean") >= PAPER_DI_THRESHOLD]
        med_b = float(np.median([_f(r, "P_T_mean") for r in below])) if below else math.nan
        med_a = float(np.median([_f(r, "P_T_mean") for r in above])) if above else math.nan
        add("di_formation_grid", "smallest R_com over the grid [%]", "(≈ 2.25 on panel c)", _lowest_r_com(di), seeds)
        add(
            "di_formation_grid",
            "median P(q,T) of the points below / above R_com = 2.25 % (grid + η extension)",
            "P rises below 2.25",
            f"{_num(med_b)} ({len(below)} pts) / {_num(med_a)} ({len(above)} pts)",
            seeds,
        )
        lost = [r for r in both if _f(r, "P_T_mean") > 1.0]
        if lost:
            worst = max(lost, key=lambda r: _f(r, "r_com_mean"))
            add(
                "di_formation_grid",
                "largest R_com with P(q,T) > 1 (formation not reached) [%]",
                "—",
                _at(worst),
                seeds,
                "from the η extension",
            )
        add(
            "di_formation_grid",
            "P(q,T) ≤ ξ for all points",
            "yes",
            f"vacuous: ξ = {di[0].get('xi', '')}",
            seeds,
            di[0].get("xi_reason", ""),
        )
    for grid, paper in (("di_tracking_grid", "≈ 7"), ("ss_tracking_grid", "≈ 1")):
        g = load(grid)
        if g:
            add(grid, "floor of R_com over the grid [%]", paper, _lowest_r_com(g), seeds)
    sg = load("ss_tracking_grid")
    if sg:
        div = [r for r in sg if _f(r, "diverged_frac") > 0]
        add(
            "ss_tracking_grid",
            "grid points with diverged episodes",
            "— (not reported)",
            f"{len(div)}/{len(sg)} points; overall {np.mean([_f(r, 'diverged_frac') for r in sg]):.1%}",
            seeds,
        )
    ext = load("eta_extension")
    for grid, paper in (
        ("di_formation_grid", "P rises below R̄_com = 2.25"),
        ("di_tracking_grid", "floor ≈ 7"),
        ("ss_tracking_grid", "floor ≈ 1"),
    ):
        g = [r for r in ext if r["grid"] == grid]
        if not g:
            continue
        top = max(float(r["eta"]) for r in g)
        for r in sorted((r for r in g if float(r["eta"]) == top), key=lambda r: float(r["dmax"])):
            add(
                "eta_extension",
                f"{grid}: R_com [%] / P(q,T) at η = {top:g}, Dmax = {float(r['dmax']):g}",
                paper,
                f"{_num(_f(r, 'r_com_mean'))} / {_num(_f(r, 'P_T_mean'))}",
                seeds,
                "beyond the paper's grid",
            )
    return rows


def comparison_markdown(rows: list[dict[str, str]]) -> str:
    """The comparison as a Markdown table."""
    lines = [
        "| experiment | quantity | paper | ours: mean ± std [min, max] | seeds | note |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['experiment']} | {r['quantity']} | {r['paper']} | {r['ours']} | {r['seeds']} | {r['note']} |"
        )
    return "\n".join(lines)


def write_comparison(out: Path, rows: list[dict[str, str]]) -> None:
    """``paper_comparison.csv`` and ``paper_comparison.md`` in ``out``."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COMPARISON_COLUMNS)
    w.writeheader()
    w.writerows(rows)
    atomic_write(out / "paper_comparison.csv", buf.getvalue())
    atomic_write(out / "paper_comparison.md", comparison_markdown(rows) + "\n")
