"""The Polar Measurement Data (PMD) protocol.

Commands, control-point responses, settings, features and data frames, as pure functions over bytes
(no Bluetooth here; importing this never imports bleak).

Layouts (docs/sensors.md): a command is ``[op][type | recording << 7][params]``; a response indication
is ``F0 op type status more [params]``; settings are TLVs ``[type][count][count × value]``; a data
notification is ``[type][u64 timestamp, ns since 2000-01-01, of the last sample][frame type][payload]``
with frame-type bit 7 meaning delta-compressed.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from hdtfusion.errors import ProtocolError

from .._files import refuse_foreign

__all__ = [
    "H10_RESET_EPOCH_NS",
    "MEASUREMENT_TYPES",
    "PMD_CONTROL_POINT",
    "PMD_DATA",
    "PMD_SERVICE",
    "POLAR_EPOCH_UNIX_NS",
    "STATUS_NAMES",
    "ControlPointResponse",
    "PmdFrame",
    "ProtocolError",
    "encode_settings",
    "get_settings_command",
    "measurement_type_id",
    "parse_control_point_response",
    "parse_data_frame",
    "parse_features",
    "parse_settings",
    "sample_timestamps",
    "start_command",
    "stop_command",
]

PMD_SERVICE = "fb005c80-02e7-f387-1cad-8acd2d8df0c8"
PMD_CONTROL_POINT = "fb005c81-02e7-f387-1cad-8acd2d8df0c8"
PMD_DATA = "fb005c82-02e7-f387-1cad-8acd2d8df0c8"

MEASUREMENT_TYPES = {
    0: "ecg", 1: "ppg", 2: "acc", 3: "ppi", 5: "gyro", 6: "mag", 7: "skin_temp", 9: "sdk_mode",
    10: "location", 11: "pressure", 12: "temperature", 13: "offline_recording", 14: "offline_hr",
}  # fmt: skip
_TYPE_IDS = {v: k for k, v in MEASUREMENT_TYPES.items()}

STATUS_NAMES = {
    0: "SUCCESS", 1: "ERROR_INVALID_OP_CODE", 2: "ERROR_INVALID_MEASUREMENT_TYPE", 3: "ERROR_NOT_SUPPORTED",
    4: "ERROR_INVALID_LENGTH", 5: "ERROR_INVALID_PARAMETER", 6: "ERROR_ALREADY_IN_STATE",
    7: "ERROR_INVALID_RESOLUTION", 8: "ERROR_INVALID_SAMPLE_RATE", 9: "ERROR_INVALID_RANGE",
    10: "ERROR_INVALID_MTU", 11: "ERROR_INVALID_NUMBER_OF_CHANNELS", 12: "ERROR_INVALID_STATE",
    13: "ERROR_DEVICE_IN_CHARGER", 14: "ERROR_DISK_FULL",
}  # fmt: skip

# setting type -> (name, value size in bytes, struct code)
_SETTINGS = {
    0: ("sample_rate", 2, "H"),
    1: ("resolution", 2, "H"),
    2: ("range", 2, "H"),
    3: ("range_milliunit", 4, "i"),
    4: ("channels", 1, "B"),
    5: ("factor", 4, "f"),
    6: ("security", 16, None),
}
_SETTING_IDS = {v[0]: k for k, v in _SETTINGS.items()}

_FEATURES_1 = {0: "ecg", 1: "ppg", 2: "acc", 3: "ppi", 5: "gyro", 6: "mag", 7: "skin_temp"}
_FEATURES_2 = {1: "sdk_mode", 2: "location", 3: "pressure", 4: "temperature", 5: "offline_recording", 6: "offline_hr"}

#: Unix ns of the Polar epoch 2000-01-01T00:00:00 (sensor time + this = Unix time, if the clock was set).
POLAR_EPOCH_UNIX_NS = 946_684_800_000_000_000
#: After a shutdown the H10's clock restarts at 2019-01-01 (in sensor ns since 2000).
H10_RESET_EPOCH_NS = 599_616_000_000_000_000

DEFAULT_RATES = {0: 130.0}


def measurement_type_id(measurement_type: int | str) -> int:
    """Return the numeric measurement type of ``0``/``"ecg"``, ``2``/``"acc"``, ...

    Parameters
    ----------
    measurement_type : int or str
        A measurement type's id or name.

    Returns
    -------
    int
        Its id.
    """
    if isinstance(measurement_type, str):
        key = measurement_type.lower()
        if key not in _TYPE_IDS:
            raise ProtocolError(f"unknown measurement type {measurement_type!r}; known: {sorted(_TYPE_IDS)}")
        return _TYPE_IDS[key]
    if isinstance(measurement_type, bool) or not isinstance(measurement_type, (int, np.integer)):
        raise ProtocolError(f"unknown measurement type {measurement_type!r}; known: {sorted(_TYPE_IDS)}")
    t = int(measurement_type)
    if t not in MEASUREMENT_TYPES:
        raise ProtocolError(f"unknown measurement type {measurement_type!r}; known: {sorted(MEASUREMENT_TYPES)}")
    return t


def _type_byte(measurement_type, offline: bool = False) -> int:
    return measurement_type_id(measurement_type) | (0x80 if offline else 0)


def get_settings_command(measurement_type: int | str) -> bytes:
    """``01 <type>``: ask for the settings a measurement supports (exactly 2 bytes).

    Parameters
    ----------
    measurement_type : int or str
        The measurement (``0``/``"ecg"``, ``2``/``"acc"``, ...).

    Returns
    -------
    bytes
        The command.

    Examples
    --------
    >>> get_settings_command("acc").hex(" ")
    '01 02'
    """
    return bytes([1, _type_byte(measurement_type)])


def stop_command(measurement_type: int | str) -> bytes:
    """``03 <type>``: stop a measurement.

    Parameters
    ----------
    measurement_type : int or str
        The measurement.

    Returns
    -------
    bytes
        The command.

    Examples
    --------
    >>> stop_command("ecg").hex(" ")
    '03 00'
    """
    return bytes([3, _type_byte(measurement_type)])


def encode_settings(settings: dict) -> bytes:
    """Encode settings TLVs with one value each, in the dict's order.

    The names are those :func:`parse_settings` gives.

    Parameters
    ----------
    settings : dict
        Setting name -> value.

    Returns
    -------
    bytes
        The TLVs.
    """
    if not isinstance(settings, Mapping):
        raise ProtocolError(f"expected the settings as a mapping of name to value, got {type(settings).__name__}")
    out = bytearray()
    for name, value in settings.items():
        if name not in _SETTING_IDS:
            raise ProtocolError(f"unknown setting {name!r}; known: {sorted(_SETTING_IDS)}")
        sid = _SETTING_IDS[name]
        _, size, code = _SETTINGS[sid]
        values = value if isinstance(value, (tuple, list)) else (value,)
        out += bytes([sid, len(values)])
        for v in values:
            if code is None:
                if not isinstance(v, (bytes, bytearray)):
                    raise ProtocolError(f"setting {name!r} needs {size} bytes, got {v!r}")
                raw = bytes(v)
                if len(raw) != size:
                    raise ProtocolError(f"setting {name!r} needs {size} bytes, got {len(raw)}")
                out += raw
                continue
            try:
                out += struct.pack("<" + code, v if code == "f" else int(v))
            except (struct.error, TypeError, ValueError, OverflowError) as exc:
                raise ProtocolError(f"setting {name!r}: value {v!r} does not fit ({exc})") from exc
    return bytes(out)


def start_command(measurement_type: int | str, settings: dict, offline: bool = False) -> bytes:
    """``02 <type> <settings TLVs>``: start a measurement.

    Parameters
    ----------
    measurement_type : int or str
        The measurement.
    settings : dict
        Setting name -> value.
    offline : bool
        Start an offline recording instead of a stream.

    Returns
    -------
    bytes
        The command.

    Examples
    --------
    >>> start_command("ecg", {"sample_rate": 130, "resolution": 14}).hex(" ")
    '02 00 00 01 82 00 01 01 0e 00'
    """
    return bytes([2, _type_byte(measurement_type, offline)]) + encode_settings(settings)


@refuse_foreign("Polar PMD")
def parse_settings(data: bytes) -> dict:
    """Parse settings TLVs into a mapping of name to the values offered.

    Settings TLVs -> ``{"sample_rate": (25, 50, 100, 200), "range": (2, 4, 8), ...}``.

    Parameters
    ----------
    data : bytes
        The TLVs.

    Returns
    -------
    dict
        Setting name -> the values offered.

    Examples
    --------
    >>> parse_settings(bytes.fromhex("00 01 82 00 01 01 0e 00"))
    {'sample_rate': (130,), 'resolution': (14,)}
    """
    data = bytes(data)
    out: dict = {}
    i = 0
    while i < len(data):
        if i + 2 > len(data):
            raise ProtocolError(f"settings TLV cut short at byte {i}", data)
        sid, count = data[i], data[i + 1]
        i += 2
        if sid not in _SETTINGS:
            raise ProtocolError(f"unknown setting type {sid} at byte {i - 2}", data)
        name, size, code = _SETTINGS[sid]
        end = i + size * count
        if end > len(data):
            raise ProtocolError(f"setting {name!r} announces {count} values of {size} bytes but the data ends", data)
        vals: tuple
        if code is None:
            vals = tuple(data[i + k * size : i + (k + 1) * size] for k in range(count))
        else:
            vals = struct.unpack_from("<" + code * count, data, i)
            if code == "f":
                vals = tuple(float(np.float32(v)) for v in vals)
        out[name] = out.get(name, ()) + tuple(vals)
        i = end
    return out


@dataclass(frozen=True)
class ControlPointResponse:
    """A control-point indication ``F0 op type status more params``."""

    op_code: int
    measurement_type: int
    status: int
    status_name: str
    more: bool
    settings: dict = field(default_factory=dict)
    params: bytes = b""

    @property
    def ok(self) -> bool:
        """Tell whether the device accepted the command."""
        return self.status == 0


@refuse_foreign("Polar PMD")
def parse_control_point_response(data: bytes) -> ControlPointResponse:
    """Parse a control-point indication.

    Settings are parsed only on success, as the SDK does; a 1-byte parameter block (the H10's
    ACC start reply ``F0 02 02 00 00 01``) is a reserved byte, not settings.

    Parameters
    ----------
    data : bytes
        The indication.

    Returns
    -------
    ControlPointResponse
        The reply.

    Examples
    --------
    >>> r = parse_control_point_response(bytes.fromhex("f0 01 02 00 00 00 01 c8 00 01 01 10 00"))
    >>> r.status_name, r.settings
    ('SUCCESS', {'sample_rate': (200,), 'resolution': (16,)})
    """
    data = bytes(data)
    if len(data) < 5:
        raise ProtocolError("control-point response shorter than 5 bytes", data)
    if data[0] != 0xF0:
        kind = "a 'measurement stopped' notice" if data[0] == 0x01 else "not a response"
        raise ProtocolError(f"control-point indication starts with {data[0]:#04x} ({kind}), expected 0xf0", data)
    op, mtype, status, more = data[1], data[2] & 0x7F, data[3], data[4] != 0
    params = data[5:]
    settings = {}
    if status == 0 and len(params) > 1 and op == 1:
        settings = parse_settings(params)
    elif status == 0 and len(params) > 1 and op == 2:
        try:  # a start reply may carry the factor (Verity ACC: 05 01 <f32>)
            settings = parse_settings(params)
        except ProtocolError:
            settings = {}
    return ControlPointResponse(
        op, mtype, status, STATUS_NAMES.get(status, f"UNKNOWN_{status}"), more, settings, params
    )


@refuse_foreign("Polar PMD")
def parse_features(data: bytes) -> frozenset:
    """Return the feature bitmap of a control-point *read* (``0F`` + bitmaps) -> ``{"ecg", "acc", ...}``.

    Parameters
    ----------
    data : bytes
        The control point's value.

    Returns
    -------
    frozenset of str
        The measurements offered.

    Examples
    --------
    >>> sorted(parse_features(bytes.fromhex("0f 05 00")))
    ['acc', 'ecg']
    """
    data = bytes(data)
    if len(data) < 2 or data[0] != 0x0F:
        raise ProtocolError("feature read must start with 0x0f and hold at least one bitmap byte", data)
    names = {n for bit, n in _FEATURES_1.items() if data[1] >> bit & 1}
    if len(data) > 2:
        names |= {n for bit, n in _FEATURES_2.items() if data[2] >> bit & 1}
    return frozenset(names)


@dataclass(frozen=True)
class PmdFrame:
    """One decoded data notification.

    Attributes
    ----------
    measurement_type : int
        0 ECG, 2 ACC, ...
    timestamp_ns : int
        Sensor time of the last sample (ns since 2000-01-01 on the sensor's clock).
    frame_type : int
        Without the compression bit.
    compressed : bool
    samples : ndarray
        ``(n,)`` µV for ECG, ``(n, 3)`` mG for ACC.
    sample_timestamps_ns : ndarray of int64, shape (n,)
        Per-sample sensor times (:func:`sample_timestamps`).
    """

    measurement_type: int
    timestamp_ns: int
    frame_type: int
    compressed: bool
    samples: np.ndarray
    sample_timestamps_ns: np.ndarray

    @property
    def kind(self) -> str:
        """Return the measurement type's name (``ecg``, ``acc``, ...)."""
        return MEASUREMENT_TYPES.get(self.measurement_type, str(self.measurement_type))


def _signed(values: np.ndarray, bits: int) -> np.ndarray:
    sign = 1 << (bits - 1)
    return (values ^ sign) - sign


def _le_ints(raw: bytes, width: int, signed: bool = True) -> np.ndarray:
    """Little-endian integers of ``width`` bytes packed back to back."""
    a = np.frombuffer(raw, dtype=np.uint8).reshape(-1, width).astype(np.int64)
    v = np.zeros(a.shape[0], dtype=np.int64)
    for k in range(width):
        v |= a[:, k] << (8 * k)
    return _signed(v, 8 * width) if signed else v


def _delta_decode(payload: bytes, channels: int, resolution_bits: int, data: bytes) -> np.ndarray:
    """Delta-compressed samples.

    A reference sample, then blocks of ``[width][count]`` + an LSB-first bit stream of interleaved,
    sign-extended deltas.
    """
    ref_bytes = math.ceil(resolution_bits / 8)
    head = channels * ref_bytes
    if len(payload) < head:
        raise ProtocolError(f"delta frame shorter than its {head}-byte reference sample", data)
    ref = _le_ints(payload[:head], ref_bytes)
    rows = [ref[None, :]]
    i = head
    while i < len(payload):
        if i + 2 > len(payload):
            raise ProtocolError(f"delta block header cut short at payload byte {i}", data)
        width, count = payload[i], payload[i + 1]
        i += 2
        if width == 0 or width > 32:
            raise ProtocolError(f"delta block with an impossible bit width {width}", data)
        nbits = width * count * channels
        nbytes = (nbits + 7) // 8
        if i + nbytes > len(payload):
            raise ProtocolError(f"delta block of {count} samples x {width} bits runs past the end of the frame", data)
        block = np.frombuffer(payload[i : i + nbytes], dtype=np.uint8)
        i += nbytes
        if count == 0:
            continue
        bits = np.unpackbits(block, bitorder="little")[:nbits].reshape(-1, width).astype(np.int64)
        deltas = _signed((bits << np.arange(width, dtype=np.int64)).sum(axis=1), width).reshape(count, channels)
        rows.append(deltas)
    return np.cumsum(np.concatenate(rows, axis=0), axis=0)


def _round_half_even(num: int, den: int) -> int:
    q, r = divmod(num, den)
    if 2 * r > den or (2 * r == den and q % 2):
        q += 1
    return q


def sample_timestamps(
    timestamp_ns: int, n: int, previous_timestamp_ns: int | None, sample_rate_hz: float | None, data: bytes = b""
) -> np.ndarray:
    """Return the sensor time of each sample of a frame.

    Per-sample sensor times: spread from the previous frame's timestamp when known, else back from
    this one at the sample rate; the last sample is exactly ``timestamp_ns`` (the SDK's rule).

    Parameters
    ----------
    timestamp_ns : int
        The frame's timestamp (its last sample), ns.
    n : int
        The frame's samples.
    previous_timestamp_ns : int or None
        The previous frame's timestamp.
    sample_rate_hz : float or None
        The rate, for a first frame.
    data : bytes
        The frame, named by an error.

    Returns
    -------
    ndarray of int, shape (n,)
        Nanoseconds.
    """
    ints = (timestamp_ns, n) + (() if previous_timestamp_ns is None else (previous_timestamp_ns,))
    if any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) for v in ints) or n < 0:
        raise ProtocolError(f"expected integer timestamps (ns) and a sample count, got {ints!r}", data)
    rate_ok = isinstance(sample_rate_hz, (int, float)) and not isinstance(sample_rate_hz, bool)
    if sample_rate_hz is not None and not (rate_ok and sample_rate_hz == sample_rate_hz):  # NaN: not a rate
        raise ProtocolError(f"expected a sample rate in Hz, got {sample_rate_hz!r}", data)
    if n == 0:
        return np.empty(0, dtype=np.int64)
    # Exact rational arithmetic with ties to even (Python's and Kotlin's round): sensor times are
    # ~1e18 ns, beyond float64's integer precision.
    if previous_timestamp_ns is not None:
        span = timestamp_ns - previous_timestamp_ns
        out = np.array(
            [_round_half_even(previous_timestamp_ns * n + span * (i + 1), n) for i in range(n)], dtype=np.int64
        )
    else:
        if not sample_rate_hz or sample_rate_hz <= 0:
            raise ProtocolError("the first frame of a stream needs the sample rate to date its samples", data)
        period = Fraction(10**9) / Fraction(sample_rate_hz).limit_denominator(10**6)
        num, den = period.numerator, period.denominator
        out = np.array(
            [_round_half_even(timestamp_ns * den - num * (n - 1 - i), den) for i in range(n)], dtype=np.int64
        )
    out[-1] = timestamp_ns
    if (np.diff(out) <= 0).any() or out[0] < 0:
        raise ProtocolError(
            f"frame timestamp {timestamp_ns} does not follow the previous one ({previous_timestamp_ns}): "
            "sample times would not increase",
            data,
        )
    return out


