"""Figures of ``etc-marl simulate --plot`` and ``etc-marl reproduce`` (matplotlib, Agg backend: no screen).

* :func:`plot_episode` — one episode like the paper's "Hexagonal formation ..." figures: the agents' paths,
  the formation at T (graph edges k_ij ≠ 0 between the agents, agents as circles, targets q_i* as crosses)
  and, below, a raster of each agent's broadcasts over time.
* :func:`plot_episodes` — several episodes side by side (e.g. the accurate and constant estimators).
* :func:`plot_grid_curves` — a metric against D_max, one curve per η (mean ± std over seeds), as the
  paper's grid figures.
* :func:`plot_scatter` — one metric against another over the grid points (the paper's P(q,T) vs R_com).
* :func:`plot_front`, :func:`plot_P_t`, :func:`plot_raster` — the figures of ``etc-marl compare``: the
  messages-vs-formation-error fronts, P(q,t) at one message budget, and one episode of Theorem 1.

Every function saves to ``path`` when one is given, at ``dpi``, as ``fmt`` (png, pdf or svg) or, without
one, in the format the path's suffix names. Axes carry units the same way everywhere: R_com in %, t in s;
P(q,t) (eq. 3) is in the units of the positions squared, weighted by the k_ij, as the paper gives it.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas, not pyplot: no screen, no global
figure state, whatever backend the caller's matplotlib is set to.

Targets. With a reference (tracking) q_i*(T) = q₁*(T) + p_i − p₁ (D1). Without one the target
formation is only defined up to a translation (P(q,t) depends on relative positions only), so it is drawn
at the translation that best fits the final positions: q_i* = p_i − mean(p) + mean(q(T)).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from etc_marl.core.metrics import event_times
from etc_marl.core.reference import agent_targets, reference_trajectory

__all__ = [
    "FORMATS",
    "check_format",
    "plot_P_t",
    "plot_episode",
    "plot_episodes",
    "plot_front",
    "plot_grid_curves",
    "plot_raster",
    "plot_scatter",
    "targets_at",
]

#: the file formats figures are written in
FORMATS = ("png", "pdf", "svg")
R_COM_LABEL = "$R_{com}$ [%]"


def check_format(fmt: str, dpi: float) -> None:
    """Raise ValueError unless ``fmt`` is one of FORMATS and ``dpi`` a number > 0."""
    if fmt not in FORMATS:
        raise ValueError(f"fmt: got {fmt!r}, expected one of {', '.join(FORMATS)}")
    _check_dpi(dpi)


def _check_dpi(dpi: float) -> None:
    if isinstance(dpi, bool) or not isinstance(dpi, int | float) or not (math.isfinite(dpi) and dpi > 0):
        raise ValueError(f"dpi: got {dpi!r}, expected a number > 0")


def _figure(size: tuple[float, float], layout: str | None = None) -> Figure:
    fig = Figure(figsize=size, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path, dpi: float, fmt: str | None) -> None:
    """Save to ``path`` as ``fmt`` (one of FORMATS), or without one as the path's suffix says (any format
    matplotlib writes)."""
    path = Path(path)
    if fmt is not None:
        check_format(fmt, dpi)
    else:
        _check_dpi(dpi)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, format=fmt)


def _finish(fig: Figure, path: str | Path | None, dpi: float, fmt: str | None = None) -> Figure:
    """Lay the figure out (unless it has its own layout engine) and save it to ``path`` when one is given."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    if path is not None:
        _save(fig, path, dpi, fmt)
    return fig


def targets_at(roll, b: int = 0, k: int = -1) -> np.ndarray:
    """Targets q_i* [N, n] of episode ``b`` at position sample ``k`` of ``roll.q`` (default: t = T)."""
    sc = roll.scenario
    offsets = sc.array("offsets")
    qk = roll.q[k, b]
    if sc.reference is None:
        return offsets - offsets.mean(axis=0) + qk.mean(axis=0)
    times = np.concatenate([[0.0], roll.t])
    q1s, _, _ = reference_trajectory(sc.reference, np.array([times[k]]), roll.q[0, b, 0])
    return agent_targets(q1s[0], offsets)  # q_i* = q₁* + p_i − p₁ (D1)


