r"""Transfer functions of biosignalsplux sensors: raw ADC values to physical units.

.. math::

    \mathrm{EDA}_{\mu S} = \frac{raw}{2^n}\,\frac{V_{CC}}{0.12}, \qquad
    \mathrm{ECG}_{mV} = \left(\frac{raw}{2^n} - \frac{1}{2}\right)\frac{V_{CC}}{1019}\,1000

with :math:`n` the resolution in bits and :math:`V_{CC} = 3\,V` (PLUX's EDA and ECG sensor
datasheets; EDA spans 0-25 µS, ECG ±1.47 mV).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hdtfusion.errors import InputError

__all__ = ["EDA_SUPPLY", "SENSOR_UNITS", "ecg_millivolts", "eda_microsiemens", "to_physical"]

SENSOR_UNITS = {"eda": "uS", "ecg": "mV"}


def _raw(raw: Any, resolution_bits: int) -> tuple[np.ndarray, int]:
    if isinstance(resolution_bits, bool) or int(resolution_bits) != resolution_bits or not 1 <= resolution_bits <= 24:
        raise InputError(
            f"Expected `resolution_bits` to be an integer in 1..24 (biosignalsplux: 8 or 16), got {resolution_bits!r}."
        )
    arr = np.asarray(raw, dtype=np.float64)
    full = 2 ** int(resolution_bits)
    if arr.size and (np.nanmin(arr) < 0 or np.nanmax(arr) >= full):
        raise InputError(
            f"Expected raw values in 0..{full - 1} for {resolution_bits}-bit data, got "
            f"{np.nanmin(arr):g}..{np.nanmax(arr):g}."
        )
    return arr, full


def eda_microsiemens(raw: Any, resolution_bits: int, vcc: float = 3.0, gain: float = 0.12) -> np.ndarray:
    """Electrodermal activity in µS from raw values (vectorised): ``raw / 2**n * vcc / gain``.

    biosignalsplux: ``vcc`` 3.0 V, ``gain`` 0.12; BITalino (r)evolution: 3.3 V and 0.132 (both
    give 25 µS full scale).

    Parameters
    ----------
    raw : array_like
        Raw ADC values.
    resolution_bits : int
        The ADC's resolution.
    vcc : float
        The supply, V.
    gain : float
        The sensor's gain.

    Returns
    -------
    ndarray
        µS.

    Examples
    --------
    >>> eda_microsiemens([0, 32768], 16).tolist()
    [0.0, 12.5]
    """
    arr, full = _raw(raw, resolution_bits)
    return arr / full * float(vcc) / float(gain)


def ecg_millivolts(raw: Any, resolution_bits: int, vcc: float = 3.0) -> np.ndarray:
    """ECG in mV from raw values of the biosignalsplux ECG sensor (vectorised).

    Parameters
    ----------
    raw : array_like
        Raw ADC values.
    resolution_bits : int
        The ADC's resolution.
    vcc : float
        The supply, V.

    Returns
    -------
    ndarray
        mV.

    Examples
    --------
    >>> ecg_millivolts([128], 8).tolist()
    [0.0]
    """
    arr, full = _raw(raw, resolution_bits)
    return (arr / full - 0.5) * float(vcc) / 1019.0 * 1000.0


#: EDA supply voltage and gain of devices whose EDA sensor differs from the biosignalsplux one.
EDA_SUPPLY = {"bitalino_rev": (3.3, 0.132), "bitalino": (3.3, 0.132)}


def to_physical(
    sensor: str, raw: Any, resolution_bits: int, vcc: float = 3.0, *, device: str = "biosignalsplux"
) -> tuple[np.ndarray, str]:
    """``(values, unit)`` for a sensor type; unknown types stay raw with unit ``"adc"``.

    A ``device`` listed in :data:`EDA_SUPPLY` (a BITalino) uses its own EDA supply and gain.

    Parameters
    ----------
    sensor : str
        ``eda``, ``ecg``, or another type (kept raw).
    raw : array_like
        Raw ADC values.
    resolution_bits : int
        The ADC's resolution.
    vcc : float
        The supply, V.
    device : str
        The device's name.

    Returns
    -------
    values : ndarray
        In the unit.
    unit : str
        ``uS``, ``mV`` or ``adc``.
    """
    if sensor == "eda":
        eda_vcc, gain = EDA_SUPPLY.get(str(device).lower(), (vcc, 0.12))
        return eda_microsiemens(raw, resolution_bits, eda_vcc, gain), "uS"
    if sensor == "ecg":
        return ecg_millivolts(raw, resolution_bits, vcc), "mV"
    arr, _ = _raw(raw, resolution_bits)
    return arr, "adc"