@refuse_foreign("Polar PMD")
def parse_data_frame(
    data: bytes,
    *,
    previous_timestamp_ns: int | None = None,
    sample_rate_hz: float | None = None,
    factor: float = 1.0,
    channels: int | None = None,
    resolution_bits: int | None = None,
) -> PmdFrame:
    """Decode a PMD data notification (ECG or ACC).

    Parameters
    ----------
    data : bytes
        The notification.
    previous_timestamp_ns : int, optional
        Timestamp of the previous frame of the same stream (dates the samples in between).
    sample_rate_hz : float, optional
        Needed to date the first frame of a stream (ECG defaults to 130 Hz).
    factor : float
        Multiplier returned by the start reply, if any (applied to compressed ACC).
    channels, resolution_bits : int, optional
        For delta frames (ACC defaults: 3 channels, 16 bits).

    Returns
    -------
    PmdFrame
        The frame's type, timestamp, samples and their sensor times.

    Examples
    --------
    >>> frame = bytes([0]) + (10**9).to_bytes(8, "little") + bytes([0]) + bytes.fromhex("ff ff ff 64 00 00")
    >>> f = parse_data_frame(frame)
    >>> f.samples.tolist(), f.sample_timestamps_ns.tolist()
    ([-1.0, 100.0], [992307692, 1000000000])
    """
    data = bytes(data)
    if len(data) < 10:
        raise ProtocolError("PMD data frame shorter than its 10-byte header", data)
    mtype = data[0] & 0x3F
    ts = int.from_bytes(data[1:9], "little")
    compressed = bool(data[9] & 0x80)
    ftype = data[9] & 0x7F
    rate = sample_rate_hz if sample_rate_hz else DEFAULT_RATES.get(mtype)
    if mtype == 0:
        samples = _ecg_samples(data, ftype, compressed)
    elif mtype == 2:
        samples = _acc_samples(data, ftype, compressed, channels or 3, resolution_bits or 16, factor)
    else:
        raise ProtocolError(
            f"measurement type {mtype} ({MEASUREMENT_TYPES.get(mtype, 'unknown')}) frames are not decoded by hdtfusion",
            data,
        )
    stamps = sample_timestamps(ts, samples.shape[0], previous_timestamp_ns, rate, data)
    return PmdFrame(mtype, ts, ftype, compressed, samples, stamps)


