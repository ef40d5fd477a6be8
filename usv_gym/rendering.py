"""Matplotlib drawing of an episode: the vessel to scale on its path and the reference, and the
three error funnels with their bounds.  Imported only when an env renders."""

from __future__ import annotations

import numpy as np

from usv_gym.scenarios import Scenario


def hull_outline(x: float, y: float, psi: float, length: float) -> np.ndarray:
    """A pointed hull polygon of ``length`` (beam ``length/4``) at ``(x, y)`` heading ``psi``."""
    half_l, half_b = 0.5 * length, 0.125 * length
    body = np.array(
        [[half_l, 0.0], [0.4 * half_l, half_b], [-half_l, half_b], [-half_l, -half_b], [0.4 * half_l, -half_b]]
    )
    c, s = np.cos(psi), np.sin(psi)
    return body @ np.array([[c, s], [-s, c]]) + np.array([x, y])


class Renderer:
    def __init__(self, scenario: Scenario, *, human: bool) -> None:
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self.plt = plt
        self.human = human
        self.fig = plt.figure(figsize=(10, 5), dpi=80)
        gs = self.fig.add_gridspec(3, 2, width_ratios=(1.3, 1.0))
        self.ax_path = self.fig.add_subplot(gs[:, 0])
        self.ax_err = [self.fig.add_subplot(gs[i, 1]) for i in range(3)]
        if human:
            plt.ion()
            plt.show(block=False)

    def draw(self, history: list[dict], scenario: Scenario):
        from matplotlib.patches import Polygon

        t = np.array([h["t"] for h in history])
        eta = np.array([h["state"]["eta"] for h in history])
        eta_d = np.array([h["reference"]["eta_d"] for h in history])
        err = np.array([h["error"] for h in history])
        low = np.array([h["bounds"]["low"] for h in history])
        up = np.array([h["bounds"]["up"] for h in history])
        ax = self.ax_path
        ax.clear()
        full = scenario.reference.evaluate(np.linspace(0.0, scenario.horizon, 2000)).eta
        L = scenario.vessel.L
        ax.plot(full[:, 0], full[:, 1], "k--", lw=0.8, label="reference")
        ax.plot(eta[:, 0], eta[:, 1], "C0", lw=1.2, label="vessel")
        ax.set_aspect("equal", adjustable="datalim")
        # The hull is drawn to scale, so a zoomed inset around the vessel shows it.
        ins = ax.inset_axes([0.62, 0.04, 0.36, 0.36])
        x, y = eta[-1, 0], eta[-1, 1]
        w = 3.0 * L
        ins.plot(full[:, 0], full[:, 1], "k--", lw=0.8)
        ins.plot(eta[:, 0], eta[:, 1], "C0", lw=1.0)
        ins.add_patch(Polygon(hull_outline(*eta[-1], L), closed=True, color="C0", alpha=0.8))
        ins.add_patch(Polygon(hull_outline(*eta_d[-1], L), closed=True, fill=False, ec="k", lw=0.8))
        ins.set_xlim(x - w, x + w)
        ins.set_ylim(y - w, y + w)
        ins.set_aspect("equal")
        ins.set_xticks([])
        ins.set_yticks([])
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{scenario.name}   t = {t[-1]:.2f} s")
        ax.legend(loc="best", fontsize=8)
        units = ("m", "m", "rad")
        for i, a in enumerate(self.ax_err):
            a.clear()
            a.fill_between(t, -low[:, i], up[:, i], color="C2", alpha=0.15, lw=0)
            a.plot(t, up[:, i], "C2", lw=0.8)
            a.plot(t, -low[:, i], "C2", lw=0.8)
            a.plot(t, err[:, i], "C0", lw=1.0)
            a.set_ylabel(f"e{i + 1} ({units[i]})")
            a.set_xlim(0.0, max(scenario.horizon, t[-1]))
        self.ax_err[-1].set_xlabel("t (s)")
        self.fig.tight_layout()
        self.fig.canvas.draw()
        if self.human:
            self.plt.pause(0.001)
            return None
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def close(self) -> None:
        self.plt.close(self.fig)
