"""The standard Bluetooth Heart Rate Measurement characteristic (0x2A37)."""

from __future__ import annotations

from dataclasses import dataclass

from hdtfusion.errors import ProtocolError

from .._files import refuse_foreign

HEART_RATE_MEASUREMENT = "00002a37-0000-1000-8000-00805f9b34fb"
BATTERY_LEVEL = "00002a19-0000-1000-8000-00805f9b34fb"

__all__ = ["BATTERY_LEVEL", "HEART_RATE_MEASUREMENT", "HeartRateMeasurement", "parse_measurement"]


@dataclass(frozen=True)
class HeartRateMeasurement:
    """One Heart Rate Measurement notification.

    Attributes
    ----------
    heart_rate_bpm : int
    contact_supported : bool
    contact_detected : bool or None
        None when the sensor does not support contact detection.
    energy_expended_kj : int or None
    rr_intervals_1024 : tuple of int
        RR intervals as sent, in 1/1024 s.
    rr_intervals_s : tuple of float
        The same in seconds.
    """

    heart_rate_bpm: int
    contact_supported: bool
    contact_detected: bool | None
    energy_expended_kj: int | None
    rr_intervals_1024: tuple
    rr_intervals_s: tuple

    @property
    def rr_intervals_ms(self) -> tuple:
        """RR in ms rounded half-up, as the Polar SDK reports them."""
        return tuple(int(rr * 1000 / 1024 + 0.5) for rr in self.rr_intervals_1024)


@refuse_foreign("Bluetooth heart-rate measurement")
def parse_measurement(data: bytes) -> HeartRateMeasurement:
    """Decode a 0x2A37 notification: flags, HR (u8 or u16), [energy u16], then RR u16 values.

    Parameters
    ----------
    data : bytes
        The notification.

    Returns
    -------
    HeartRateMeasurement
        The heart rate, contact, energy and RR intervals.

    Examples
    --------
    >>> m = parse_measurement(bytes.fromhex("10 48 40 03"))
    >>> m.heart_rate_bpm, m.rr_intervals_1024, m.rr_intervals_s
    (72, (832,), (0.8125,))
    """
    data = bytes(data)
    if len(data) < 2:
        raise ProtocolError("heart rate measurement shorter than 2 bytes", data)
    flags = data[0]
    i = 1
    if flags & 0x01:
        if len(data) < 3:
            raise ProtocolError("heart rate measurement announces a 16-bit rate but is cut short", data)
        hr = int.from_bytes(data[1:3], "little")
        i = 3
    else:
        hr = data[1]
        i = 2
    supported = bool(flags & 0x04)
    detected = bool(flags & 0x02) if supported else None
    energy = None
    if flags & 0x08:
        if len(data) < i + 2:
            raise ProtocolError("heart rate measurement announces energy expended but is cut short", data)
        energy = int.from_bytes(data[i : i + 2], "little")
        i += 2
    rr: tuple = ()
    if flags & 0x10:
        rest = data[i:]
        if len(rest) % 2:
            raise ProtocolError("RR intervals are 16-bit values but an odd number of bytes follows", data)
        rr = tuple(int.from_bytes(rest[k : k + 2], "little") for k in range(0, len(rest), 2))
    elif len(data) > i:
        raise ProtocolError(f"{len(data) - i} unexpected trailing bytes after the heart rate", data)
    return HeartRateMeasurement(hr, supported, detected, energy, rr, tuple(v / 1024.0 for v in rr))
