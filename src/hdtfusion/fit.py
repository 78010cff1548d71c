r"""The per-frame fit, in one place.

One batched kernel per rule, which the whole-recording path calls on every frame at once and the
streaming path on a batch of one.

One frame gives the reference points :math:`P` (markerless) and the moving points :math:`Q`
(inertial) of the configured joints: ``n`` rotation rows, then the translation rows. The fit

1. keeps the rotation rows finite in both (at least 3, else the frame is skipped) and the finite
   translation rows (at least 1);
2. centres the rotation rows, :math:`m_i = q_i - \bar q`, :math:`r_i = p_i - \bar p`, and forms the
   cross-covariance :math:`H = \sum_i m_i r_i^\top = U \Sigma V^\top`;
3. takes the Kabsch rotation, the proper rotation that maximises :math:`\operatorname{tr}(HR)`,
   :math:`R = V \operatorname{diag}(1, 1, d) U^\top`, :math:`d = \operatorname{sign}\det(V U^\top)`
   (Kabsch 1976; the reflection case gives the nearest proper rotation), as a unit quaternion:
   the eigenvector of the largest eigenvalue :math:`\lambda_1 = \sigma_1 + \sigma_2 + d\sigma_3`
   of Horn's symmetric :math:`4\times4` matrix :math:`N(H)` (:func:`quaternion_fits`), refusing
   (near-)collinear points (:math:`\sigma_2 \le 10^{-9}\sigma_1`, from the eigenvalues too);
4. the residual without computing it point by point:
   :math:`\mathrm{rms}^2 = \bigl(\sum\lVert m_i\rVert^2 + \sum\lVert r_i\rVert^2 - 2\lambda_1\bigr) / n`;
5. the translation from the centroids of the translation rows,
   :math:`t = \bar p_t - R\,\bar q_t`;
6. with flip detection, the *mirrored* fit: the same rows with the reference's left/right labels
   swapped (a row permutation :math:`M`), :math:`H_m = \sum_i m_i (M r)_i^\top`, stacked with the
   direct fits so that both go through the one rotation kernel at once.

:func:`fit_frames` fits every frame of a recording in a few array operations, and
:class:`FrameFitter` is the streaming path: :func:`fit_frames` on one frame, then the
estimate-based flip test (:func:`estimate_flip`), which both paths share. A frame costs one
eigendecomposition of two :math:`4\times4` matrices and a few dozen array operations; in a stack
of 64 frames or more, the well-conditioned ones take a scaled Newton polar iteration instead, which
is faster per frame (:func:`fit_covariances`). :func:`hdtfusion.kabsch` uses the same rotation
kernel (:func:`rotations_from_covariances`).

These are kernels: they take the arrays that the public entry points (:func:`hdtfusion.kabsch`,
:class:`~hdtfusion.SkeletonAligner`, :func:`hdtfusion.align_sequence`) have checked, and check
nothing themselves.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ._so3 import angle_of, relative
from ._validation import MAX_COORDINATE
from .joints import JOINT_SETS
from .rotations import quat_xyzw_from_matrix

if TYPE_CHECKING:
    from .skeleton import Skeleton

Quat = tuple[float, float, float, float]

__all__ = [
    "COLLINEAR_TOLERANCE",
    "FLIP_CHECK_ANGLE",
    "FLIP_CHECK_RMS",
    "FLIP_MARGIN",
    "SKIP_REASONS",
    "FrameFit",
    "FrameFits",
    "FrameFitter",
    "JointRows",
    "estimate_flip",
    "finite_rows",
    "fit_covariances",
    "fit_frames",
    "flip_by_estimate",
    "flip_decision",
    "kabsch_rotations_batch",
    "mirror_permutation",
    "mirrored_fit",
    "needs_estimate_check",
    "quaternion_fits",
    "rotation_matrices",
    "rotations_from_covariances",
]

#: Points are treated as collinear when the second singular value of the cross-covariance is
#: below this fraction of the first: the rotation about their common line is then undetermined.
COLLINEAR_TOLERANCE = 1e-9

#: With flip detection, a frame is examined when its rotation is this far from the estimate (rad).
FLIP_CHECK_ANGLE = math.radians(60.0)
_COS_HALF_CHECK = math.cos(FLIP_CHECK_ANGLE / 2)
#: ... or when its residual is above this (m): a flipped frame seen on one side only (the other
#: side occluded) fits badly at a moderate angle instead of well at ~180 degrees.
FLIP_CHECK_RMS = 0.06
#: A frame whose mirrored labelling fits better by more than this (m) is flipped, estimate or not.
FLIP_MARGIN = 0.005

# Skip reasons the fit itself can give (the aligner's SKIP_REASONS hold them with the same text).
SKIP_FEW_PAIRS = "too few rotation pairs"
SKIP_NO_TRANSLATION = "no translation pair"
SKIP_COLLINEAR = "collinear rotation joints"
SKIP_MIRRORED = "mirrored reference skeleton"
SKIP_AMBIGUOUS = "bodies too close to tell apart"
SKIP_NOT_THERE = "no body where the suit is"


# --- the rules of the flip test (on quaternions of the fits) ----------------------------------------
def mirror_permutation(system: str, ids: tuple[int, ...]) -> tuple[int, ...] | None:
    """Positions ``k`` such that ``ids[k]`` is the left/right mirror of ``ids[i]``.

    None if the id set is not closed under mirroring or the system is unknown.

    Parameters
    ----------
    system : str
        The joint system.
    ids : tuple of int
        The joint ids, in row order.

    Returns
    -------
    tuple of int or None
        For each row, the row of its mirror; None as above.
    """
    names = JOINT_SETS.get(system)
    if names is None:
        return None
    by_name = {n: i for i, n in names.items()}

    def mirror(name: str) -> str:
        for a, b in (("LEFT", "RIGHT"), ("Left", "Right")):
            if a in name:
                return name.replace(a, b)
            if b in name:
                return name.replace(b, a)
        return name

    pos = {j: k for k, j in enumerate(ids)}
    perm = []
    for j in ids:
        m = by_name.get(mirror(names[j]))
        if m is None or m not in pos:
            return None
        perm.append(pos[m])
    return tuple(perm)


def flip_decision(q: Quat, rms: float, mirrored: tuple[Quat, float] | None, estimate_q: Quat | None) -> bool:
    """Tell whether a frame is a front/back flip of the tracker (left/right labels swapped).

    Yes when the mirrored labelling fits better by more than :data:`FLIP_MARGIN` (the evidence of
    the frame alone, decisive on real data), or, when the frame is far from the estimate (more than
    :data:`FLIP_CHECK_ANGLE`) or fits badly (rms above :data:`FLIP_CHECK_RMS`), when the mirrored
    fit is about as good (rms <= max(1.5 rms, rms + 3 cm)) and closer to the estimate (a
    left/right-symmetric pose, where the residuals cannot tell). :func:`fit_frames` applies the
    first test to every frame, :func:`estimate_flip` the second.

    Parameters
    ----------
    q : tuple of 4 float
        The frame's fitted rotation, ``(x, y, z, w)``.
    rms : float
        Its residual RMS, metres.
    mirrored : (tuple of 4 float, float) or None
        The fit with left and right swapped and its RMS (None when it cannot be made).
    estimate_q : tuple of 4 float or None
        The estimate in force (None before the first).

    Returns
    -------
    bool
        True for a flipped frame.
    """
    if mirrored is None:
        return False
    q_m, rms_m = mirrored
    if rms_m + FLIP_MARGIN < rms:
        return True
    if estimate_q is None or not needs_estimate_check(q, rms, estimate_q):
        return False
    return flip_by_estimate(q, rms, q_m, rms_m, estimate_q)


def needs_estimate_check(q: Quat, rms: float, estimate_q: Quat) -> bool:
    """Whether the estimate-based flip test applies.

    The frame is more than :data:`FLIP_CHECK_ANGLE` from the estimate (|<q_est, q>| = cos(angle / 2)) or
    fits worse than :data:`FLIP_CHECK_RMS`.

    Parameters
    ----------
    q : tuple of 4 float
        The frame's fitted rotation.
    rms : float
        Its residual RMS, metres.
    estimate_q : tuple of 4 float
        The estimate in force.

    Returns
    -------
    bool
        Whether to run the test.
    """
    ex, ey, ez, ew = estimate_q
    return rms > FLIP_CHECK_RMS or abs(ex * q[0] + ey * q[1] + ez * q[2] + ew * q[3]) <= _COS_HALF_CHECK


def flip_by_estimate(q: Quat, rms: float, q_m: Quat, rms_m: float, estimate_q: Quat) -> bool:
    """Return the estimate-based part of :func:`flip_decision`.

    The mirrored fit is about as good and closer to the estimate.

    Parameters
    ----------
    q : tuple of 4 float
        The frame's fitted rotation.
    rms : float
        Its residual RMS, metres.
    q_m : tuple of 4 float
        The mirrored fit's rotation.
    rms_m : float
        Its residual RMS.
    estimate_q : tuple of 4 float
        The estimate in force.

    Returns
    -------
    bool
        True for a flipped frame.
    """
    d_direct = angle_of(relative(estimate_q, q))
    return angle_of(relative(estimate_q, q_m)) < d_direct and rms_m <= max(1.5 * rms, rms + 0.03)


# --- the kernels ------------------------------------------------------------------------------------
def _batch_moments(
    moving: np.ndarray, reference: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the centred moments of a stack of frames.

    Centred cross-covariances ``H (T, 3, 3)``, centred sums of squares ``ss (T,)`` and ``1 / n``
    of the valid rows of each frame (the sums over joints as matrix products: numpy's reductions
    over a short middle axis are several times slower).
    """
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


