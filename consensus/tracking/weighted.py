"""``tracking.consensus``: what the consensus rounds of a consensus-fusion run average.

The round state's information block (:mod:`consensus.tracking.info_rounds`) is a dynamic
average of one local vector per sensor, ``[A_i (d*d) | b_i (d)]``, injected when the
sensor measures (``x_info <- x_info + v_i(k) - v_i(k-1)``) and mixed in every round. Its
``n`` multiple is then fused with the sensor's prior. Three choices of ``v_i`` and fusion:

``"measurements"``: consensus on measurements (Olfati-Saber 2005; the CM of Battistelli,
Chisci, Mugnai, Farina & Graziano, "Consensus-based linear and nonlinear filtering", IEEE
TAC 60(5), 2015): ``v_i = [U_i | y_i]`` (:func:`consensus.tracking.infofilter.contribution_i`),
fused as ``Omega^+ = P_i^-1 + n U_bar_i`` (:func:`consensus.tracking.infofilter.fuse_i`).
The prior is the sensor's own: where the measurements have not mixed (a few rounds a step,
a clustered start that sees the target from one side), each sensor's prior drifts its own
way and nothing pulls the priors together.

``"information_weighted"``: the information-weighted consensus filter (Kamal, Farrell &
Roy-Chowdhury, "Information weighted consensus filters and their application in distributed
camera networks", IEEE TAC 58(4), 2013): the prior information enters the average too,
weighted ``1 / n``, ``v_i = [Omega_i / n + U_i | Omega_i x_i / n + y_i]`` with
``Omega_i = P_i^-1`` (:func:`weighted_contribution_i`), and the posterior is ``n`` times the
average, ``Omega^+ = n V_bar_i``, ``Omega^+ x^+ = n v_bar_i`` (:func:`weighted_fuse_i`). When
the averages are exact every sensor gets ``mean_j Omega_j + sum_j U_j``: the central EKF's
update when the priors agree, and a consensus on the priors (consensus on information) when
they do not. The prior weight ``1 / n`` is what keeps the prior counted once.

``"hybrid"``: hybrid consensus on measurements and information (Battistelli et al. 2015)
fuses the average prior information with ``omega`` times the average measurement
information, ``Omega^+ = Omega_bar_i + omega U_bar_i``; with ``omega = n`` (the choice that
equals the central update when the averages are exact) it is, average for average, the
information-weighted filter above, and on a linear dynamic average of both blocks the two
differ only by round-off. This module runs ``"hybrid"`` as that same iteration with the
prior and the measurement blocks averaged as two blocks (:func:`hybrid_contribution_i`,
:func:`hybrid_fuse_i`), so each can be checked against the other.

``"squared_ranges"``: the information-weighted filter above with the measurements carried as
moments of squared-range pseudo-measurements, so that every sensor linearises every range about
its own prior. Range ``m_j`` from ``s_j`` gives the squared range to first order about sensor
``j``'s prior, ``r_j^2 + 2 r_j (m_j - r_j) = |x - s_j|^2`` (``r_j = |x_j - s_j|``, noise variance
``4 sigma_j^2 r_j^2``), i.e. ``a_j = 2 r_j m_j - r_j^2 - |s_j|^2 = |x|^2 - 2 s_j . x``, whose
extended information pair about any point ``x`` is ``U(x) = 4 (S2 - S1 x^T - x S1^T + S0 x x^T)``,
``y(x) = 2 (x (A0 + S0 |x|^2) - A1 - S1 |x|^2)`` in the sums ``S0 = sum w_j``, ``S1 = sum w_j s_j``,
``S2 = sum w_j s_j s_j^T``, ``A0 = sum w_j a_j``, ``A1 = sum w_j a_j s_j`` (``w_j = 1 / (4 sigma_j^2
r_j^2)``). About sensor ``j``'s own prior this is its range EKF pair exactly. A sensor injects ``[Omega_i / n | Omega_i x_i / n | w_i |
w_i s_i | w_i s_i s_i^T | w_i a_i | w_i a_i s_i]`` (:func:`squared_contribution_i`) and fuses
``Omega^+ = n Omega_bar + U(x_i)``, ``Omega^+ x^+ = n q_bar + y(x_i)`` with the ``n`` multiples of
the averaged sums (:func:`squared_fuse_i`). With the plain ``[U_j | y_j]`` each linearised about
the sensor's own prior, priors that have not agreed make the ranges' Jacobian rows point in more
directions than the ranges from one point would (information across the line of sight that a
clustered geometry does not have); here they all come from the fusing sensor's point.

``"common_point"``: the squared-range moments of ``"squared_ranges"`` (the same injected vector),
every range linearised instead about the sensor's consensus estimate of the information-weighted
average of all the priors, ``x_bar_i = (n Omega_bar_i)^-1 (n q_bar_i)``: the prior block it
already holds after the rounds of the time step (no extra float, no extra round). Where the
averages have mixed, every sensor linearises about the same point, the average prior; the
posterior is ``Omega^+ = n Omega_bar + U(x_bar_i)``, ``Omega^+ x^+ = n q_bar + y(x_bar_i)``
(:func:`common_point_fuse_i`; the prior term ``n q_bar`` is unchanged, only the point the ranges
are linearised about moves, as in one step of an iterated EKF started at ``x_bar_i``).

``"common_point_shared"``: ``"common_point"`` with the error of that linearisation counted as a
noise that every range shares. About ``x_bar`` the pseudo-measurement ``|x|^2 - 2 s_j . x`` is
``|x_bar|^2 - 2 s_j . x_bar + H_j (x - x_bar) + |x - x_bar|^2`` exactly, ``H_j = 2 (x_bar - s_j)^T``:
the dropped term ``|x - x_bar|^2`` is the same for every range, of variance ``omega = 2 tr(P_bar^2)``
under the prior ``N(x_bar, P_bar)``, ``P_bar = (n Omega_bar)^-1`` (its position block). With the
noise covariance ``diag(1 / w_j) + omega 1 1^T`` in place of ``diag(1 / w_j)`` (Sherman-Morrison)
the pair becomes ``U - omega g g^T / (1 + omega S0)``, ``y - omega g (A0 + S0 |x_bar|^2) / (1 + omega S0)``,
``g = 2 (S0 x_bar - S1)``: all from the sums the rounds already average.

All functions take and return small numpy arrays (plain sequences accepted) so the reference
loop and an agent call the same arithmetic.
"""

