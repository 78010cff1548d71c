"""The Polar H10 as a live-session source."""

from __future__ import annotations

import numpy as np

from hdtfusion import streams as S
from hdtfusion.errors import ConfigError
from hdtfusion.streams import ClockWatch, Item

from .client import Chunk, PolarH10

RATES = {"ecg": 130.0}


def chunk_signals(c: Chunk) -> list[tuple[str, dict]]:
    """Return the signal records of one chunk as ``(stream, fields)``.

    The signal records of one chunk, ``(stream, fields)`` with the fields of
    ``hdtfusion_msgs/SignalChunk`` (what ``Recorder.write_signal`` takes): ECG and ACC as they come,
    HR with its RR intervals as a second record; nothing for a ``"gap"`` chunk.
    """
    if c.kind == "gap":
        return []
    out = [
        (
            c.kind,
            {
                "sensor": f"polar_h10_{c.kind}",
                "unit": c.unit,
                "stamps": c.host_stamps,
                "values": c.values,
                "sample_rate": RATES.get(c.kind, 0.0),
                "sensor_stamps_ns": c.sensor_stamps_ns,
            },
        )
    ]
    if c.kind == "hr" and c.rr_s:
        out.append(
            (
                "rr",
                {
                    "sensor": "polar_h10_rr",
                    "unit": "s",
                    "stamps": np.repeat(c.host_stamps[-1], len(c.rr_s)),
                    "values": np.array(c.rr_s),
                    "sample_rate": 0.0,
                },
            )
        )
    return out


async def polar_source(options: dict):
    """Options: ``address``, ``ecg`` (true), ``acc`` (rate or null), ``hr`` (true).

    Other keys go to :class:`PolarH10` (``timeout``, ...).
    """
    opts = {k: v for k, v in options.items() if k != "name"}
    address = opts.pop("address")
    # the strap's clock (ns since 2000-01-01 on the sensor) in seconds -> host seconds, per stream
    watches = {k: ClockWatch(f"polar_h10 {k} sensor time (s since 2000-01-01)") for k in ("ecg", "acc")}
    async with PolarH10(address, **opts) as strap:
        async for c in strap.chunks():
            w = watches.get(c.kind)
            if w is not None and len(c.sensor_stamps_ns):
                # host_ns = sensor_ns + offset_ns exactly; its float form, from the last sample
                offset = float(c.host_stamps[-1]) - int(c.sensor_stamps_ns[-1]) / 1e9
                clock = w.update(offset, float(c.host_stamps[-1]))
                if clock is not None:
                    yield clock
            for stream, fields in chunk_signals(c):
                yield Item(stream, "signal", float(fields["stamps"][-1]), fields)


#: The options of a ``polar_h10`` source and their checks.
OPTIONS = {
    "address": S.string,
    "ecg": S.boolean,
    "acc": S.optional(S.one_of(25, 50, 100, 200)),
    "acc_range": S.one_of(2, 4, 8),
    "hr": S.boolean,
    "timeout": S.positive,
    "reconnect": S.boolean,
    "max_backoff": S.positive,
    # Python objects, for a session built in code (a fake strap in tests): see PolarH10
    "client_factory": S.anything,
    "device_finder": S.anything,
}


def _check_polar(options: dict, key: str) -> dict:
    opts = S.check_options(options, OPTIONS, key)
    if "address" not in opts:
        raise ConfigError("missing the strap's Bluetooth address or advertised name", key=f"{key}.address")
    return opts


polar_source.check_options = _check_polar  # type: ignore[attr-defined]
