r"""The streaming skeleton aligner: the per-frame fit, the cluster buffer, and stream pairing.

For each pair of skeletons (reference = markerless, moving = inertial) the aligner

1. takes the configured rotation pairs whose joints are finite in both (and confident enough),
2. finds the rotation :math:`R` by Kabsch on them (docs/method.md, section 1) and the translation
   :math:`t = c_{ref} - R\,c_{mov}` from the centroids of the translation joints
   (:class:`hdtfusion.fit.FrameFitter`),
3. pushes :math:`T_{ref,mov} = (R, t)` into a :class:`~hdtfusion.ClusterBuffer` with the
   reference skeleton's stamp, whose output is the current estimate.

Streams are paired in time as :mod:`hdtfusion.pairing` describes. A frame that cannot be aligned
is not an error: the step is returned with a ``skipped`` reason and the estimate holds.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .association import Gate, fit_columns, pick, trusted
from .cluster import ClusterBuffer
from .config import AlignerConfig
from .errors import InputError
from .fit import (
    FLIP_CHECK_ANGLE,
    FLIP_CHECK_RMS,
    FLIP_MARGIN,
    SKIP_REASONS,
    FrameFitter,
    JointRows,
    fit_frames,
    flip_decision,
    mirror_permutation,
    mirrored_fit,
    needs_estimate_check,
)
from .pairing import interpolate_moving
from .skeleton import Skeleton
from .transform import Transform

__all__ = [
    "FLIP_CHECK_ANGLE",
    "FLIP_CHECK_RMS",
    "FLIP_MARGIN",
    "MOVING_HISTORY",
    "SKIP_REASONS",
    "AlignmentStep",
    "SkeletonAligner",
    "flip_decision",
    "frame_set",
    "mirror_permutation",
    "mirrored_fit",
    "needs_estimate_check",
]

(SKIP_FEW_PAIRS, SKIP_NO_TRANSLATION, SKIP_COLLINEAR, SKIP_NO_MOVING, SKIP_OUT_OF_ORDER, SKIP_MIRRORED, *_) = (
    SKIP_REASONS
)

#: Moving samples the ``"nearest"`` pairing keeps for interpolation (the newest ones). At 60 Hz
#: that is about 4 s, far more than a pending reference skeleton can wait (``max_skew`` behind the
#: newest reference), so it never changes a result; it bounds the memory of a long session.
MOVING_HISTORY = 256

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


class AlignmentStep:
    """The outcome of aligning one reference skeleton (an immutable value).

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
    body : int
        Which body of the frame set entered the fit (its index among the bodies given at that
        stamp), -1 when none did (:mod:`hdtfusion.association`). Default: 0 for an aligned step,
        -1 for a skipped one.
    n_bodies : int
        The bodies seen at that stamp (default 1).

    Notes
    -----
    The streaming aligner makes one step per frame; it keeps the two transforms as quaternion and
    translation floats and builds the :class:`Transform` objects when they are first read.
    """

    __slots__ = (
        "_body",
        "_est",
        "_est_qt",
        "_flipped",
        "_frame",
        "_frame_qt",
        "_n_bodies",
        "_n_clusters",
        "_n_pairs",
        "_rms",
        "_skew",
        "_skipped",
        "_stamp",
    )

    def __init__(
        self,
        stamp: float,
        frame_transform: Transform | None,
        transform: Transform | None,
        skipped: str | None,
        rms: float,
        n_rotation_pairs: int,
        n_clusters: int,
        flipped: bool = False,
        skew: float = 0.0,
        body: int | None = None,
        n_bodies: int = 1,
    ) -> None:
        self._stamp, self._frame, self._est, self._skipped = stamp, frame_transform, transform, skipped
        self._rms, self._n_pairs, self._n_clusters, self._flipped, self._skew = (
            rms,
            n_rotation_pairs,
            n_clusters,
            flipped,
            skew,
        )
        self._body = (0 if skipped is None else -1) if body is None else int(body)
        self._n_bodies = int(n_bodies)
        self._frame_qt: tuple[Quat, Vec3] | None = None
        self._est_qt: tuple[Quat, Vec3] | None = None

    @classmethod
    def _of_push(
        cls,
        stamp: float,
        frame_qt: tuple[Quat, Vec3],
        estimate_qt: tuple[Quat, Vec3] | None,
        rms: float,
        n_pairs: int,
        n_clusters: int,
        skew: float,
        body: int = 0,
        n_bodies: int = 1,
    ) -> AlignmentStep:
        """Return an aligned step from the frame's and the estimate's floats.

        An aligned step from the quaternion and translation floats of the frame and the estimate
        (the streaming hot path: the Transform objects are made when first read).
        """
        obj = cls.__new__(cls)
        obj._stamp, obj._frame, obj._est, obj._skipped = stamp, None, None, None
        obj._rms, obj._n_pairs, obj._n_clusters, obj._flipped, obj._skew = rms, n_pairs, n_clusters, False, skew
        obj._frame_qt, obj._est_qt = frame_qt, estimate_qt
        obj._body, obj._n_bodies = body, n_bodies
        return obj

    @property
    def stamp(self) -> float:
        """Stamp of the reference frame (seconds)."""
        return self._stamp

    @property
    def frame_transform(self) -> Transform | None:
        """The frame's own fit ``T_reference_moving``, None when the frame was skipped."""
        if self._frame is None and self._frame_qt is not None:
            self._frame = Transform.from_quaternion(*self._frame_qt, check=False)
        return self._frame

    @property
    def transform(self) -> Transform | None:
        """The buffer's estimate after this step, None before the first."""
        if self._est is None and self._est_qt is not None:
            self._est = Transform.from_quaternion(*self._est_qt, check=False)
        return self._est

    @property
    def skipped(self) -> str | None:
        """Why the frame was skipped (one of :data:`SKIP_REASONS`), None when it was aligned."""
        return self._skipped

    @property
    def rms(self) -> float:
        """RMS residual of the frame's fit (m), NaN when skipped before the fit."""
        return self._rms

    @property
    def n_rotation_pairs(self) -> int:
        """Rotation pairs with both joints known."""
        return self._n_pairs

    @property
    def n_clusters(self) -> int:
        """Clusters in the buffer after this step."""
        return self._n_clusters

    @property
    def flipped(self) -> bool:
        """Whether the reference skeleton was found mirrored (left and right swapped)."""
        return self._flipped

    @property
    def skew(self) -> float:
        """Stamp difference to the paired moving skeleton (seconds)."""
        return self._skew

    @property
    def body(self) -> int:
        """The index of the body taken among those seen at the stamp, -1 when none was."""
        return self._body

    @property
    def n_bodies(self) -> int:
        """The bodies seen at the stamp."""
        return self._n_bodies

    def _fields(self) -> tuple:
        return (
            self.stamp,
            self.frame_transform,
            self.transform,
            self.skipped,
            self.rms,
            self.n_rotation_pairs,
            self.n_clusters,
            self.flipped,
            self.skew,
            self.body,
            self.n_bodies,
        )

    def __eq__(self, other: object) -> bool:
        """Compare every field."""
        if not isinstance(other, AlignmentStep):
            return NotImplemented
        return self._fields() == other._fields()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        """Show the fields."""
        names = (
            "stamp",
            "frame_transform",
            "transform",
            "skipped",
            "rms",
            "n_rotation_pairs",
            "n_clusters",
            "flipped",
            "skew",
            "body",
            "n_bodies",
        )
        return "AlignmentStep(" + ", ".join(f"{k}={v!r}" for k, v in zip(names, self._fields())) + ")"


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
        mirror = None
        if config.detect_flips:
            perm = mirror_permutation(ref, tuple(config.rotation_ids[ref]))
            mirror = None if perm is None else np.array(perm)
        #: The per-frame fit of this configuration's joint mapping.
        self.fitter = FrameFitter(len(config.rotation_ids[ref]), len(config.translation_ids[ref]), mirror)
        #: The reference and moving rows the fit uses, in its order.
        self.reference_rows = JointRows([*config.rotation_ids[ref], *config.translation_ids[ref]])
        self.moving_rows = JointRows([*config.rotation_ids[mov], *config.translation_ids[mov]])
        self._latest_ref: tuple[Skeleton, ...] | None = None
        self._latest_mov: Skeleton | None = None
        self._mov_stamps: deque[float] = deque(maxlen=MOVING_HISTORY)
        self._mov_points: deque[np.ndarray] = deque(maxlen=MOVING_HISTORY)
        self._pending: deque[tuple[Skeleton, ...]] = deque()
        self._last_ref_stamp = -math.inf
        #: The association's gate and its state (:class:`hdtfusion.association.Gate`).
        self.gate = Gate(config.body_gate, config.body_gate_rate)
        self.counters: Counter[str] = Counter()
        self.last_step: AlignmentStep | None = None

    # --- state ----------------------------------------------------------------------------------
    @property
    def transform(self) -> Transform | None:
        """The current estimate ``T_ref_mov`` (the buffer's mean), or None before any aligned frame."""
        return self.buffer.mean

    # --- one pair -------------------------------------------------------------------------------
    def reference_points(self, reference: Skeleton) -> np.ndarray:
        """Return the rows of ``reference`` the fit uses (NaN where missing or below ``min_confidence``).

        Parameters
        ----------
        reference : Skeleton
            A reference (markerless) skeleton.

        Returns
        -------
        ndarray, shape (n_rotation + n_translation, 3)
            Its configured joints, in the configuration's order.
        """
        return self.reference_rows.confident_points(reference, self.config.min_confidence)

    def align_pair(self, reference: Skeleton | Sequence[Skeleton], moving: Skeleton) -> AlignmentStep:
        """Align one reference frame with one moving skeleton and push the result.

        The buffer's clock is the reference stamp. ``reference`` is one skeleton or every body
        seen at that stamp; the body whose pose and place match the suit enters the fit
        (:mod:`hdtfusion.association`). Returns the step (skipped with a reason when the frame
        cannot be aligned; never raises for a bad frame).

        Parameters
        ----------
        reference : Skeleton or sequence of Skeleton
            The reference (markerless) skeleton, or the bodies seen at one stamp.
        moving : Skeleton
            The moving (inertial) skeleton paired with it.

        Returns
        -------
        AlignmentStep
            The step.
        """
        bodies = frame_set(reference)
        if not isinstance(moving, Skeleton):
            raise InputError(f"Expected `moving` to be an hdtfusion.Skeleton, got {type(moving).__name__}.")
        return self._step(bodies[0].stamp, self._points(bodies), self.moving_rows.points(moving))

    def _points(self, bodies: tuple[Skeleton, ...]) -> np.ndarray:
        """Return the fit's rows of every body, ``(B, k, 3)``."""
        if len(bodies) == 1:
            return self.reference_points(bodies[0])[None]
        return np.stack([self.reference_points(b) for b in bodies])

    def _step(self, stamp: float, P: np.ndarray, Q: np.ndarray, skew: float = 0.0) -> AlignmentStep:
        """Fit the bodies ``P (B, k, 3)`` to the suit's rows ``Q (k, 3)``, take one, push it."""
        fits, Qb, skip, flipped, cols = self._fit_set(P, Q)
        width, margin = self.gate.width, self.config.body_margin
        est = self.buffer.estimate
        sure = trusted(self.buffer)
        k, code = pick(
            fits,
            0,
            P.shape[0],
            cols,
            P,
            Qb,
            self.fitter.mirror,
            est,
            width,
            margin,
            skip,
            flipped,
            sure,
            self.config.body_residual,
        )
        return self._commit(stamp, fits, cols, flipped, k, code, skew)

    def _fit_set(self, P: np.ndarray, Q: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, list]:
        """Fit every body of a frame set to the suit: the fits, the suit's rows per body, skip, flip, columns."""
        B = P.shape[0]
        Qb = Q[None] if B == 1 else np.broadcast_to(Q, P.shape)
        fits = fit_frames(P, Qb, self.fitter.n_rotation, self.fitter.mirror, np.full(B, -1, dtype=np.int8))
        return fits, Qb, fits.skip.copy(), fits.flipped.copy(), fit_columns(fits)

    def _commit(
        self, stamp: float, fits: Any, cols: list, flipped: np.ndarray, k: int, code: int, skew: float
    ) -> AlignmentStep:
        """Push row ``k`` of a fitted frame set (``code < 0``), or skip the step with its reason."""
        buf = self.buffer
        B = len(cols[0])
        self.gate.update(stamp, code)
        if code >= 0:  # k: the row the skipped step reports
            rms_k = cols[7][k]
            return self._skip(stamp, SKIP_REASONS[code], int(fits.n_pairs[k]), skew, rms_k, bool(flipped[k]), B)
        q = (cols[0][k], cols[1][k], cols[2][k], cols[3][k])
        t = (cols[4][k], cols[5][k], cols[6][k])
        buf.push_quat(q, t, stamp)
        step = AlignmentStep._of_push(
            stamp, (q, t), buf.estimate, cols[7][k], int(fits.n_pairs[k]), len(buf), skew, k, B
        )
        self.last_step = step
        return step

    def _skip(
        self,
        stamp: float,
        reason: str,
        n_pairs: int,
        skew: float,
        rms: float = math.nan,
        flipped: bool = False,
        n_bodies: int = 1,
    ) -> AlignmentStep:
        self.counters[reason] += 1
        buf = self.buffer
        step = AlignmentStep(stamp, None, buf.mean, reason, rms, n_pairs, len(buf), flipped, skew, -1, n_bodies)
        self.last_step = step
        return step

    # --- streaming ------------------------------------------------------------------------------
    def _emit(self, step: AlignmentStep | None) -> AlignmentStep | None:
        if step is not None and self.on_step is not None:
            self.on_step(step)
        return step

    def push_reference(self, skeleton: Skeleton | Sequence[Skeleton]) -> AlignmentStep | None:
        """Accept a reference (markerless) frame; returns the step it completes, if any.

        Parameters
        ----------
        skeleton : Skeleton or sequence of Skeleton
            A reference (markerless) skeleton, or every body the tracker saw at one stamp (one
            call per stamp: a second call with the same stamp is out of order).

        Returns
        -------
        AlignmentStep or None
            The step it completes (with ``pairing="nearest"``, once a moving sample after it has come).
        """
        bodies = frame_set(skeleton)
        stamp = bodies[0].stamp
        if stamp <= self._last_ref_stamp:  # counted once, under its skip reason
            return self._emit(self._skip(stamp, SKIP_OUT_OF_ORDER, 0, 0.0, n_bodies=len(bodies)))
        self._last_ref_stamp = stamp
        if self.config.pairing == "latest":
            self._latest_ref = bodies
            return self._emit(self._pair_latest())
        out = None
        # A pending reference older than max_skew before this one cannot get a later moving sample
        # any more (streams are merged by stamp): resolve it with what exists.
        horizon = stamp - self.config.max_skew
        while self._pending and self._pending[0][0].stamp < horizon:
            out = self._emit(self._resolve(self._pending.popleft()))
        if self._mov_stamps and self._mov_stamps[-1] >= stamp:
            out = self._emit(self._resolve(bodies))
        else:
            self._pending.append(bodies)
        return out

    def push_moving(self, skeleton: Skeleton) -> AlignmentStep | None:
        """Accept a moving (inertial) skeleton; returns the step it completes, if any.

        Parameters
        ----------
        skeleton : Skeleton
            A moving (inertial) skeleton.

        Returns
        -------
        AlignmentStep or None
            The last step it completes (every one goes to ``on_step``).
        """
        if not isinstance(skeleton, Skeleton):
            raise InputError(f"Expected an hdtfusion.Skeleton, got {type(skeleton).__name__}.")
        if self.config.pairing == "latest":
            self._latest_mov = skeleton
            return self._emit(self._pair_latest())
        if self._mov_stamps and skeleton.stamp <= self._mov_stamps[-1]:
            self.counters["out_of_order_moving"] += 1
            return None
        self._mov_stamps.append(skeleton.stamp)
        self._mov_points.append(self.moving_rows.points(skeleton))
        out = None
        while self._pending and self._pending[0][0].stamp <= skeleton.stamp:
            out = self._emit(self._resolve(self._pending.popleft()))
        return out

    def flush(self) -> AlignmentStep | None:
        """Resolve every pending reference skeleton with the moving samples received (end of stream).

        Returns
        -------
        AlignmentStep or None
            The last step resolved (every one goes to ``on_step``).
        """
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

    def _resolve(self, bodies: tuple[Skeleton, ...]) -> AlignmentStep:
        t = bodies[0].stamp
        Q, skew = interpolate_moving(self._mov_stamps, self._mov_points, t, self.config.max_skew)
        if Q is None:
            return self._skip(t, SKIP_NO_MOVING, 0, skew, n_bodies=len(bodies))
        return self._step(t, self._points(bodies), Q, skew)


def frame_set(reference: Any) -> tuple[Skeleton, ...]:
    """Return a reference frame as the tuple of its bodies (one skeleton, or several of one stamp).

    Parameters
    ----------
    reference : Skeleton or sequence of Skeleton
        One skeleton, or the bodies seen at one stamp.

    Returns
    -------
    tuple of Skeleton
        The bodies, at least one.
    """
    if isinstance(reference, Skeleton):
        return (reference,)
    if not isinstance(reference, Sequence) or isinstance(reference, str) or not reference:
        raise InputError(
            f"Expected an hdtfusion.Skeleton or a non-empty sequence of them, got {type(reference).__name__}."
        )
    bodies = tuple(reference)
    for b in bodies:
        if not isinstance(b, Skeleton):
            raise InputError(f"Expected every body to be an hdtfusion.Skeleton, got {type(b).__name__}.")
    if any(b.stamp != bodies[0].stamp for b in bodies):
        raise InputError(f"The bodies of one frame must share a stamp, got {sorted({b.stamp for b in bodies})}.")
    return bodies
