"""The dac step's per-sensor work fused in one compiled loop (optional: Numba).

:func:`consensus.vectorized.dac.dac_step` does a step as about 120 numpy passes over the
sensors, each one floating-point operation of :mod:`consensus.vectorized.arith` on one
component. :func:`step_pass_3d` (and :func:`step_pass_2d`) does the same operations on the
same numbers in the same order, sensor after sensor, in one loop compiled by Numba: the
distance of ``G_hat_i`` to G, the move with the bearings of the previous step, the new
bearings, ``phi_i`` and the first consensus round
``x_i <- (0 + sum_j W_ij x_j) + phi_i(new) - phi_i(old)`` with ``W``'s entries in their
stored order (scipy's order). Numba compiles without
``fastmath``, so LLVM neither contracts a product and a sum into one fused
multiply-add nor reorders a sum: positions, bearings, ``phi`` and ``x`` are the numpy
passes' bits (and so the reference's). The consensus error may differ in its last bit:
numpy takes each sensor's weighted sum of squares as a BLAS product, the loop adds the
terms left to right.

Numba is an optional extra (``pip install -e ".[fast]"``); without it, or with the
environment variable ``SWARM_FUSED=0``, below :data:`MIN_SENSORS` sensors, or for a law
it has no pass for, :func:`kernel_for` returns ``None`` and the numpy passes run. The
compiled loop is cached on disk (``cache=True``): the first run of an installation
compiles it once (about a second), later runs load it. The loop also adds up each
block's share of ``G = sum_i phi_i`` (left to right, where the numpy passes take a BLAS
product: G, which only the measures read, may differ in its last bit); V_E and rounds
2..m stay numpy's.
"""

import os

import numpy as np

from consensus.problem.local import MIN_RANGE
from consensus.problem.potentials import Altitude, Ellipse, NoPotential

__all__ = ["MIN_SENSORS", "Kernel", "bind", "enabled", "jitted", "kernel_for", "potential_args", "step_pass_2d",
           "step_pass_3d"]

#: Fewest sensors for which :func:`kernel_for` uses the compiled loop: below it a step of
#: the numpy passes costs about 0.1 ms, and importing Numba and loading the cached loop
#: (about 0.14 s) would take longer than it saves in a run of a few hundred steps.
MIN_SENSORS = 512

_compiled = {}          # function -> its jitted twin, once compiled (or loaded from the cache)


