"""Input checks shared by the physiology functions."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from .._validation import as_float_array, check_finite, check_positive, check_shape
from ..errors import InputError


def signal(value: Any, name: str, *, min_len: int = 1) -> np.ndarray:
    """Return a finite float64 1-D array with at least ``min_len`` samples."""
    arr = check_finite(check_shape(as_float_array(value, name), (None,), name), name)
    if len(arr) < min_len:
        raise InputError(f"Expected `{name}` to hold at least {min_len} samples, got {len(arr)}.")
    return arr


#: The highest sampling rate the physiology functions take (Hz): their cost follows the rate (filter
#: lengths, analysis grids), so a rate is checked before anything is allocated.
MAX_RATE_HZ = 100_000.0


def rate(value: Any, name: str = "sampling_rate_hz", *, low: float = 0.0, high: float = MAX_RATE_HZ) -> float:
    """Return a sampling rate in Hz, in ``[low, high]``."""
    fs = check_positive(value, name)
    if fs < low:
        raise InputError(f"Expected `{name}` to be at least {low:g} Hz, got {fs:g}.")
    if fs > high:
        raise InputError(f"Expected `{name}` to be at most {high:g} Hz, got {fs:g}.")
    return fs


#: The longest interval between beats taken for seconds (s).
MAX_INTERVAL_S = 5.0
#: The shortest (s), a tenth of the finest RR resolution in use (Polar's 1/1024 s). Shorter is no
#: interval between two beats (a detector's double detection is tens of milliseconds, which the
#: cleaning flags); 1e-308 s gave an infinite heart rate and a periodogram of coincident beats.
MIN_INTERVAL_S = 1e-4


def are_seconds(rr: np.ndarray) -> np.ndarray:
    """Which of the intervals ``rr`` are beat intervals in seconds: finite and in [0.1 ms, 5 s)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(rr) & (rr >= MIN_INTERVAL_S) & (rr < MAX_INTERVAL_S)


def intervals(value: Any, name: str = "rr_s") -> np.ndarray:
    """RR/NN intervals in seconds: finite, 1-D, each in [0.1 ms, 5 s) (anything else is not seconds)."""
    arr = signal(value, name)
    bad = np.flatnonzero(~are_seconds(arr))
    if len(bad):
        raise InputError(
            f"Expected `{name}` in seconds, each in [0.0001, 5) s; {len(bad)} value(s) are not, first "
            f"{float(arr[bad[0]])!r} at index {bad[0]} (milliseconds? divide by 1000)."
        )
    return arr


class AsDict:
    """Mixin of the result records: ``as_dict()`` gives their fields as a plain dict."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]
