"""True target motions ``p(t)`` for tracking runs (the paper's Section IV-B and simple others).

Every motion starts at its ``p0`` (``p(0) = p0``) and maps a time ``t`` (seconds) to a
position, shape (d,). Engines evaluate the truth at ``t_k = k * dt`` (a product, never a
running sum, so every engine gets the same bits).
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["MOTIONS", "Circular", "Linear", "PaperPath", "Static", "largest", "make_motion", "rms"]


@dataclass(frozen=True)
class Static:
    """A target that does not move: ``p(t) = p0``."""

    p0: tuple

    def position(self, t):
        """Return ``p0``, shape (d,)."""
        return np.array(self.p0, dtype=float)

    def velocity_at(self, t):
        """Return ``p'(t) = 0``, shape (d,)."""
        return np.zeros(len(self.p0))

    def acceleration_at(self, t):
        """Return ``p''(t) = 0``, shape (d,)."""
        return np.zeros(len(self.p0))


@dataclass(frozen=True)
class PaperPath:
    """The maneuvering ground target of the paper's Section IV-B, shifted to start at ``p0``.

    ``p(t) = p0 + [0.5 t, 10 sin(pi t / 5), 3 - 3 cos(pi t / 20)]`` (3D only; the paper
    has ``p0 = 0``).
    """

    p0: tuple

    def position(self, t):
        """Return ``p(t)``, shape (3,)."""
        t = float(t)
        path = np.array([0.5 * t,
                         10.0 * np.sin(np.pi * t / 5.0),
                         3.0 - 3.0 * np.cos(np.pi * t / 20.0)])
        return np.array(self.p0, dtype=float) + path

    def velocity_at(self, t):
        """Return ``p'(t) = [0.5, 2 pi cos(pi t / 5), (3 pi / 20) sin(pi t / 20)]``."""
        w1, w2 = np.pi / 5.0, np.pi / 20.0
        return np.array([0.5, 10.0 * w1 * np.cos(w1 * t), 3.0 * w2 * np.sin(w2 * t)])

    def acceleration_at(self, t):
        """Return ``p''(t) = [0, -10 (pi/5)^2 sin(pi t / 5), 3 (pi/20)^2 cos(pi t / 20)]``."""
        w1, w2 = np.pi / 5.0, np.pi / 20.0
        return np.array([0.0, -10.0 * w1 * w1 * np.sin(w1 * t), 3.0 * w2 * w2 * np.cos(w2 * t)])


@dataclass(frozen=True)
class Linear:
    """Constant velocity: ``p(t) = p0 + velocity t``."""

    p0: tuple
    velocity: tuple

    def position(self, t):
        """Return ``p0 + velocity t``, shape (d,)."""
        return np.array(self.p0, dtype=float) + float(t) * np.array(self.velocity, dtype=float)

    def velocity_at(self, t):
        """Return ``p'(t) = velocity``, shape (d,)."""
        return np.array(self.velocity, dtype=float)

    def acceleration_at(self, t):
        """Return ``p''(t) = 0``, shape (d,)."""
        return np.zeros(len(self.p0))


@dataclass(frozen=True)
class Circular:
    """Uniform circular motion about ``center`` at ``omega`` rad/s, starting at ``p0``.

    The circle lies in the horizontal (x, y) plane through ``p0``: the radius is the
    horizontal distance from ``center`` to ``p0``; in 3D the height stays ``p0[2]``.
    Positive ``omega`` turns counter-clockwise seen from above.
    """

    p0: tuple
    center: tuple
    omega: float

    def position(self, t):
        """Return ``p(t)``, shape (d,)."""
        p0 = np.array(self.p0, dtype=float)
        center = np.array(self.center, dtype=float)
        angle = self.omega * float(t)
        cos, sin = np.cos(angle), np.sin(angle)
        dx, dy = p0[0] - center[0], p0[1] - center[1]
        out = p0.copy()
        out[0] = center[0] + cos * dx - sin * dy
        out[1] = center[1] + sin * dx + cos * dy
        return out

    def _turned(self, t, factor):
        # d^j/dt^j of the horizontal offset is omega^j R(angle + j pi / 2) (dx, dy).
        p0, center = np.array(self.p0, dtype=float), np.array(self.center, dtype=float)
        angle = self.omega * float(t)
        dx, dy = p0[0] - center[0], p0[1] - center[1]
        out = np.zeros(len(p0))
        out[0], out[1] = dx * np.cos(angle) - dy * np.sin(angle), dx * np.sin(angle) + dy * np.cos(angle)
        return factor * out

    def velocity_at(self, t):
        """Return ``p'(t)``: the offset from the axis turned a quarter turn, times omega."""
        r = self._turned(t, self.omega)
        out = r.copy()
        out[0], out[1] = -r[1], r[0]
        return out

    def acceleration_at(self, t):
        """Return ``p''(t) = -omega^2 (p(t) - center)`` horizontally (0 vertically)."""
        return self._turned(t, -self.omega * self.omega)


#: Motion name -> (class, parameter names besides p0).
MOTIONS = {
    "static": (Static, ()),
    "paper": (PaperPath, ()),
    "linear": (Linear, ("velocity",)),
    "circular": (Circular, ("center", "omega")),
}


def largest(motion, what, dt, steps):
    """Return ``max_k |what(t_k)|`` over the run's times ``t_k = k dt`` (``what``: "velocity" or
    "acceleration"): the target's largest speed or acceleration."""
    f = getattr(motion, f"{what}_at")
    return float(max(np.linalg.norm(f(k * dt)) for k in range(steps)))


def rms(motion, what, dt, steps):
    """Return ``sqrt(mean_k |what(t_k)|^2)`` over the run's times ``t_k = k dt`` (see :func:`largest`)."""
    f = getattr(motion, f"{what}_at")
    return float(np.sqrt(np.mean([float(np.sum(f(k * dt) ** 2)) for k in range(steps)])))


def make_motion(kind, p0, **params):
    """Return the motion ``kind`` starting at ``p0`` with its parameters.

    Examples
    --------
    >>> make_motion("linear", (0.0, 0.0), velocity=(1.0, 2.0)).position(2.0)
    array([2., 4.])
    """
    cls, names = MOTIONS[kind]
    return cls(tuple(float(v) for v in p0), **{k: params[k] for k in names})
