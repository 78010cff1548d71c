"""Polar H10 chest strap: ECG, accelerometer and heart rate/RR over Bluetooth LE.

``protocol`` and ``heart_rate`` are pure codecs over bytes and never import bleak; the device client
:class:`PolarH10` needs the ``ble`` extra (``python -m pip install "hdtfusion[ble]"``).
"""

from . import heart_rate, protocol
from .client import Chunk, PolarError, PolarH10, scan

__all__ = ["Chunk", "PolarError", "PolarH10", "heart_rate", "protocol", "scan"]