import numpy as np

from consensus.tracking.infofilter import _estimate, _vector, fuse_i, info_size, pad
from consensus.tracking.process import state_dim

__all__ = ["CONSENSUS_KINDS", "SQUARED_KINDS", "block_size", "common_point_fuse_i", "contribute", "fuse", "hybrid_contribution_i",
           "shared_error_pair",
           "hybrid_fuse_i", "moments_size", "squared_contribution_i", "squared_fuse_i", "squared_information",
           "weighted_contribution_i", "weighted_fuse_i"]

#: ``tracking.consensus``.
CONSENSUS_KINDS = ("measurements", "hybrid", "information_weighted", "squared_ranges", "common_point",
                   "common_point_shared")


#: The choices that carry the squared-range moments.
SQUARED_KINDS = ("squared_ranges", "common_point", "common_point_shared")


def moments_size(d: int) -> int:
    """Return the length ``2 + 2 d + d*d`` of one sensor's squared-range moments."""
    return 2 + 2 * d + d * d


def block_size(d: int, kind: str, model: str = "random_walk") -> int:
    """Return the length of the information block for ``kind``: ``D*D + D``, twice that for "hybrid",
    ``D*D + D`` plus :func:`moments_size` ``(d)`` for "squared_ranges" and "common_point", with ``d``
    the position's dimension and ``D`` the filter state's (``d``, or ``2 d`` with the
    constant-velocity ``model``)."""
    D = state_dim(d, model)
    if kind in SQUARED_KINDS:
        return info_size(D) + moments_size(d)
    return 2 * info_size(D) if kind == "hybrid" else info_size(D)


