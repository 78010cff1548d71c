"""The biosignalsplux hub as a live-session source."""

from __future__ import annotations

from hdtfusion.live import Item

from .hub import PluxHub


async def plux_source(options: dict):
    """Options: ``address``, ``channels`` ({port: sensor}), ``rate`` (1000), ``resolution`` (16),
    ``api_path``. One item per channel per chunk."""
    channels = {int(k): v for k, v in dict(options.get("channels", {1: "eda"})).items()}
    hub = PluxHub(
        options["address"],
        channels,
        int(options.get("rate", 1000)),
        int(options.get("resolution", 16)),
        api_path=options.get("api_path"),
    )
    with hub:
        async for chunk in hub.achunks(max_samples=max(int(options.get("rate", 1000)) // 10, 1)):
            for port, values in chunk.values.items():
                payload = {
                    "sensor": f"biosignalsplux_{channels[port]}",
                    "unit": chunk.units[port],
                    "stamps": chunk.timestamps,
                    "values": values,
                    "sample_rate": chunk.sampling_rate,
                    "gaps": chunk.gaps,
                }
                yield Item(f"ch{port}_{channels[port]}", "signal", float(chunk.timestamps[-1]), payload)
