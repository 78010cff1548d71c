"""The simulator as a live source (kind ``sim``): a simulated session played in real time or faster."""

from __future__ import annotations

import asyncio
import dataclasses
import heapq
import math
import time
from collections.abc import AsyncIterator, Iterator
from typing import Any

from ... import streams as S
from ...errors import ConfigError
from ...streams import Item
from .plugins import register_source

__all__ = ["sim_source"]


async def sim_source(options: dict) -> AsyncIterator[Item]:
    """Yield a simulated session played at ``speed`` x real time, stamped in host time (``start_time`` = now).

    The markerless stream as ``reference``, the inertial one as ``moving``, and (unless ``physiology:
    false``) the worker's ECG and RR as a Polar H10 gives them (streams ``ecg``, ``rr``) and EDA as the
    PLUX does (``ch1_eda``).

    Parameters
    ----------
    options : dict
        ``speed``, ``physiology``, :class:`~hdtfusion.app.sim.ScenarioConfig` fields and ``name``.
    """
    from ..sim import ScenarioConfig, simulate

    opts = dict(options)
    speed = float(opts.pop("speed", 1.0))
    physiology_on = bool(opts.pop("physiology", True))
    opts.pop("name", None)
    fields = {f.name for f in dataclasses.fields(ScenarioConfig)}
    unknown = set(opts) - fields
    if unknown:
        raise ConfigError(f"unknown simulator option(s) {sorted(unknown)}", key="sources.sim")
    opts.setdefault("duration_s", 60.0)
    opts["start_time"] = time.time()
    # simulating takes a while: off the event loop, which goes on meanwhile
    session = await asyncio.get_running_loop().run_in_executor(None, simulate, ScenarioConfig(**opts))
    skeletons = (
        (stamp, "markerless" if ref else "inertial", "skeleton", skel, "reference" if ref else "moving")
        for stamp, ref, skel in session.events()
    )
    physiology = _physiology_events(session.physiology, opts["start_time"]) if physiology_on else iter(())
    t0 = wall0 = math.nan
    for stamp, stream, kind, payload, role in heapq.merge(skeletons, physiology, key=lambda e: e[0]):
        if math.isnan(t0):
            t0, wall0 = stamp, time.monotonic()
        due = (stamp - t0) / speed - (time.monotonic() - wall0)
        # behind schedule (overload): still yield to the loop, so the sinks, the status line and
        # Ctrl-C go on; the lag shows on the status line
        await asyncio.sleep(due if due > 0 else 0)
        yield Item(stream, kind, stamp, payload, role, max(-due, 0.0))


def _physiology_events(ph: Any, start: float) -> Iterator[tuple]:
    """Return the simulated worker's signal chunks as ``(stamp, stream, kind, fields, role)``."""
    if ph is None:
        return iter(())
    return ((stamp, stream, "signal", fields, None) for stamp, stream, fields in ph.chunks(start))


def _check_sim(options: dict, key: str) -> dict:
    from ..sim import ScenarioConfig

    spec: dict = {f.name: S.anything for f in dataclasses.fields(ScenarioConfig) if f.name != "start_time"}
    spec["speed"] = S.positive
    spec["physiology"] = S.boolean
    opts = S.check_options(options, spec, key)
    try:
        ScenarioConfig(**{k: v for k, v in opts.items() if k not in ("speed", "physiology")})
    except ConfigError as exc:
        raise ConfigError(exc.message, key=f"{key}.{exc.key}" if exc.key else key) from exc
    except TypeError as exc:
        raise ConfigError(str(exc), key=key) from exc
    return opts


sim_source.check_options = _check_sim  # type: ignore[attr-defined]
register_source("sim", sim_source)