def _reference_path(roll, b: int) -> np.ndarray | None:
    sc = roll.scenario
    if sc.reference is None:
        return None
    times = np.concatenate([[0.0], roll.t])
    q1s, _, _ = reference_trajectory(sc.reference, times, roll.q[0, b, 0])
    return q1s


def _agent_colors(N: int):
    cmap = colormaps.get_cmap("tab10")
    return [cmap(i % 10) for i in range(N)]


def _draw_formation(ax, roll, b: int) -> None:
    sc = roll.scenario
    q = roll.q[:, b]  # [S+1, N, n]
    N = sc.N
    colors = _agent_colors(N)
    ref = _reference_path(roll, b)
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], color="0.5", ls="--", lw=1.0, label=r"$q_1^*(t)$")
    for i in range(N):
        ax.plot(q[:, i, 0], q[:, i, 1], color=colors[i], lw=1.2)
        ax.plot(q[0, i, 0], q[0, i, 1], marker="s", ms=4, color=colors[i], ls="none")
    qT = q[-1]
    ei, ej, _ = sc.edges
    for a, c in zip(ei, ej, strict=True):
        ax.plot([qT[a, 0], qT[c, 0]], [qT[a, 1], qT[c, 1]], color="k", lw=0.8, alpha=0.6)
    tgt = targets_at(roll, b)
    ax.plot(tgt[:, 0], tgt[:, 1], "x", color="k", ms=7, mew=1.5, label=r"targets $q_i^*(T)$")
    for i in range(N):
        ax.plot(qT[i, 0], qT[i, 1], "o", ms=11, mfc="none", mec=colors[i], mew=1.8)
        ax.annotate(str(i + 1), (qT[i, 0], qT[i, 1]), fontsize=7, ha="center", va="center")
    if sc.n == 3:  # ship heading ψ at T
        L = 0.4
        ax.quiver(
            qT[:, 0],
            qT[:, 1],
            L * np.cos(qT[:, 2]),
            L * np.sin(qT[:, 2]),
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.004,
            color="0.3",
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)


def _draw_raster(ax, roll, b: int) -> None:
    sc = roll.scenario
    N = sc.N
    colors = _agent_colors(N)
    ev = roll.record(b).event_times
    for i in range(N):
        ts = np.asarray(ev[i])
        ax.plot(ts, np.full(ts.shape, i + 1), "o", ms=3, mfc="none", mec=colors[i], ls="none")
    lost = getattr(roll, "lost", None)  # over a lossy channel (D37): the messages a neighbour lost, crossed
    if lost is not None and lost[:, b].any():
        lt = [np.asarray(ts) for ts in event_times(lost[:, b] > 0, sc.dt)]
        first = next(i for i in range(N) if lt[i].size)
        for i in range(N):
            label = "lost by a neighbour" if i == first else None
            ax.plot(lt[i], np.full(lt[i].shape, i + 1), "x", ms=4, color="orange", ls="none", label=label)
        ax.legend(loc="upper right", fontsize=7)
    ax.set_yticks(range(1, N + 1))
    ax.set_ylim(0.5, N + 0.5)
    ax.set_xlim(-0.02 * sc.T, sc.T * 1.02)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("agent")
    ax.grid(True, axis="x", alpha=0.3)


def _episode_title(roll, b: int) -> str:
    sc = roll.scenario
    m = roll.record(b, events=False)
    parts = [
        f"{sc.name}: {sc.model}, {sc.estimator}",
        f"Dmax={sc.perturbation.dmax:g}",
        f"η={sc.trigger.eta:g}",
        f"η₂={sc.trigger.eta2:g}",
        f"T={sc.T:g}s",
    ]
    line2 = f"R_com={m.r_com:.2f}%  P(q,T)={m.P_T:.3g}"
    if sc.reference is not None:
        line2 += f"  ‖ε₀(T)‖={m.eps0_T:.3g}"
    if m.diverged:
        line2 += "  DIVERGED"
    return ", ".join(parts) + "\n" + line2 + f"  (seed {roll.seeds[b]})"