def step_pass_3d(n_f, s_old, g_old, rn_old, x_old, phi_old, G_tri, p, c2, kc, unit_c, h, k_I, k_E, kind, params,
                 altitudes, indptr, indices, data, block, parts, s, g, rn, phi, x):
    """Do the per-sensor work of one dac step for every sensor in 3D; return ``(worst, bad)``.

    Parameters
    ----------
    n_f : float
        The number of sensors (``G_hat_i = n x_i``).
    s_old, g_old : ndarray, shape (d, n)
        Positions and their bearings after the previous step.
    rn_old : ndarray, shape (n,)
    x_old, phi_old : ndarray, shape (n, k)
        Upper triangles of the previous step's ``x_i`` and ``phi_i``, entries (0, 0), (0, 1),
        ... row by row (:func:`consensus.vectorized.dac` order).
    G_tri : ndarray, shape (k,)
        Upper triangle of the previous step's G.
    p : ndarray, shape (d,)
    c2, kc : ndarray, shape (n,)
        ``c_i^2`` and ``4 c_i^2``.
    unit_c : bool
        Every ``c_i^2`` is exactly 1.0 (the product is skipped, as in the numpy passes).
    h, k_I, k_E : float
    kind : int
        The potential: 0 none, 1 ellipse, 2 altitude.
    params : ndarray, shape (4,)
        Ellipse: ``c0, c1, 1 / a^2, 1 / b^2``.
    altitudes : ndarray, shape (n,)
        Altitude: each sensor's altitude.
    indptr, indices, data : ndarray
        ``W`` as CSR, each row's entries in their stored order.
    block : int
        Sensors per block of the sum ``G = sum_i phi_i``.
    parts : ndarray, shape (ceil(n / block), k)
        Zeros; written: each block's ``sum_i phi_i``, added left to right.
    s, g : ndarray, shape (d, n)
        Written: the new positions and bearings.
    rn : ndarray, shape (n,)
        Written: the new ranges.
    phi, x : ndarray, shape (n, k)
        Written: the new ``phi_i`` and ``x_i`` after the first round.

    Returns
    -------
    worst : float
        ``max_i ||n x_i - G||_F^2`` of the previous step.
    bad : int
        The first sensor whose new range is below ``MIN_RANGE`` (or not finite), -1 if none;
        the arrays are then incomplete.
    """
    n = s_old.shape[1]
    worst = 0.0
    T0, T1, T2, T3, T4, T5 = G_tri[0], G_tri[1], G_tri[2], G_tri[3], G_tri[4], G_tri[5]
    p0, p1, p2 = p[0], p[1], p[2]
    b, edge = 0, block
    for i in range(n):
        if i == edge:
            b, edge = b + 1, edge + block
        x0 = n_f * x_old[i, 0]; x1 = n_f * x_old[i, 1]; x2 = n_f * x_old[i, 2]
        x3 = n_f * x_old[i, 3]; x4 = n_f * x_old[i, 4]; x5 = n_f * x_old[i, 5]
        d0 = x0 - T0; d1 = x1 - T1; d2 = x2 - T2; d3 = x3 - T3; d4 = x4 - T4; d5 = x5 - T5
        total = (((((d0 * d0) + 2.0 * (d1 * d1)) + 2.0 * (d2 * d2)) + d3 * d3) + 2.0 * (d4 * d4)) + d5 * d5
        if total > worst:
            worst = total
        g0, g1, g2 = g_old[0, i], g_old[1, i], g_old[2, i]
        a0 = (x0 * g0 + x1 * g1) + x2 * g2
        a1 = (x1 * g0 + x3 * g1) + x4 * g2
        a2 = (x2 * g0 + x4 * g1) + x5 * g2
        q = (g0 * a0 + g1 * a1) + g2 * a2
        kk = kc[i] / rn_old[i]
        f0 = kk * (a0 - g0 * q); f1 = kk * (a1 - g1 * q); f2 = kk * (a2 - g2 * q)
        if k_I != 1.0:
            f0 = k_I * f0; f1 = k_I * f1; f2 = k_I * f2
        if kind == 1:
            e0 = s_old[0, i] - params[0]
            e1 = s_old[1, i] - params[1]
            eq0 = e0 * params[2]
            eq1 = e1 * params[3]
            res4 = 4.0 * ((e0 * eq0 + e1 * eq1) - 1.0)
            f0 = f0 + k_E * (res4 * eq0)
            f1 = f1 + k_E * (res4 * eq1)
        elif kind == 2:
            f2 = f2 + k_E * (2.0 * (s_old[2, i] - altitudes[i]))
        n0 = s_old[0, i] - h * f0; n1 = s_old[1, i] - h * f1; n2 = s_old[2, i] - h * f2
        s[0, i] = n0; s[1, i] = n1; s[2, i] = n2
        r0 = n0 - p0; r1 = n1 - p1; r2 = n2 - p2
        range_i = np.sqrt((r0 * r0 + r1 * r1) + r2 * r2)
        rn[i] = range_i
        if not range_i >= MIN_RANGE:
            return worst, i
        h0 = r0 / range_i; h1 = r1 / range_i; h2 = r2 / range_i
        g[0, i] = h0; g[1, i] = h1; g[2, i] = h2
        q0 = h0 * h0; q1 = h0 * h1; q2 = h0 * h2; q3 = h1 * h1; q4 = h1 * h2; q5 = h2 * h2
        if not unit_c:
            c = c2[i]
            q0 = c * q0; q1 = c * q1; q2 = c * q2; q3 = c * q3; q4 = c * q4; q5 = c * q5
        phi[i, 0] = q0; phi[i, 1] = q1; phi[i, 2] = q2; phi[i, 3] = q3; phi[i, 4] = q4; phi[i, 5] = q5
        parts[b, 0] += q0; parts[b, 1] += q1; parts[b, 2] += q2
        parts[b, 3] += q3; parts[b, 4] += q4; parts[b, 5] += q5
        y0 = y1 = y2 = y3 = y4 = y5 = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            w = data[e]; j = np.uint64(indices[e])    # unsigned: no negative-index check
            y0 += w * x_old[j, 0]; y1 += w * x_old[j, 1]; y2 += w * x_old[j, 2]
            y3 += w * x_old[j, 3]; y4 += w * x_old[j, 4]; y5 += w * x_old[j, 5]
        x[i, 0] = (y0 + q0) - phi_old[i, 0]; x[i, 1] = (y1 + q1) - phi_old[i, 1]
        x[i, 2] = (y2 + q2) - phi_old[i, 2]; x[i, 3] = (y3 + q3) - phi_old[i, 3]
        x[i, 4] = (y4 + q4) - phi_old[i, 4]; x[i, 5] = (y5 + q5) - phi_old[i, 5]
    return worst, -1


