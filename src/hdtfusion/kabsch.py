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

from ._validation import as_float_array, check_points, check_shape
from .errors import DegenerateAlignmentError, InputError
from .fit import COLLINEAR_TOLERANCE, rotations_from_covariances
from .transform import Transform

__all__ = ["COLLINEAR_TOLERANCE", "RigidAlignment", "kabsch"]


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
        Wrong shapes, mismatched lengths, infinite values or values beyond ±1e100 (whose
        cross-covariance overflows), negative or non-finite weights.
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
    Rs, degenerate, _, singular_sum = rotations_from_covariances(H[None])
    if degenerate[0]:
        raise DegenerateAlignmentError(
            "the points are coincident or (near-)collinear: the rotation about their line is undetermined "
            f"(singular values of the cross-covariance {np.linalg.svd(H, compute_uv=False).tolist()})."
        )
    R = Rs[0]
    scale = 1.0
    if with_scale:
        var = float(w @ (mc * mc).sum(axis=1))
        scale = float(singular_sum[0]) / var
    t = cr - scale * (R @ cm)
    resid = r - (scale * (m @ R.T) + t)
    rms = math.sqrt(float(w @ (resid * resid).sum(axis=1)) / wsum)
    return RigidAlignment(Transform(R, t, check=False), float(scale), rms, n)
