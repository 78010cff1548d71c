"""LSL outlets for a live session.

ECG, EDA, HR/RR and other signals, the aligned skeleton, the transform and the alignment
diagnostics, with the stream types, units and channel meta-data that LabRecorder, pyxdf and other
LSL tools read.

Timestamps are on liblsl's ``local_clock()``, as LSL requires: a sample's Unix stamp ``u`` (the session's
host clock) is pushed as ``u - offset`` with ``offset = time.time() - local_clock()`` measured when the
sink starts and written into every stream's ``desc/hdtfusion/unix_minus_lsl_clock_s``, so a consumer
gets Unix time back as ``timestamp + offset``. Recorders align the streams of several machines from
these raw stamps with their own clock-offset measurements; nothing is pre-corrected.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from hdtfusion.errors import ConfigError
from hdtfusion.joints import JOINT_SETS, joint_name, system_of

from ._common import MACHINE_SCOPE_NOTICE, SCOPES, clock_offset, configure

log = logging.getLogger(__name__)

__all__ = ["LslSink", "signal_header", "signal_type", "skeleton_header", "stream_header"]

#: Content type of a signal stream by its stream name (``ecg``, ``ch1_eda``, ...).
_TYPES = {"ecg": "ECG", "eda": "EDA", "hr": "HR", "rr": "RR", "acc": "Accelerometer", "emg": "EMG"}
#: Unit spellings in the LSL/XDF style.
_UNITS = {"uV": "microvolts", "mV": "millivolts", "uS": "microsiemens", "bpm": "bpm", "s": "seconds", "mG": "milli-g"}
_DIAG = ("aligned", "rms_m", "n_rotation_pairs", "n_clusters", "flipped", "skew_s")


def signal_type(stream: str) -> str:
    """Return the LSL content type of a signal stream.

    ``ECG``, ``EDA``, ``HR``, ``RR``, ``Accelerometer``, ``EMG``, or the stream name itself.

    Parameters
    ----------
    stream : str
        The item stream's name.

    Returns
    -------
    str
        The LSL content type.
    """
    key = stream.rsplit("_", 1)[-1].lower()
    return _TYPES.get(key, stream)


def _joint_label(system: str, j: int) -> str:
    return joint_name(system, j) if j in JOINT_SETS[system] else f"joint{j}"


def stream_header(
    prefix: str,
    key: str,
    name: str,
    ctype: str,
    n: int,
    rate: float,
    fmt: str,
    channels: list[dict],
    manufacturer: str,
    unix_minus_lsl_clock_s: float,
    **own: str,
) -> dict:
    """How an hdtfusion stream describes itself on LSL, as plain data (the XML a recorder stores).

    ``name`` ("<prefix> <name>"), ``type``, ``channel_count``, ``nominal_srate``, ``channel_format``,
    ``source_id`` ("<prefix>:<key>", from which ``convert`` takes the topic back) and ``desc`` (the
    channels, the acquisition, and hdtfusion's own part: the clock offset and ``own``). One description
    serves the live outlets and the XDF files ``hdtfusion demo --xdf`` writes.

    Parameters
    ----------
    prefix, key, name : str
        The name prefix, the stream's key and its name.
    ctype : str
        The content type.
    n : int
        The channel count.
    rate : float
        The nominal rate, Hz (0: irregular).
    fmt : str
        The channel format.
    channels : list of dict
        Each channel's description.
    manufacturer : str
        The source's maker.
    unix_minus_lsl_clock_s : float
        Unix time minus the LSL clock, seconds.
    **own : str
        More fields of the ``<hdtfusion>`` description.

    Returns
    -------
    dict
        The header.
    """
    desc = {
        "channels": {"channel": [{k: str(v) for k, v in ch.items()} for ch in channels]},
        "acquisition": {"manufacturer": manufacturer, "compensated_lag": "0"},
        "hdtfusion": {"unix_minus_lsl_clock_s": repr(float(unix_minus_lsl_clock_s)), **own},
    }
    return {
        "name": f"{prefix} {name}",
        "type": ctype,
        "channel_count": int(n),
        "nominal_srate": float(rate),
        "channel_format": fmt,
        "source_id": f"{prefix}:{key}",
        "desc": desc,
    }


def signal_header(prefix: str, key: str, stream: str, payload: dict, n_ch: int, offset: float) -> dict:
    """:func:`stream_header` of a signal stream (``payload``: a SignalChunk's fields).

    Parameters
    ----------
    prefix : str
        The streams' name prefix.
    key : str
        The stream's key (``<source>/<stream>``).
    stream : str
        The item stream's name.
    payload : dict
        A SignalChunk's fields.
    n_ch : int
        Its channel count.
    offset : float
        Unix time minus the LSL clock, seconds.

    Returns
    -------
    dict
        As :func:`stream_header`.
    """
    unit = str(payload.get("unit", ""))
    ctype = signal_type(stream)
    labels = [ctype] if n_ch == 1 else [f"{ctype}_{'xyz'[k] if n_ch == 3 else k}" for k in range(n_ch)]
    chans = [{"label": lb, "unit": _UNITS.get(unit, unit), "type": ctype} for lb in labels]
    rate = float(payload.get("sample_rate") or 0.0)
    sensor = str(payload.get("sensor", ""))
    return stream_header(prefix, key, key.replace("/", " "), ctype, n_ch, rate, "float32", chans, sensor, offset)


def skeleton_header(prefix: str, key: str, skel: Any, role: str, offset: float) -> dict:
    """:func:`stream_header` of a skeleton stream: ``PositionX/Y/Z`` channels in metres per joint.

    Parameters
    ----------
    prefix : str
        The streams' name prefix.
    key : str
        The stream's key.
    skel : Skeleton
        A skeleton of the stream (its joints name the channels).
    role : str
        ``reference``, ``moving`` or ``aligned``.
    offset : float
        Unix time minus the LSL clock, seconds.

    Returns
    -------
    dict
        As :func:`stream_header`.
    """
    system = system_of(skel) or "kinect"
    chans = []
    for j in skel.ids.tolist():
        name = _joint_label(system, j)
        for axis in "XYZ":
            chans.append(
                {"label": f"{name}_{axis.lower()}", "marker": name, "object": role, "type": f"Position{axis}",
                 "unit": "meters"}
            )  # fmt: skip
    return stream_header(
        prefix, key, key.replace("/", " "), "MoCap", len(chans), 0.0, "float32", chans, "hdtfusion", offset,
        frame_id=skel.frame_id, joint_system=system,
    )  # fmt: skip


#: The LSL content type of each indicator stream.
INDICATOR_TYPES = {"ergonomics": "Ergonomics", "hrv": "HRV", "eda": "EDA"}
_INDICATOR_UNITS = (
    ("_bpm", "bpm"),
    ("_ms2", "ms^2"),
    ("_ms", "ms"),
    ("_uS", "uS"),
    ("_per_min", "1/min"),
    ("_hf", "ratio"),
    ("_share", "share"),
    ("_s", "s"),
    ("_m", "m"),
)
#: Indicator columns whose unit is not in their name.
_NAMED_UNITS = {"quality": "share", "zone": "index", "intrusion": "flag"}


def indicator_unit(name: str) -> str:
    """Return the unit of an indicator column, from its name.

    The unit of an indicator column, from its name (``rmssd_ms`` -> ``ms``, ``dwell_s`` -> ``s``,
    ``robot_distance_m`` -> ``m``; RULA/REBA scores, counts, percentages, shares (``quality``), the
    workcell's zone index and intrusion flag; joint angles in degrees).
    """
    if name.startswith(("rula", "reba")):
        return "score"
    if name.startswith(("n_", "scr_count")):
        return "count"
    if name.startswith("pnn"):
        return "percent"
    if name in _NAMED_UNITS:
        return _NAMED_UNITS[name]
    for suffix, unit in _INDICATOR_UNITS:
        if name.endswith(suffix):
            return unit
    return "degrees"


class LslSink:
    """Publish a live session on Lab Streaming Layer outlets (extra ``lsl``).

    One outlet per signal stream (created on its first chunk), one for the aligned inertial skeleton
    (type ``MoCap``, three ``PositionX/Y/Z`` channels in metres per segment), one for the estimated
    transform (type ``MoCap``: ``PositionX/Y/Z`` and the quaternion as ``OrientationA..D``, A = w) and
    one for the alignment diagnostics, plus a ``Markers`` stream with the reason of every skipped
    step. Source ids are stable (``<prefix>:<source>/<stream>``), so inlets reconnect after a restart.

    Parameters
    ----------
    prefix : str
        Stream-name prefix (default ``hdtfusion``).
    scope : {None, "machine", "link", "site"}
        liblsl's discovery scope (see :func:`hdtfusion.adapters.lsl.configure`); ``None`` keeps
        liblsl's configuration, which by default reaches the local network.
    session_id : str
        liblsl's session id.
    """

    @staticmethod
    def check_options(options: dict, key: str = "session.lsl") -> dict:
        """Check the options before anything starts (known keys, a prefix without ':', a scope).

        Parameters
        ----------
        options : dict
            The ``session.lsl`` options.
        key : str
            Their key path, named by an error.

        Returns
        -------
        dict
            The options checked.
        """
        from hdtfusion import streams as S

        spec = {"prefix": S.string, "scope": S.one_of(*SCOPES), "session_id": S.string}
        opts = S.check_options(options, spec, key)
        prefix = opts.get("prefix", "hdtfusion")
        if not prefix.strip() or ":" in prefix:
            raise ConfigError(
                f"expected a non-empty stream-name prefix without ':', got {prefix!r}", key=f"{key}.prefix"
            )
        return opts

    def __init__(self, prefix: str = "hdtfusion", *, scope: str | None = None, session_id: str = "default") -> None:
        self.check_options({"prefix": prefix, "scope": scope, "session_id": session_id})
        #: A line for the user when the session starts (None: nothing to say).
        self.notice = MACHINE_SCOPE_NOTICE if scope == "machine" else None
        self.lsl = configure(scope, session_id)
        self.prefix = prefix
        self.offset = clock_offset(self.lsl)
        self.outlets: dict[str, Any] = {}
        self._layouts: dict[str, tuple[bytes, dict[int, int]]] = {}  # outlet key -> its ids, id -> row
        self._skipped_warned: set[str] = set()

    # --- stream descriptions -----------------------------------------------------------------
    def _info(self, key: str, name: str, ctype: str, n: int, rate: float, fmt: str, channels, manufacturer: str):
        header = stream_header(self.prefix, key, name, ctype, n, rate, fmt, channels, manufacturer, self.offset)
        return self._stream_info(header)

    def _stream_info(self, h: dict) -> Any:
        """Return a pylsl StreamInfo from a :func:`stream_header`."""
        info = self.lsl.StreamInfo(
            h["name"], h["type"], h["channel_count"], h["nominal_srate"], h["channel_format"], h["source_id"]
        )

        def fill(node: Any, d: dict) -> None:
            for k, v in d.items():
                if isinstance(v, dict) and list(v) == ["channel"]:
                    holder = node.append_child(k)
                    for ch in v["channel"]:
                        fill(holder.append_child("channel"), ch)
                elif isinstance(v, dict):
                    fill(node.append_child(k), v)
                else:
                    node.append_child_value(k, str(v))

        fill(info.desc(), h["desc"])
        return info

    def _open(self, key: str, info: Any) -> Any:
        outlet = self.lsl.StreamOutlet(info, 0, 360)
        self.outlets[key] = outlet
        log.info("LSL outlet %r (%s, %d channels)", info.name(), info.type(), info.channel_count())
        return outlet

    def _signal_outlet(self, key: str, stream: str, p: dict, n_ch: int):
        return self._open(key, self._stream_info(signal_header(self.prefix, key, stream, p, n_ch, self.offset)))

    def _skeleton_outlet(self, key: str, skel, role: str):
        info = self._stream_info(skeleton_header(self.prefix, key, skel, role, self.offset))
        self._layouts[key] = (skel.ids.tobytes(), {int(j): k for k, j in enumerate(skel.ids.tolist())})
        return self._open(key, info)

    # --- the sink interface ------------------------------------------------------------------
    def write_item(self, source: str, item) -> None:
        """Push one item to its outlet (made on first use).

        Push a signal chunk (``item.kind == "signal"``), indicators (one sample, a channel per name)
        or an alert (a string marker); skeletons from sources are not re-published.

        Parameters
        ----------
        source : str
            The source's name.
        item : Item
            The item.
        """
        if item.kind == "indicators":
            self._indicators(f"{source}/{item.stream}", item)
            return
        if item.kind == "marker":
            key = f"{source}/{item.stream}"
            outlet = self.outlets.get(key) or self._open(
                key, self._info(key, item.stream, "Markers", 1, 0.0, "string", [{"label": "alert"}], "hdtfusion")
            )
            outlet.push_sample([str(item.payload.get("text", ""))], item.stamp - self.offset)
            return
        if item.kind != "signal":
            return
        p = item.payload
        values = np.asarray(p["values"], dtype=np.float32)
        if values.size == 0:
            return
        values = values.reshape(values.shape[0], -1)
        key = f"{source}/{item.stream}"
        outlet = self.outlets.get(key) or self._signal_outlet(key, item.stream, p, values.shape[1])
        if values.shape[1] != outlet.channel_count:
            if key not in self._skipped_warned:
                log.warning(
                    "LSL %s: chunk with %d channels, the outlet has %d; skipped",
                    key,
                    values.shape[1],
                    outlet.channel_count,
                )
                self._skipped_warned.add(key)
            return
        stamps = np.asarray(p["stamps"], dtype=np.float64) - self.offset
        outlet.push_chunk(values, stamps.tolist() if stamps.size > 1 else float(stamps[0]))

    def _indicators(self, key: str, item) -> None:
        names, values = list(item.payload["names"]), item.payload["values"]
        outlet = self.outlets.get(key)
        if outlet is None:
            stream = key.split("/")[-1]
            chans = [{"label": n, "unit": indicator_unit(n)} for n in names]
            ctype = INDICATOR_TYPES.get(stream, stream)
            info = self._info(key, stream, ctype, len(names), 0.0, "double64", chans, "hdtfusion")
            outlet = self._open(key, info)
            self._layouts[key] = (",".join(names).encode(), {})
        if self._layouts[key][0] != ",".join(names).encode():
            if key not in self._skipped_warned:
                log.warning("LSL %s: indicators changed names; skipped", key)
                self._skipped_warned.add(key)
            return
        outlet.push_sample([float(v) for v in values], item.stamp - self.offset)

    def write_aligned(self, source: str, skel) -> None:
        """Push one aligned inertial skeleton (positions in the reference frame, metres).

        Parameters
        ----------
        source : str
            The source's name.
        skel : Skeleton
            The aligned skeleton.
        """
        key = f"{source}/aligned"
        outlet = self.outlets.get(key) or self._skeleton_outlet(key, skel, "aligned")
        ids, layout = self._layouts[key]
        if skel.ids.tobytes() == ids:
            row = skel.positions.astype(np.float32).ravel()
        else:  # another id order or subset: place what fits, NaN elsewhere
            pos = np.full((len(layout), 3), np.nan, np.float32)
            for k, j in enumerate(skel.ids.tolist()):
                if j in layout:
                    pos[layout[j]] = skel.positions[k]
            row = pos.ravel()
        outlet.push_sample(row, skel.stamp - self.offset)

    def write_step(self, step, frame_id: str) -> None:
        """Push the step's diagnostics, its skip reason (if skipped) and the estimate (if aligned).

        Parameters
        ----------
        step : AlignmentStep
            The step.
        frame_id : str
            The markerless skeleton's frame.
        """
        ts = step.stamp - self.offset
        diag = self.outlets.get("alignment")
        if diag is None:
            chans = [
                {
                    "label": c,
                    "unit": "meters" if c == "rms_m" else ("seconds" if c == "skew_s" else ""),
                    "type": "Diagnostics",
                }
                for c in _DIAG
            ]
            diag = self._open(
                "alignment",
                self._info("alignment", "alignment", "Diagnostics", len(_DIAG), 0.0, "double64", chans, "hdtfusion"),
            )
            marks = self._info(
                "skips", "alignment skips", "Markers", 1, 0.0, "string", [{"label": "reason"}], "hdtfusion"
            )
            self._open("skips", marks)
        diag.push_sample(
            [
                float(step.skipped is None),
                float(step.rms),
                float(step.n_rotation_pairs),
                float(step.n_clusters),
                float(step.flipped),
                float(step.skew),
            ],
            ts,
        )
        if step.skipped is not None:
            self.outlets["skips"].push_sample([step.skipped], ts)
        if step.transform is not None and step.skipped is None:
            tf = self.outlets.get("transform")
            if tf is None:
                parent = frame_id or "markerless"
                chans = [
                    {
                        "label": f"t{a}",
                        "type": f"Position{a.upper()}",
                        "unit": "meters",
                        "object": f"{parent}<-inertial",
                    }
                    for a in "xyz"
                ]
                chans += [
                    {"label": f"q{c}", "type": f"Orientation{o}", "unit": "quaternion", "object": f"{parent}<-inertial"}
                    for c, o in zip("wxyz", "ABCD")
                ]
                info = self._info("transform", "transform", "MoCap", 7, 0.0, "double64", chans, "hdtfusion")
                info.desc().child("hdtfusion").append_child_value("parent_frame", parent)
                info.desc().child("hdtfusion").append_child_value("child_frame", "inertial")
                tf = self._open("transform", info)
            T = step.transform
            x, y, z, w = T.quat_xyzw.tolist()
            tf.push_sample([*T.translation.tolist(), w, x, y, z], ts)

    def close(self, ended: str = "complete") -> None:
        """Destroy every outlet (inlets see the streams end).

        Parameters
        ----------
        ended : str
            How the session ended (unused).
        """
        self.outlets.clear()