def step_pass_2d(n_f, s_old, g_old, rn_old, x_old, phi_old, G_tri, p, c2, kc, unit_c, h, k_I, k_E, kind, params,
                 altitudes, indptr, indices, data, block, parts, s, g, rn, phi, x):
    """Do what :func:`step_pass_3d` does, in 2D (triangles of 3 entries; no altitude)."""
    n = s_old.shape[1]
    worst = 0.0
    T0, T1, T2 = G_tri[0], G_tri[1], G_tri[2]
    p0, p1 = p[0], p[1]
    b, edge = 0, block
    for i in range(n):
        if i == edge:
            b, edge = b + 1, edge + block
        x0 = n_f * x_old[i, 0]; x1 = n_f * x_old[i, 1]; x2 = n_f * x_old[i, 2]
        d0 = x0 - T0; d1 = x1 - T1; d2 = x2 - T2
        total = ((d0 * d0) + 2.0 * (d1 * d1)) + d2 * d2
        if total > worst:
            worst = total
        g0, g1 = g_old[0, i], g_old[1, i]
        a0 = x0 * g0 + x1 * g1
        a1 = x1 * g0 + x2 * g1
        q = g0 * a0 + g1 * a1
        kk = kc[i] / rn_old[i]
        f0 = kk * (a0 - g0 * q); f1 = kk * (a1 - g1 * q)
        if k_I != 1.0:
            f0 = k_I * f0; f1 = k_I * f1
        if kind == 1:
            e0 = s_old[0, i] - params[0]
            e1 = s_old[1, i] - params[1]
            eq0 = e0 * params[2]
            eq1 = e1 * params[3]
            res4 = 4.0 * ((e0 * eq0 + e1 * eq1) - 1.0)
            f0 = f0 + k_E * (res4 * eq0)
            f1 = f1 + k_E * (res4 * eq1)
        n0 = s_old[0, i] - h * f0; n1 = s_old[1, i] - h * f1
        s[0, i] = n0; s[1, i] = n1
        r0 = n0 - p0; r1 = n1 - p1
        range_i = np.sqrt(r0 * r0 + r1 * r1)
        rn[i] = range_i
        if not range_i >= MIN_RANGE:
            return worst, i
        h0 = r0 / range_i; h1 = r1 / range_i
        g[0, i] = h0; g[1, i] = h1
        q0 = h0 * h0; q1 = h0 * h1; q2 = h1 * h1
        if not unit_c:
            c = c2[i]
            q0 = c * q0; q1 = c * q1; q2 = c * q2
        phi[i, 0] = q0; phi[i, 1] = q1; phi[i, 2] = q2
        parts[b, 0] += q0; parts[b, 1] += q1; parts[b, 2] += q2
        y0 = y1 = y2 = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            w = data[e]; j = np.uint64(indices[e])    # unsigned: no negative-index check
            y0 += w * x_old[j, 0]; y1 += w * x_old[j, 1]; y2 += w * x_old[j, 2]
        x[i, 0] = (y0 + q0) - phi_old[i, 0]; x[i, 1] = (y1 + q1) - phi_old[i, 1]
        x[i, 2] = (y2 + q2) - phi_old[i, 2]
    return worst, -1


