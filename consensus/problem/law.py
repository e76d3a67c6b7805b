"""The gradient control law (eq. 8) and its integration for the all-to-all baseline."""

from dataclasses import dataclass, field

import numpy as np

from consensus.problem.bounds import lower_bound
from consensus.problem.local import LocalLaw
from consensus.problem.placement import MIN_RANGE, bearings, fisher_G, grad_V_I, V_I
from consensus.problem.potentials import NoPotential

__all__ = ["History", "Law", "consensus_errors_of", "converged", "euler_step", "history_from_positions", "rk4_step",
           "run_all_to_all"]


@dataclass(frozen=True)
class Law:
    """The gradient law ``ds_i/dt = -(k_I grad V_I + k_E grad V_E)`` of one problem.

    Parameters
    ----------
    p : ndarray, shape (d,)
        Target (estimate).
    c : ndarray, shape (n,)
        Weights ``1 / sigma_i``.
    potential : Potential
        The external potential V_E.
    k_I, k_E : float
        Gains of the inter-sensor and external potentials.
    h : float
        Step of the integrator.
    """

    p: np.ndarray
    c: np.ndarray
    potential: object = field(default_factory=NoPotential)
    k_I: float = 1.0
    k_E: float = 1.0
    h: float = 0.1

    def force(self, s, G=None):
        """Return ``k_I grad V_I + k_E grad V_E`` for every sensor, shape (n, d)."""
        return self.k_I * grad_V_I(s, self.p, self.c, G) + self.k_E * self.potential.grad(s)

    def __post_init__(self):
        object.__setattr__(self, "_local", {})
        object.__setattr__(self, "_bound", {})

    def local(self, i):
        """Return sensor ``i``'s :class:`~consensus.problem.local.LocalLaw` (its terms on plain floats)."""
        found = self._local.get(i)
        if found is None:
            found = self._local[i] = LocalLaw(self, i)
        return found

    def force_one(self, i, s_i, G_hat_i):
        """Return sensor ``i``'s force using its own estimate ``G_hat_i``, shape (d,).

        The arithmetic is :meth:`LocalLaw.force`'s (the agent loop's), bit for bit.
        """
        s_i = np.asarray(s_i, dtype=float).tolist()
        return np.array(self.local(i).force(s_i, np.ravel(np.asarray(G_hat_i, dtype=float)).tolist()))

    def G(self, s):
        """Return the true G of the placement ``s``, shape (d, d)."""
        return fisher_G(bearings(s, self.p), self.c)

    def lower_bound(self, d):
        """Return the lower bound of ``||G||^2`` of this law's weights in dimension ``d`` (computed once)."""
        found = self._bound.get(d)
        if found is None:
            found = self._bound[d] = lower_bound(self.c, d)
        return found

    def measures(self, s):
        """Return (objective ``||G||^2``, optimality error, ``V_E``) of a placement."""
        G = self.G(s)
        objective = V_I(G)
        return objective, objective - self.lower_bound(G.shape[0]), self.potential.value(s)

    def G_of(self, positions):
        """Return the true G of every placement of ``positions`` (K, n, d), shape (K, d, d), and which are defined.

        The operations of :meth:`G`, element by element (the ranges, bearings and weighted
        bearings of the whole stack at once, each ``G`` by the same product on the same
        layout, one stacked ``matmul`` for them all): the same bits as :meth:`G` of each. A placement with a sensor
        within :data:`~consensus.problem.local.MIN_RANGE` of the target is not defined
        (False; its G is left NaN), where :meth:`G` raises.
        """
        positions = np.asarray(positions, dtype=float)
        r = positions - np.asarray(self.p, dtype=float)
        ranges = np.linalg.norm(r, axis=-1)
        defined = ~(ranges < MIN_RANGE).any(axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):  # the placements not defined
            g = r / ranges[..., None]
        c2 = np.asarray(self.c, dtype=float) ** 2
        G = np.full((len(positions), positions.shape[2], positions.shape[2]), np.nan)
        if defined.any():
            g_k = g[defined]  # each slice's product is the one G makes: the same BLAS call on the same layout
            G[defined] = np.matmul(np.swapaxes(g_k * c2[:, None], 1, 2), g_k)
        return G, defined

    def measures_of(self, positions, G_of=None):
        """Return :meth:`measures` of every placement of ``positions`` (K, n, d), shape (K, 3), with its bits.

        ``G_of``: :meth:`G_of` of ``positions`` if the caller has it already.
        """
        positions = np.asarray(positions, dtype=float)
        if positions.ndim != 3 or not len(positions):
            return np.array([self.measures(s) for s in positions]).reshape(-1, 3)
        G, defined = self.G_of(positions) if G_of is None else G_of
        if not defined.all():  # the error of the first such placement
            return np.array([self.measures(s) for s in positions]).reshape(-1, 3)
        flat = G.reshape(len(G), -1)
        out = np.empty((len(positions), 3))
        out[:, 0] = np.add.reduce(flat * flat, axis=1)  # each V_I(G): one pass over its d * d numbers
        out[:, 1] = out[:, 0] - self.lower_bound(positions.shape[2])
        out[:, 2] = [self.potential.value(s) for s in positions]
        return out


def euler_step(law, s):
    """Return ``s - h F(s)``: one forward-Euler step of the all-to-all law."""
    return s - law.h * law.force(s)


def rk4_step(law, s):
    """Return one classical Runge-Kutta step of the all-to-all law."""
    h = law.h
    k1 = -law.force(s)
    k2 = -law.force(s + 0.5 * h * k1)
    k3 = -law.force(s + 0.5 * h * k2)
    k4 = -law.force(s + h * k3)
    return s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


