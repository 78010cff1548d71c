r"""The streaming skeleton aligner: per-frame Kabsch, the cluster buffer, and stream pairing.

For each pair of skeletons (reference = markerless, moving = inertial) the aligner

1. takes the configured rotation pairs whose joints are finite in both (and confident enough),
2. finds the rotation :math:`R` by Kabsch on them (SPEC §3) and the translation
   :math:`t = c_{ref} - R\,c_{mov}` from the centroids of the translation joints,
3. pushes :math:`T_{ref,mov} = (R, t)` into a :class:`~hdtfusion.ClusterBuffer` with the
   reference skeleton's stamp, whose output is the current estimate.

A frame that cannot be aligned is not an error: the step is returned with a ``skipped`` reason and
the estimate holds.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ._so3 import angle_of, quat_from_rows, relative
from .cluster import ClusterBuffer
from .config import AlignerConfig
from .errors import DegenerateAlignmentError, InputError
from .joints import JOINT_SETS
from .kabsch import _residual_rms, _rotation_from_covariance
from .skeleton import Skeleton
from .transform import Transform

__all__ = [
    "SKIP_REASONS",
    "AlignmentStep",
    "SkeletonAligner",
    "flip_decision",
    "mirror_permutation",
    "mirrored_fit",
    "needs_estimate_check",
]

#: The reasons a step can be skipped for (the ``skipped`` field holds one of these).
SKIP_REASONS = (
    "too few rotation pairs",
    "no translation pair",
    "collinear rotation joints",
    "no moving skeleton within max_skew",
    "out-of-order reference stamp",
    "mirrored reference skeleton",
)
(SKIP_FEW_PAIRS, SKIP_NO_TRANSLATION, SKIP_COLLINEAR, SKIP_NO_MOVING, SKIP_OUT_OF_ORDER, SKIP_MIRRORED) = SKIP_REASONS

#: With flip detection, a frame is examined when its rotation is this far from the estimate (rad).
FLIP_CHECK_ANGLE = math.radians(60.0)
_COS_HALF_CHECK = math.cos(FLIP_CHECK_ANGLE / 2)
#: ... or when its residual is above this (m): a flipped frame seen on one side only (the other
#: side occluded) fits badly at a moderate angle instead of well at ~180 degrees.
FLIP_CHECK_RMS = 0.06
#: A frame whose mirrored labelling fits better by more than this (m) is flipped, estimate or not.
FLIP_MARGIN = 0.005


@dataclasses.dataclass(frozen=True, slots=True)
class AlignmentStep:
    """The outcome of aligning one reference skeleton.

    Attributes
    ----------
    stamp : float
        The reference skeleton's stamp (seconds); the cluster buffer's clock.
    frame_transform : Transform or None
        This frame's own ``T_ref_mov`` (None when skipped).
    transform : Transform or None
        The buffer's estimate ``T_ref_mov`` after this step (holds through skipped steps).
    skipped : str or None
        Why the frame was not pushed (one of :data:`SKIP_REASONS`), or None.
    rms : float
        Kabsch residual RMS of the rotation pairs in metres (NaN when not computed).
    n_rotation_pairs : int
        Rotation pairs used (finite in both skeletons).
    n_clusters : int
        Clusters in the buffer after this step.
    flipped : bool
        Flip detection found this reference skeleton mirrored (front/back) and rejected it.
    skew : float
        Seconds between the reference stamp and the nearest moving sample used (0 for ``latest``).
    """

    stamp: float
    frame_transform: Transform | None
    transform: Transform | None
    skipped: str | None
    rms: float
    n_rotation_pairs: int
    n_clusters: int
    flipped: bool = False
    skew: float = 0.0


def mirror_permutation(system: str, ids: tuple[int, ...]) -> tuple[int, ...] | None:
    """Positions ``k`` such that ``ids[k]`` is the left/right mirror of ``ids[i]``; None if the id set
    is not closed under mirroring or the system is unknown."""
    names = JOINT_SETS.get(system)
    if names is None:
        return None
    by_name = {n: i for i, n in names.items()}

    def mirror(name: str) -> str:
        swaps = (("LEFT", "RIGHT"), ("Left", "Right"))
        for a, b in swaps:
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


class SkeletonAligner:
    """Estimates ``T_ref_mov`` (reference ← moving) from a stream of skeleton pairs.

    Parameters
    ----------
    config : AlignerConfig, optional
        Defaults to :meth:`AlignerConfig` ``()`` (lab mapping, nearest pairing).
    on_step : callable, optional
        Called with every :class:`AlignmentStep` the streaming methods produce (one push can
        resolve several pending reference skeletons; the push returns only the last).

    Examples
    --------
    >>> import numpy as np, hdtfusion as hf
    >>> rng = np.random.default_rng(1)
    >>> mov = hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), stamp=0.0, frame_id="xsens")
    >>> T = hf.Transform.from_quaternion([0, 0, np.sin(0.2), np.cos(0.2)], [1.0, 2.0, 0.0])
    >>> ref_pos = np.full((32, 3), np.nan)
    >>> cfg = hf.AlignerConfig()
    >>> ref_pos[list(cfg.rotation_ids["kinect"])] = T.apply(mov.position_of(cfg.rotation_ids["xsens"]))
    >>> ref = hf.Skeleton(np.arange(32), ref_pos, stamp=0.0, frame_id="camera")
    >>> step = hf.SkeletonAligner(cfg).align_pair(ref, mov)
    >>> step.transform.allclose(T), step.n_rotation_pairs
    (True, 13)
    """

    def __init__(self, config: AlignerConfig | None = None, on_step: Callable[[AlignmentStep], Any] | None = None):
        if config is None:
            config = AlignerConfig()
        if not isinstance(config, AlignerConfig):
            raise InputError(f"Expected an hdtfusion.AlignerConfig, got {type(config).__name__}.")
        self.config = config
        self.on_step = on_step
        self.buffer = ClusterBuffer(
            config.weight,
            time_threshold=config.time_threshold,
            clustering_threshold=config.clustering_threshold,
            max_translation=config.max_translation,
            max_rotation=config.max_rotation,
        )
        ref, mov = config.reference, config.moving
        self._n_rot = len(config.rotation_ids[ref])
        self._ref_ids = np.array(config.rotation_ids[ref] + config.translation_ids[ref], dtype=np.int64)
        self._mov_ids = np.array(config.rotation_ids[mov] + config.translation_ids[mov], dtype=np.int64)
        n_tr = len(config.translation_ids[ref])
        # rows: centroid of the rotation joints, centroid of the translation joints
        self._sel = np.zeros((2, self._n_rot + n_tr))
        self._sel[0, : self._n_rot] = 1.0 / self._n_rot
        self._sel[1, self._n_rot :] = 1.0 / n_tr
        self._index_cache: dict[tuple[int, bytes], tuple[np.ndarray, bool]] = {}
        self._mirror = None
        if config.detect_flips:
            perm = mirror_permutation(ref, tuple(config.rotation_ids[ref]))
            self._mirror = None if perm is None else np.array(perm)
        self._latest_ref: Skeleton | None = None
        self._latest_mov: Skeleton | None = None
        self._mov_stamps: deque[float] = deque(maxlen=256)
        self._mov_points: deque[np.ndarray] = deque(maxlen=256)
        self._pending: deque[Skeleton] = deque()
        self._last_ref_stamp = -math.inf
        self.counters: Counter[str] = Counter()
        self.last_step: AlignmentStep | None = None

    # --- state ----------------------------------------------------------------------------------
    @property
    def transform(self) -> Transform | None:
        """The current estimate ``T_ref_mov`` (the buffer's mean), or None before any aligned frame."""
        return self.buffer.mean

    # --- gathering ------------------------------------------------------------------------------
    def _index(self, skel: Skeleton, ids: np.ndarray, which: int) -> tuple[np.ndarray, bool]:
        """Row of each configured id in ``skel`` (-1 if absent) and whether all are present,
        cached per id layout."""
        key = (which, skel.ids.tobytes())
        hit = self._index_cache.get(key)
        if hit is None:
            idx = skel.index_of(ids)
            hit = (idx, bool(idx.min() >= 0))
            if len(self._index_cache) > 64:
                self._index_cache.clear()
            self._index_cache[key] = hit
        return hit

    def _gather(self, skel: Skeleton, ids: np.ndarray, which: int) -> np.ndarray:
        idx, complete = self._index(skel, ids, which)
        if complete:
            return skel.positions[idx]
        return skel.position_of(ids)

    def _reference_points(self, ref: Skeleton) -> np.ndarray:
        idx, complete = self._index(ref, self._ref_ids, 0)
        P = ref.positions[idx] if complete else ref.position_of(self._ref_ids)
        mc = self.config.min_confidence
        if mc is not None and ref.confidences is not None:
            conf = (
                ref.confidences[idx] if complete else np.where(idx >= 0, ref.confidences[np.maximum(idx, 0)], -np.inf)
            )
            low = conf < mc
            if low.any():
                P = np.where(low[:, None], np.nan, P)
        return P

    # --- one pair -------------------------------------------------------------------------------
    def align_pair(self, reference: Skeleton, moving: Skeleton) -> AlignmentStep:
        """Align one reference skeleton with one moving skeleton and push the result.

        The buffer's clock is ``reference.stamp``. Returns the step (skipped with a reason when the
        frame cannot be aligned; never raises for a bad frame).
        """
        if not isinstance(reference, Skeleton) or not isinstance(moving, Skeleton):
            raise InputError(
                f"Expected two hdtfusion.Skeleton, got {type(reference).__name__} and {type(moving).__name__}."
            )
        return self._step(reference.stamp, self._reference_points(reference), self._gather(moving, self._mov_ids, 1))

    def _step(self, stamp: float, P: np.ndarray, Q: np.ndarray, skew: float = 0.0) -> AlignmentStep:
        n = self._n_rot
        # Centroids of the rotation rows and of the translation rows in one product each; a NaN
        # anywhere shows up in them, which sends the frame to the (rarer) masked path.
        CP = self._sel @ P
        CQ = self._sel @ Q
        cp, cpt = CP.tolist()
        cq, cqt = CQ.tolist()
        if math.isnan(sum(cp) + sum(cpt) + sum(cq) + sum(cqt)):
            rowsum = P.sum(axis=1) + Q.sum(axis=1)  # NaN where either row has a NaN coordinate
            ok = rowsum == rowsum
            okr = ok[:n]
            n_pairs = int(np.count_nonzero(okr))
            if n_pairs < 3:
                return self._skip(stamp, SKIP_FEW_PAIRS, n_pairs, skew)
            okt = ok[n:]
            k_t = int(np.count_nonzero(okt))
            if k_t == 0:
                return self._skip(stamp, SKIP_NO_TRANSLATION, n_pairs, skew)
            m, r = Q[:n][okr], P[:n][okr]
            mc = m - m.sum(axis=0) * (1.0 / n_pairs)
            rc = r - r.sum(axis=0) * (1.0 / n_pairs)
            if k_t == 1 and okt.size == 1:  # the usual single translation joint (the pelvis)
                cqt, cpt = Q[n].tolist(), P[n].tolist()
            elif k_t == okt.size:
                cqt = (Q[n:].sum(axis=0) * (1.0 / k_t)).tolist()
                cpt = (P[n:].sum(axis=0) * (1.0 / k_t)).tolist()
            else:
                cqt = (Q[n:][okt].sum(axis=0) * (1.0 / k_t)).tolist()
                cpt = (P[n:][okt].sum(axis=0) * (1.0 / k_t)).tolist()
        else:
            n_pairs = n
            mc = Q[:n] - CQ[0]
            rc = P[:n] - CP[0]
        try:
            R, sigma, d = _rotation_from_covariance(mc.T @ rc)
        except DegenerateAlignmentError:
            return self._skip(stamp, SKIP_COLLINEAR, n_pairs, skew)
        ss = float(np.vdot(mc, mc) + np.vdot(rc, rc))
        rms = _residual_rms(ss, sigma, d, n_pairs)
        rows = R.tolist()
        q = quat_from_rows(rows)
        buf = self.buffer
        if self._mirror is not None and flip_decision(
            q, rms, self._mirrored(mc, rc, ss, n_pairs, Q, P), buf._clusters[0]._q if buf._clusters else None
        ):
            return self._skip(stamp, SKIP_MIRRORED, n_pairs, skew, rms=rms, flipped=True)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
        x, y, z = cqt
        t = [
            cpt[0] - (r00 * x + r01 * y + r02 * z),
            cpt[1] - (r10 * x + r11 * y + r12 * z),
            cpt[2] - (r20 * x + r21 * y + r22 * z),
        ]
        buf._push_q(q, t, stamp)
        clusters = buf._clusters
        best = clusters[0]
        step = AlignmentStep(
            stamp,
            Transform._lazy(R, q, t),
            Transform._lazy(None, best._q, best._t),
            None,
            rms,
            n_pairs,
            len(clusters),
            False,
            skew,
        )
        self.last_step = step
        return step

    def _mirrored(self, mc, rc, ss: float, n_pairs: int, Q: np.ndarray, P: np.ndarray):
        """The mirrored fit of this frame. With every rotation row valid the mirrored labelling uses
        the same rows: the centred rows, their sums of squares and the centroids are shared, and only
        the cross-covariance and its SVD are new."""
        n = self._n_rot
        if n_pairs != n:
            return mirrored_fit(Q[:n], P[:n], self._mirror)
        try:
            Rm, sm, dm = _rotation_from_covariance(mc.T @ rc[self._mirror])
        except DegenerateAlignmentError:
            return None
        return quat_from_rows(Rm.tolist()), _residual_rms(ss, sm, dm, n)

    def _skip(self, stamp, reason, n_pairs, skew, rms=math.nan, flipped=False) -> AlignmentStep:
        self.counters[reason] += 1
        buf = self.buffer
        step = AlignmentStep(stamp, None, buf.mean, reason, rms, n_pairs, len(buf._clusters), flipped, skew)
        self.last_step = step
        return step

    # --- streaming ------------------------------------------------------------------------------
    def _emit(self, step: AlignmentStep | None) -> AlignmentStep | None:
        if step is not None and self.on_step is not None:
            self.on_step(step)
        return step

    def push_reference(self, skeleton: Skeleton) -> AlignmentStep | None:
        """Accept a reference (markerless) skeleton; returns the step it completes, if any."""
        if not isinstance(skeleton, Skeleton):
            raise InputError(f"Expected an hdtfusion.Skeleton, got {type(skeleton).__name__}.")
        if skeleton.stamp <= self._last_ref_stamp:
            self.counters["out_of_order_reference"] += 1
            return self._emit(self._skip(skeleton.stamp, SKIP_OUT_OF_ORDER, 0, 0.0))
        self._last_ref_stamp = skeleton.stamp
        if self.config.pairing == "latest":
            self._latest_ref = skeleton
            return self._emit(self._pair_latest())
        out = None
        # A pending reference older than max_skew before this one cannot get a later moving sample
        # any more (streams are merged by stamp): resolve it with what exists.
        horizon = skeleton.stamp - self.config.max_skew
        while self._pending and self._pending[0].stamp < horizon:
            out = self._emit(self._resolve(self._pending.popleft()))
        if self._mov_stamps and self._mov_stamps[-1] >= skeleton.stamp:
            out = self._emit(self._resolve(skeleton))
        else:
            self._pending.append(skeleton)
        return out

    def push_moving(self, skeleton: Skeleton) -> AlignmentStep | None:
        """Accept a moving (inertial) skeleton; returns the step it completes, if any."""
        if not isinstance(skeleton, Skeleton):
            raise InputError(f"Expected an hdtfusion.Skeleton, got {type(skeleton).__name__}.")
        if self.config.pairing == "latest":
            self._latest_mov = skeleton
            return self._emit(self._pair_latest())
        if self._mov_stamps and skeleton.stamp <= self._mov_stamps[-1]:
            self.counters["out_of_order_moving"] += 1
            return None
        self._mov_stamps.append(skeleton.stamp)
        self._mov_points.append(self._gather(skeleton, self._mov_ids, 1))
        out = None
        while self._pending and self._pending[0].stamp <= skeleton.stamp:
            out = self._emit(self._resolve(self._pending.popleft()))
        return out

    def flush(self) -> AlignmentStep | None:
        """Resolve every pending reference skeleton with the moving samples received (end of stream)."""
        out = None
        while self._pending:
            out = self._emit(self._resolve(self._pending.popleft()))
        return out

    def _pair_latest(self) -> AlignmentStep | None:
        if self._latest_ref is None or self._latest_mov is None:
            return None
        ref, mov = self._latest_ref, self._latest_mov
        self._latest_ref = self._latest_mov = None
        return self.align_pair(ref, mov)

    def _resolve(self, ref: Skeleton) -> AlignmentStep:
        stamps = self._mov_stamps
        t = ref.stamp
        Q, skew = interpolate_moving(stamps, self._mov_points, t, self.config.max_skew)
        if Q is None:
            return self._skip(t, SKIP_NO_MOVING, 0, skew)
        return self._step(t, self._reference_points(ref), Q, skew)


def mirrored_fit(moving: np.ndarray, reference: np.ndarray, mirror: np.ndarray):
    """Kabsch fit of the rotation rows with the reference's left/right labels swapped.

    Returns ``(quaternion, rms)`` or None when fewer than 3 mirrored pairs exist or they are
    degenerate. ``moving``, ``reference``: ``(n, 3)`` rows (NaN = missing); ``mirror``: the row
    permutation that swaps left and right.
    """
    rm = reference[mirror]
    ok = ~(np.isnan(moving).any(axis=1) | np.isnan(rm).any(axis=1))
    k = int(ok.sum())
    if k < 3:
        return None
    m, r = moving[ok], rm[ok]
    mc = m - m.sum(axis=0) / k
    rc = r - r.sum(axis=0) / k
    try:
        Rm, sm, dm = _rotation_from_covariance(mc.T @ rc)
    except DegenerateAlignmentError:
        return None
    return quat_from_rows(Rm.tolist()), _residual_rms(float(np.vdot(mc, mc) + np.vdot(rc, rc)), sm, dm, k)


def flip_decision(q, rms: float, mirrored, estimate_q) -> bool:
    """Is this frame a front/back flip of the tracker (left/right labels swapped)?

    Yes when the mirrored labelling fits better by more than :data:`FLIP_MARGIN` (the evidence of
    the frame alone, decisive on real data), or, when the frame is far from the estimate (more than
    :data:`FLIP_CHECK_ANGLE`) or fits badly (rms above :data:`FLIP_CHECK_RMS`), when the mirrored
    fit is about as good (rms <= max(1.5 rms, rms + 3 cm)) and closer to the estimate (a
    left/right-symmetric pose, where the residuals cannot tell).
    """
    if mirrored is None:
        return False
    q_m, rms_m = mirrored
    if rms_m + FLIP_MARGIN < rms:
        return True
    if estimate_q is None or not needs_estimate_check(q, rms, estimate_q):
        return False
    return flip_by_estimate(q, rms, q_m, rms_m, estimate_q)


def needs_estimate_check(q, rms: float, estimate_q) -> bool:
    """Whether the estimate-based flip test applies: the frame is more than
    :data:`FLIP_CHECK_ANGLE` from the estimate (|<q_est, q>| = cos(angle / 2)) or fits worse than
    :data:`FLIP_CHECK_RMS`."""
    ex, ey, ez, ew = estimate_q
    return rms > FLIP_CHECK_RMS or abs(ex * q[0] + ey * q[1] + ez * q[2] + ew * q[3]) <= _COS_HALF_CHECK


def flip_by_estimate(q, rms: float, q_m, rms_m: float, estimate_q) -> bool:
    """The estimate-based part of :func:`flip_decision`: the mirrored fit is about as good and
    closer to the estimate."""
    d_direct = angle_of(relative(estimate_q, q))
    return angle_of(relative(estimate_q, q_m)) < d_direct and rms_m <= max(1.5 * rms, rms + 0.03)


def interpolate_moving(stamps, points, t: float, max_skew: float) -> tuple[np.ndarray | None, float]:
    """Moving points at time ``t`` from time-sorted samples.

    Interpolates linearly between the two samples that bracket ``t`` when both are within
    ``max_skew``; otherwise takes the nearer sample if it is within ``max_skew``; otherwise None.
    Returns ``(points or None, skew)`` where skew is the distance in time to the nearer sample.
    """
    k = bisect.bisect_left(stamps, t)  # stamps[k-1] < t <= stamps[k]
    n = len(stamps)
    if k < n and stamps[k] == t:
        return points[k], 0.0
    before = t - stamps[k - 1] if k > 0 else math.inf
    after = stamps[k] - t if k < n else math.inf
    skew = min(before, after)
    if before <= max_skew and after <= max_skew:
        a = before / (before + after)
        return points[k - 1] + a * (points[k] - points[k - 1]), skew
    if skew <= max_skew:
        return (points[k - 1] if before <= after else points[k]), skew
    return None, skew