def plot_episodes(
    rolls: Sequence,
    path: str | Path | None = None,
    *,
    b: int = 0,
    titles: Sequence[str] | None = None,
    dpi: float = 110,
    fmt: str | None = None,
):
    """Paths + formation at T (top) and broadcast raster (bottom), one column per rollout; saved to ``path``."""
    cols = len(rolls)
    fig = _figure((5.2 * cols, 7.0))
    axes = fig.subplots(2, cols, gridspec_kw={"height_ratios": [3, 1.2]}, squeeze=False)
    for c, roll in enumerate(rolls):
        _draw_formation(axes[0, c], roll, b)
        _draw_raster(axes[1, c], roll, b)
        title = titles[c] if titles is not None else _episode_title(roll, b)
        axes[0, c].set_title(title, fontsize=8)
        axes[1, c].set_title("communication events", fontsize=8)
    return _finish(fig, path, dpi, fmt)


def plot_episode(
    roll,
    path: str | Path | None = None,
    *,
    b: int = 0,
    title: str | None = None,
    dpi: float = 110,
    fmt: str | None = None,
):
    """One episode of an :class:`~etc_marl.analysis.episodes.Episodes` (positions must have been kept)."""
    if roll.q.shape[0] == 0:
        raise ValueError("plot_episode: the rollout has no positions (run it with keep_positions=True)")
    return plot_episodes([roll], path, b=b, titles=None if title is None else [title], dpi=dpi, fmt=fmt)


_GROUP_NAMES = {"eta": "η", "dmax": "Dmax"}


def _group_label(group: str, value: float) -> str:
    return f"{_GROUP_NAMES.get(group, group)}={value:g}"


def _group(rows: Sequence[Mapping], key: str) -> dict[float, list[Mapping]]:
    out: dict[float, list[Mapping]] = {}
    for r in rows:
        out.setdefault(float(r[key]), []).append(r)
    return dict(sorted(out.items()))


def plot_grid_curves(
    rows: Sequence[Mapping],
    metrics: Sequence[tuple[str, str]],
    path: str | Path | None = None,
    *,
    x: str = "dmax",
    group: str = "eta",
    title: str = "",
    logy: Sequence[str] = (),
    logx: bool = False,
    hlines: Mapping[str, tuple[float, str]] | None = None,
    dpi: float = 110,
    fmt: str | None = None,
):
    """One panel per metric: ``<metric>_mean`` ± ``<metric>_std`` against ``x``, one curve per ``group`` value.

    ``metrics``: (column prefix, axis label) pairs; ``logy``: prefixes drawn on a log axis; ``hlines``:
    prefix → (value, label) of a horizontal reference line (e.g. a floor the paper reports).
    """
    k = len(metrics)
    fig = _figure((4.6 * k, 3.9))
    axes = fig.subplots(1, k, squeeze=False)
    groups = _group(rows, group)
    cmap = colormaps.get_cmap("viridis")
    for a, (prefix, label) in enumerate(metrics):
        ax = axes[0, a]
        for gi, (gval, grows) in enumerate(groups.items()):
            grows = sorted(grows, key=lambda r: float(r[x]))
            xs = np.array([float(r[x]) for r in grows])
            ys = np.array([float(r[f"{prefix}_mean"]) for r in grows])
            es = np.array([float(r[f"{prefix}_std"]) for r in grows])
            color = cmap(gi / max(1, len(groups) - 1))
            ax.errorbar(
                xs,
                ys,
                yerr=np.nan_to_num(es),
                color=color,
                marker="o",
                ms=3,
                lw=1.2,
                capsize=2,
                label=_group_label(group, gval),
            )
        if prefix in logy:
            ax.set_yscale("log")
        if logx:
            ax.set_xscale("symlog", linthresh=1.0)
            ax.set_xlim(left=0.0)
        if hlines and prefix in hlines:
            v, lab = hlines[prefix]
            ax.axhline(v, color="r", ls=":", lw=1.2, label=lab)
        ax.set_xlabel({"dmax": "$D_{max}$", "eta": r"$\eta$"}.get(x, x))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"({chr(ord('a') + a)})", fontsize=9)
    axes[0, -1].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=9)
    return _finish(fig, path, dpi, fmt)


