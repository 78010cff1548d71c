r"""The static transform between two body trackers, from the person both see.

Two markerless trackers (two cameras of one cell) report the same joints of the same person, each
in its own frame. Where both see the person, every pair of frames gives a rigid fit
:math:`T_{ab}` (Kabsch on every joint both know, the translation from their centroids:
:func:`hdtfusion.fit.fit_frames`, the aligner's own per-frame fit), and the cluster buffer
(:class:`~hdtfusion.ClusterBuffer` with equal weights and no expiry: the transform is static)
keeps the fits that agree and averages them with the iterative least-squares mean. The largest
cluster's mean is the calibration.

Its uncertainty is the standard error of the mean over one-second blocks (fits within a second
are not independent): the translations and the rotation angles of the block means about the
estimate, :math:`s/\sqrt{n_{blocks}}`. :func:`static_transform` refuses a calibration whose
overlap (the seconds with fits) is shorter than ``min_overlap_s``, or whose fits disagree (the
largest cluster holds less than ``min_agreement`` of them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import check_positive
from .cluster import ClusterBuffer
from .errors import InputError
from .fit import JointRows, fit_frames
from .pairing import interpolate_moving_batch
from .rotations import matrix_from_quat_xyzw, rotation_angle
from .skeleton import Skeleton, skeleton_stream
from .transform import Transform

__all__ = ["StaticCalibration", "static_transform"]


@dataclass(frozen=True)
class StaticCalibration:
    """What :func:`static_transform` found.

    Attributes
    ----------
    transform : Transform
        ``T_reference_moving``: the moving tracker's frame seen from the reference tracker's.
    frames : int
        The frame pairs fitted.
    inliers : int
        The fits in the largest cluster (the ones averaged).
    overlap_s : float
        Seconds with a fit (one-second blocks that hold one).
    rms_m : float
        Median residual of the averaged fits, metres.
    translation_se_m, rotation_se_deg : float
        Standard errors of the mean over one-second blocks.
    """

    transform: Transform
    frames: int
    inliers: int
    overlap_s: float
    rms_m: float
    translation_se_m: float
    rotation_se_deg: float


def static_transform(
    reference_frames: Any,
    moving_frames: Any,
    *,
    max_skew: float = 0.02,
    min_overlap_s: float = 10.0,
    min_agreement: float = 0.6,
    min_confidence: float | None = None,
) -> StaticCalibration:
    """Return the static transform between two trackers that see the same person (see the module).

    Parameters
    ----------
    reference_frames, moving_frames : sequence of Skeleton
        The two trackers' skeletons of the one person (None entries skipped), in increasing
        stamps, of the same joint system.
    max_skew : float
        Seconds: a moving frame is interpolated at each reference stamp from samples at most this
        far away (else the frame pair is left out).
    min_overlap_s : float
        Seconds with fits below which the calibration is refused.
    min_agreement : float
        The share of the fits the largest cluster must hold, in (0, 1].
    min_confidence : float, optional
        Joints either tracker gives a confidence below this are left out of that frame's fit (for
        the Azure Kinect, 2 keeps the joints it measured and drops those it predicted).

    Returns
    -------
    StaticCalibration
        The transform and how well it is known.

    Raises
    ------
    InputError
        Frames of different systems, too short an overlap, or fits that disagree.
    """
    max_skew = check_positive(max_skew, "max_skew")
    min_overlap_s = check_positive(min_overlap_s, "min_overlap_s")
    min_agreement = check_positive(min_agreement, "min_agreement")
    if min_agreement > 1.0:
        raise InputError(f"Expected `min_agreement` in (0, 1], got {min_agreement!r}.")
    refs = skeleton_stream(reference_frames, "reference_frames")
    movs = skeleton_stream(moving_frames, "moving_frames")
    if not refs or not movs:
        raise InputError("Both trackers need frames: got none for one of them.")
    ids = np.intersect1d(_ids(refs), _ids(movs))
    if ids.size < 3:
        raise InputError(f"The trackers share {ids.size} joint ids; at least 3 are needed.")
    rows = JointRows(np.concatenate([ids, ids]))  # every joint for the rotation, their centroid for t
    rs = np.array([s.stamp for s in refs])
    ms = np.array([s.stamp for s in movs])
    if np.any(np.diff(rs) <= 0) or np.any(np.diff(ms) <= 0):
        raise InputError("Expected each tracker's stamps to increase.")
    if min_confidence is not None:
        min_confidence = float(min_confidence)
    P = np.stack([rows.confident_points(s, min_confidence) for s in refs])
    mp = np.stack([rows.confident_points(s, min_confidence) for s in movs])
    Q, _, none = interpolate_moving_batch(ms, mp, rs, max_skew)
    fits = fit_frames(P, Q, ids.size, None, np.where(none, 3, -1).astype(np.int8))
    ok = np.flatnonzero(fits.skip < 0)
    blocks = np.unique(np.floor(rs[ok] - rs[0])) if ok.size else np.empty(0)
    if blocks.size < min_overlap_s:
        raise InputError(
            f"The trackers saw the person together for {blocks.size} s with fits (min_overlap_s = {min_overlap_s:g})."
        )
    buf = ClusterBuffer(1.0, time_threshold=0.0, clustering_threshold=0.5, max_translation=0.5, max_rotation=0.5)
    members = _cluster(buf, fits, ok, rs)
    inliers = ok[members]
    if inliers.size < min_agreement * ok.size:
        raise InputError(
            f"The fits disagree: the largest cluster holds {inliers.size:,} of {ok.size:,} "
            f"({100 * inliers.size / ok.size:.0f} %, min_agreement = {100 * min_agreement:.0f} %)."
        )
    est = buf.mean
    assert est is not None  # (there are fits)
    t_se, r_se = _block_errors(est, fits, inliers, rs)
    return StaticCalibration(
        transform=est,
        frames=int(ok.size),
        inliers=int(inliers.size),
        overlap_s=float(blocks.size),
        rms_m=float(np.median(fits.rms[inliers])),
        translation_se_m=t_se,
        rotation_se_deg=r_se,
    )


def _ids(frames: list[Skeleton]) -> np.ndarray:
    systems = {s.system for s in frames if s.system is not None}
    if len(systems) > 1:
        raise InputError(f"Expected one joint system in a tracker's frames, got {sorted(systems)}.")
    return np.unique(np.concatenate([s.ids for s in frames]))


def _cluster(buf: ClusterBuffer, fits: Any, ok: np.ndarray, rs: np.ndarray) -> np.ndarray:
    """Push every fit; return the mask (over ``ok``) of those within the threshold of the final mean."""
    q, t = fits.quat_xyzw[ok], fits.translation[ok]
    for qi, ti, stamp in zip(q.tolist(), t.tolist(), rs[ok].tolist()):
        buf.push_quat(tuple(qi), tuple(ti), stamp)
    mean = buf.mean
    assert mean is not None
    R = matrix_from_quat_xyzw(q)
    d_t = np.linalg.norm(t - mean.translation, axis=1) / buf.max_translation
    d_r = rotation_angle(R, np.broadcast_to(mean.rotation, R.shape)) / buf.max_rotation
    return np.maximum(d_t, d_r) < buf.clustering_threshold


def _block_errors(est: Transform, fits: Any, inliers: np.ndarray, rs: np.ndarray) -> tuple[float, float]:
    """Return the standard errors of the mean over one-second blocks: translation (m), rotation (degrees)."""
    block = np.floor(rs[inliers] - rs[0]).astype(np.int64)
    keys, index = np.unique(block, return_inverse=True)
    if keys.size < 2:
        return math.nan, math.nan
    t = np.zeros((keys.size, 3))
    np.add.at(t, index, fits.translation[inliers])
    t /= np.bincount(index)[:, None]
    # the rotations' block means: the projection of the mean matrix of each block
    M = np.zeros((keys.size, 3, 3))
    np.add.at(M, index, fits.rotation[inliers])
    u, _, vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    R = u @ vt
    n = math.sqrt(keys.size)
    dt = np.linalg.norm(t - est.translation, axis=1)
    dr = np.degrees(rotation_angle(R, np.broadcast_to(est.rotation, R.shape)))
    return float(np.sqrt(np.mean(dt**2)) / n), float(np.sqrt(np.mean(dr**2)) / n)