def jitted(function):
    """Return ``function`` compiled by Numba: cached on disk, no ``fastmath``, numpy's error model.

    Every compiled pass of :mod:`consensus.vectorized` goes through here; the first call
    imports Numba (``ImportError`` where it is not installed).
    """
    if function not in _compiled:
        import numba
        _compiled[function] = numba.njit(cache=True, nogil=True, error_model="numpy")(function)
    return _compiled[function]


_PASSES = {2: step_pass_2d, 3: step_pass_3d}


class Kernel:
    """The compiled pass bound to a law's constants (see :func:`kernel_for`).

    Parameters
    ----------
    arrays : consensus.vectorized.arith.LawArrays
    kind : int
    params : ndarray, shape (4,)
    altitudes : ndarray, shape (n,)
    """

    def __init__(self, arrays, kind, params, altitudes):
        self.arrays, self.kind, self.params, self.altitudes = arrays, kind, params, altitudes
        self.run = jitted(_PASSES[len(arrays.p)])

    def __call__(self, plan, state, g_old, rn_old, out):
        """Run the pass of one step of ``plan`` from ``state`` into ``out`` = (s, g, rn, phi, x).

        Returns ``(worst, bad, parts)``: see :func:`step_pass_3d`.
        """
        a, W = self.arrays, plan.W
        s, g, rn, phi, x = out
        G_tri = np.ascontiguousarray(state.G.reshape(-1)[plan.triangle])
        block = plan.blocks[0][0].stop
        parts = np.zeros((len(plan.blocks), len(plan.upper)))
        worst, bad = self.run(float(plan.n), state.s, g_old, rn_old, state.x, state.phi, G_tri, plan.arrays.p,
                              a.c2, a.kc, plan.unit_c, a.h, a.k_I, a.k_E, self.kind, self.params, self.altitudes,
                              W.indptr, W.indices, W.data, max(block, 1), parts, s, g, rn, phi, x)
        return worst, bad, parts


def enabled():
    """Return False if the environment says ``SWARM_FUSED=0`` (the numpy passes always)."""
    return os.environ.get("SWARM_FUSED", "1") != "0"


def kernel_for(arrays, n, make=None):
    """Return a kernel for a law's arrays, or ``None`` where the numpy passes must run.

    ``make`` is the kernel class (default :class:`Kernel`, the dac step;
    :class:`consensus.vectorized.compiled.fused_flow.FlowKernel` for flow). ``None`` when there are
    fewer than :data:`MIN_SENSORS` sensors, Numba is not installed, ``SWARM_FUSED=0`` is
    set, or :func:`bind` has no pass for the law.
    """
    if n < MIN_SENSORS or not enabled():
        return None
    try:
        return bind(arrays, n, make)
    except ImportError:                 # no Numba here
        return None


def potential_args(arrays, n):
    """Return ``(kind, params, altitudes)`` of the law's potential for the passes, ``None`` if they have none.

    There are passes for d = 2 and 3 with no potential, the ellipse or (3D) the altitude.
    """
    d, potential, params, altitudes = len(arrays.p), arrays.potential, np.zeros(4), np.zeros(n)
    if d not in _PASSES:
        return None
    if isinstance(potential, NoPotential):
        return 0, params, altitudes
    if isinstance(potential, Ellipse):
        (c0, c1), (a, b) = potential.center, potential.semi_axes
        return 1, np.array([float(c0), float(c1), 1.0 / (a * a), 1.0 / (b * b)]), altitudes
    if isinstance(potential, Altitude) and d == 3:
        return 2, params, np.ascontiguousarray(np.asarray(potential.altitudes, dtype=float))
    return None


def bind(arrays, n, make=None):
    """Return the kernel (``make``, default :class:`Kernel`) of ``arrays`` whatever ``n``.

    ``None`` if there is no pass for the law (see :func:`potential_args`).
    """
    found = potential_args(arrays, n)
    return None if found is None else (make or Kernel)(arrays, *found)