def plot_scatter(
    rows: Sequence[Mapping],
    xcol: str,
    ycol: str,
    path: str | Path | None = None,
    *,
    xlabel: str = "",
    ylabel: str = "",
    group: str = "eta",
    logy: bool = False,
    vline: tuple[float, str] | None = None,
    title: str = "",
    dpi: float = 110,
    fmt: str | None = None,
):
    """``ycol`` against ``xcol`` over the grid points, coloured by ``group`` (the paper's P(q,T) vs R_com)."""
    fig = _figure((5.0, 3.9))
    ax = fig.subplots()
    groups = _group(rows, group)
    cmap = colormaps.get_cmap("viridis")
    for gi, (gval, grows) in enumerate(groups.items()):
        xs = [float(r[xcol]) for r in grows]
        ys = [float(r[ycol]) for r in grows]
        ax.plot(xs, ys, "o", ms=4, color=cmap(gi / max(1, len(groups) - 1)), label=_group_label(group, gval))
    if vline is not None:
        ax.axvline(vline[0], color="r", ls=":", lw=1.2, label=vline[1])
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel or xcol)
    ax.set_ylabel(ylabel or ycol)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return _finish(fig, path, dpi, fmt)


# ---------------------------------------------------------------------------------------------------
# The figures of ``etc-marl compare``
# ---------------------------------------------------------------------------------------------------
#: the swept families, their markers and whether a line joins their points (a random point's rate is
#: another policy's, so its points are not one sweep)
FAMILIES = {
    "analytic": ("o", True),
    "periodic": ("s", True),
    "static": ("^", True),
    "dynamic": ("d", True),
    "relative": ("p", True),
    "random": ("x", False),
}
LEARNED_MARKERS = ("*", "P", "D", "v", "<", ">", "h", "X")


def _series(summaries: Sequence) -> list[tuple[str, list, str, bool]]:
    """(legend label, points sorted by R_com, marker, joined) per family, then one per learned policy."""
    out = []
    for name, (marker, joined) in FAMILIES.items():
        pts = sorted((s for s in summaries if s.policy == name and not s.tag), key=lambda s: s.mean["r_com"])
        if pts:
            out.append((name, pts, marker, joined))
    others = [s for s in summaries if s.tag or s.policy not in FAMILIES]
    for k, s in enumerate(others):
        out.append((s.label, [s], LEARNED_MARKERS[k % len(LEARNED_MARKERS)], False))
    return out


def _diverged_note(summaries: Sequence) -> str:
    bad = [s for s in summaries if s.diverged]
    if not bad:
        return ""
    return (
        f"; {len(bad)} point(s) with diverged episodes: their means are over the others "
        f"({', '.join(s.label for s in bad[:3])}{' …' if len(bad) > 3 else ''})"
    )


