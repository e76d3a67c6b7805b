"""A dac step with range links in one compiled pass (optional: Numba): the move and the first round, the same bits.

A range step of estimator dac (:mod:`consensus.vectorized.range_runs`) moves every sensor
(:func:`consensus.vectorized.compiled.fused_flow.move_pass`) and then runs round 0 over the
packed rows of the step's links
(:func:`consensus.vectorized.compiled.range_rounds.dac_round_pass`). :func:`step_pass` does
both sensor after sensor in 3D with symmetric rows: sensor ``i``'s move reads only its own
``x_i`` and round 0 reads the ``x_j`` of before the step, so each row is moved and mixed in
one visit, with the operations of the two passes in their order (no ``fastmath``): the
positions, ``phi`` and ``x`` are theirs to the bit. ``phi_i = c_i^2 (g_a g_b)`` is symmetric
bit for bit (a product does not depend on the order of its factors), so only ``x`` and the
old ``phi`` need the check of :class:`~consensus.vectorized.compiled.range_rounds.DacRows`.
"""

import numpy as np

from consensus.problem.local import MIN_RANGE
from consensus.vectorized.compiled import fused

__all__ = ["step_pass"]


def step_pass(n_f, s_old, x, p, c2, kc, h, k_I, k_E, kind, params, altitudes, indptr, count, near, degree, recip,
              phi_old, s, phi, out, w, have, g, rn_all):
    """Move every sensor and write round 0's ``x`` into ``out``; return ``(bad, range)`` as ``move_pass`` does.

    The arguments are :func:`~consensus.vectorized.compiled.fused_flow.move_pass`' (``s``,
    ``phi`` written) and :func:`~consensus.vectorized.compiled.range_rounds.dac_round_pass`'
    (``x`` the round's, ``phi_old`` the previous step's local terms, ``out`` written, ``w``
    room for a row's weights); every row of ``x`` and ``phi_old`` is a symmetric 3 x 3 matrix.
    ``g`` (n, 3) and ``rn_all`` (n,): each sensor's bearing and range; read as those at
    ``s_old`` when ``have`` (a pass that wrote ``s_old`` computed them, with the same
    operations), and overwritten with those at ``s``.
    """
    n = s_old.shape[0]
    p0, p1, p2 = p[0], p[1], p[2]
    tri = np.empty((n, 8))      # the triangle of every x_j and its 1 / (1 + deg_j): 64 bytes a neighbour
    for i in range(n):
        tri[i, 6] = recip[degree[i]]
        tri[i, 0] = x[i, 0]; tri[i, 1] = x[i, 1]; tri[i, 2] = x[i, 2]
        tri[i, 3] = x[i, 4]; tri[i, 4] = x[i, 5]; tri[i, 5] = x[i, 8]
    for i in range(n):
        if have:
            rn = rn_all[i]
            g0 = g[i, 0]; g1 = g[i, 1]; g2 = g[i, 2]
        else:
            r0 = s_old[i, 0] - p0
            total = r0 * r0
            r1 = s_old[i, 1] - p1
            total = total + r1 * r1
            r2 = s_old[i, 2] - p2
            total = total + r2 * r2
            rn = np.sqrt(total)
            if not rn >= MIN_RANGE:
                return 2 * i, rn
            g0 = r0 / rn; g1 = r1 / rn; g2 = r2 / rn
        a0 = (n_f * x[i, 0]) * g0
        a0 = a0 + (n_f * x[i, 1]) * g1
        a0 = a0 + (n_f * x[i, 2]) * g2
        a1 = (n_f * x[i, 3]) * g0
        a1 = a1 + (n_f * x[i, 4]) * g1
        a1 = a1 + (n_f * x[i, 5]) * g2
        a2 = (n_f * x[i, 6]) * g0
        a2 = a2 + (n_f * x[i, 7]) * g1
        a2 = a2 + (n_f * x[i, 8]) * g2
        q = g0 * a0
        q = q + g1 * a1
        q = q + g2 * a2
        kk = kc[i] / rn
        eq0 = eq1 = res4 = 0.0
        if kind == 1:
            e0 = s_old[i, 0] - params[0]
            e1 = s_old[i, 1] - params[1]
            eq0 = e0 * params[2]
            eq1 = e1 * params[3]
            res4 = 4.0 * ((e0 * eq0 + e1 * eq1) - 1.0)
        f0 = kk * (a0 - g0 * q); f1 = kk * (a1 - g1 * q); f2 = kk * (a2 - g2 * q)
        if k_I != 1.0:
            f0 = k_I * f0; f1 = k_I * f1; f2 = k_I * f2
        if kind == 1:
            f0 = f0 + k_E * (res4 * eq0)
            f1 = f1 + k_E * (res4 * eq1)
        elif kind == 2:
            f2 = f2 + k_E * (2.0 * (s_old[i, 2] - altitudes[i]))
        n0 = s_old[i, 0] - h * f0; n1 = s_old[i, 1] - h * f1; n2 = s_old[i, 2] - h * f2
        s[i, 0] = n0; s[i, 1] = n1; s[i, 2] = n2
        r0 = n0 - p0
        total = r0 * r0
        r1 = n1 - p1
        total = total + r1 * r1
        r2 = n2 - p2
        total = total + r2 * r2
        rn = np.sqrt(total)
        if not rn >= MIN_RANGE:
            return 2 * i + 1, rn
        g0 = r0 / rn; g1 = r1 / rn; g2 = r2 / rn
        g[i, 0] = g0; g[i, 1] = g1; g[i, 2] = g2
        rn_all[i] = rn
        c = c2[i]
        q0 = c * (g0 * g0); q1 = c * (g0 * g1); q2 = c * (g0 * g2)
        q4 = c * (g1 * g1); q5 = c * (g1 * g2); q8 = c * (g2 * g2)
        phi[i, 0] = q0; phi[i, 1] = q1; phi[i, 2] = q2; phi[i, 3] = q1; phi[i, 4] = q4
        phi[i, 5] = q5; phi[i, 6] = q2; phi[i, 7] = q5; phi[i, 8] = q8
        # round 0 of row i: dac_round_pass' symmetric branch, then + phi_i(new) - phi_i(old)
        lo, size = indptr[i], count[i]
        mine = tri[i, 6]
        a = 1.0
        for t in range(size):
            far = tri[near[lo + t], 6]
            v = mine if mine <= far else far
            a = a - v
            w[t] = v
        y0 = 0.0 + a * x[i, 0]; y1 = 0.0 + a * x[i, 1]; y2 = 0.0 + a * x[i, 2]
        y4 = 0.0 + a * x[i, 4]; y5 = 0.0 + a * x[i, 5]; y8 = 0.0 + a * x[i, 8]
        for t in range(size):
            v = w[t]
            j = np.uint64(near[lo + t])
            y0 += v * tri[j, 0]; y1 += v * tri[j, 1]; y2 += v * tri[j, 2]
            y4 += v * tri[j, 3]; y5 += v * tri[j, 4]; y8 += v * tri[j, 5]
        y0 = (y0 + q0) - phi_old[i, 0]; y1 = (y1 + q1) - phi_old[i, 1]; y2 = (y2 + q2) - phi_old[i, 2]
        y4 = (y4 + q4) - phi_old[i, 4]; y5 = (y5 + q5) - phi_old[i, 5]; y8 = (y8 + q8) - phi_old[i, 8]
        out[i, 0] = y0; out[i, 1] = y1; out[i, 2] = y2; out[i, 3] = y1; out[i, 4] = y4
        out[i, 5] = y5; out[i, 6] = y2; out[i, 7] = y5; out[i, 8] = y8
    return -1, 0.0


