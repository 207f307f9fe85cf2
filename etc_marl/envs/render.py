"""Matplotlib frames of one episode: agents, formation edges, targets, reference, broadcast flashes, and over a
lossy channel (D37) the links that lost the slot's messages (dashed orange, sender → receiver).

Frames (``render_mode="rgb_array"``) are drawn on a ``matplotlib.figure.Figure`` with its own
``FigureCanvasAgg``, without pyplot: they work on a headless machine and leave the caller's backend and
pyplot's figures alone. Only ``render_mode="human"`` uses pyplot, to show the frame in a window of whatever
backend the caller has selected; the backend is never switched here.
"""

from __future__ import annotations

import numpy as np


class FormationRenderer:
    """Draws episode ``b`` of a BatchSimulator into an RGB array [H, W, 3] (uint8)."""

    def __init__(self, sim, size: tuple[int, int] = (480, 480)):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.sim = sim
        self.fig = Figure(figsize=(size[0] / 80, size[1] / 80), dpi=80)
        self.canvas = FigureCanvasAgg(self.fig)  # the figure's own canvas: no pyplot, no backend switch
        self.ax = self.fig.add_subplot(111)
        self.trail: list[np.ndarray] = []
        self.ref_trail: list[np.ndarray] = []
        self._window = None

    def reset(self, sim=None) -> None:
        """A new episode: the trails start again; ``sim``, when given, is the simulator to draw from now (a
        random family's reset builds a new one)."""
        if sim is not None:
            self.sim = sim
        self.trail = []
        self.ref_trail = []

    def frame(self, b: int = 0) -> np.ndarray:
        sim = self.sim
        q = sim.q[b, :, :2]
        self.trail.append(q.copy())
        ax = self.ax
        ax.clear()
        # episode b's own graph and offsets: the episodes of a batch may run different scenarios (D32)
        g = sim.graphs.episode(b)
        off = sim.episode_offsets[b, :, :2]
        if sim.scenarios[b].reference is None:
            # targets: the formation placed where the agents' centroid is (formation-only: P depends on
            # relative positions alone)
            targets = q.mean(axis=0) - off.mean(axis=0) + off
        else:
            qs, _ = sim.reference()
            targets = qs[b, :, :2]
            self.ref_trail.append(targets[0].copy())
            rt = np.array(self.ref_trail)
            ax.plot(rt[:, 0], rt[:, 1], "k--", lw=0.8, label="q₁* reference")
        tr = np.array(self.trail)
        for i in range(sim.N):
            ax.plot(tr[:, i, 0], tr[:, i, 1], lw=0.8, color=f"C{i}")
        for a, c in zip(g.edge_i, g.edge_j, strict=True):
            ax.plot(q[[a, c], 0], q[[a, c], 1], color="0.6", lw=0.8, zorder=1)
        ax.scatter(targets[:, 0], targets[:, 1], marker="x", color="0.3", s=30, zorder=2, label="targets")
        sent = getattr(sim, "delivered", np.zeros((sim.B, sim.N), bool))[b]
        ax.scatter(q[:, 0], q[:, 1], c=[f"C{i}" for i in range(sim.N)], s=60, zorder=3)
        if sent.any():
            ax.scatter(
                q[sent, 0], q[sent, 1], s=300, facecolors="none", edgecolors="red", lw=2, zorder=4, label="broadcast"
            )
        self._draw_losses(ax, q, b)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"t = {sim.slots[b] * sim.dt:.2f} s   P = {sim.P[b]:.3g}   messages = {sim.messages[b].sum()}")
        ax.legend(loc="upper right", fontsize=7)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def _draw_losses(self, ax, q: np.ndarray, b: int) -> None:
        """The directed links of episode b that lost the message of the last slot (per-edge estimates, D38)."""
        sim = self.sim
        if not getattr(sim, "per_edge", False):
            return
        M = int(sim.graphs.nbr_ptr[b, -1])
        lost = np.flatnonzero(sim.lost[b, :M])
        receivers = np.repeat(np.arange(sim.N), np.diff(sim.graphs.nbr_ptr[b]))
        for k, e in enumerate(lost.tolist()):
            j, i = int(sim.graphs.nbr_idx[b, e]), int(receivers[e])
            ax.plot(
                q[[j, i], 0],
                q[[j, i], 1],
                "--",
                color="orange",
                lw=2,
                zorder=2,
                label="lost delivery" if k == 0 else None,
            )

    def show(self, b: int = 0) -> None:
        """``render_mode="human"``: the frame in a matplotlib window (needs a display)."""
        import matplotlib.pyplot as plt

        img = self.frame(b)
        if self._window is None:
            plt.ion()
            self._window = plt.figure("etc_marl")
            self._im = self._window.add_subplot(111).imshow(img)
            self._window.axes[0].axis("off")
        else:
            self._im.set_data(img)
        self._window.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None


def render(env, mode: str | None):
    """``env.render()`` of the env forms: a frame of episode 0 (``"rgb_array"``), a window (``"human"``), or a
    warning without a render mode. The renderer is made on first use and kept in ``env._renderer``."""
    if mode is None:
        import gymnasium

        gymnasium.logger.warn("render() called without a render_mode: pass render_mode='rgb_array' or 'human'")
        return None
    if env._renderer is None:
        env._renderer = FormationRenderer(env.core.sim)
    if mode == "rgb_array":
        return env._renderer.frame(0)
    env._renderer.show(0)
    return None
