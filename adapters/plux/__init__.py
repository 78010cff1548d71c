"""PLUX biosignalsplux: EDA, ECG and any analog channel in physical units.

PLUX biosignalsplux: EDA, ECG and any analog channel in physical units, live and from OpenSignals recordings.



PLUX's Python API is a compiled module ``plux`` that PLUX distributes itself (see
:data:`vendor.WHERE_TO_GET`); the ``plux`` extra installs nothing from PyPI. The transfer
functions and the OpenSignals reader need no vendor module.
"""

from .hub import MAX_RATE, Chunk, PluxHub
from .opensignals import read_opensignals
from .transfer import SENSOR_UNITS, ecg_millivolts, eda_microsiemens, to_physical
from .vendor import WHERE_TO_GET, PluxError, find_plux_module

__all__ = [
    "MAX_RATE",
    "SENSOR_UNITS",
    "WHERE_TO_GET",
    "Chunk",
    "PluxError",
    "PluxHub",
    "ecg_millivolts",
    "eda_microsiemens",
    "find_plux_module",
    "read_opensignals",
    "to_physical",
]
