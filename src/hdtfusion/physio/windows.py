r"""Streaming windows: the last minute's HRV and EDA indicators, every few seconds.

Both windows are fed as data arrive, with host stamps (s), and give, at every step boundary
:math:`t_k = t_0 + k\,\Delta` (:math:`t_0` the first stamp), the indicators of the window
:math:`(t_k - W, t_k]`. A push that crosses several boundaries gives one result per boundary
whose window still holds data; a boundary with too little data, or whose window the data do not
yet cover for :data:`MIN_COVERAGE` of its length (the first windows of a stream), gives NaN
indicators rather than none, so the output keeps its cadence. The boundaries of a gap longer
than the window hold nothing: one result (NaN, ``gap`` true) says so, the others are skipped, and
the steps go on at their cadence from the new data, so one push costs what its data span,
whatever its stamp. Stamps are seconds: a stamp above :data:`MAX_STAMP_S` (milliseconds or
nanoseconds), one that is not finite, one that goes back, or one more than ``max_jump_s``
(default :data:`MAX_JUMP_S`, a day) after the last is an :class:`~hdtfusion.InputError`, and the
window is left as it was (a live session logs the item and goes on).

- :class:`HrvWindow` takes RR intervals (s). The intervals of one notification end at its stamp,
  the last one exactly and the earlier ones at the stamp minus the later intervals. Each step
  cleans the window's intervals with :data:`MARGIN_S` of history before it
  (:func:`~hdtfusion.physio.clean_rr`), keeps the corrected intervals ending inside, and computes
  :func:`~hdtfusion.physio.hrv_time` and, once the window spans 50 s, the LF and HF powers.
- :class:`EdaWindow` takes conductance samples (µS). They are reduced on arrival to block medians
  at about 20 Hz (so a glitch cannot count), and each step finds the window's SCRs
  (:func:`~hdtfusion.physio.scr_peaks`; the rate counts those with their onset in the window) and
  the tonic level of the window's last step.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import as_float_array, check_positive, check_stamp
from ..errors import InputError
from ._checks import AsDict, intervals, rate, signal
from .eda import ANALYSIS_HZ, analysis_grid, responses, tonic_level
from .hrv import LF_HZ, hrv_frequency, hrv_time
from .quality import GOOD
from .rr import clean_rr

__all__ = ["MIN_GOOD_SHARE", "MIN_STEP_S", "EdaIndicators", "EdaWindow", "HrvIndicators", "HrvWindow", "with_quality"]

_NAN = float("nan")
#: History kept before an HRV window, so that the cleaning sees an artefact across its start (s).
MARGIN_S = 15.0
#: The largest stamp taken for seconds (the year 5138): larger ones are milliseconds or finer.
MAX_STAMP_S = 1e11
#: A window gives indicators once its data span this share of its length (NaN before: the first
#: windows of a stream, and those after a gap, would otherwise hold a few seconds of beats).
MIN_COVERAGE = 0.9
#: The shortest step between two results (s): finer steps repeat the same beats, and a step of
#: 1e-6 s made one push of a few seconds give millions of results (1e-308 s, a MemoryError).
MIN_STEP_S = 0.1
#: The default of ``max_jump_s``: a stamp further than this after the last one is a clock that
#: jumped (a device that booted at 1970, then got network time), not a gap in the data.
MAX_JUMP_S = 86400.0


@dataclass(frozen=True)
class HrvIndicators(AsDict):
    """The HRV of one window ending at ``stamp`` (NaN where the window has too few beats)."""

    stamp: float
    heart_rate_bpm: float
    rmssd_ms: float
    sdnn_ms: float
    pnn50: float
    mean_nn_ms: float
    lf_ms2: float
    hf_ms2: float
    lf_hf: float
    n_beats: int
    n_artefacts: int
    #: The first boundary of a gap longer than the window (the boundaries after it are skipped).
    gap: bool = False
    #: The share of the window's beats of good ECG quality (NaN when the beats came without one).
    quality: float = _NAN


#: A window whose share of good-quality beats is under this gives NaN indicators: with more than a
#: fifth of its beats deformed, the intervals between them are not the heart's.
MIN_GOOD_SHARE = 0.8
_VALUES = ("heart_rate_bpm", "rmssd_ms", "sdnn_ms", "pnn50", "mean_nn_ms", "lf_ms2", "hf_ms2", "lf_hf")


def with_quality(result: HrvIndicators, share: float) -> HrvIndicators:
    """Return ``result`` with its quality set.

    ``result`` with its ``quality`` set to ``share`` (the share of good beats, see
    :func:`hdtfusion.physio.ecg_quality`) and, under :data:`MIN_GOOD_SHARE`, its indicators NaN
    (the beat count kept): the one rule by which a window of noise gives no HRV.

    Parameters
    ----------
    result : HrvIndicators
        A window's indicators.
    share : float
        Its share of good beats, in [0, 1] or NaN (not known: nothing is gated).

    Returns
    -------
    HrvIndicators
        As above.
    """
    import dataclasses

    if not isinstance(result, HrvIndicators) or isinstance(share, bool) or not isinstance(share, (int, float)):
        raise InputError(f"Expected HrvIndicators and a share in [0, 1], got {type(result).__name__}, {share!r}.")
    if math.isfinite(share) and share < MIN_GOOD_SHARE:
        blank: dict[str, Any] = dict.fromkeys(_VALUES, _NAN)
        return dataclasses.replace(result, quality=share, **blank)
    return dataclasses.replace(result, quality=share)


@dataclass(frozen=True)
class EdaIndicators(AsDict):
    """The EDA of one window ending at ``stamp``."""

    stamp: float
    tonic_uS: float
    scr_rate_per_min: float
    scr_count: int
    scr_amplitude_uS: float
    n_samples: int
    #: The first boundary of a gap longer than the window (the boundaries after it are skipped).
    gap: bool = False


def seconds(stamp: Any, name: str) -> float:
    """``stamp`` as finite float seconds of at most :data:`MAX_STAMP_S`, else InputError."""
    x = check_stamp(stamp, name)
    if abs(x) > MAX_STAMP_S:
        raise InputError(
            f"Expected `{name}` in seconds, got {x!r}: over {MAX_STAMP_S:.0e} s, that is milliseconds, "
            "microseconds or nanoseconds."
        )
    return x


class _Stepper:
    """Step boundaries t0 + k * step, passed as stamps advance (those of a long gap skipped)."""

    def __init__(self, window_s: float, step_s: float, max_jump_s: float) -> None:
        self.window_s = check_positive(window_s, "window_s")
        self.step_s = check_positive(step_s, "step_s")
        self.max_jump_s = check_positive(max_jump_s, "max_jump_s")
        if self.step_s > self.window_s:
            raise InputError(f"Expected `step_s` <= `window_s`, got {step_s} > {window_s}.")
        if self.step_s < MIN_STEP_S:
            raise InputError(f"Expected `step_s` >= {MIN_STEP_S:g} s, got {step_s!r}.")
        self._next: float | None = None
        self._t0 = 0.0
        #: Since when the data run without a gap longer than the window (the earliest sample).
        self.since = np.inf
        self.last_stamp = -np.inf

    def check(self, stamp: float, name: str) -> float:
        """``stamp`` if it can follow the last one (seconds, not back in time, no jump), else InputError."""
        stamp = seconds(stamp, name)
        if stamp < self.last_stamp:
            raise InputError(f"Stamps must not go back in time: {stamp} after {self.last_stamp}.")
        if self._next is not None and stamp - self.last_stamp > self.max_jump_s:
            raise InputError(
                f"`{name}` {stamp} is {stamp - self.last_stamp:.0f} s after the last one ({self.last_stamp}): more "
                f"than max_jump_s = {self.max_jump_s:g} s, a clock that jumped rather than a gap in the data."
            )
        return stamp

    def due(self, stamp: float, first: float) -> list[tuple[float, bool]]:
        """Return the boundaries up to ``stamp`` (checked with :meth:`check`), in order, as ``(t, gap)``.

        Those whose window holds data (the data before still reach them, or they come from ``first``, the
        push's earliest sample, on) with ``gap`` false, and the first boundary of a gap longer than the
        window, whose window is empty, with ``gap`` true (the rest of the gap is skipped). The boundaries
        keep their cadence ``t0 + k * step``, so one push costs at most ``window_s / step_s`` boundaries
        plus those its own data span.
        """
        prev, self.last_stamp = self.last_stamp, stamp
        if self._next is None:
            self._t0, self.since = stamp, min(first, stamp)
            self._next = stamp + self.step_s
            return []
        out = []
        while self._next <= min(stamp, prev + self.window_s):
            out.append((self._next, False))
            self._next += self.step_s
        if self._next < min(first, stamp + self.step_s):  # windows that hold nothing: said once, skipped
            out.append((self._next, True))
            self.since = first
            k = math.ceil((max(first, self._next) - self._t0) / self.step_s)
            self._next = max(self._t0 + k * self.step_s, self._next + self.step_s)
        while self._next <= stamp:
            out.append((self._next, False))
            self._next += self.step_s
        return out


class _Window:
    """What both windows share: their step boundaries."""

    def __init__(self, window_s: float, step_s: float, max_jump_s: float) -> None:
        self._steps = _Stepper(window_s, step_s, max_jump_s)

    @property
    def window_s(self) -> float:
        """Window length (s)."""
        return self._steps.window_s

    @property
    def step_s(self) -> float:
        """Time between results (s)."""
        return self._steps.step_s

    @property
    def warming_up(self) -> tuple[float, float] | None:
        """Return ``(seconds covered, seconds needed)`` while the window has too little data, else None.

        The data since the stream's start or its last gap longer than the window; their span must
        reach :data:`MIN_COVERAGE` of the window (54 s of a minute).
        """
        st = self._steps
        have, need = st.last_stamp - st.since, MIN_COVERAGE * st.window_s
        return (have, need) if 0 <= have < need else None

    def _covered(self, t: float) -> bool:
        """Whether the data reach back :data:`MIN_COVERAGE` of the window from the boundary ``t``."""
        return t - self._steps.since >= MIN_COVERAGE * self.window_s


class HrvWindow(_Window):
    """Windowed HRV of a stream of RR intervals.

    Parameters
    ----------
    window_s : float
        Window length (s); 60 s is the short-term HRV standard used here.
    step_s : float
        Time between results (s).
    max_jump_s : float
        The largest step from one stamp to the next (s) taken for a gap in the data (default a day).

    Examples
    --------
    >>> w = HrvWindow(window_s=60, step_s=5)
    >>> out = [r for k in range(200) for r in w.push(0.8, 0.8 * (k + 1))]
    >>> round(out[-1].heart_rate_bpm, 1)
    75.0
    """

    def __init__(self, window_s: float = 60.0, step_s: float = 5.0, *, max_jump_s: float = MAX_JUMP_S) -> None:
        super().__init__(window_s, step_s, max_jump_s)
        self._ends: deque[float] = deque()
        self._rr: deque[float] = deque()
        self._q: deque[float] = deque()

    def push(self, rr_s: Any, stamp_s: float, *, quality: Any = None) -> list[HrvIndicators]:
        """Add the RR intervals (s) of one notification that arrived at ``stamp_s``.

        ``quality`` (one value in [0, 1] per interval, optional) is the ECG quality of the interval's
        beats (the lower of its two beats' :func:`~hdtfusion.physio.ecg_quality`); with it, each
        result gives the share of good intervals and NaN indicators under :data:`MIN_GOOD_SHARE`
        (:func:`with_quality`).

        Returns the results of the step boundaries up to ``stamp_s`` (usually none or one).
        Raises InputError for intervals that are not seconds and for a stamp that is not seconds,
        goes back or jumps (the window is then left as it was).

        Parameters
        ----------
        rr_s : array_like
            The notification's RR intervals, seconds.
        stamp_s : float
            Its arrival, host seconds.
        quality : array_like, optional
            As above.

        Returns
        -------
        list of HrvIndicators
            As above.
        """
        rr = np.atleast_1d(as_float_array(rr_s, "rr_s"))
        rr = intervals(rr, "rr_s") if rr.size else np.zeros(0)
        q = np.full(rr.size, np.nan) if quality is None else np.atleast_1d(as_float_array(quality, "quality"))
        if q.shape != rr.shape:
            raise InputError(f"Expected one `quality` per interval ({rr.size}), got {q.size}.")
        stamp = self._steps.check(stamp_s, "stamp_s")
        ends = stamp - np.concatenate((np.cumsum(rr[::-1])[::-1][1:], [0.0])) if len(rr) else rr
        due = self._steps.due(stamp, float(ends[0]) if len(ends) else stamp)
        self._ends.extend(ends.tolist())
        self._rr.extend(rr.tolist())
        self._q.extend(q.tolist())
        # each takes the beats that ended by its boundary
        out = [HrvIndicators(t, *(_NAN,) * 8, 0, 0, gap=True) if gap else self._result(t) for t, gap in due]
        while self._ends and self._ends[0] <= stamp - self.window_s - MARGIN_S:
            self._ends.popleft()
            self._rr.popleft()
            self._q.popleft()
        return out

    def _result(self, t: float) -> HrvIndicators:
        ends = np.fromiter(self._ends, float, len(self._ends))
        rr_all = np.fromiter(self._rr, float, len(self._rr))
        hist = (ends > t - self.window_s - MARGIN_S) & (ends <= t)
        inside = ends[hist] > t - self.window_s
        n = int(inside.sum())
        too_few = HrvIndicators(t, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, n, 0)
        if n < 3 or not self._covered(t):
            return too_few
        # clean with the margin before the window, so that an artefact across its start is seen whole
        rr = rr_all[hist]
        clean = clean_rr(rr)
        nn_end = ends[hist][0] - rr[0] + np.cumsum(clean.nn_s)
        nn = clean.nn_s[nn_end > t - self.window_s + 1e-9]
        if len(nn) < 3:
            return too_few
        n_art = int(np.count_nonzero(clean.artefacts >= int(np.argmax(inside))))
        ht = hrv_time(nn)
        lf = hf = ratio = _NAN
        if nn.sum() >= 2.0 / LF_HZ[0] and len(nn) >= 4:
            f = hrv_frequency(nn)
            lf, hf, ratio = f.lf_ms2, f.hf_ms2, f.lf_hf
        values = (ht.mean_hr_bpm, ht.rmssd_ms, ht.sdnn_ms, ht.pnn50, ht.mean_nn_ms, lf, hf, ratio)
        q = np.fromiter(self._q, float, len(self._q))[hist][inside]
        known = q[np.isfinite(q)]
        share = float(np.mean(known >= GOOD)) if known.size else _NAN
        return with_quality(HrvIndicators(t, *values, n, n_art), share)


class EdaWindow(_Window):
    """Windowed EDA of a stream of conductance samples.

    Parameters
    ----------
    window_s, step_s : float
        Window length and time between results (s).
    sampling_rate_hz : float, optional
        The samples' rate. Needed when pushes give one stamp per chunk; with a stamp per sample
        it is estimated from the first chunk.
    amplitude_min_uS : float
        Smallest SCR that counts (µS), as in :func:`~hdtfusion.physio.scr_peaks`.
    max_jump_s : float
        The largest step from one chunk's last stamp to the next's (s) taken for a gap in the data.
    """

    def __init__(
        self,
        window_s: float = 60.0,
        step_s: float = 5.0,
        *,
        sampling_rate_hz: float | None = None,
        amplitude_min_uS: float = 0.01,
        max_jump_s: float = MAX_JUMP_S,
    ) -> None:
        super().__init__(window_s, step_s, max_jump_s)
        self.sampling_rate_hz = None if sampling_rate_hz is None else rate(sampling_rate_hz, low=1.0)
        self.amplitude_min_uS = check_positive(amplitude_min_uS, "amplitude_min_uS")
        self._block = 0
        # samples not yet in a full block, and their stamps
        self._pending_v = np.zeros(0)
        self._pending_t = np.zeros(0)
        self._t: deque[float] = deque()
        self._v: deque[float] = deque()
        self._last: deque[float] = deque()  # each block's last sample's stamp

    def push(self, eda_uS: Any, stamps_s: Any) -> list[EdaIndicators]:
        """Add a chunk of conductance samples (µS) with their host stamps.

        ``stamps_s`` is one stamp per sample, or a single stamp for the chunk's last sample (then
        the window needs ``sampling_rate_hz``). Returns the results of the step boundaries up to
        the chunk's last stamp.

        Parameters
        ----------
        eda_uS : array_like, shape (n,)
            Conductance, µS.
        stamps_s : array_like, shape (n,), or float
            Host stamps, seconds.

        Returns
        -------
        list of EdaIndicators
            As above.
        """
        v = signal(np.atleast_1d(as_float_array(eda_uS, "eda_uS")), "eda_uS")
        stamps = np.atleast_1d(as_float_array(stamps_s, "stamps_s"))
        if stamps.shape == (1,) and len(v) > 1:
            if self.sampling_rate_hz is None:
                raise InputError("EdaWindow needs `sampling_rate_hz` when a chunk has one stamp.")
            stamps = stamps[0] - np.arange(len(v))[::-1] / self.sampling_rate_hz
        if stamps.shape != v.shape:
            raise InputError(f"Expected one stamp per sample or one per chunk, got {stamps.shape} for {v.shape}.")
        signal(stamps, "stamps_s")
        seconds(float(stamps[np.argmax(np.abs(stamps))]), "stamps_s")  # every stamp of the chunk is seconds
        last = self._steps.check(float(stamps[-1]), "stamps_s")
        if self.sampling_rate_hz is None:
            steps = np.diff(stamps)
            if not len(steps) or np.median(steps) <= 0:
                raise InputError("EdaWindow cannot tell the sampling rate from one sample; pass `sampling_rate_hz`.")
            self.sampling_rate_hz = float(1.0 / np.median(steps))
        if not self._block:
            fs = self.sampling_rate_hz
            self._block = int(fs // ANALYSIS_HZ) if fs >= 3 * ANALYSIS_HZ else 1
        due = self._steps.due(last, float(stamps[0]))
        pv, pt = np.concatenate((self._pending_v, v)), np.concatenate((self._pending_t, stamps))
        n = len(pv) // self._block
        if n:
            b = self._block
            self._v.extend(np.median(pv[: n * b].reshape(n, b), axis=1).tolist())
            self._t.extend(pt[: n * b].reshape(n, b).mean(axis=1).tolist())
            self._last.extend(pt[b - 1 : n * b : b].tolist())
        self._pending_v, self._pending_t = pv[n * self._block :], pt[n * self._block :]
        ts, vs, lasts = (np.fromiter(d, float, len(d)) for d in (self._t, self._v, self._last))  # once a push
        ordered = bool((ts[1:] >= ts[:-1]).all())  # then each window is found by bisection
        out = [
            EdaIndicators(t, _NAN, _NAN, 0, _NAN, 0, gap=True) if gap else self._result(t, ts, vs, lasts, ordered)
            for t, gap in due
        ]
        while self._t and self._t[0] <= stamps[-1] - self.window_s:
            self._t.popleft()
            self._v.popleft()
            self._last.popleft()
        return out

    def _result(self, t: float, ts: np.ndarray, vs: np.ndarray, last: np.ndarray, ordered: bool) -> EdaIndicators:
        # the blocks of the window whose samples have all come by t: the same, however the samples were cut
        lo, hi = 0, ts.size
        if ordered:
            lo = int(np.searchsorted(ts, t - self.window_s, side="right"))
            hi = int(np.searchsorted(ts, t, side="right"))
        sel = (ts[lo:hi] > t - self.window_s) & (last[lo:hi] <= t)
        v = vs[lo:hi][sel]
        if len(v) < 3 or not self._covered(t):
            return EdaIndicators(t, _NAN, _NAN, 0, _NAN, len(v))
        fa = float(self.sampling_rate_hz) / self._block  # type: ignore[arg-type]
        _, s, fa, grid_t = analysis_grid(v, fa)
        tonic = tonic_level(s, fa)
        scr = responses(s, fa, grid_t, self.amplitude_min_uS)
        minutes = len(v) / fa / 60.0
        amp = float(np.mean(scr.amplitude_uS)) if len(scr) else _NAN
        recent = tonic[-max(1, round(min(self.step_s, 10.0) * fa)) :]  # the level now, not 30 s ago
        return EdaIndicators(t, float(np.median(recent)), len(scr) / minutes, len(scr), amp, len(v))
