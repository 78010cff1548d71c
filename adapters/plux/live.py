"""The biosignalsplux hub as a live-session source."""

from __future__ import annotations

from hdtfusion import streams as S
from hdtfusion.errors import ConfigError
from hdtfusion.streams import ClockWatch, Item

from .hub import Chunk, PluxHub
from .vendor import PluxError


def chunk_signals(chunk: Chunk, channels: dict) -> list[tuple[str, dict]]:
    """Return the signal records of one chunk, one per channel.

    ``(stream, fields)`` with the fields of ``hdtfusion_msgs/SignalChunk`` (what
    ``Recorder.write_signal`` takes).
    """
    return [
        (
            f"ch{port}_{channels[port]}",
            {
                "sensor": f"biosignalsplux_{channels[port]}",
                "unit": chunk.units[port],
                "stamps": chunk.timestamps,
                "values": values,
                "sample_rate": chunk.sampling_rate,
                "gaps": chunk.gaps,
            },
        )
        for port, values in chunk.values.items()
    ]


async def plux_source(options: dict):
    """Options: ``address``, ``channels`` ({port: sensor}), ``rate`` (1000), ``resolution`` (16), ``api_path``.

    One item per channel per chunk.
    """
    channels = {int(k): v for k, v in dict(options.get("channels", {1: "eda"})).items()}
    rate = int(options.get("rate", 1000))
    hub = PluxHub(
        options["address"], channels, rate, int(options.get("resolution", 16)), api_path=options.get("api_path")
    )
    watch = ClockWatch("biosignalsplux sample counter", scale=1.0 / rate)  # host = seq / rate + offset
    with hub:
        async for chunk in hub.achunks(max_samples=max(rate // 10, 1)):
            if len(chunk.timestamps):
                clock = watch.update(
                    float(chunk.timestamps[0]) - int(chunk.sequence[0]) / rate, float(chunk.timestamps[-1])
                )
                if clock is not None:
                    yield clock
            for stream, fields in chunk_signals(chunk, channels):
                yield Item(stream, "signal", float(chunk.timestamps[-1]), fields)


#: The options of a ``plux`` source and their checks (the values are checked together by
#: :class:`PluxHub`, whose constructor touches no device).
OPTIONS = {
    "address": S.string,
    "channels": S.anything,
    "rate": S.number(low=1, integer=True),
    "resolution": S.one_of(8, 16),
    "api_path": S.optional(S.string),
}


def _check_plux(options: dict, key: str) -> dict:
    opts = S.check_options(options, OPTIONS, key)
    if "address" not in opts:
        raise ConfigError("missing the hub's address (e.g. BTH00:07:80:4D:2E:76)", key=f"{key}.address")
    channels = opts.get("channels", {1: "eda"})
    if not isinstance(channels, dict):
        raise ConfigError(f"expected a mapping of port to sensor, got {channels!r}", key=f"{key}.channels")
    try:
        PluxHub(
            opts["address"],
            {int(k): v for k, v in channels.items()},
            opts.get("rate", 1000),
            opts.get("resolution", 16),
            api_path=opts.get("api_path"),
        )
    except (PluxError, TypeError, ValueError) as exc:
        raise ConfigError(str(exc), key=key) from exc
    return opts


plux_source.check_options = _check_plux  # type: ignore[attr-defined]
