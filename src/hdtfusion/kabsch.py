r"""Least-squares rigid (and similarity) alignment of point sets: Kabsch (1976), Umeyama (1991).

Given moving points :math:`m_i` and reference points :math:`r_i` with weights :math:`w_i \ge 0`,
find the rotation :math:`R`, translation :math:`t` and (optionally) scale :math:`s` minimising

.. math:: E(R, t, s) = \sum_i w_i \lVert r_i - (s R m_i + t) \rVert^2 .

With the weighted centroids :math:`\bar m, \bar r` and the cross-covariance
:math:`H = \sum_i w_i (m_i - \bar m)(r_i - \bar r)^\top = U \Sigma V^\top`, the optimum is
:math:`R = V D U^\top` with :math:`D = \operatorname{diag}(1, 1, d)`,
:math:`d = \operatorname{sign}\det(V U^\top)` (which turns a reflection into the nearest proper
rotation), :math:`s = \operatorname{tr}(D\Sigma) / \sum_i w_i \lVert m_i - \bar m \rVert^2` and
:math:`t = \bar r - s R \bar m`.

References
----------
W. Kabsch, "A solution for the best rotation to relate two sets of vectors", Acta Cryst. A32, 1976.
S. Umeyama, "Least-squares estimation of transformation parameters between two point patterns",
IEEE TPAMI 13(4), 1991.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import lapack

from ._validation import as_float_array, check_points, check_shape
from .errors import DegenerateAlignmentError, InputError
from .transform import Transform

__all__ = ["COLLINEAR_TOLERANCE", "RigidAlignment", "kabsch"]

#: Points are treated as collinear when the second singular value of the cross-covariance is
#: below this fraction of the first: the rotation about their common line is then undetermined.
COLLINEAR_TOLERANCE = 1e-9


@dataclass(frozen=True)
class RigidAlignment:
    r"""Result of :func:`kabsch`.

    Attributes
    ----------
    transform : Transform
        Maps moving coordinates into the reference frame (``T_reference_moving``); with scale, the
        full map is ``scale * R @ m + t`` and ``transform`` holds ``R`` and ``t``.
    scale : float
        The similarity scale ``s`` (1.0 unless ``with_scale``).
    rms : float
        Weighted root-mean-square residual :math:`\sqrt{E / \sum w_i}` in metres.
    n_points : int
        Number of point pairs used (finite in both sets, positive weight).
    """

    transform: Transform
    scale: float
    rms: float
    n_points: int


def kabsch(moving: Any, reference: Any, weights: Any = None, with_scale: bool = False) -> RigidAlignment:
    r"""Best rigid (or similarity) transform mapping ``moving`` onto ``reference``.

    Minimises :math:`\sum_i w_i \lVert r_i - (s R m_i + t)\rVert^2` over the rows where both point
    sets are finite (a row with NaN in either is dropped, pairwise).

    Parameters
    ----------
    moving, reference : array_like, shape (N, 3)
        Corresponding points in metres; NaN marks an unknown point.
    weights : array_like, shape (N,), optional
        Non-negative finite weights (default: all 1).
    with_scale : bool
        Also estimate a uniform scale (Umeyama). Default False.

    Returns
    -------
    RigidAlignment

    Raises
    ------
    InputError
        Wrong shapes, mismatched lengths, infinite values, negative or non-finite weights.
    DegenerateAlignmentError
        Fewer than 3 usable pairs, or (near-)collinear / coincident points.

    Examples
    --------
    >>> import numpy as np, hdtfusion as hf
    >>> rng = np.random.default_rng(0)
    >>> m = rng.normal(size=(10, 3))
    >>> T = hf.Transform.from_quaternion([0, 0, np.sin(0.3), np.cos(0.3)], [0.5, -1.0, 2.0])
    >>> fit = hf.kabsch(m, T.apply(m))
    >>> fit.transform.allclose(T), fit.n_points, fit.rms < 1e-12
    (True, 10, True)
    """
    m = check_points(moving, "moving", allow_nan=True)
    r = check_points(reference, "reference", allow_nan=True)
    if m.shape != r.shape:
        raise InputError(f"Expected `moving` and `reference` to have the same shape, got {m.shape} and {r.shape}.")
    valid = np.isfinite(m).all(axis=1) & np.isfinite(r).all(axis=1)
    if weights is None:
        w = valid.astype(np.float64)
    else:
        w = check_shape(as_float_array(weights, "weights"), (m.shape[0],), "weights")
        if not np.isfinite(w).all() or (w < 0).any():
            raise InputError("Expected `weights` to be finite and >= 0, got " + np.array2string(w, threshold=8) + ".")
        valid &= w > 0
        w = np.where(valid, w, 0.0)
    n = int(valid.sum())
    if n < 3:
        raise DegenerateAlignmentError(f"kabsch needs at least 3 finite point pairs with positive weight, got {n}.")
    m, r, w = m[valid], r[valid], w[valid]
    wsum = w.sum()
    cm = (w @ m) / wsum
    cr = (w @ r) / wsum
    mc = m - cm
    rc = r - cr
    H = (mc * w[:, None]).T @ rc
    R, sigma, d = _rotation_from_covariance(H)
    scale = 1.0
    if with_scale:
        var = float(w @ (mc * mc).sum(axis=1))
        scale = (sigma[0] + sigma[1] + d * sigma[2]) / var
    t = cr - scale * (R @ cm)
    resid = r - (scale * (m @ R.T) + t)
    rms = math.sqrt(float(w @ (resid * resid).sum(axis=1)) / wsum)
    return RigidAlignment(Transform._unchecked(R, t), float(scale), rms, n)


def _rotation_from_covariance(H: np.ndarray) -> tuple[np.ndarray, list[float], float]:
    """Kabsch rotation of a finite 3x3 cross-covariance; raises on (near-)collinear input."""
    u, s, vt, info = lapack.dgesvd(H)
    sigma = s.tolist()
    if info != 0 or not sigma[0] > 0.0 or sigma[1] <= COLLINEAR_TOLERANCE * sigma[0]:
        raise DegenerateAlignmentError(
            "the points are coincident or (near-)collinear: the rotation about their line is undetermined "
            f"(singular values of the cross-covariance {sigma})."
        )
    R = vt.T @ u.T
    d = 1.0
    if _det3(R) < 0:
        d = -1.0
        vt[2] = -vt[2]
        R = vt.T @ u.T
    return R, sigma, d


def _residual_rms(ss: float, sigma: list[float], d: float, n: int) -> float:
    r"""Kabsch residual RMS from the centred sums of squares ``ss`` and the singular values:
    :math:`\sqrt{(ss - 2(\sigma_1 + \sigma_2 + d\sigma_3)) / n}` (clipped at 0)."""
    return math.sqrt(max(ss - 2.0 * (sigma[0] + sigma[1] + d * sigma[2]), 0.0) / n)


def _det3(m: np.ndarray) -> float:
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _batch_moments(moving: np.ndarray, reference: np.ndarray, valid: np.ndarray):
    """Centred cross-covariances ``H (T, 3, 3)``, centred sums of squares ``ss (T,)`` and ``1 / n``
    of the valid rows of each frame (the sums over joints as matrix products: numpy's reductions
    over a short middle axis are several times slower)."""
    w = valid.astype(np.float64)
    n = w.sum(axis=1)
    inv_n = 1.0 / np.where(n > 0, n, 1.0)
    m = np.where(valid[..., None], moving, 0.0)
    r = np.where(valid[..., None], reference, 0.0)
    wr = w[:, None, :]
    sm = np.matmul(wr, m)[:, 0]
    sr = np.matmul(wr, r)[:, 0]
    # Centred sums from raw moments: H = sum m r^T - n cm cr^T (no centred copies of the points).
    H = np.matmul(m.transpose(0, 2, 1), r) - sm[:, :, None] * sr[:, None, :] * inv_n[:, None, None]
    ss = np.einsum("tij,tij->t", m, m) + np.einsum("tij,tij->t", r, r)
    ss -= (np.einsum("ti,ti->t", sm, sm) + np.einsum("ti,ti->t", sr, sr)) * inv_n
    return H, ss, inv_n


def kabsch_rotations_batch(moving: np.ndarray, reference: np.ndarray, valid: np.ndarray):
    r"""Kabsch rotations for a stack of frames at once (no validation; used by batch alignment).

    Parameters
    ----------
    moving, reference : ndarray, shape (T, N, 3)
        Points; rows where ``valid`` is False are ignored (their values may be anything).
    valid : ndarray of bool, shape (T, N)

    Returns
    -------
    rotations : ndarray, shape (T, 3, 3)
    degenerate : ndarray of bool, shape (T,)
        Coincident or (near-)collinear points (as :func:`kabsch` rejects them).
    d : ndarray, shape (T,)
        The reflection sign used.
    rms : ndarray, shape (T,)
        Residual RMS with the centroid-optimal translation.

    Notes
    -----
    The rotation is the orthogonal polar factor of :math:`H^\top`, :math:`V U^\top`, when
    :math:`\det H > 0`. For well-conditioned frames (:math:`\lvert\det H\rvert / \lVert H\rVert_F^3 > 10^{-6}`,
    which bounds :math:`\sigma_3/\sigma_1` from below) it is found by the scaled Newton iteration
    :math:`X \leftarrow (\gamma X + \gamma^{-1} X^{-\top})/2` on element arrays, much faster than
    one LAPACK SVD per frame; every other frame (reflections, ill-conditioned or collinear points)
    goes through the SVD, exactly like :func:`kabsch`.
    """
    H, ss, inv_n = _batch_moments(moving, reference, valid)
    T = H.shape[0]
    R = np.empty((T, 3, 3))
    d = np.ones(T)
    trace = np.empty(T)  # sigma1 + sigma2 + d * sigma3 = tr(H R)
    degenerate = np.zeros(T, dtype=bool)
    fro = np.sqrt(np.einsum("tij,tij->t", H, H))
    det = np.linalg.det(H)
    good = det > 1e-6 * fro**3
    X, ok = _polar_newton(np.ascontiguousarray(H[good].transpose(0, 2, 1)))
    idx = np.flatnonzero(good)
    R[idx[ok]] = X[ok]
    rest = np.concatenate([np.flatnonzero(~good), idx[~ok]])
    if rest.size:
        u, sv, vt = np.linalg.svd(H[rest])
        dd = np.where(np.linalg.det(u) * np.linalg.det(vt) < 0, -1.0, 1.0)
        vt[:, 2, :] *= dd[:, None]
        R[rest] = np.matmul(vt.transpose(0, 2, 1), u.transpose(0, 2, 1))
        d[rest] = dd
        degenerate[rest] = ~(sv[:, 0] > 0) | (sv[:, 1] <= COLLINEAR_TOLERANCE * sv[:, 0])
    trace[:] = np.einsum("tij,tji->t", H, R)
    rms = np.sqrt(np.maximum(ss - 2 * trace, 0.0) * inv_n)
    return R, degenerate, d, rms


def _polar_newton(X: np.ndarray, iterations: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Orthogonal polar factors of nonsingular 3x3 matrices (det > 0) by scaled Newton iteration
    (Higham, "Computing the polar decomposition", 1986), on element arrays. Returns the factors and
    a mask of those that converged to an orthonormal matrix."""
    x = [X[:, i, j].copy() for i in range(3) for j in range(3)]
    for k in range(iterations):
        a, b, c, e, f, g, h, i_, j = x
        c00, c01, c02 = f * j - g * i_, g * h - e * j, e * i_ - f * h
        c10, c11, c12 = c * i_ - b * j, a * j - c * h, b * h - a * i_
        c20, c21, c22 = b * g - c * f, c * e - a * g, a * f - b * e
        det = a * c00 + b * c01 + c * c02
        cof = (c00, c01, c02, c10, c11, c12, c20, c21, c22)  # X^{-T} = cof / det
        if k < 6:
            nx = np.sqrt(sum(v * v for v in x))
            nc = np.sqrt(sum(v * v for v in cof)) / np.abs(det)
            gam = np.sqrt(nc / nx)
        else:
            gam = 1.0
        ga = 0.5 * gam
        gb = 0.5 / (gam * det)
        x = [ga * v + gb * w for v, w in zip(x, cof)]
    out = np.stack(x, axis=1).reshape(-1, 3, 3)
    err = np.abs(np.matmul(out.transpose(0, 2, 1), out) - np.eye(3)).max(axis=(1, 2))
    return out, err < 1e-12


def kabsch_rms_batch(moving: np.ndarray, reference: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residual RMS of the best proper rotation for a stack of frames, without the rotation.

    :math:`\\sigma_i^2` are the eigenvalues of :math:`H^\top H` and :math:`d = \\operatorname{sign}\\det H`,
    so :math:`E = \\sum\\lVert m_c\rVert^2 + \\sum\\lVert r_c\rVert^2 - 2(\\sigma_1 + \\sigma_2 + d\\sigma_3)`.
    Returns ``(rms, degenerate)`` as :func:`kabsch_rotations_batch` would.
    """
    H, ss, inv_n = _batch_moments(moving, reference, valid)
    ev = np.linalg.eigvalsh(np.matmul(H.transpose(0, 2, 1), H))  # ascending
    sig = np.sqrt(np.maximum(ev[:, ::-1], 0.0))
    d = np.where(np.linalg.det(H) < 0, -1.0, 1.0)
    rms = np.sqrt(np.maximum(ss - 2 * (sig[:, 0] + sig[:, 1] + d * sig[:, 2]), 0.0) * inv_n)
    degenerate = ~(sig[:, 0] > 0) | (sig[:, 1] <= COLLINEAR_TOLERANCE * sig[:, 0])
    return rms, degenerate
