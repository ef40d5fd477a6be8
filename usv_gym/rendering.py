"""Matplotlib drawing of an episode: the vessel to scale on its path and the reference, with a
zoomed inset (and a scale bar) around the hull, and the three error funnels with their bounds.

The figure is built once per scenario: everything that does not change during an episode (the
whole reference path, the bound funnels over the horizon, axes, ticks, labels) is drawn once into
a background; every frame restores that background and redraws only the artists that move (the
vessel's trace and hull, the error curves, the shaded violations, the time, the inset).  Only the
steps added since the last frame are read from the episode's history, so a frame costs the same
at the end of an episode as at its start (the source tree's rendering benchmark measures the
frame rate).

Imported only when an env renders.
"""

from __future__ import annotations

from typing import Any, Literal, cast

import numpy as np

from usv_gym.scenarios import Scenario

__all__ = ["Renderer", "hull_outline", "inset_corner"]

#: Candidate inset positions in axes fractions ``[x0, y0, width, height]``: the four corners.
_CORNERS = {
    "upper left": (0.02, 0.60, 0.36, 0.36),
    "upper right": (0.62, 0.60, 0.36, 0.36),
    "lower left": (0.02, 0.04, 0.36, 0.36),
    "lower right": (0.62, 0.04, 0.36, 0.36),
}
VIOLATION_COLOR = "C3"

_Corner = Literal["upper left", "upper right", "lower left", "lower right"]


def hull_outline(x: float, y: float, psi: float, length: float) -> np.ndarray:
    """A pointed hull polygon of ``length`` (beam ``length/4``) at ``(x, y)`` heading ``psi``."""
    half_l, half_b = 0.5 * length, 0.125 * length
    body = np.array(
        [[half_l, 0.0], [0.4 * half_l, half_b], [-half_l, half_b], [-half_l, -half_b], [0.4 * half_l, -half_b]]
    )
    c, s = np.cos(psi), np.sin(psi)
    return body @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def inset_corner(points: np.ndarray, xlim: tuple[float, float], ylim: tuple[float, float]) -> tuple[str, int]:
    """The corner of the axes whose inset rectangle covers the fewest of ``points`` (M, 2), and
    how many it covers."""
    fx = (points[:, 0] - xlim[0]) / (xlim[1] - xlim[0])
    fy = (points[:, 1] - ylim[0]) / (ylim[1] - ylim[0])
    best: tuple[str, int] | None = None
    for name, (x0, y0, w, h) in _CORNERS.items():
        # A little room around the rectangle, so a path running along its edge is not hidden either.
        m = 0.03
        inside = int(np.count_nonzero((fx > x0 - m) & (fx < x0 + w + m) & (fy > y0 - m) & (fy < y0 + h + m)))
        if best is None or inside < best[1]:
            best = (name, inside)
    assert best is not None  # _CORNERS is not empty
    return best


