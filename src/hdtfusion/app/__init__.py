"""The application built on the hdtfusion library.

The ``hdtfusion`` command line, the demo, the simulated lab session, the reports and the
live-session runtime.

Nothing here is loaded by ``import hdtfusion``; the library's math never imports this package.

**Whole recordings from a script or a notebook** (the MCAP adapter's extra ``mcap``), the same
functions the ``wellbeing`` command runs:

- :func:`ergonomics_of_recording` (path) -> joint angles, RULA, REBA and ISO zones of the inertial
  skeleton, per frame and per step;
- :func:`physiology_of_recording` (path) -> HRV and EDA windows and the whole recording's values;
- :func:`score_recording` (path) -> both;
- :func:`workcell_of_recording` (path, workcell, work_dir=...) -> the zones, visits, intrusions and
  the indicators per zone (aligning first when the recording holds no alignment).

They are loaded on first use, so ``import hdtfusion.app`` stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["ergonomics_of_recording", "physiology_of_recording", "score_recording", "workcell_of_recording"]

_WHERE = {
    "ergonomics_of_recording": "wellbeing",
    "score_recording": "wellbeing",
    "physiology_of_recording": "physiology_report",
    "workcell_of_recording": "workcell_report",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