def _moments_dim(D, length):
    """Return the position's dimension ``d`` (``D`` or ``D / 2``) of a squared-range block of ``length``."""
    for d in (D, D // 2):
        if length == info_size(D) + moments_size(d):
            return d
    raise ValueError(f"info: expected shape ({info_size(D) + moments_size(D)},) or "
                     f"({info_size(D) + moments_size(D // 2)},), got ({length},)")


def _information(x_i, P_i):
    """Return ``(Omega, Omega x)`` of a prior, ``Omega = P^-1`` symmetrised."""
    x_i, P_i = _estimate(x_i, P_i)
    omega = np.linalg.inv(P_i)
    omega = 0.5 * (omega + omega.T)
    return omega, omega @ x_i


def weighted_contribution_i(x_i, P_i, c_i, n: int) -> np.ndarray:
    """Return ``[Omega_i / n + U_i | Omega_i x_i / n + y_i]``, shape (d*d + d,).

    ``c_i``: the sensor's ``[U_i | y_i]`` (:func:`consensus.tracking.infofilter.contribution_i`);
    ``n``: the sensors in the run.

    Examples
    --------
    >>> weighted_contribution_i([1.0], [[0.5]], [4.0, 2.0], 2).tolist()   # Omega = 2: [1 + 4, 1 + 2]
    [5.0, 3.0]
    """
    omega, q = _information(x_i, P_i)
    d = len(q)
    U, y = np.asarray(c_i, dtype=float)[: d * d], np.asarray(c_i, dtype=float)[d * d:]
    return np.concatenate([omega.ravel() / n + U, q / n + y])


def weighted_fuse_i(x_i, P_i, info_i, n: int):
    """Return the posterior ``(x, P)``: ``Omega^+ = n V_bar``, ``x^+ = (n V_bar)^-1 (n v_bar)``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``n V_bar`` is not positive definite.
    """
    x_i, _ = _estimate(x_i, P_i)
    d = len(x_i)
    info = _vector(info_i, "info", info_size(d))
    post = n * info[: d * d].reshape(d, d)
    return _solve(0.5 * (post + post.T), n * info[d * d:], f"{n:g} V_bar")


def hybrid_contribution_i(x_i, P_i, c_i, n: int) -> np.ndarray:
    """Return ``[Omega_i (d*d) | Omega_i x_i (d) | U_i (d*d) | y_i (d)]``, shape (2 (d*d + d),)."""
    omega, q = _information(x_i, P_i)
    return np.concatenate([omega.ravel(), q, np.asarray(c_i, dtype=float)])


def hybrid_fuse_i(x_i, P_i, info_i, n: int):
    """Return ``Omega^+ = Omega_bar + n U_bar``, ``Omega^+ x^+ = q_bar + n y_bar``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the fused information is not positive definite.
    """
    d, k, info = _block(x_i, P_i, info_i, lambda d: 2 * info_size(d))
    prior, meas = info[:k], info[k:]
    post = prior[: d * d].reshape(d, d) + n * meas[: d * d].reshape(d, d)
    return _solve(0.5 * (post + post.T), prior[d * d:] + n * meas[d * d:], f"Omega_bar + {n:g} U_bar")


def squared_contribution_i(x_i, P_i, s_i, m_i: float, sigma_i: float, n: int) -> np.ndarray:
    """Return ``[Omega_i / n | Omega_i x_i / n | w | w s | w s s^T | w a | w a s]`` of sensor ``i``.

    ``r = |x_i - s_i|``, ``w = 1 / (4 sigma_i^2 r^2)``, ``a = 2 r m_i - r^2 - |s_i|^2``; shape
    (d*d + d + :func:`moments_size`,).
    """
    omega, q = _information(x_i, P_i)
    x_i = np.asarray(x_i, dtype=float)
    d = np.size(s_i) if len(x_i) == 2 * np.size(s_i) else len(x_i)
    s = _vector(s_i, "s_i", d)
    r = float(np.linalg.norm(x_i[:d] - s))
    if not (r > 0 and np.isfinite(m_i) and sigma_i > 0):
        raise ValueError("squared_contribution_i: x_i off the sensor, m_i finite and sigma_i > 0 expected")
    w = 1.0 / (4.0 * float(sigma_i) * float(sigma_i) * r * r)
    wa = w * (2.0 * r * float(m_i) - r * r - float(s @ s))
    return np.concatenate([omega.ravel() / n, q / n, [w], w * s, (w * np.outer(s, s)).ravel(), [wa], wa * s])


def squared_information(x, sums):
    """Return ``(U(x), y(x))``: the extended information pair about ``x`` of the squared-range sums.

    ``sums``: ``[S0 | S1 (d) | S2 (d*d) | A0 | A1 (d)]`` (the module docstring).
    """
    x = np.asarray(x, dtype=float)
    d = len(x)
    S0, S1, S2 = sums[0], sums[1:1 + d], sums[1 + d:1 + d + d * d].reshape(d, d)
    A0, A1 = sums[1 + d + d * d], sums[2 + d + d * d:]
    xx = float(x @ x)
    U = 4.0 * (S0 * np.outer(x, x) - np.outer(x, S1) - np.outer(S1, x) + S2)
    return 0.5 * (U + U.T), 2.0 * (x * (A0 + S0 * xx) - (A1 + S1 * xx))


def squared_fuse_i(x_i, P_i, info_i, n: int):
    """Return ``Omega^+ = n Omega_bar + U(x_i)``, ``Omega^+ x^+ = n q_bar + y(x_i)`` (sums ``n`` times the averages).

    Raises
    ------
    numpy.linalg.LinAlgError
        If the fused information is not positive definite.
    """
    d, k, info = _squared_block(x_i, P_i, info_i)
    U, y = _padded(x_i, n * info[k:], d)
    post = n * info[: d * d].reshape(d, d) + U
    return _solve(0.5 * (post + post.T), n * info[d * d:k] + y, f"{n:g} Omega_bar + U(x_i)")


def common_point_fuse_i(x_i, P_i, info_i, n: int, shared: bool = False):
    """Return ``Omega^+ = n Omega_bar + U(x_bar)``, ``Omega^+ x^+ = n q_bar + y(x_bar)``.

    ``x_bar = (n Omega_bar)^-1 (n q_bar)`` is the sensor's consensus estimate of the information-weighted
    average of the priors (the block's prior part); ``x_i`` and ``P_i`` are only checked. ``shared``:
    the pair with the linearisation's error counted as a noise every range shares
    (``"common_point_shared"``, the module docstring: :func:`shared_error_pair`).

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``n Omega_bar`` or the fused information is not positive definite.
    """
    d, k, info = _squared_block(x_i, P_i, info_i)
    prior = n * info[: d * d].reshape(d, d)
    prior = 0.5 * (prior + prior.T)
    q = n * info[d * d:k]
    x_bar, P_bar = _solve(prior, q, f"{n:g} Omega_bar")
    U, y = _padded(x_bar, n * info[k:], d)
    if shared:
        U, y = shared_error_pair(U, y, x_bar, P_bar, n * info[k:])
    post = prior + U
    return _solve(0.5 * (post + post.T), q + y, f"{n:g} Omega_bar + U(x_bar)")


def shared_error_pair(U, y, x_bar, P_bar, sums):
    """Return ``(U, y)`` (the state's rows) with the common linearisation error ``|x - x_bar|^2`` as
    a noise of variance ``omega = 2 tr(P_bar^2)`` that every squared range shares (the module docstring).

    ``x_bar`` and ``P_bar``: the prior's mean and covariance (the state's, position first); ``sums``:
    ``[S0 | S1 | S2 | A0 | A1]`` (:func:`squared_information`).
    """
    D = len(x_bar)
    d = _moments_dim(D, info_size(D) + len(sums))
    P_pos = P_bar[:d, :d]
    omega = 2.0 * float(np.sum(P_pos * P_pos.T))
    S0, S1, A0 = sums[0], sums[1:1 + d], sums[1 + d + d * d]
    x = x_bar[:d]
    g = pad(2.0 * (S0 * x - S1), D)
    scale = omega / (1.0 + omega * S0)
    return U - scale * np.outer(g, g), y - scale * (A0 + S0 * float(x @ x)) * g


def _squared_block(x_i, P_i, info_i):
    """Return ``(D, D*D + D, info)`` of a checked prior and a squared-range block (:func:`block_size`)."""
    x_i, _ = _estimate(x_i, P_i)
    D = len(x_i)
    info = np.asarray(info_i, dtype=float)
    return D, info_size(D), _vector(info, "info", info_size(D) + moments_size(_moments_dim(D, info.size)))


def _padded(x, sums, D):
    """Return :func:`squared_information` about the position of the state ``x`` (the first d of its
    ``D``), in the state's rows and columns."""
    d = _moments_dim(D, info_size(D) + len(sums))
    U, y = squared_information(np.asarray(x, dtype=float)[:d], sums)
    return pad(U, D), pad(y, D)


def _block(x_i, P_i, info_i, size):
    """Return ``(d, d*d + d, info)`` of a checked prior and a checked block of ``size(d)`` floats."""
    x_i, _ = _estimate(x_i, P_i)
    d = len(x_i)
    return d, info_size(d), _vector(info_i, "info", size(d))


def _solve(post, b, what):
    try:
        L = np.linalg.cholesky(post)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError(f"the fused information {what} is not positive definite") from None
    L_inv = np.linalg.inv(L)
    P = L_inv.T @ L_inv
    P = 0.5 * (P + P.T)
    return P @ b, P


def contribute(kind, x_i, P_i, c_i, n, s_i=None, m_i=None, sigma_i=None):
    """Return the vector sensor ``i`` injects for ``kind`` (its prior ``(x_i, P_i)``, ``[U_i | y_i]``;
    "squared_ranges" and "common_point" take where it measured from, the range and its sigma instead of
    ``c_i``)."""
    if kind == "measurements":
        return np.asarray(c_i, dtype=float)
    if kind in SQUARED_KINDS:
        return squared_contribution_i(x_i, P_i, s_i, m_i, sigma_i, n)
    return (hybrid_contribution_i if kind == "hybrid" else weighted_contribution_i)(x_i, P_i, c_i, n)


def fuse(kind, x_i, P_i, info_i, n):
    """Return the posterior ``(x, P)`` of ``kind`` from the sensor's information block."""
    if kind == "measurements":
        return fuse_i(x_i, P_i, info_i, n)
    if kind == "squared_ranges":
        return squared_fuse_i(x_i, P_i, info_i, n)
    if kind in ("common_point", "common_point_shared"):
        return common_point_fuse_i(x_i, P_i, info_i, n, shared=kind == "common_point_shared")
    return (hybrid_fuse_i if kind == "hybrid" else weighted_fuse_i)(x_i, P_i, info_i, n)
