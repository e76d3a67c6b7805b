"""One frame of ``swarm animate``: the artists of a run's figure, updated step by step.

Everything that moves is a few artists (one line collection each for the paths, the
bearings and the links, one scatter of the sensors, the target, the clock), all
``animated``: the figure is drawn once without them and each frame draws only them over
that background (see :mod:`agents.view.frames`).
"""

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from agents.results.colors import SensorColors

__all__ = ["Scene"]

#: Opacity of the paths so far.
TRAIL_ALPHA = 0.55


class Scene:
    """The figure of an animation and :meth:`draw` for one step.

    Parameters
    ----------
    run : agents.view.folder.RunFolder
    positions : ndarray, shape (K + 1, n, d)
    alive : ndarray of bool, shape (K + 1, n)

    Attributes
    ----------
    moving : list of matplotlib.artist.Artist
        The animated artists, which :meth:`draw` updates and returns (a full draw of the
        figure leaves them out: the background of the frames).
    colors : agents.results.colors.SensorColors
        One colour per sensor (by σ, with a colour bar, when σ varies).
    """

    dpi = 90

    def __init__(self, run, positions, alive):
        s = run.summary
        self.positions, self.alive = positions, alive
        self.K, self.n, self.d = positions.shape[0] - 1, positions.shape[1], positions.shape[2]
        self.target = np.asarray(s.get("target") or np.zeros(self.d), dtype=float)
        self.edges = [tuple(e) for e in ((s.get("network") or {}).get("edges") or [])]
        self.links = run.link_record()  # a range run: the links of every step
        self.tracking = _tracking(run, s)
        self.constraint, self.altitudes = _constraint(run)
        fixed = self._fixed_points()
        lo, hi = self._bounds(fixed)
        aspect = 1.0 if self.d == 3 else float(np.clip((hi[1] - lo[1]) / (hi[0] - lo[0]), 0.4, 1.4))
        self.fig = Figure(figsize=(6.6, 1.2 + 5.4 * aspect if self.d == 2 else 5.4), dpi=self.dpi,
                          layout="constrained")
        FigureCanvasAgg(self.fig)
        three = self.d == 3
        self.ax = ax = self.fig.add_subplot(projection="3d") if three else self.fig.add_subplot()
        self._limits(lo, hi)
        self._static(fixed)
        self.colors = SensorColors(self.n, _sigmas(run, self.n))
        rgba, line = self.colors.rgba, self._line
        self.truth_line = None
        if self.tracking is not None:
            self.truth_line = line(color="k", linewidth=1.0, alpha=0.6, label="target path")[0]
        self.edge_lines = self._lines(colors="0.3", linewidth=0.9, label="links" if self.edges or self.links else None)
        self.bearings = self._lines(colors=rgba, linestyle=":", linewidth=0.8)
        self.trails = self._lines(colors=rgba, linewidth=1.3, alpha=TRAIL_ALPHA)
        self.dots = ax.scatter(*positions[0].T, s=42, c=rgba, edgecolors=rgba, label="sensors", zorder=3,
                               **({"depthshade": False} if three else {}))
        self.target_dot = line(marker="*", color="red", markersize=14, linestyle="none", label="target")[0]
        self.estimate_dot = None
        if self.tracking is not None:
            self.estimate_dot = line(marker="D", color="C3", markerfacecolor="none", markersize=8,
                                     linestyle="none", label="estimate")[0]
        title = f"{s.get('scenario')} ({s.get('engine')}, {(s.get('network') or {}).get('graph', 'all-to-all')})"
        if s.get("status") != "completed":
            title += f" — {s.get('status')}"
        self.fig.suptitle(title, fontsize=9)
        put = ax.text2D if three else ax.text
        self.clock = put(0.01, 0.99, "", transform=ax.transAxes, fontsize=8, family="monospace", va="top",
                         bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "none"})
        ax.legend(loc="upper right", fontsize=7)
        self.colors.colorbar(self.fig, ax)
        self.moving = [a for a in (self.edge_lines, self.bearings, self.trails, self.truth_line, self.dots,
                                   self.target_dot, self.estimate_dot, self.clock) if a is not None]
        for artist in self.moving:
            artist.set_animated(True)

    def _lines(self, **style):
        """Add an empty line collection (one polyline per sensor or link, set by :meth:`draw`)."""
        if self.d == 3:
            from mpl_toolkits.mplot3d.art3d import Line3DCollection

            col = Line3DCollection([], **style)
            self.ax.add_collection3d(col, autolim=False)
        else:
            from matplotlib.collections import LineCollection

            col = LineCollection([], **style)
            self.ax.add_collection(col, autolim=False)
        return col

    def _line(self, **style):
        return self.ax.plot(*([[]] * self.d), **style)

    def _fixed_points(self):
        """Return the outline of the constraint (the ellipse), shape (m, d), or None."""
        if self.constraint is not None and self.constraint["kind"] == "ellipse" and self.d == 2:
            t = np.linspace(0.0, 2.0 * np.pi, 241)
            (cx, cy), (a, b) = self.constraint["center"], self.constraint["semi_axes"]
            return np.column_stack([cx + a * np.cos(t), cy + b * np.sin(t)])
        return None

    def _bounds(self, fixed):
        pts = [self.positions.reshape(-1, self.d), self.target[None, :]]
        pts += [a for a in (fixed, None if self.tracking is None else self.tracking[0]) if a is not None]
        pts = np.vstack(pts)
        pts = pts[np.isfinite(pts).all(axis=1)]
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.06 * max(float(np.max(hi - lo)), 1e-3)
        return lo - pad, hi + pad

    def _limits(self, lo, hi):
        ax = self.ax
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        if self.d == 3:
            ax.set_zlim(lo[2], hi[2])
            ax.set_zlabel("z (m)")
            ax.set_box_aspect(np.maximum(hi - lo, 0.25 * float(np.max(hi - lo))))
        else:
            ax.set_aspect("equal", adjustable="box")
            ax.grid(True, alpha=0.3)
        self.lo, self.hi = lo, hi

    def _static(self, fixed):
        """Draw what does not move: the ellipse, or the outline of each altitude plane."""
        if fixed is not None:
            self.ax.plot(*fixed.T, color="0.6", linewidth=1.0, linestyle="--", label="ellipse")
        elif self.altitudes and self.d == 3:
            (x0, y0), (x1, y1) = self.lo[:2], self.hi[:2]
            for k, z in enumerate(sorted(set(self.altitudes))):
                self.ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], [z] * 5, color="0.75",
                             linewidth=0.6, zorder=0, label="altitude planes" if k == 0 else None)

    def draw(self, k):
        """Update every moving artist to step ``k``; return them (see :attr:`moving`)."""
        s, alive = self.positions[k], self.alive[k]
        target = self.target if self.tracking is None else self._truth(k)
        trails = self.positions[:k + 1].transpose(1, 0, 2).copy()  # (n, k + 1, d)
        trails[~self.alive[:k + 1].T] = np.nan  # a departed sensor's path ends where it left
        self.trails.set_segments(list(trails))
        self._set_dots(s, alive)
        bearings = np.stack([np.broadcast_to(target, s.shape), s], axis=1)
        bearings[~alive] = np.nan
        self.bearings.set_segments(list(bearings))
        if self.edges or self.links is not None:
            uv = np.asarray(self.edges if self.links is None else self.links.at(k), dtype=int).reshape(-1, 2)
            links = s[uv].copy()  # (edges, 2, d)
            links[~(alive[uv[:, 0]] & alive[uv[:, 1]])] = np.nan
            self.edge_lines.set_segments(list(links))
        self._set(self.target_dot, target[None, :])
        text = f"step {k:>5d} / {self.K}"
        if self.tracking is not None:
            truth, estimate, dt, gsu = self.tracking
            j = min(k // gsu, len(truth) - 1)
            self._set(self.estimate_dot, estimate[j][None, :])
            self._set(self.truth_line, truth[:j + 1])
            text += f"   t = {j * dt:6.1f} s"
        text += f"   sensors in the run: {int(alive.sum())}/{self.n}"
        self.clock.set_text(text)
        return self.moving

    def _set_dots(self, s, alive):
        """Place the sensors' dots (filled while in the run, white once departed)."""
        if self.d == 3:
            self.dots._offsets3d = tuple(s.T)
        else:
            self.dots.set_offsets(s)
        faces = self.colors.rgba.copy()
        faces[~alive] = (1.0, 1.0, 1.0, 1.0)
        self.dots.set_facecolors(faces)

    def _truth(self, k):
        truth, _, _, gsu = self.tracking
        return truth[min(k // gsu, len(truth) - 1)]

    def _set(self, line, pts):
        pts = np.asarray(pts, dtype=float).reshape(-1, self.d)
        if self.d == 3:
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        else:
            line.set_data(pts[:, 0], pts[:, 1])


def _constraint(run):
    """Return ``(constraint table, altitudes)`` of the run's scenario (None, None if unreadable)."""
    try:
        sc = run.scenario()
    except Exception:  # noqa: BLE001 - an animation without its constraint is still one
        return None, None
    return sc["constraint"], sc["sensors"].get("altitudes")


def _sigmas(run, n):
    """Return the sensors' σ of the run's scenario (None if unreadable: one colour each)."""
    try:
        return run.scenario()["sensors"].get("sigmas")
    except Exception:  # noqa: BLE001 - the colours of the cycle then
        return None


def _tracking(run, summary):
    """Return ``(truth, estimate, dt, gradient steps per update)`` of a tracking run, or None."""
    block = summary.get("tracking")
    if not block:
        return None
    found = run.tracking_truth()
    if found is None or len(found[0]) == 0:
        return None
    truth, estimate = found
    return truth, estimate, float(block.get("dt") or 1.0), int(block.get("gradient_steps_per_update") or 1)
