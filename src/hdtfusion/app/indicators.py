"""Live well-being indicators.

The ergonomics of the inertial skeleton, every ``step_s`` seconds, and the heart-rate variability
and electrodermal activity of the physiological streams (:class:`PhysioMonitor`, 60 s windows every
5 s).

:class:`ErgonomicsMonitor` collects the inertial (Xsens MVN) skeletons a live session receives and,
once a step is complete, scores its frames (:mod:`hdtfusion.ergonomics`) and gives an ``Item`` of
kind ``"indicators"`` on stream ``ergonomics``: the step's worst RULA grand score and REBA final
score with their levels, and the median joint angles, scored as ``hdtfusion wellbeing`` scores them
(the same steps, with the frames' stamps). When RULA >= 5 or REBA >= 8 has held for
``alert_after_s`` seconds it also gives one ``"marker"`` item on stream ``alerts`` (and again only
after the condition has cleared). The inertial frame is gravity-aligned, and the angles do not
depend on heading or position, so the skeletons are scored as they come (see docs/ergonomics.md).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from typing import Any

import numpy as np

from .. import ergonomics as E
from .. import physio
from ..errors import InputError
from ..joints import joint_ids, system_of
from ..physio import EdaWindow, HrvWindow, ecg_quality, r_peaks
from ..physio.windows import with_quality
from ..skeleton import Skeleton
from ..streams import RESTART_S, Item
from .tables import ANGLES, EDA_NAMES, HRV_NAMES, step_table

__all__ = ["ALERT_REBA", "ALERT_RULA", "EDA_NAMES", "HISTORY_S", "HRV_NAMES", "ErgonomicsMonitor", "PhysioMonitor"]

log = logging.getLogger(__name__)

#: The scores from which a held posture raises an alert.
ALERT_RULA, ALERT_REBA = 5, 8
#: Seconds of frames each step is scored with: RULA's muscle-use point looks back a minute (a
#: posture held or repeated), plus a step and a margin.
HISTORY_S = 75.0
_IDS = joint_ids("xsens")
_ANGLE_NAMES = tuple(f.name for f in dataclasses.fields(E.JointAngles))
NAMES = ("rula_grand", "rula_action_level", "reba_final", "reba_risk_level", *ANGLES)


class ErgonomicsMonitor:
    r"""Score the inertial skeletons of a live session in steps of ``step_s`` seconds.

    The steps are those of ``hdtfusion wellbeing``: frame ``i`` belongs to step
    :math:`\lfloor (t_i - t_0)/\Delta \rfloor`, :math:`t_0` the first frame's stamp; a step is
    published when the first frame of the next one arrives. Each step is scored with the frames'
    stamps over the last :data:`HISTORY_S` seconds (RULA's muscle-use point and REBA's activity
    point look back a minute), so the live values equal the report's on the same recording
    (tests/test_live.py).

    Parameters
    ----------
    step_s : float
        Seconds per published step (default 1).
    alert_after_s : float
        Seconds RULA >= 5 or REBA >= 8 must hold before an alert (default 10).
    """

    #: A skeleton this many seconds older than the last one starts the history again (a replay that
    #: loops, a suit restarted); a smaller step back is an out-of-order frame, dropped and counted.
    RESTART_S = RESTART_S

    def __init__(self, step_s: float = 1.0, alert_after_s: float = 10.0) -> None:
        self.step_s, self.alert_after_s = float(step_s), float(alert_after_s)
        self._reset()
        #: Frames dropped for a stamp not after the last one's; histories restarted by a jump back.
        self.out_of_order = self.restarts = 0
        #: The last step's values by name (empty before the first step).
        self.last: dict[str, float] = {}
        self.alerts = 0

    def _reset(self) -> None:
        self._stamps: deque[float] = deque()
        self._frames: list[np.ndarray] = []  # frames whose angles are not computed yet
        self._angles = np.empty((0, len(_ANGLE_NAMES)))  # one row per frame of the history
        self._base = 0  # the history's first frame, counted from the session's first
        self._n = 0  # frames taken
        self._t0 = math.nan
        self._open: list | None = None  # the step being filled: [k, first frame, last stamp]
        self._due: deque[tuple[int, int, float]] = deque()  # closed steps: (first frame, end, last stamp)
        self._risky_since = math.nan
        self._alerted = False

    def push(self, skeleton: Skeleton) -> list[Item]:
        """Take one inertial skeleton.

        Returns the items of the steps it lets publish (often none): a step is published once a frame
        :data:`~hdtfusion.ergonomics.MIN_POSTURE_S` after its last one has come, since whether a posture
        lasted that long decides its scores.

        Parameters
        ----------
        skeleton : Skeleton
            An inertial skeleton.

        Returns
        -------
        list of Item
            As above.
        """
        if system_of(skeleton) != "xsens":
            return []
        t = skeleton.stamp
        if self._stamps and t <= self._stamps[-1]:
            if self._stamps[-1] - t <= self.RESTART_S:
                self.out_of_order += 1
                return []
            log.warning("ergonomics: the inertial stamps went back %.1f s; starting the history again",
                        self._stamps[-1] - t)  # fmt: skip
            self.restarts += 1
            self._reset()
        if math.isnan(self._t0):
            self._t0 = t
        k = math.floor((t - self._t0) / self.step_s)
        if self._open is not None and k != self._open[0]:
            self._due.append((self._open[1], self._n, self._open[2]))
            self._open = None
        if self._open is None:
            self._open = [k, self._n, t]
        self._open[2] = t
        self._stamps.append(t)
        self._frames.append(skeleton.position_of(_IDS))
        self._n += 1
        out: list[Item] = []
        while self._due and t >= self._due[0][2] + E.MIN_POSTURE_S:
            out += self._step(*self._due.popleft())
        return out

    def _step(self, first_frame: int, end_frame: int, _last: float) -> list[Item]:
        stamps = np.fromiter(self._stamps, float, len(self._stamps))
        if self._frames:  # a frame's angles are its own: computed once, kept with the history
            new = E.joint_angles(np.stack(self._frames), "xsens").as_dict()
            self._angles = np.vstack([self._angles, np.column_stack([new[n] for n in _ANGLE_NAMES])])
            self._frames.clear()
        angles = E.JointAngles(*self._angles.T)
        first, end = first_frame - self._base, end_frame - self._base
        rula, reba = E.rula(angles, stamps=stamps), E.reba(angles, stamps=stamps)
        starts = np.array([first, end] if end < len(stamps) else [first], dtype=np.int64)
        row = step_table(stamps, angles, rula, reba, starts)
        # keep the history the next step's scores look back over, and no more
        keep_from = stamps[end - 1] - HISTORY_S
        dropped = 0
        while self._stamps and self._stamps[0] < keep_from:
            self._stamps.popleft()
            dropped += 1
        self._angles = self._angles[dropped:]
        self._base += dropped
        stamps = stamps[first:end]
        values = [float(row[name][0]) for name in NAMES]
        stamp = float(stamps[0])  # a step is stamped with its first frame, as the report's rows are
        self.last = dict(zip(NAMES, values))
        items = [Item("ergonomics", "indicators", stamp, {"names": list(NAMES), "values": values, "source": "xsens"})]
        risky = values[0] >= ALERT_RULA or values[2] >= ALERT_REBA
        if not risky:
            self._risky_since, self._alerted = math.nan, False
        else:
            if math.isnan(self._risky_since):
                self._risky_since = float(stamps[0])
            if not self._alerted and stamp - self._risky_since >= self.alert_after_s:
                self._alerted = True
                self.alerts += 1
                held = stamp - self._risky_since
                text = f"posture at risk for {held:.0f} s: RULA {values[0]:.0f}, REBA {values[2]:.0f}"
                text += f" (trunk {values[4]:.0f} deg)"
                log.warning("ergonomics alert: %s", text)
                items.append(
                    Item("alerts", "marker", stamp, {"text": text, "rula_grand": values[0], "reba_final": values[2]})
                )
        return items


def _shown(value: float, spec: str, unit: str = "") -> str:
    """Return ``value`` formatted with its unit, or ``--`` when it is not known (NaN)."""
    return "--" if value != value else f"{value:{spec}}{unit}"


class PhysioMonitor:
    """Windowed HRV and EDA of a live session's physiological streams.

    RR intervals (a signal stream ``rr`` in seconds: the Polar H10's, or the simulator's) go to an
    :class:`~hdtfusion.physio.HrvWindow`, skin conductance (any signal in ``uS``: the PLUX EDA
    channel) to an :class:`~hdtfusion.physio.EdaWindow`, one window per source stream. Every
    ``step_s`` they give an ``Item`` of kind ``"indicators"`` on stream ``hrv`` (columns
    :data:`HRV_NAMES`) or ``eda`` (:data:`EDA_NAMES`), whose ``source`` names the stream it came from.

    With ``hr_max`` (or ``age``), each HRV item carries ``hrr_pct`` too, the relative heart rate
    (:func:`hdtfusion.physio.relative_heart_rate`) against ``hr_rest``, or by default the resting
    heart rate of the session so far (:class:`hdtfusion.physio.RestingHeartRate`: NaN for its first
    5 minutes).

    Parameters
    ----------
    window_s, step_s : float
        Window length and step (default 60 s every 5 s).
    hr_rest, hr_max, age : float, optional
        The relative heart rate's ends (bpm) and the age for ``hr_max`` (Tanaka).
    """

    def __init__(
        self,
        window_s: float = 60.0,
        step_s: float = 5.0,
        *,
        hr_rest: float | None = None,
        hr_max: float | None = None,
        age: float | None = None,
    ) -> None:
        # what the windows' steps use, loaded now (0.6 s) rather than at the first step mid-stream
        import scipy.interpolate
        import scipy.ndimage
        import scipy.signal  # noqa: F401

        self.window_s, self.step_s = float(window_s), float(step_s)
        self._hrv: dict[str, HrvWindow] = {}
        self._eda: dict[str, EdaWindow] = {}
        self._ecg: dict[str, deque] = {}  # by source: its last ECG chunks (stamps, values, rate)
        #: The last values by stream (``"hrv"``, ``"eda"``) and name.
        self.last: dict[str, dict[str, float]] = {}
        self.hr_rest, self.hr_max = physio.workload.heart_rate_ends(hr_rest=hr_rest, hr_max=hr_max, age=age)
        self._rest: dict[str, physio.RestingHeartRate] = {}

    def push(self, source: str, item: Item) -> list[Item]:
        """Take one signal item; returns the indicator items of the steps it completes.

        Parameters
        ----------
        source : str
            The source's name.
        item : Item
            A signal item.

        Returns
        -------
        list of Item
            As above.
        """
        if item.kind != "signal":
            return []
        p = item.payload
        key = f"{source}/{item.stream}"
        values = np.asarray(p["values"], dtype=float).reshape(-1)
        if not values.size:
            return []
        try:
            if item.stream == "ecg" and p.get("unit") in ("uV", "mV"):
                self._keep_ecg(source, np.asarray(p["stamps"], dtype=float).reshape(-1), values, p)
                return []
            if item.stream == "rr" and p.get("unit") == "s":
                w = self._hrv.setdefault(key, HrvWindow(self.window_s, self.step_s))
                results = [self._graded(source, r) for r in w.push(values, float(np.max(p["stamps"])))]
                return self._with_hrr(self._items("hrv", HRV_NAMES, results, key), key)
            if p.get("unit") == "uS":
                rate = float(p.get("sample_rate") or 0.0) or None
                e = self._eda.setdefault(key, EdaWindow(self.window_s, self.step_s, sampling_rate_hz=rate))
                return self._items("eda", EDA_NAMES, e.push(values, p["stamps"]), key)
        except InputError as exc:  # one bad chunk: said once per chunk, the stream goes on
            log.warning("%s: %s; chunk skipped", key, exc)
        return []

    def _keep_ecg(self, source: str, stamps: np.ndarray, values: np.ndarray, p: dict) -> None:
        """Keep the source's ECG of the last window, for the quality of its beats."""
        if stamps.size != values.size:
            stamps = float(np.max(p["stamps"])) - (values.size - 1 - np.arange(values.size)) / float(p["sample_rate"])
        kept = self._ecg.setdefault(source, deque())
        kept.append((stamps, values, float(p.get("sample_rate") or 0.0)))
        while kept and kept[0][0][-1] < stamps[-1] - self.window_s - 5.0:
            kept.popleft()

    def _graded(self, source: str, result: Any) -> Any:
        """Return an HRV result graded by the share of good beats of its window.

        An HRV result with the share of good beats of the same source's ECG over its window
        (:func:`hdtfusion.physio.with_quality`): NaN indicators when the ECG says the beats are
        not clean. Without an ECG from that source, the result as it is.
        """
        kept = self._ecg.get(source)
        if not kept or result.gap:
            return result
        t = np.concatenate([c[0] for c in kept])
        x = np.concatenate([c[1] for c in kept])
        fs = kept[-1][2] or 1.0 / float(np.median(np.diff(t)))
        sel = (t > result.stamp - self.window_s) & (t <= result.stamp)
        if sel.sum() < 2 * fs:
            return result
        try:
            peaks = r_peaks(x[sel], fs)
            share = ecg_quality(x[sel], fs, peaks).share_good() if peaks.size >= 3 else float("nan")
        except InputError:
            return result
        return with_quality(result, share)

    def _with_hrr(self, items: list[Item], key: str) -> list[Item]:
        """Add ``hrr_pct`` to HRV items when the maximal heart rate is known (see the class)."""
        if self.hr_max is None:
            return items
        rest = self._rest.setdefault(key, physio.RestingHeartRate())
        for item in items:
            hr = item.payload["values"][0]  # heart_rate_bpm, the first of HRV_NAMES
            known = rest.push(item.stamp, hr) if self.hr_rest is None else self.hr_rest
            hrr = math.nan
            if math.isfinite(known) and math.isfinite(hr) and known < self.hr_max:
                hrr = float(physio.relative_heart_rate(hr, hr_rest=known, hr_max=self.hr_max))
            item.payload["names"].append("hrr_pct")
            item.payload["values"].append(hrr)
            self.last["hrv"]["hrr_pct"] = hrr
        return items

    def _items(self, stream: str, names: tuple[str, ...], results: list, key: str) -> list[Item]:
        out = []
        for r in results:
            d = r.as_dict()
            values = [float(d[n]) for n in names]
            self.last[stream] = dict(zip(names, values))
            out.append(
                Item(stream, "indicators", float(d["stamp"]), {"names": list(names), "values": values, "source": key})
            )
        return out

    def status(self, *, short: bool = False) -> str:
        """Return the physiology's part of the status line.

        ``hrv: HR 74 bpm, RMSSD 24 ms | eda: tonic 4.1 µS, 2.0 SCR/min`` (what is known so far), or
        with ``short`` ``HR 74 RMSSD 24 ms | EDA 4.1 µS 2.0/min``.

        Parameters
        ----------
        short : bool
            The short form.

        Returns
        -------
        str
            As above.
        """
        parts = []
        h, e = self.last.get("hrv"), self.last.get("eda")
        if h:
            warm = self._warming(self._hrv)
            hr, rmssd = f"HR {_shown(h['heart_rate_bpm'], '.0f')}", f"RMSSD {_shown(h['rmssd_ms'], '.0f', ' ms')}"
            parts.append(f"{hr} {rmssd}{warm}" if short else f"hrv: {hr} bpm, {rmssd}{warm}")
        if e:
            warm = self._warming(self._eda)
            tonic, rate = _shown(e["tonic_uS"], ".2f", " µS"), _shown(e["scr_rate_per_min"], ".1f")
            parts.append(f"EDA {tonic} {rate}/min{warm}" if short else f"eda: tonic {tonic}, {rate} SCR/min{warm}")
        return " | ".join(parts)

    @staticmethod
    def _warming(windows: dict) -> str:
        """Return `` (warming up 23/54 s)`` while a window's data cover less than it needs, else ``""``."""
        for w in windows.values():
            if w.warming_up is not None:
                have, need = w.warming_up
                return f" (warming up {have:.0f}/{need:.0f} s)"
        return ""
