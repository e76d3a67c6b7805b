"""External potentials V_E for trajectory constraints (eqs. 12-15).

Every potential is vectorised over sensors: ``value(s)`` is the total ``V_E`` of the
rows of ``s`` and ``grad(s)`` the per-sensor gradients, shape (n, d). A sensor that
runs alone uses ``grad_one(i, s_i)`` (its own force; ``grad_one_floats`` is the same on
plain floats, for the agent loop) or ``restrict([i])``, the same potential seen by sensor ``i`` only.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["Altitude", "Ellipse", "NoPotential", "Potential"]


@dataclass(frozen=True)
class NoPotential:
    """No trajectory constraint: ``V_E = 0``."""

    def residuals(self, s):
        """Return the per-sensor constraint residuals (all zero), shape (n,)."""
        return np.zeros(len(np.atleast_2d(s)))

    def value(self, s):
        """Return ``V_E = 0``."""
        return 0.0

    def grad(self, s):
        """Return zero forces, shape (n, d)."""
        return np.zeros_like(np.atleast_2d(np.asarray(s, dtype=float)))

    def grad_one(self, i, s_i):
        """Return sensor ``i``'s zero force, shape (d,)."""
        return np.zeros(len(s_i))

    def grad_one_floats(self, i, s_i):
        """Return sensor ``i``'s zero force as a tuple of d floats."""
        return (0.0,) * len(s_i)

    def restrict(self, indices):
        """Return the same (empty) constraint for a subset of sensors."""
        return self


@dataclass(frozen=True)
class Ellipse:
    """Sensors on the ellipse ``(s - s0)^T Q (s - s0) = 1``, ``Q = diag(1/a^2, 1/b^2)`` (eq. 12).

    Parameters
    ----------
    center : tuple of float, length 2
        ``s0``.
    semi_axes : tuple of float, length 2
        ``(a, b)``.
    """

    center: tuple
    semi_axes: tuple

    @property
    def Q(self):
        """Return ``diag(1/a^2, 1/b^2)``."""
        return np.diag(1.0 / np.asarray(self.semi_axes, dtype=float) ** 2)

    def residuals(self, s):
        """Return ``(s_i - s0)^T Q (s_i - s0) - 1`` per sensor, shape (n,)."""
        e = np.atleast_2d(np.asarray(s, dtype=float)) - np.asarray(self.center, dtype=float)
        q = 1.0 / np.asarray(self.semi_axes, dtype=float) ** 2
        return np.sum(e * e * q, axis=1) - 1.0

    def value(self, s):
        """Return ``V_E = sum_i [(s_i - s0)^T Q (s_i - s0) - 1]^2`` (eq. 12)."""
        res = self.residuals(s)
        return float(np.sum(res * res))

    def grad(self, s):
        """Return ``4 [(s_i - s0)^T Q (s_i - s0) - 1] Q (s_i - s0)`` per sensor (eq. 13)."""
        e = np.atleast_2d(np.asarray(s, dtype=float)) - np.asarray(self.center, dtype=float)
        q = 1.0 / np.asarray(self.semi_axes, dtype=float) ** 2
        res = np.sum(e * e * q, axis=1) - 1.0
        return 4.0 * res[:, None] * (e * q)

    def grad_one(self, i, s_i):
        """Return sensor ``i``'s force (eq. 13), shape (2,); the rows of :meth:`grad` one at a time."""
        return np.array(self.grad_one_floats(i, s_i))

    def grad_one_floats(self, i, s_i):
        """Return sensor ``i``'s force (eq. 13) as a tuple of 2 floats."""
        (c0, c1), (a, b) = self.center, self.semi_axes
        e0, e1 = s_i[0] - c0, s_i[1] - c1
        eq0, eq1 = e0 * (1.0 / (a * a)), e1 * (1.0 / (b * b))
        res = (e0 * eq0 + e1 * eq1) - 1.0
        return (4.0 * res * eq0, 4.0 * res * eq1)

    def restrict(self, indices):
        """Return the same ellipse (it does not depend on the sensor)."""
        return self


@dataclass(frozen=True)
class Altitude:
    """Sensor ``i`` flies (or drives) at the fixed altitude ``l_i`` (eq. 14).

    Parameters
    ----------
    altitudes : tuple of float, length n
    """

    altitudes: tuple

    def residuals(self, s):
        """Return ``e_3^T s_i - l_i`` per sensor, shape (n,)."""
        s = np.atleast_2d(np.asarray(s, dtype=float))
        return s[:, 2] - np.asarray(self.altitudes, dtype=float)

    def value(self, s):
        """Return ``V_E = sum_i (e_3^T s_i - l_i)^2`` (eq. 14)."""
        res = self.residuals(s)
        return float(np.sum(res * res))

    def grad(self, s):
        """Return ``2 (e_3^T s_i - l_i) e_3`` per sensor (eq. 15), shape (n, 3)."""
        s = np.atleast_2d(np.asarray(s, dtype=float))
        out = np.zeros_like(s)
        out[:, 2] = 2.0 * (s[:, 2] - np.asarray(self.altitudes, dtype=float))
        return out

    def grad_one(self, i, s_i):
        """Return sensor ``i``'s force ``2 (e_3^T s_i - l_i) e_3`` (eq. 15), shape (3,)."""
        return np.array(self.grad_one_floats(i, s_i))

    def grad_one_floats(self, i, s_i):
        """Return sensor ``i``'s force (eq. 15) as a tuple of 3 floats."""
        return (0.0, 0.0, 2.0 * (s_i[2] - self.altitudes[i]))

    def restrict(self, indices):
        """Return the altitude constraint of the sensors ``indices`` only."""
        alt = np.asarray(self.altitudes, dtype=float)[list(indices)]
        return Altitude(tuple(float(a) for a in alt))


#: Any of the potentials above (they share one duck-typed interface).
Potential = NoPotential | Ellipse | Altitude