def plot_front(
    summaries: Sequence, scenario, path: str | Path | None = None, *, dpi: float = 110, fmt: str | None = None
) -> Figure:
    """P(q,T) and P_tail against R_com, one series per swept policy and one per learned policy, one legend
    for both panels; means over the held-out seeds (:class:`~etc_marl.analysis.evaluation.Summary`)."""
    fig = _figure((11, 4.6), layout="constrained")
    axes = fig.subplots(1, 2)
    panels = (("P_T", "$P(q,T)$"), ("P_tail", "$P_{tail}$: mean of $P(q,t)$ over the last quarter"))
    series = _series(summaries)
    for ax, (key, ylabel) in zip(axes, panels, strict=True):
        for k, (name, pts, marker, joined) in enumerate(series):
            x = [s.mean["r_com"] for s in pts]
            y = [max(s.mean[key], 1e-16) for s in pts]
            ax.plot(
                x,
                y,
                marker=marker,
                ls="-" if joined else "none",
                label=name,
                color=f"C{k % 10}",
                ms=9 if marker == "*" else 6,
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(R_COM_LABEL + " (t = 0 messages included)")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=8)
    rc = [s.mean["r_com"] for s in summaries if math.isfinite(s.mean["r_com"])]
    n = max((s.n for s in summaries), default=0)
    budgets = f", budgets R_com {min(rc):.3g} % to {max(rc):.3g} %" if rc else ""
    fig.suptitle(
        f"{scenario.name}: messages against formation error, mean over {n} held-out seeds{budgets}"
        f"{_diverged_note(summaries)}",
        fontsize=10,
    )
    return _finish(fig, path, dpi, fmt)


def plot_P_t(
    summaries: Sequence, scenario, path: str | Path | None = None, *, dpi: float = 110, fmt: str | None = None
) -> Figure:
    """Mean P(q,t) of each swept policy at its point closest in messages to the analytic trigger at the
    scenario's η (or to the family's median), and of every learned policy; the title states the budget."""
    fig = _figure((7.5, 4.4), layout="constrained")
    ax = fig.subplots()
    t = (np.arange(scenario.num_slots) + 1) * scenario.dt
    ref = [s for s in summaries if s.policy == "analytic" and not s.tag and s.knob == scenario.trigger.eta]
    target = ref[0].mean["messages"] if ref else None
    shown = []  # (series index: the front's colour, summary)
    for k, (name, pts, _, _) in enumerate(_series(summaries)):
        pts = [s for s in pts if s.P_mean is not None]
        if not pts or name == "random":
            continue
        if len(pts) == 1:  # a learned policy: its own curve
            shown.append((k, pts[0]))
            continue
        goal = target if target is not None else float(np.median([s.mean["messages"] for s in pts]))
        shown.append((k, min(pts, key=lambda s: abs(s.mean["messages"] - goal))))
    for k, s in shown:
        ax.semilogy(
            t, np.maximum(s.P_mean, 1e-16), color=f"C{k % 10}", label=f"{s.label}: R_com {s.mean['r_com']:.2f} %"
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("$P(q,t)$ (mean over the seeds)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    if ref:
        budget = f"the budget closest to R_com = {ref[0].mean['r_com']:.2f} % (Theorem 1 at η = {ref[0].knob:g})"
    else:
        budget = "each family's median budget"
    n = max((s.n for _, s in shown), default=0)
    ax.set_title(
        f"{scenario.name}: P(q,t) at {budget},\nmean over {n} held-out seeds (a learned policy: at its own "
        "budget, in the legend)",
        fontsize=9,
    )
    return _finish(fig, path, dpi, fmt)


def plot_raster(
    scenario, path: str | Path | None = None, *, seed: int, dpi: float = 110, fmt: str | None = None
) -> Figure:
    """Paths, formation at T and communication events per agent of one episode (``seed``) under the analytic
    trigger at the scenario's η (:func:`plot_episode`)."""
    from etc_marl.analysis.episodes import run_episodes

    roll = run_episodes("ctc", scenario, [seed], keep_positions=True)
    m = roll.record(0, events=False)
    return plot_episode(
        roll,
        path,
        dpi=dpi,
        fmt=fmt,
        title=f"{scenario.name}: Theorem 1 (η = {scenario.trigger.eta:g}), seed {seed}: "
        f"R_com {m.r_com:.2f} %, P(q,T) {m.P_T:.3g}",
    )
