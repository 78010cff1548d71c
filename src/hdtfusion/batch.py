r"""Batch alignment of a whole recording: vectorised per-frame Kabsch, lean sequential clustering.

:func:`align_sequence` gives the same result as streaming the recording through
:class:`~hdtfusion.SkeletonAligner` (in stamp order): pairing, skip reasons, per-frame transforms
and buffer means agree to floating-point precision. It is much faster, because every frame's
Kabsch fit is computed at once and only the cluster buffer's short recursion runs per step.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import as_float_array
from .aligner import SKIP_REASONS, AlignmentStep, SkeletonAligner
from .association import fit_columns, pick, trusted
from .config import AlignerConfig
from .drift import DriftEstimate, estimate_drift
from .errors import InputError
from .fit import JointRows, fit_frames
from .joints import joint_ids
from .pairing import increasing, interpolate_moving_batch, pair_latest_batch
from .rotations import matrix_from_quat_xyzw
from .series import SkeletonSeries
from .skeleton import Skeleton, skeleton_stream
from .transform import Transform

__all__ = ["SequenceAlignment", "SequenceState", "align_sequence"]

_DEFAULT_IDS = {s: joint_ids(s) for s in ("kinect", "xsens")}


@dataclass
class SequenceAlignment:
    """Per-step results of :func:`align_sequence` (one step per reference frame).

    Attributes
    ----------
    stamps : (S,) seconds, the reference stamps
    frame_rotation, frame_translation : (S, 3, 3), (S, 3)
        Each frame's own ``T_ref_mov`` (NaN where skipped).
    rotation, translation, quat_xyzw : (S, 3, 3), (S, 3), (S, 4)
        The buffer's estimate after each step (NaN before the first aligned frame).
    skip_code : (S,) int8, -1 for an aligned step, else an index into :data:`SKIP_REASONS`
    rms : (S,) metres (NaN where not computed)
    n_rotation_pairs, n_clusters : (S,) int
    flipped : (S,) bool
    skew : (S,) seconds
    body : (S,) int
        Which body of the step's frame set entered the fit (its index among the rows of that
        stamp), -1 where none did (:mod:`hdtfusion.association`).
    n_bodies : (S,) int
        The bodies seen at each step's stamp.
    reference_frame, moving_frame : str or None
        The skeletons' frame ids when :func:`align_sequence` was given skeletons (None for arrays).
    """

    stamps: np.ndarray
    frame_rotation: np.ndarray
    frame_translation: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    quat_xyzw: np.ndarray
    skip_code: np.ndarray
    rms: np.ndarray
    n_rotation_pairs: np.ndarray
    n_clusters: np.ndarray
    flipped: np.ndarray
    skew: np.ndarray
    body: np.ndarray
    n_bodies: np.ndarray
    reference_frame: str | None = None
    moving_frame: str | None = None

    def __len__(self) -> int:
        """Return the number of steps."""
        return int(self.stamps.shape[0])

    def __repr__(self) -> str:
        """Summarise the alignment."""
        n_ok = int((self.skip_code < 0).sum())
        span = float(self.stamps[-1] - self.stamps[0]) if len(self) else 0.0
        skipped = ", ".join(f"{k}: {v:,}" for k, v in self.skip_counts().items()) or "none"
        frames = f", {self.reference_frame} <- {self.moving_frame}" if self.reference_frame else ""
        return (
            f"SequenceAlignment({len(self):,} steps over {span:.1f} s, {n_ok:,} aligned, "
            f"{int(self.flipped.sum()):,} flipped, skipped: {skipped}{frames})"
        )

    @property
    def start(self) -> float:
        """The first step's stamp (seconds; NaN for an empty result)."""
        return float(self.stamps[0]) if len(self) else math.nan

    @property
    def elapsed(self) -> np.ndarray:
        """Each step's time from the first step, seconds (``stamps - start``)."""
        return self.stamps - self.start if len(self) else self.stamps.copy()

    @property
    def aligned(self) -> np.ndarray:
        """(S,) bool: the steps whose frame was fitted and pushed (not skipped)."""
        return self.skip_code < 0

    def in_frame(
        self, frame_tree: Any, root: str, *, reference_frame: str | None = None, moving_frame: str | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Return the estimate of every step as ``T_root_movroot``.

        The moving skeleton's root frame (the drifting inertial frame) seen from ``root`` (for example
        ``world``).

        .. math:: T_{root,movroot} = T_{root,ref}\; T_{ref,mov}[k]\; T_{movroot,mov}^{-1}

        with :math:`T_{root,ref}` looked up in ``frame_tree`` (a :class:`~hdtfusion.FrameTree`
        holding the static calibrations, such as ``world -> depth_camera_link``) and
        :math:`T_{movroot,mov}` the moving skeleton's frame relative to its own root (identity
        when the tree does not know it).

        Parameters
        ----------
        frame_tree : FrameTree
        root : str
            The frame to express the estimate in; it must be connected to the reference frame.
        reference_frame, moving_frame : str, optional
            The skeletons' frame ids (default: those recorded by :func:`align_sequence`).

        Returns
        -------
        rotation : ndarray, shape (S, 3, 3)
        translation : ndarray, shape (S, 3)
            NaN before the first estimate.
        """
        from .frames import FrameTree

        if not isinstance(frame_tree, FrameTree):
            raise InputError(f"Expected a hdtfusion.FrameTree, got {type(frame_tree).__name__}.")
        ref = reference_frame or self.reference_frame
        mov = moving_frame or self.moving_frame
        if not ref:
            raise InputError("The reference frame is not known (the result came from arrays): pass reference_frame=.")
        T_root_ref = frame_tree.lookup(str(root), ref)
        T_mov_movroot = frame_tree.to_root(mov)[1].inverse() if mov else Transform.identity()
        Ra, ta = T_root_ref.rotation, T_root_ref.translation
        Rb, tb = T_mov_movroot.rotation, T_mov_movroot.translation
        R = Ra @ self.rotation @ Rb
        t = (self.rotation @ tb) @ Ra.T + self.translation @ Ra.T + ta
        return R, t

    @property
    def skipped(self) -> list[str | None]:
        """The skip reason of each step (None where aligned)."""
        return [None if c < 0 else SKIP_REASONS[c] for c in self.skip_code.tolist()]

    def drift(self, **options: Any) -> DriftEstimate:
        """Fit robust drift rates to the estimate over the aligned steps.

        Robust drift rates of the estimate over the aligned steps
        (:func:`hdtfusion.drift.estimate_drift`; ``options`` are passed on).

        Parameters
        ----------
        **options : Any
            Passed on to :func:`hdtfusion.drift.estimate_drift`.

        Returns
        -------
        DriftEstimate
            The rates and the series they were fitted to.
        """
        ok = self.skip_code < 0
        return estimate_drift(self.stamps[ok], self.rotation[ok], self.translation[ok], **options)

    def skip_counts(self) -> dict[str, int]:
        """How many steps were skipped, by reason.

        Returns
        -------
        dict of str to int
            Skip reason -> number of steps, for the reasons that occur.
        """
        codes, counts = np.unique(self.skip_code[self.skip_code >= 0], return_counts=True)
        return {SKIP_REASONS[c]: int(n) for c, n in zip(codes, counts)}

    def step(self, i: int) -> AlignmentStep:
        """Step ``i`` as an :class:`~hdtfusion.AlignmentStep`.

        Parameters
        ----------
        i : int
            The step's index.

        Returns
        -------
        AlignmentStep
            The step as the streaming aligner would have given it.
        """

        def tf(R: np.ndarray, t: np.ndarray) -> Transform | None:
            return None if np.isnan(t[0]) else Transform(np.array(R), np.array(t), check=False)

        code = int(self.skip_code[i])
        return AlignmentStep(
            float(self.stamps[i]),
            tf(self.frame_rotation[i], self.frame_translation[i]),
            tf(self.rotation[i], self.translation[i]),
            None if code < 0 else SKIP_REASONS[code],
            float(self.rms[i]),
            int(self.n_rotation_pairs[i]),
            int(self.n_clusters[i]),
            bool(self.flipped[i]),
            float(self.skew[i]),
            int(self.body[i]),
            int(self.n_bodies[i]),
        )

    @classmethod
    def from_steps(
        cls, steps: Sequence[AlignmentStep], reference_frame: str | None = None, moving_frame: str | None = None
    ) -> SequenceAlignment:
        """Gather streaming steps into one result (the inverse of :meth:`step`).

        Parameters
        ----------
        steps : sequence of AlignmentStep
            The steps, in order (for example those a :class:`~hdtfusion.CellAligner` gave one suit).
        reference_frame, moving_frame : str, optional
            The frames the transforms map between.

        Returns
        -------
        SequenceAlignment
            One row per step.
        """
        if isinstance(steps, AlignmentStep) or not isinstance(steps, Sequence):
            raise InputError(f"Expected a sequence of hdtfusion.AlignmentStep, got {type(steps).__name__}.")
        bad = next((i for i, s in enumerate(steps) if not isinstance(s, AlignmentStep)), None)
        if bad is not None:
            raise InputError(
                f"Expected steps[{bad}] to be an hdtfusion.AlignmentStep, got {type(steps[bad]).__name__}."
            )
        S = len(steps)

        def poses(which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            q, t = np.full((S, 4), np.nan), np.full((S, 3), np.nan)
            for i, s in enumerate(steps):
                tf = getattr(s, which)
                if tf is not None:
                    q[i], t[i] = tf.quat_xyzw, tf.translation
            R = np.full((S, 3, 3), np.nan)
            has = ~np.isnan(q[:, 0])
            R[has] = matrix_from_quat_xyzw(q[has])
            return R, t, q

        fR, ft, _ = poses("frame_transform")
        R, t, q = poses("transform")
        codes = [-1 if s.skipped is None else SKIP_REASONS.index(s.skipped) for s in steps]

        def column(name: str, dtype: Any) -> np.ndarray:
            return np.array([getattr(s, name) for s in steps], dtype=dtype).reshape(S)

        return cls(
            stamps=column("stamp", np.float64), frame_rotation=fR, frame_translation=ft, rotation=R,
            translation=t, quat_xyzw=q, skip_code=np.array(codes, dtype=np.int8).reshape(S),
            rms=column("rms", np.float64), n_rotation_pairs=column("n_rotation_pairs", np.int64),
            n_clusters=column("n_clusters", np.int64), flipped=column("flipped", bool),
            skew=column("skew", np.float64), body=column("body", np.int64), n_bodies=column("n_bodies", np.int64),
            reference_frame=reference_frame, moving_frame=moving_frame,
        )  # fmt: skip

    def transform_at(self, times: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the estimate in force at each time (the last step at or before it; causal).

        Returns ``(rotation (K, 3, 3), translation (K, 3))``, NaN before the first estimate.

        Parameters
        ----------
        times : array_like, shape (K,)
            Seconds.

        Returns
        -------
        rotation : ndarray, shape (K, 3, 3)
            The estimate's rotation in force at each time, NaN before the first.
        translation : ndarray, shape (K, 3)
            Its translation, metres.
        """
        times = np.asarray(times, dtype=np.float64)
        k = np.searchsorted(self.stamps, times, side="right") - 1
        R = np.full(times.shape + (3, 3), np.nan)
        t = np.full(times.shape + (3,), np.nan)
        ok = k >= 0
        R[ok] = self.rotation[k[ok]]
        t[ok] = self.translation[k[ok]]
        return R, t