#: From this many frames on, the well-conditioned ones go through the Newton iteration.
_NEWTON_FROM = 64


def _horn_map() -> np.ndarray:
    r"""Return the linear map from :math:`H` (9 entries, row-major) to Horn's :math:`N` (16 entries).

    With :math:`S_{ab} = H_{ab}`, the rows and columns of :math:`N` in the order :math:`(w, x, y, z)`
    (Horn 1987, eq. 30 with the moving points first).
    """
    K = np.zeros((9, 4, 4))
    x, y, z = 0, 1, 2
    diag = {0: (1, 1, 1), 1: (1, -1, -1), 2: (-1, 1, -1), 3: (-1, -1, 1)}
    for k, signs in diag.items():
        for a, sign in zip((x, y, z), signs):
            K[3 * a + a, k, k] = sign
    off = {
        (0, 1): ((1, y, z), (-1, z, y)),
        (0, 2): ((1, z, x), (-1, x, z)),
        (0, 3): ((1, x, y), (-1, y, x)),
        (1, 2): ((1, x, y), (1, y, x)),
        (1, 3): ((1, z, x), (1, x, z)),
        (2, 3): ((1, y, z), (1, z, y)),
    }
    for (r, c), terms in off.items():
        for sign, a, b in terms:
            K[3 * a + b, r, c] = K[3 * a + b, c, r] = sign
    return K.reshape(9, 16)