class Bearings:
    """The bearings and ranges :func:`step_pass` left at the positions it wrote (``s``), for the next step's pass."""

    def __init__(self, n):
        self.g, self.rn, self.s = np.empty((n, 3)), np.empty(n), None

    def at(self, s_old):
        """Return True when the bearings are those of ``s_old`` (the very array the last pass wrote)."""
        return self.s is not None and self.s is s_old


def step(kernel, rows, edges, degree, recip, s_old, x, phi_old, bearings=None):
    """Return ``(s, phi, x, bad, range)``: :func:`step_pass` with the law of ``kernel`` (a ``FlowKernel``) and ``rows`` (a ``DacRows``).

    ``bearings`` (a :class:`Bearings`): reused where they are those of ``s_old``, then left at ``s``.
    """
    a, n = kernel.arrays, len(s_old)
    s, phi, out = np.empty_like(s_old), np.empty_like(x), np.empty_like(x)
    if bearings is None:
        bearings = Bearings(n)
    have = bearings.at(s_old)
    bearings.s = None
    bad, rn = fused.jitted(step_pass)(float(n), s_old, x, a.p, a.c2, a.kc, a.h, a.k_I, a.k_E, kernel.kind,
                                      kernel.params, kernel.altitudes, edges.indptr, rows.count, rows.near, degree,
                                      recip, phi_old, s, phi, out, np.empty(int(rows.count.max(initial=0))),
                                      have, bearings.g, bearings.rn)
    if bad < 0:
        bearings.s = s
    return s, phi, out, bad, rn