def _frames_to_arrays(
    frames: Any, stamps: Any, ids: Any, conf: Any, system: str, want_ids: np.ndarray, name: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Gather the configured joints: returns (stamps (F,), points (F, k, 3), confidences (F, k) | None)."""
    if isinstance(frames, SkeletonSeries):  # its own stamps, ids and confidences
        if stamps is not None or ids is not None or conf is not None:
            raise InputError(f"`{name}` is a SkeletonSeries: it has its stamps, ids and confidences; pass none.")
        has_conf = bool(np.isfinite(frames.confidence).any())
        return _array_frames(frames.positions, frames.stamps, frames.ids, frames.confidence if has_conf else None,
                             system, want_ids, name)  # fmt: skip
    if isinstance(frames, np.ndarray) or (not isinstance(frames, Sequence | list) and hasattr(frames, "shape")):
        return _array_frames(frames, stamps, ids, conf, system, want_ids, name)
    skels = skeleton_stream(frames, name)
    rows = JointRows(want_ids)
    st = np.array([s.stamp for s in skels], dtype=np.float64)
    pts = np.stack([rows.points(s) for s in skels]) if skels else np.empty((0, want_ids.size, 3))
    c = None
    if any(s.confidences is not None for s in skels):
        c = np.full((len(skels), want_ids.size), np.inf)
        for k, s in enumerate(skels):
            conf = rows.confidences(s)
            if conf is not None:
                c[k] = conf
    return st, pts, c


def _array_frames(
    frames: Any, stamps: Any, ids: Any, conf: Any, system: str, want_ids: np.ndarray, name: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`_frames_to_arrays` of an array ``(T, N, 3)`` with its stamps and column ids."""
    arr = as_float_array(frames, name)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise InputError(f"Expected `{name}` to have shape (T, N, 3), got {arr.shape}.")
    if stamps is None:
        raise InputError(f"`{name}` is an array: pass its stamps too ({name.split('_')[0]}_stamps=...).")
    st = as_float_array(stamps, f"{name} stamps")
    if st.shape != (arr.shape[0],):
        raise InputError(f"Expected {arr.shape[0]} stamps for `{name}`, got shape {st.shape}.")
    if ids is None:
        ids = _DEFAULT_IDS.get(system)
        if ids is None or ids.size != arr.shape[1]:
            raise InputError(f"`{name}` is an array: pass the joint ids of its {arr.shape[1]} columns.")
    col = {int(j): k for k, j in enumerate(np.asarray(ids).tolist())}
    sel = np.array([col.get(int(j), -1) for j in want_ids])
    if (sel >= 0).all():
        pts = np.take(arr, sel, axis=1)  # several times faster than arr[:, sel]
    else:
        pts = np.full((arr.shape[0], want_ids.size, 3), np.nan)
        pts[:, sel >= 0] = arr[:, sel[sel >= 0]]
    c = None
    if conf is not None:
        ca = as_float_array(conf, f"{name} confidences")
        c = np.full((arr.shape[0], want_ids.size), -np.inf)
        c[:, sel >= 0] = ca[:, sel[sel >= 0]]
    return st, pts, c


class SequenceState:
    """What :func:`align_sequence` leaves for its next call when a recording is aligned in windows.

    The cluster buffer and the flip test's state (a :class:`~hdtfusion.SkeletonAligner`) and the
    latest reference stamp. Consecutive windows (the reference frames of each in turn; the moving
    frames that increase strictly, with those within ``max_skew`` of the window's reference
    frames) then give the steps of the whole recording aligned at once.

    Parameters
    ----------
    config : AlignerConfig
        The aligner's configuration (``pairing`` other than ``"latest"``, which pairs across the
        two streams' interleaving and is aligned whole).
    """

    def __init__(self, config: AlignerConfig) -> None:
        if not isinstance(config, AlignerConfig):
            raise InputError(f"Expected an hdtfusion.AlignerConfig, got {type(config).__name__}.")
        if config.pairing == "latest":
            raise InputError('pairing="latest" pairs by arrival: align such a recording in one call.')
        self.config = config
        self.aligner = SkeletonAligner(config)
        #: The latest reference stamp of the windows so far (a later frame not after it is out of order).
        self.last_reference_stamp = -math.inf


def align_sequence(
    reference_frames: Any,
    moving_frames: Any,
    config: AlignerConfig | None = None,
    *,
    reference_stamps: Any = None,
    moving_stamps: Any = None,
    reference_ids: Any = None,
    moving_ids: Any = None,
    reference_confidences: Any = None,
    state: SequenceState | None = None,
) -> SequenceAlignment:
    """Align a whole recording at once (or one window of it after another, with ``state``).

    Parameters
    ----------
    reference_frames, moving_frames : sequence of Skeleton (None entries are skipped), SkeletonSeries,
        or array ``(T, N, 3)`` with ``*_stamps`` (seconds) and ``*_ids`` (default: all joints of
        the system in id order). A :class:`~hdtfusion.SkeletonSeries` brings its own stamps, ids
        and confidences (NaN confidences: none). Consecutive reference frames with the same stamp are the bodies the
        tracker saw at that stamp: one step is made of them, with the body that is the suit's
        operator (:mod:`hdtfusion.association`); give them to the streaming aligner in one
        ``push_reference`` call to get the same steps. A joint with NaN, an infinity or a value beyond ±1e100 counts as
        missing (:func:`~hdtfusion.fit.finite_rows`), as a damaged recording's may decode.
    config : AlignerConfig, optional
        Pairing, mapping and buffer parameters (default ``AlignerConfig()``).
    reference_stamps, moving_stamps : array (T,), optional
        The stamps (seconds) of array frames.
    reference_ids, moving_ids : array (N,), optional
        The joint ids of array frames' columns.
    reference_confidences : array (T, N), optional
        Joint confidences of an array reference stream (used with ``config.min_confidence``).
    state : SequenceState, optional
        Carried from the previous window to the next (its ``config`` is used); see
        :class:`SequenceState`.

    Returns
    -------
    SequenceAlignment
        One step per reference frame, equal (to 1e-9) to streaming the two streams in stamp order
        through :class:`~hdtfusion.SkeletonAligner`.
    """
    if state is not None and not isinstance(state, SequenceState):
        raise InputError(f"Expected `state` to be an hdtfusion.batch.SequenceState, got {type(state).__name__}.")
    cfg = state.config if state is not None else config or AlignerConfig()
    if not isinstance(cfg, AlignerConfig):
        raise InputError(f"Expected an hdtfusion.AlignerConfig, got {type(cfg).__name__}.")
    ref_sys, mov_sys = cfg.reference, cfg.moving
    n = len(cfg.rotation_ids[ref_sys])
    want_r = np.array([*cfg.rotation_ids[ref_sys], *cfg.translation_ids[ref_sys]])
    want_m = np.array([*cfg.rotation_ids[mov_sys], *cfg.translation_ids[mov_sys]])
    rs, rp, rc = _frames_to_arrays(
        reference_frames, reference_stamps, reference_ids, reference_confidences, ref_sys, want_r, "reference_frames"
    )
    ms, mp, _ = _frames_to_arrays(moving_frames, moving_stamps, moving_ids, None, mov_sys, want_m, "moving_frames")
    if cfg.min_confidence is not None and rc is not None:
        rp = np.where((rc < cfg.min_confidence)[..., None], np.nan, rp)
    rows = _pair(cfg, rs, rp, ms, mp, -math.inf if state is None else state.last_reference_stamp)
    rs, rp, Q, starts = rows.stamps, rows.reference, rows.moving, rows.starts
    S = starts.shape[0]

    # the per-frame fit, every body of every frame at once; then the sequential part: which body
    # is the operator (hdtfusion.association) and the cluster buffer
    aligner = SkeletonAligner(cfg) if state is None else state.aligner
    before = aligner.buffer.estimate  # the state the window starts from (None: no estimate yet)
    n_before = len(aligner.buffer)
    fits = fit_frames(rp, Q, n, aligner.fitter.mirror, rows.skip)
    skip, flipped = fits.skip, fits.flipped.copy()
    passed = _buffer_pass(aligner, fits, rs, rp, Q, skip, flipped, starts)
    if state is not None and S:
        state.last_reference_stamp = max(state.last_reference_stamp, float(rs.max()))

    # every step holds the state after the last push at or before it (nothing changes in between)
    last = np.full(S, -1, dtype=np.int64)
    last[passed.pushed] = np.arange(len(passed.pushed))
    last = np.maximum.accumulate(last) if S else last
    first = np.full((1, 7), np.nan) if before is None else np.array([[*before[0], *before[1]]], dtype=np.float64)
    table = np.vstack([first, np.frombuffer(passed.means, dtype=np.float64).reshape(-1, 7)])
    out = table[last + 1]
    out_q, out_t = np.ascontiguousarray(out[:, :4]), np.ascontiguousarray(out[:, 4:])
    has = ~np.isnan(out_q[:, 0])
    rot = np.full((S, 3, 3), np.nan)
    rot[has] = matrix_from_quat_xyzw(out_q[has])
    code = passed.codes
    aligned = code < 0
    shown = passed.shown
    unpaired = [
        SKIP_REASONS.index("no moving skeleton within max_skew"),
        SKIP_REASONS.index("out-of-order reference stamp"),
    ]
    return SequenceAlignment(
        stamps=rs[starts],
        frame_rotation=np.where(aligned[:, None, None], fits.rotation[shown], np.nan),
        frame_translation=np.where(aligned[:, None], fits.translation[shown], np.nan),
        rotation=rot,
        translation=out_t,
        quat_xyzw=out_q,
        skip_code=code,
        rms=fits.rms[shown],
        n_rotation_pairs=np.where(np.isin(code, unpaired), 0, fits.n_pairs[shown]),
        n_clusters=np.concatenate([[n_before], np.array(passed.sizes, dtype=np.int64)])[last + 1],
        flipped=flipped[shown],
        skew=rows.skew,
        reference_frame=_frame_id(reference_frames),
        moving_frame=_frame_id(moving_frames),
        body=np.where(aligned, passed.chosen - starts, -1),
        n_bodies=np.diff(np.append(starts, rs.shape[0])),
    )


@dataclass(frozen=True)
class _Rows:
    """The reference rows paired with the moving stream (what :func:`_pair` gives)."""

    stamps: np.ndarray  # (R,) every row's stamp
    reference: np.ndarray  # (R, k, 3)
    moving: np.ndarray  # (R, k, 3) the moving rows paired with each
    skip: np.ndarray  # (R,) int8, the skip codes so far (-1: none)
    starts: np.ndarray  # (S,) the first row of each frame set (rows of one stamp, consecutive)
    skew: np.ndarray  # (S,) seconds


def _pair(cfg: AlignerConfig, rs: np.ndarray, rp: np.ndarray, ms: np.ndarray, mp: np.ndarray, last_ref: float) -> _Rows:
    """Pair each reference frame set with the moving stream, as the streaming aligner does.

    Consecutive rows with the same stamp are the bodies of one frame set (with ``"nearest"``
    pairing; ``"latest"`` pairs row by row, in arrival order, and reorders). A frame set whose
    stamp is not after ``last_ref`` (the previous window's latest) or an earlier one is out of order.
    """
    R = rs.shape[0]
    if cfg.pairing == "latest":
        order_r, order_m = pair_latest_batch(rs, ms)
        n = order_r.shape[0]
        return _Rows(rs[order_r], rp[order_r], mp[order_m], np.full(n, -1, np.int8), np.arange(n), np.zeros(n))
    keep_m = increasing(ms)  # the streaming aligner drops the others
    if not keep_m.all():
        ms, mp = ms[keep_m], mp[keep_m]
    new = np.ones(R, dtype=bool)
    np.not_equal(rs[1:], rs[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    gs = rs[starts]
    skip = np.full(starts.shape[0], -1, dtype=np.int8)
    if R:  # out-of-order reference stamps are skipped
        skip[~increasing(gs, last_ref)] = SKIP_REASONS.index("out-of-order reference stamp")
    Q, skew, none = interpolate_moving_batch(ms, mp, gs, cfg.max_skew)
    skip[(skip < 0) & none] = SKIP_REASONS.index("no moving skeleton within max_skew")
    if starts.shape[0] < R:  # frame sets of several bodies: each row gets its set's pairing
        of_row = np.cumsum(new) - 1
        Q, skip = Q[of_row], skip[of_row]
    return _Rows(rs, rp, Q, skip, starts, skew)


@dataclass
class _Passed:
    """What the buffer pass gives: the means after each push and the choice of every frame set."""

    means: array  # 7 floats per push: quaternion xyzw and translation
    pushed: list[int]  # the frame sets pushed, in order
    sizes: list[int]  # the buffer's size after each push
    chosen: np.ndarray  # (S,) the row taken of each frame set, -1 for none
    codes: np.ndarray  # (S,) int8, each step's skip code (-1: aligned)
    shown: np.ndarray  # (S,) the row each step reports


def _buffer_pass(
    aligner: SkeletonAligner,
    fits: Any,
    rs: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    skip: np.ndarray,
    flipped: np.ndarray,
    starts: np.ndarray,
) -> _Passed:
    """Take one body of each frame set and push it through the cluster buffer, in order.

    The association (:func:`hdtfusion.association.pick`, with the estimate-based flip test) runs
    here, only on the frame sets that have a fitted row; a row the flip test finds mirrored is
    marked in ``skip`` and ``flipped`` (in place).
    """
    buf, cfg = aligner.buffer, aligner.config
    mirror = aligner.fitter.mirror
    S, R = starts.shape[0], skip.shape[0]
    stops = np.append(starts[1:], R)
    codes = skip[starts].copy()  # a set none of whose rows could be fitted: its first row's reason
    chosen = np.full(S, -1, dtype=np.int64)
    shown = starts.copy()  # the row each step reports: its body, else the one pick names, else its first
    live = np.flatnonzero(np.logical_or.reduceat(skip < 0, starts)) if S else starts
    push = buf.push_quat
    estimate = buf.estimate  # None for a new buffer; the previous window's otherwise
    gate, margin, residual = aligner.gate, cfg.body_margin, cfg.body_residual
    pushed: list[int] = []
    sizes: list[int] = []
    # The means after each push go into a flat float array, and the per-row inputs arrive as
    # columns of floats: no per-row containers that the cyclic garbage collector would scan.
    means = array("d")
    keep = means.extend
    cols = fit_columns(fits)
    qx, qy, qz, qw, tx, ty, tz = cols[:7]
    for g, a, b, stamp in zip(live.tolist(), starts[live].tolist(), stops[live].tolist(), rs[starts[live]].tolist()):
        k, code = pick(
            fits, a, b, cols, P, Q, mirror, estimate, gate.width, margin, skip, flipped, trusted(buf), residual
        )
        gate.update(stamp, code)
        codes[g] = code
        shown[g] = k
        if code >= 0:
            continue
        push((qx[k], qy[k], qz[k], qw[k]), (tx[k], ty[k], tz[k]), stamp)
        chosen[g] = k
        pushed.append(g)
        estimate = buf.estimate
        assert estimate is not None  # (a push always leaves a cluster)
        keep(estimate[0])
        keep(estimate[1])
        sizes.append(len(buf))
    return _Passed(means, pushed, sizes, chosen, codes, shown)


def _frame_id(frames: Any) -> str | None:
    """Return the frame id of the first skeleton of a sequence of skeletons (None for an array)."""
    if isinstance(frames, np.ndarray) or not isinstance(frames, Sequence):
        return None
    first = next((f for f in frames if f is not None), None)
    return first.frame_id if isinstance(first, Skeleton) else None