def _rotation_map() -> np.ndarray:
    r"""Return the linear map from the outer product :math:`q q^\top` (16 entries, xyzw) to :math:`R` (9 entries)."""
    M = np.zeros((4, 4, 3, 3))
    x, y, z, w = 0, 1, 2, 3
    squares = {0: (1, -1, -1), 1: (-1, 1, -1), 2: (-1, -1, 1)}  # R_ii = w^2 + (signs) . (x^2, y^2, z^2)
    for i, signs in squares.items():
        M[w, w, i, i] = 1.0
        for a, sign in zip((x, y, z), signs):
            M[a, a, i, i] = sign
    # R_ij = 2 (q_i q_j -+ w q_k): each product split over both halves of the symmetric outer product
    pairs = {(0, 1): (x, y, z, -1), (1, 0): (x, y, z, 1), (0, 2): (x, z, y, 1), (2, 0): (x, z, y, -1)}
    pairs.update({(1, 2): (y, z, x, -1), (2, 1): (y, z, x, 1)})
    for (i, j), (a, b, k, sign) in pairs.items():
        M[a, b, i, j] = M[b, a, i, j] = 1.0
        M[w, k, i, j] = M[k, w, i, j] = sign
    return M.reshape(16, 9)


_HORN, _ROTATION = _horn_map(), _rotation_map()
#: Horn's eigenvector is ``(w, x, y, z)``: these columns give ``(x, y, z, w)``.
_XYZW = np.array([1, 2, 3, 0])