INTEGRATORS = {"euler": euler_step, "rk4": rk4_step}


@dataclass
class History:
    """Per-step record of a run; index k is the placement after k steps (0: initial).

    Attributes
    ----------
    positions : ndarray, shape (K + 1, n, d)
        Every step's placement; with ``stored_steps`` set, only those steps' (S rows).
    objective, optimality_error, constraint_residual : ndarray, shape (K + 1,)
        Always every step.
    G_hat : ndarray, shape (K + 1, n, d, d) or None
        Every sensor's estimate of G (None for the all-to-all law), rows as ``positions``.
    stored_steps : ndarray of int, shape (S,), or None
        The steps the rows of ``positions`` and ``G_hat`` are, increasing, always the
        last one included; None means every step (S = K + 1).
    consensus_error : ndarray, shape (K + 1,), or None
        ``max_i ||G_hat_i - G||_F / ||G||_F`` of every step when the engine measured it
        (None: compute it from ``positions`` and ``G_hat``).
    diverged_at : int or None
        The step the runner refused because it was not finite (it stopped there), or
        None (:mod:`consensus.problem.divergence`).
    diverged_what : str
        What stopped being finite at ``diverged_at``.
    messages_sent, bytes_sent : ndarray of int64, shape (K + 1,), or None
        The round messages the sensors put on the wire by the end of each step, and their
        bytes, headers included (:mod:`consensus.network.traffic`); None where nothing is
        counted (the all-to-all law).
    links : LinkRecord or None
        The links of every record of a range run (:mod:`consensus.network.link_record`), or None.
    """

    positions: np.ndarray
    objective: np.ndarray
    optimality_error: np.ndarray
    constraint_residual: np.ndarray
    G_hat: np.ndarray | None = None
    stored_steps: np.ndarray | None = None
    consensus_error: np.ndarray | None = None
    diverged_at: int | None = None
    diverged_what: str = ""
    messages_sent: np.ndarray | None = None
    bytes_sent: np.ndarray | None = None
    links: object = None

    @property
    def steps(self):
        """Return the number of steps run."""
        return len(self.objective) - 1

    def stored(self):
        """Return the steps of the rows of ``positions`` (every step when ``stored_steps`` is None)."""
        if self.stored_steps is None:
            return np.arange(len(self.positions))
        return np.asarray(self.stored_steps)


def consensus_errors_of(G, defined, G_hat, chunk=256):
    """Return ``max_i ||G_hat_i - G||_F / ||G||_F`` of every step, shape (K,), NaN where not ``defined``.

    ``G, defined``: :meth:`Law.G_of` of the steps' placements; ``G_hat`` shape (K, n, d, d).
    The numbers of ``np.linalg.norm`` step by step (the numerator's sum of squares over each
    d x d block, the denominator's dot product of G with itself), for ``chunk`` steps a call.
    """
    G_hat = np.asarray(G_hat, dtype=float)
    out = np.full(len(G_hat), np.nan)
    for a in range(0, len(out), chunk):
        b = min(a + chunk, len(out))
        k = a + np.flatnonzero(defined[a:b])
        if not k.size:
            continue
        worst = np.linalg.norm(G_hat[k] - G[k][:, None], axis=(2, 3)).max(axis=1)
        scale = np.sqrt([v @ v for v in G[k].reshape(len(k), -1)])  # norm(G): ravel, dot
        with np.errstate(divide="ignore", invalid="ignore"):  # an overflowed placement: G = 0 or not finite
            out[k] = worst / scale
    return out


def history_from_positions(law, positions, G_hat=None):
    """Return the :class:`History` of a sequence of placements, shape (K + 1, n, d).

    With estimates ``G_hat`` (rows as ``positions``) its ``consensus_error`` is measured too
    (:func:`consensus_errors_of`, from the same true G as the measures).
    """
    positions = np.asarray(positions, dtype=float)
    G_of = law.G_of(positions) if positions.ndim == 3 and len(positions) else None
    rows = law.measures_of(positions, G_of)
    consensus = None
    if G_hat is not None and G_of is not None and len(G_hat) == len(positions):
        consensus = consensus_errors_of(*G_of, G_hat)
    return History(positions, rows[:, 0], rows[:, 1], rows[:, 2], G_hat, consensus_error=consensus)


def run_all_to_all(law, s0, steps, *, integrator="euler", tolerance=0.0):
    """Return the :class:`History` of the all-to-all law from ``s0``.

    Parameters
    ----------
    law : Law
    s0 : ndarray, shape (n, d)
    steps : int
        Number of steps to run.
    integrator : {"euler", "rk4"}
    tolerance : float, optional
        Stop early once both the optimality error and V_E are below it (0: never).

    A step whose positions are not finite is not kept: the run stops before it and
    the history's ``diverged_at`` says which step it was.
    """
    step = INTEGRATORS[integrator]
    s = np.array(s0, dtype=float)
    out = [s]
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
        for _ in range(steps):
            if tolerance > 0 and converged(law, out[-1], tolerance):
                break
            s = step(law, s)
            if not np.isfinite(s).all():
                diverged = len(out)
                break
            out.append(s)
        history = history_from_positions(law, np.array(out))
    history.diverged_at = diverged
    if diverged is not None:
        history.diverged_what = "the positions stopped being finite"
    return history


def converged(law, s, tolerance):
    """Return True when the placement's optimality error and V_E are both below ``tolerance``."""
    _, err, v_e = law.measures(s)
    return err < tolerance and v_e < tolerance