def _ecg_samples(data: bytes, ftype: int, compressed: bool) -> np.ndarray:
    """Return an ECG frame's samples in uV: 3-byte signed integers (type 0), or 14 bits of 3 bytes (type 1)."""
    payload = data[10:]
    if compressed:
        raise ProtocolError("compressed ECG frames are not supported (the H10 never sends them)", data)
    if ftype not in (0, 1):
        raise ProtocolError(f"ECG frame type {ftype} is not supported", data)
    if len(payload) % 3:
        raise ProtocolError(
            f"ECG type-{ftype} payload of {len(payload)} bytes is not a whole number of 3-byte samples", data
        )
    if ftype == 0:
        return _le_ints(payload, 3).astype(np.float64)
    a = np.frombuffer(payload, dtype=np.uint8).reshape(-1, 3).astype(np.int64)
    return _signed(a[:, 0] | ((a[:, 1] & 0x3F) << 8), 14).astype(np.float64)


def _acc_samples(data: bytes, ftype: int, compressed: bool, ch: int, bits: int, factor: float) -> np.ndarray:
    """Return an accelerometer frame's samples ``(n, ch)``: delta-compressed, or 1-3 byte integers (mG)."""
    payload = data[10:]
    if compressed:
        if ftype not in (0, 1):
            raise ProtocolError(f"compressed ACC frame type {ftype} is not supported", data)
        raw = _delta_decode(payload, ch, bits, data).astype(np.float64)
        if ftype == 0:  # raw x factor = g; mG as the SDK gives it (float32, truncated)
            return np.trunc(raw.astype(np.float32) * np.float32(factor) * np.float32(1000.0)).astype(np.float64)
        return raw * factor if factor != 1.0 else raw
    width = {0: 1, 1: 2, 2: 3}.get(ftype)
    if width is None:
        raise ProtocolError(f"ACC frame type {ftype} is not supported", data)
    if len(payload) % (width * ch):
        raise ProtocolError(f"ACC payload of {len(payload)} bytes is not whole samples of {ch} x {width} bytes", data)
    return _le_ints(payload, width).reshape(-1, ch).astype(np.float64)