def quaternion_fits(H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Kabsch rotations of cross-covariances ``H (T, 3, 3)`` as quaternions, in one eigendecomposition.

    Horn's closed form (1987): the unit quaternion of the proper rotation maximising
    :math:`\operatorname{tr}(H R)` is the eigenvector of the largest eigenvalue of the symmetric
    :math:`4\times4` matrix :math:`N(H)`, a linear function of :math:`H`, and that eigenvalue is the
    maximum, :math:`\lambda_1 = \sigma_1 + \sigma_2 + d\sigma_3` (:math:`d = \operatorname{sign}\det H`).
    The eigenvalues are :math:`\sigma_1 + \sigma_2 + d\sigma_3 \ge \sigma_1 - \sigma_2 - d\sigma_3
    \ge -\sigma_1 + \sigma_2 - d\sigma_3 \ge -\sigma_1 - \sigma_2 + d\sigma_3`, so
    :math:`\sigma_1 = (\lambda_1 + \lambda_2)/2` and :math:`\sigma_2 = (\lambda_1 + \lambda_3)/2`
    give the collinearity test without an SVD.

    Parameters
    ----------
    H : ndarray, shape (T, 3, 3)
        Cross-covariances :math:`\sum m_i r_i^\top` (moving, reference).

    Returns
    -------
    quat_xyzw : ndarray, shape (T, 4)
        Unit quaternions ``(x, y, z, w)``, ``w >= 0``.
    trace : ndarray, shape (T,)
        :math:`\lambda_1 = \max_R \operatorname{tr}(H R)`.
    degenerate : ndarray of bool, shape (T,)
        :math:`\sigma_2 \le` :data:`COLLINEAR_TOLERANCE` :math:`\sigma_1` (or no spread at all).
    """
    lam, vec = np.linalg.eigh((H.reshape(-1, 9) @ _HORN).reshape(-1, 4, 4))  # ascending
    q = vec[:, _XYZW, 3]
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    s1 = 0.5 * (lam[:, 3] + lam[:, 2])
    s2 = 0.5 * (lam[:, 3] + lam[:, 1])
    return q, lam[:, 3], ~(s1 > 0) | (s2 <= COLLINEAR_TOLERANCE * s1)


def rotation_matrices(quat_xyzw: np.ndarray) -> np.ndarray:
    """Return the rotation matrices ``(T, 3, 3)`` of unit quaternions ``(T, 4)`` (one matrix product, no check).

    Parameters
    ----------
    quat_xyzw : ndarray, shape (T, 4)
        Unit quaternions.

    Returns
    -------
    ndarray, shape (T, 3, 3)
        As above.
    """
    q = quat_xyzw
    return ((q[:, :, None] * q[:, None, :]).reshape(-1, 16) @ _ROTATION).reshape(-1, 3, 3)


def fit_covariances(
    H: np.ndarray, rotations: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Kabsch rotations of cross-covariances ``H (T, 3, 3)``: quaternions, matrices, traces, degeneracy.

    Every frame by :func:`quaternion_fits`, except, in a stack of at least 64, the well-conditioned
    ones (:math:`\lvert\det H\rvert / \lVert H\rVert_F^3 > 10^{-6}`, which bounds
    :math:`\sigma_3/\sigma_1` from below, and :math:`\det H > 0`): the rotation is then the
    orthogonal polar factor of :math:`H^\top`, found by the scaled Newton iteration
    :math:`X \leftarrow (\gamma X + \gamma^{-1} X^{-\top})/2` on element arrays, faster per frame
    than an eigendecomposition. Both give the one rotation that maximises
    :math:`\operatorname{tr}(H R)`. In such a stack, the frames ``rotations`` leaves out get their
    trace and degeneracy alone, from the singular values (the eigenvalues of :math:`H^\top H`) and
    :math:`d = \operatorname{sign}\det H`, and NaN rotations.

    Parameters
    ----------
    H : ndarray, shape (T, 3, 3)
        Cross-covariances.
    rotations : ndarray of bool, shape (T,), optional
        The frames whose rotation is wanted (default all).

    Returns
    -------
    quat_xyzw : ndarray, shape (T, 4)
        Unit quaternions, ``w >= 0``.
    rotations : ndarray, shape (T, 3, 3)
        The same rotations as matrices.
    trace : ndarray, shape (T,)
        :math:`\sigma_1 + \sigma_2 + d\sigma_3 = \operatorname{tr}(H R)`.
    degenerate : ndarray of bool, shape (T,)
        Coincident or (near-)collinear points.
    """
    T = H.shape[0]
    if T < _NEWTON_FROM:  # a few frames (a live step): one eigendecomposition of them all
        q, trace, degenerate = quaternion_fits(H)
        return q, rotation_matrices(q), trace, degenerate
    q, R = np.full((T, 4), np.nan), np.full((T, 3, 3), np.nan)
    trace, degenerate = np.empty(T), np.zeros(T, dtype=bool)
    wanted = np.arange(T)
    if rotations is not None:
        wanted = np.flatnonzero(rotations)
        alone = np.flatnonzero(~rotations)
        trace[alone], degenerate[alone] = _traces(H[alone])
    Hw = H[wanted]
    fro = np.sqrt(np.einsum("tij,tij->t", Hw, Hw))
    good = wanted[np.linalg.det(Hw) > 1e-6 * fro**3]
    X, ok = _polar_newton(np.ascontiguousarray(H[good].transpose(0, 2, 1)))
    done = good[ok]
    R[done] = X[ok]
    q[done] = quat_xyzw_from_matrix(X[ok])
    trace[done] = np.einsum("tij,tji->t", H[done], X[ok])
    rest = np.setdiff1d(wanted, done, assume_unique=True)
    if rest.size:
        q[rest], trace[rest], degenerate[rest] = quaternion_fits(H[rest])
        R[rest] = rotation_matrices(q[rest])
    return q, R, trace, degenerate


def _traces(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Return :math:`\sigma_1 + \sigma_2 + d\sigma_3` and the degeneracy of ``H (T, 3, 3)``, without a rotation."""
    ev = np.linalg.eigvalsh(np.matmul(H.transpose(0, 2, 1), H))  # ascending: sigma^2
    sig = np.sqrt(np.maximum(ev[:, ::-1], 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):  # a singular H: det 0 (or NaN), sign +1
        d = np.where(np.linalg.det(H) < 0, -1.0, 1.0)
    degenerate = ~(sig[:, 0] > 0) | (sig[:, 1] <= COLLINEAR_TOLERANCE * sig[:, 0])
    return sig[:, 0] + sig[:, 1] + d * sig[:, 2], degenerate


def rotations_from_covariances(H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Kabsch rotations of cross-covariances ``H (T, 3, 3)`` (no validation; :func:`fit_covariances`).

    Parameters
    ----------
    H : ndarray, shape (T, 3, 3)
        Cross-covariances.

    Returns
    -------
    rotations : ndarray, shape (T, 3, 3)
        The proper rotation that maximises :math:`\operatorname{tr}(H R)` (Kabsch 1976; for
        :math:`H = U \Sigma V^\top`, :math:`R = V \operatorname{diag}(1, 1, d) U^\top`).
    degenerate : ndarray of bool, shape (T,)
        Coincident or (near-)collinear points: :math:`\sigma_2 \le` :data:`COLLINEAR_TOLERANCE`
        :math:`\sigma_1` (the rotation about their line is undetermined).
    d : ndarray, shape (T,)
        The reflection sign :math:`\operatorname{sign}\det H` (+1 for a singular one).
    singular_sum : ndarray, shape (T,)
        :math:`\sigma_1 + \sigma_2 + d\sigma_3 = \operatorname{tr}(H R)`.
    """
    _, R, trace, degenerate = fit_covariances(H)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(np.linalg.det(H) < 0, -1.0, 1.0)
    return R, degenerate, d, trace


def kabsch_rotations_batch(
    moving: np.ndarray, reference: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Kabsch rotations for a stack of frames at once (no validation).

    Parameters
    ----------
    moving, reference : ndarray, shape (T, N, 3)
        Points; rows where ``valid`` is False are ignored (their values may be anything).
    valid : ndarray of bool, shape (T, N)
        The rows to fit, per frame.

    Returns
    -------
    rotations : ndarray, shape (T, 3, 3)
        The rotation of each frame (:func:`rotations_from_covariances`).
    degenerate : ndarray of bool, shape (T,)
        Coincident or (near-)collinear points.
    d : ndarray, shape (T,)
        The reflection sign used.
    rms : ndarray, shape (T,)
        Residual RMS with the centroid-optimal translation, without computing it point by point:
        :math:`\mathrm{rms}^2 = (\sum\lVert m_i\rVert^2 + \sum\lVert r_i\rVert^2
        - 2(\sigma_1 + \sigma_2 + d\sigma_3)) / n` of the centred rows (clipped at 0).
    """
    H, ss, inv_n = _batch_moments(moving, reference, valid)
    R, degenerate, d, trace = rotations_from_covariances(H)
    return R, degenerate, d, np.sqrt(np.maximum(ss - 2 * trace, 0.0) * inv_n)


def _polar_newton(X: np.ndarray, iterations: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Return the orthogonal polar factors of 3x3 matrices by scaled Newton iteration.

    Orthogonal polar factors of nonsingular 3x3 matrices (det > 0) by scaled Newton iteration
    (Higham, "Computing the polar decomposition", 1986), on element arrays. Returns the factors and
    a mask of those that converged to an orthonormal matrix.
    """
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


def finite_rows(a: np.ndarray) -> np.ndarray:
    """Tell which points ``(..., 3)`` a fit may use: three numbers within ±:data:`MAX_COORDINATE`.

    NaN (an unknown joint), an infinity or a value beyond the bound (what a damaged recording's
    bytes decode to; its squares would overflow the frame's sums) makes a row missing, in the
    streaming and the batch path alike. Column by column (several times faster than a reduction).

    Parameters
    ----------
    a : ndarray, shape (..., 3)
        Points.

    Returns
    -------
    ndarray of bool, shape (...)
        Whether each point is usable.
    """
    x, y, z = np.abs(a[..., 0]), np.abs(a[..., 1]), np.abs(a[..., 2])
    return (x <= MAX_COORDINATE) & (y <= MAX_COORDINATE) & (z <= MAX_COORDINATE)


def mirrored_fit(moving: np.ndarray, reference: np.ndarray, mirror: np.ndarray) -> tuple[Quat, float] | None:
    """Kabsch fit of one frame's rotation rows with the reference's left/right labels swapped.

    Returns ``(quaternion, rms)`` or None when fewer than 3 mirrored pairs exist or they are
    degenerate. ``moving``, ``reference``: ``(n, 3)`` rows (NaN = missing); ``mirror``: the row
    permutation that swaps left and right.

    Parameters
    ----------
    moving, reference : ndarray, shape (n, 3)
        Rotation rows, NaN where missing.
    mirror : ndarray of int, shape (n,)
        The row permutation that swaps left and right.

    Returns
    -------
    (tuple of 4 float, float) or None
        As above.
    """
    rm = reference[mirror]
    ok = finite_rows(moving) & finite_rows(rm)
    if int(ok.sum()) < 3:
        return None
    R, degenerate, _, rms = kabsch_rotations_batch(moving[None], rm[None], ok[None])
    if degenerate[0]:
        return None
    x, y, z, w = quat_xyzw_from_matrix(R[0]).tolist()
    return (x, y, z, w), float(rms[0])


# --- every frame at once ----------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameFits:
    """Every frame's fit, arrays over the frames ``S``.

    ``skip`` holds the index into :data:`SKIP_REASONS` of each skipped frame, -1 where fitted.
    ``flipped`` marks the frames the mirrored fit alone found flipped (skipped as mirrored);
    ``maybe_flipped`` the fitted frames whose mirrored fit is usable but not decisive on its own
    (the estimate-based test needs the estimate in force: :func:`estimate_flip`).
    """

    rotation: np.ndarray  # (S, 3, 3)
    translation: np.ndarray  # (S, 3)
    quat_xyzw: np.ndarray  # (S, 4)
    rms: np.ndarray  # (S,), NaN where skipped
    n_pairs: np.ndarray  # (S,)
    skip: np.ndarray  # (S,) int8
    flipped: np.ndarray  # (S,) bool
    maybe_flipped: np.ndarray  # (S,) bool
    #: the mirrored fit's rms of the maybe-flipped frames, and its quaternion where it was fitted
    #: with the others (a short stack: all; a long one: those above FLIP_CHECK_RMS); NaN elsewhere
    mirrored_quat_xyzw: np.ndarray  # (S, 4)
    mirrored_rms: np.ndarray  # (S,)
    #: the centroids of the translation rows known in both, reference and moving (what the
    #: association compares with the estimate: :mod:`hdtfusion.association`)
    reference_centre: np.ndarray  # (S, 3)
    moving_centre: np.ndarray  # (S, 3)


#: Every reason a step can be skipped for: the fit's own four, the two of stream pairing, and the
#: two of the association of bodies with the suit (:mod:`hdtfusion.association`).
SKIP_REASONS = (
    SKIP_FEW_PAIRS,
    SKIP_NO_TRANSLATION,
    SKIP_COLLINEAR,
    "no moving skeleton within max_skew",
    "out-of-order reference stamp",
    SKIP_MIRRORED,
    SKIP_AMBIGUOUS,
    SKIP_NOT_THERE,
)


def fit_frames(P: np.ndarray, Q: np.ndarray, n_rotation: int, mirror: np.ndarray | None, skip: np.ndarray) -> FrameFits:
    """Every frame's fit at once (the steps 1-6 of the module's description).

    Parameters
    ----------
    P, Q : ndarray, shape (S, n_rotation + n_translation, 3)
        Reference and moving rows of every frame (NaN = missing).
    n_rotation : int
        The number of rotation rows (the translation rows follow them).
    mirror : ndarray or None
        The left/right permutation of the rotation rows (flip detection), or None.
    skip : ndarray of int8, shape (S,)
        Frames already skipped (an index into :data:`SKIP_REASONS`) or -1; not modified.

    Returns
    -------
    FrameFits
        The fits, with the estimate-free flip test applied.
    """
    n = n_rotation
    code = SKIP_REASONS.index
    skip = skip.copy()
    okp, okq = finite_rows(P), finite_rows(Q)
    ok = okp & okq
    okr, okt = ok[:, :n], ok[:, n:]
    n_pairs = okr.sum(axis=1)
    skip[(skip < 0) & (n_pairs < 3)] = code(SKIP_FEW_PAIRS)
    skip[(skip < 0) & ~okt.any(axis=1)] = code(SKIP_NO_TRANSLATION)
    S = P.shape[0]
    Qr, Pr = Q[:, :n], P[:, :n]
    if mirror is None:
        H, ss, inv_n = _batch_moments(Qr, Pr, okr)
    else:  # the mirrored fit of every frame beside the direct one: one stack, one rotation kernel
        okm = okq[:, :n] & okp[:, :n][:, mirror]
        H, ss, inv_n = _batch_moments(
            np.concatenate([Qr, Qr]), np.concatenate([Pr, np.take(Pr, mirror, axis=1)]), np.concatenate([okr, okm])
        )
    direct = None if mirror is None else np.arange(2 * S) < S  # the mirrored rotations: only where needed
    q_all, R_all, trace, degenerate = fit_covariances(H, direct)
    rms_all = np.sqrt(np.maximum(ss - 2 * trace, 0.0) * inv_n)
    R, q = R_all[:S], q_all[:S]
    skip[(skip < 0) & degenerate[:S]] = code(SKIP_COLLINEAR)
    wt = okt.astype(float)[:, None, :]
    cnt = np.maximum(wt.sum(axis=2), 1.0)
    cpt = np.matmul(wt, np.where(okt[..., None], P[:, n:], 0.0))[:, 0] / cnt
    cqt = np.matmul(wt, np.where(okt[..., None], Q[:, n:], 0.0))[:, 0] / cnt
    t = cpt - np.matmul(R, cqt[:, :, None])[:, :, 0]
    rms = np.where(skip < 0, rms_all[:S], np.nan)
    flipped = np.zeros(S, dtype=bool)
    maybe = np.zeros(S, dtype=bool)
    q_m = np.full((S, 4), np.nan)
    rms_out = np.full(S, np.nan)
    if mirror is not None:
        # flip_decision's first, estimate-free test; the mirrored fits kept for the estimate-based one
        rms_m = rms_all[S:]
        usable = (okm.sum(axis=1) >= 3) & ~degenerate[S:] & (skip < 0)
        alone = usable & (rms_m + FLIP_MARGIN < rms)
        skip[alone] = code(SKIP_MIRRORED)
        flipped[alone] = True
        maybe = usable & ~alone
        # a long stack fitted the mirrored traces alone: the frames that fit badly always get the
        # estimate-based test, so their mirrored rotations now; the others' when the test asks
        ahead = np.flatnonzero(maybe & np.isnan(q_all[S:, 0]) & (rms > FLIP_CHECK_RMS))
        if ahead.size:
            q_all[S + ahead] = quaternion_fits(H[S + ahead])[0]
        q_m[maybe] = q_all[S:][maybe]
        rms_out[maybe] = rms_m[maybe]
    return FrameFits(R, t, q, rms, n_pairs, skip, flipped, maybe, q_m, rms_out, cpt, cqt)


def estimate_flip(
    fits: FrameFits, i: int, q: Quat, rms: float, P: np.ndarray, Q: np.ndarray, mirror: np.ndarray, estimate_q: Quat
) -> bool:
    """Run the estimate-based flip test on one frame of a batch fit.

    The estimate-based flip test (:func:`flip_decision`'s second part) of frame ``i`` of ``fits``,
    fitted as ``q`` with ``rms``, against the estimate in force ``estimate_q``; ``P``, ``Q`` hold the
    frame's rows (``(S, n + n_t, 3)``). Only the frames ``fits.maybe_flipped`` marks can be flipped
    this way; the mirrored rotation is taken from ``fits`` when it was computed with the others
    (always in a short stack, for the frames that fit badly in a long one), else fitted.

    Parameters
    ----------
    fits : FrameFits
        The batch fit.
    i : int
        The frame.
    q : tuple of 4 float
        Its fitted rotation.
    rms : float
        Its residual RMS, metres.
    P, Q : ndarray, shape (S, n + n_t, 3)
        Every frame's reference and moving rows.
    mirror : ndarray of int
        The row permutation that swaps left and right.
    estimate_q : tuple of 4 float
        The estimate in force.

    Returns
    -------
    bool
        True for a flipped frame.
    """
    if not fits.maybe_flipped[i] or not needs_estimate_check(q, rms, estimate_q):
        return False
    x, y, z, w = fits.mirrored_quat_xyzw[i].tolist()
    mirrored: tuple[Quat, float] | None = ((x, y, z, w), float(fits.mirrored_rms[i]))
    if x != x:  # not fitted with the others: only needed here
        n = mirror.shape[0]
        mirrored = mirrored_fit(Q[i, :n], P[i, :n], mirror)
    return mirrored is not None and flip_by_estimate(q, rms, mirrored[0], mirrored[1], estimate_q)


# --- one frame at a time (streaming) ------------------------------------------------------------------
class FrameFit(NamedTuple):
    """One frame's fit (streaming).

    ``skipped`` is None or the reason the frame gives no transform (then ``quat_xyzw`` and
    ``translation`` are None, and ``rms`` may be NaN). ``quat_xyzw`` (``w >= 0``) and
    ``translation`` are Python floats; ``flipped`` says the frame was taken for a left/right flip.
    """

    skipped: str | None
    n_pairs: int
    rms: float
    quat_xyzw: tuple[float, float, float, float] | None = None
    translation: tuple[float, float, float] | None = None
    flipped: bool = False


_NOT_SKIPPED = np.full(1, -1, dtype=np.int8)


class FrameFitter:
    """The per-frame fit of one joint mapping.

    ``n_rotation`` rotation rows then ``n_translation`` translation rows, with flip detection when
    ``mirror`` (the left/right row permutation of the rotation rows) is given. A frame is
    :func:`fit_frames` of a batch of one, then :func:`estimate_flip` against the estimate in force.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> Q = rng.normal(size=(5, 3))
    >>> P = Q @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T + [1.0, 2.0, 3.0]  # 90 deg about z
    >>> fit = FrameFitter(4, 1).fit(P, Q)
    >>> fit.skipped, fit.n_pairs, np.round(fit.translation, 9).tolist()
    (None, 4, [1.0, 2.0, 3.0])
    """

    def __init__(self, n_rotation: int, n_translation: int, mirror: np.ndarray | None = None) -> None:
        self.n_rotation, self.n_translation = int(n_rotation), int(n_translation)
        #: The left/right permutation of the rotation rows (None: no flip detection).
        self.mirror = None if mirror is None else np.asarray(mirror, dtype=np.int64)

    def fit(self, P: np.ndarray, Q: np.ndarray, estimate_q: Quat | None = None) -> FrameFit:
        """Fit one frame.

        Fit one frame: ``P`` reference rows and ``Q`` moving rows, ``(n_rotation + n_translation, 3)``
        (NaN = missing). ``estimate_q``: the current estimate's quaternion, for the flip test.

        Parameters
        ----------
        P : ndarray, shape (n_rotation + n_translation, 3)
            Reference rows.
        Q : ndarray, shape (n_rotation + n_translation, 3)
            Moving rows.
        estimate_q : tuple of 4 float, optional
            The estimate in force.

        Returns
        -------
        FrameFit
            The fit, or why the frame was skipped.
        """
        P1, Q1 = P[None], Q[None]
        fits = fit_frames(P1, Q1, self.n_rotation, self.mirror, _NOT_SKIPPED)
        n_pairs, rms, code = int(fits.n_pairs[0]), float(fits.rms[0]), int(fits.skip[0])
        if code >= 0:
            return FrameFit(SKIP_REASONS[code], n_pairs, rms, flipped=bool(fits.flipped[0]))
        x, y, z, w = fits.quat_xyzw[0].tolist()
        q = (x, y, z, w)
        if (
            self.mirror is not None
            and estimate_q is not None
            and estimate_flip(fits, 0, q, rms, P1, Q1, self.mirror, estimate_q)
        ):
            return FrameFit(SKIP_MIRRORED, n_pairs, rms, flipped=True)
        tx, ty, tz = fits.translation[0].tolist()
        return FrameFit(None, n_pairs, rms, q, (tx, ty, tz))


class JointRows:
    """The rows of a skeleton that hold the configured joint ids.

    The rows of a skeleton that hold the configured joint ids, cached per id layout (most
    streams send the same ids every frame).

    Parameters
    ----------
    ids : array_like of int
        The joint ids wanted, in row order.
    """

    def __init__(self, ids: Iterable[int]) -> None:
        self.ids = np.asarray(list(ids), dtype=np.int64)
        self._cache: dict[bytes, tuple[np.ndarray, bool]] = {}

    def index(self, skeleton: Skeleton) -> tuple[np.ndarray, bool]:
        """Row of each wanted id in ``skeleton`` (-1 where absent) and whether all are present.

        Parameters
        ----------
        skeleton : Skeleton
            Any skeleton.

        Returns
        -------
        rows : ndarray of int
            The row of each wanted id, -1 where absent.
        complete : bool
            Whether every wanted id is present.
        """
        key = skeleton.ids.tobytes()
        hit = self._cache.get(key)
        if hit is None:
            idx = skeleton.index_of(self.ids)
            hit = (idx, bool(idx.min() >= 0))
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = hit
        return hit

    def points(self, skeleton: Skeleton) -> np.ndarray:
        """Positions ``(len(ids), 3)``, NaN rows for ids the skeleton lacks.

        Parameters
        ----------
        skeleton : Skeleton
            Any skeleton.

        Returns
        -------
        ndarray, shape (len(ids), 3)
            As above.
        """
        idx, complete = self.index(skeleton)
        return skeleton.positions[idx] if complete else skeleton.position_of(self.ids)

    def confidences(self, skeleton: Skeleton) -> np.ndarray | None:
        """Confidences of the wanted joints (-inf for ids the skeleton lacks), None without any.

        Parameters
        ----------
        skeleton : Skeleton
            Any skeleton.

        Returns
        -------
        ndarray, shape (len(ids),), or None
            As above.
        """
        if skeleton.confidences is None:
            return None
        idx, complete = self.index(skeleton)
        c = skeleton.confidences
        if complete:
            return c[idx]
        out = np.full(idx.shape, -np.inf)
        has = idx >= 0
        out[has] = c[idx[has]]
        return out

    def confident_points(self, skeleton: Skeleton, min_confidence: float | None) -> np.ndarray:
        """:meth:`points` with the rows below ``min_confidence`` set to NaN (when confidences exist).

        Parameters
        ----------
        skeleton : Skeleton
            Any skeleton.
        min_confidence : float or None
            The lowest confidence kept (None: keep all).

        Returns
        -------
        ndarray, shape (len(ids), 3)
            As above.
        """
        P = self.points(skeleton)
        if min_confidence is None or skeleton.confidences is None:
            return P
        conf = self.confidences(skeleton)
        if conf is None:
            return P
        low = conf < min_confidence
        return np.where(low[:, None], np.nan, P) if low.any() else P