def _nice_length(target: float) -> float:
    """The largest of 1, 2, 5 × 10^k not above ``target`` (a scale bar's length)."""
    k = np.floor(np.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= target:
            return float(m * 10**k)
    return float(10**k)


def _runs(t: np.ndarray, flag: np.ndarray, dt: float) -> list[tuple[float, float]]:
    """Time intervals ``[t_start - dt, t_end]`` over which ``flag`` holds (a step's violation is
    reported at its end, so it covers the period before)."""
    if not flag.any():
        return []
    f = np.concatenate([[False], flag, [False]]).astype(np.int8)
    d = np.diff(f)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [(max(t[a] - dt, 0.0), t[b]) for a, b in zip(starts, ends)]


class _Buffer:
    """Growing arrays of what the renderer needs from an episode's history."""

    def __init__(self, capacity: int) -> None:
        self.n = 0
        self.t = np.empty(capacity)
        self.eta = np.empty((capacity, 3))
        self.eta_d = np.empty((capacity, 3))
        self.err = np.empty((capacity, 3))
        self.viol = np.empty(capacity, dtype=bool)

    def extend(self, infos: list[dict]) -> None:
        need = self.n + len(infos)
        if need > self.t.shape[0]:
            cap = max(need, 2 * self.t.shape[0])
            for name in ("t", "eta", "eta_d", "err", "viol"):
                old = getattr(self, name)
                new = np.empty((cap, *old.shape[1:]), dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        for k, h in enumerate(infos, start=self.n):
            self.t[k] = h["t"]
            self.eta[k] = h["state"]["eta"]
            self.eta_d[k] = h["reference"]["eta_d"]
            self.err[k] = h["error"]
            self.viol[k] = h["violation"]
        self.n = need


class Renderer:
    """One figure for one scenario; :meth:`draw` renders the current state of an episode."""

    def __init__(self, scenario: Scenario, *, human: bool) -> None:
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self.plt = plt
        self.human = human
        if human:
            plt.ion()
        self.fig = plt.figure(figsize=(10, 5), dpi=80)
        self._build(scenario)
        if human:
            plt.show(block=False)

    # -- the static figure --------------------------------------------------------------------------
    def _build(self, scenario: Scenario) -> None:
        from matplotlib.collections import PolyCollection
        from matplotlib.patches import Polygon
        from matplotlib.transforms import blended_transform_factory
        from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

        fig = self.fig
        fig.clear()
        self.scenario = scenario
        self._history_id: int | None = None
        self._buf = _Buffer(scenario.horizon_steps + 1)
        gs = fig.add_gridspec(3, 2, width_ratios=(1.3, 1.0), left=0.07, right=0.98, bottom=0.1, top=0.93,
                              wspace=0.22, hspace=0.15)  # fmt: skip
        ax = self.ax_path = fig.add_subplot(gs[:, 0])
        self.ax_err = [fig.add_subplot(gs[i, 1]) for i in range(3)]
        horizon = scenario.horizon
        ts = np.linspace(0.0, horizon, 2000)
        full = scenario.reference.evaluate(ts).eta
        L = scenario.vessel.L
        ax.plot(full[:, 0], full[:, 1], "k--", lw=0.8, label="reference")
        (self.trace,) = ax.plot([], [], "C0", lw=1.2, label="vessel", animated=True)
        (self.trace_viol,) = ax.plot([], [], color=VIOLATION_COLOR, lw=2.0, label="outside the bounds", animated=True)
        self.hull = Polygon(hull_outline(0, 0, 0, L), closed=True, color="C0", alpha=0.9, animated=True)
        ax.add_patch(self.hull)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(scenario.name, loc="left", fontsize=10)
        self.time_text = ax.set_title("t = 0.00 s", loc="right", fontsize=10)
        self.time_text.set_animated(True)
        # Limits: the reference and the initial position with a margin, at equal scale in x and
        # y (set through the limits, for the axes' box in pixels), then enlarged away from the
        # path until one corner leaves room for the inset.
        eta0 = np.asarray(scenario.eta0, dtype=float)
        pts = np.vstack([full[:, :2], eta0[None, :2]])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = 0.5 * (lo + hi)
        half = 0.5 * np.maximum(hi - lo, 4.0 * L) * 1.08
        box = ax.get_position()
        ratio = (box.height * fig.get_figheight()) / (box.width * fig.get_figwidth())  # height / width
        for _ in range(8):
            half = np.array([max(half[0], half[1] / ratio), max(half[1], half[0] * ratio)])
            xlim, ylim = (centre[0] - half[0], centre[0] + half[0]), (centre[1] - half[1], centre[1] + half[1])
            corner, covered = inset_corner(pts, xlim, ylim)
            if covered == 0:
                break
            sx = -1.0 if "left" in corner else 1.0
            sy = 1.0 if "upper" in corner else -1.0
            grow = 0.12 * half
            centre = centre + grow * np.array([sx, sy])
            half = half + grow
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.legend(loc=_opposite_vertical(corner), fontsize=8, framealpha=0.9)
        # The inset follows the hull, drawn to scale; a scale bar gives the size.
        self.inset_corner = corner
        ins = self.inset = ax.inset_axes(_CORNERS[corner])
        ins.set_animated(True)
        self._w = w = 3.0 * L
        ins.plot(full[:, 0], full[:, 1], "k--", lw=0.8)
        (self.ins_trace,) = ins.plot([], [], "C0", lw=1.0)
        self.ins_hull = Polygon(hull_outline(0, 0, 0, L), closed=True, color="C0", alpha=0.8)
        self.ins_ref = Polygon(hull_outline(0, 0, 0, L), closed=True, fill=False, ec="k", lw=0.8)
        ins.add_patch(self.ins_hull)
        ins.add_patch(self.ins_ref)
        ins.set_xticks([])
        ins.set_yticks([])
        bar = _nice_length(0.6 * w)
        ins.add_artist(AnchoredSizeBar(ins.transData, bar, f"{bar:g} m", "lower left", pad=0.3, frameon=False,
                                       size_vertical=0.02 * w, fontproperties={"size": 7}))  # fmt: skip
        x0, y0, iw, ih = _CORNERS[corner]
        self._wy = w * ratio * ih / iw  # equal scale in the inset too
        ins.set_xlim(-w, w)
        ins.set_ylim(-self._wy, self._wy)
        # Funnels: the bounds over the whole horizon are static.
        b = scenario.bounds.evaluate(ts)
        units = ("m", "m", "rad")
        self.err_lines = []
        self.viol_spans = []
        for i, a in enumerate(self.ax_err):
            a.fill_between(ts, -b.low[:, i], b.up[:, i], color="C2", alpha=0.15, lw=0)
            a.plot(ts, b.up[:, i], "C2", lw=0.8)
            a.plot(ts, -b.low[:, i], "C2", lw=0.8)
            (line,) = a.plot([], [], "C0", lw=1.0, animated=True)
            self.err_lines.append(line)
            spans = PolyCollection([], facecolor=VIOLATION_COLOR, alpha=0.25, lw=0, animated=True,
                                   transform=blended_transform_factory(a.transData, a.transAxes))  # fmt: skip
            a.add_collection(spans)
            self.viol_spans.append(spans)
            a.set_ylabel(f"e{i + 1} ({units[i]})")
            a.set_xlim(0.0, horizon)
            top, bottom = float(b.up[:, i].max()), float(-b.low[:, i].max())
            pad = 0.08 * (top - bottom)
            a.set_ylim(bottom - pad, top + pad)
            if i < 2:
                a.tick_params(labelbottom=False)
        self.ax_err[0].set_title("errors and their bounds (shaded red: outside)", fontsize=9)
        self.ax_err[-1].set_xlabel("t (s)")
        self._animated = [self.trace, self.trace_viol, self.hull, *self.err_lines, *self.viol_spans, self.time_text,
                          self.inset]  # fmt: skip
        self._background: tuple[tuple[int, int], Any] | None = None  # (canvas size, its saved pixels)

    # -- one frame ----------------------------------------------------------------------------------
    def _consume(self, history: list[dict]) -> None:
        if self._history_id != id(history) or len(history) < self._buf.n:
            self._history_id = id(history)
            self._buf.n = 0
        if len(history) > self._buf.n:
            self._buf.extend(history[self._buf.n :])

    def _update(self) -> None:
        b, n, L = self._buf, self._buf.n, self.scenario.vessel.L
        t, eta, err, viol = b.t[:n], b.eta[:n], b.err[:n], b.viol[:n]
        self.trace.set_data(eta[:, 0], eta[:, 1])
        masked = np.where(viol, eta[:, 1], np.nan)
        self.trace_viol.set_data(eta[:, 0], masked)
        self.hull.set_xy(hull_outline(eta[-1, 0], eta[-1, 1], eta[-1, 2], L))
        self.time_text.set_text(f"t = {t[-1]:.2f} s")
        runs = _runs(t, viol, self.scenario.dt)
        verts = [[(a, 0.0), (a, 1.0), (c, 1.0), (c, 0.0)] for a, c in runs]
        for i in range(3):
            self.err_lines[i].set_data(t, err[:, i])
            self.viol_spans[i].set_verts(verts)
        x, y = eta[-1, 0], eta[-1, 1]
        self.ins_trace.set_data(eta[:, 0], eta[:, 1])
        self.ins_hull.set_xy(hull_outline(eta[-1, 0], eta[-1, 1], eta[-1, 2], L))
        self.ins_ref.set_xy(hull_outline(b.eta_d[n - 1, 0], b.eta_d[n - 1, 1], b.eta_d[n - 1, 2], L))
        self.inset.set_xlim(x - self._w, x + self._w)
        self.inset.set_ylim(y - self._wy, y + self._wy)

    def draw(self, history: list[dict], scenario: Scenario) -> np.ndarray | None:
        """Render the episode in ``history`` (the env's list of infos, one per report): an
        ``(H, W, 3)`` uint8 frame, or ``None`` when drawing to a window."""
        if scenario is not self.scenario:
            self._build(scenario)
        self._consume(history)
        if self._buf.n == 0:
            return None
        # An Agg-based canvas (Agg, or an interactive backend that blits): it has copy_from_bbox,
        # restore_region and buffer_rgba, which FigureCanvasBase does not declare.
        canvas: Any = self.fig.canvas
        size = canvas.get_width_height()
        if self._background is None or self._background[0] != size:
            canvas.draw()  # the static part (animated artists are skipped)
            self._background = (size, canvas.copy_from_bbox(self.fig.bbox))
        canvas.restore_region(self._background[1])
        self._update()
        for artist in self._animated:
            self.fig.draw_artist(artist)
        if self.human:
            canvas.blit(self.fig.bbox)
            canvas.flush_events()
            return None
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.plt.close(self.fig)


def _opposite_vertical(corner: str) -> _Corner:
    # A corner of _CORNERS goes to another of them.
    return cast(_Corner, corner.replace("upper", "LOWER").replace("lower", "upper").replace("LOWER", "lower"))
