"""Input checks used at the public edge. Each returns the cleaned array or raises InputError."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError


def as_array(value: Any, name: str) -> np.ndarray:
    """Return ``np.asarray(value)``; an InputError for a ragged list or anything numpy cannot make an array of."""
    try:
        return np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"Expected `{name}` as an array, got {type(value).__name__}: {exc}") from exc


def as_float_array(value: Any, name: str) -> np.ndarray:
    """Convert to a float64 array, with a clear error for non-numeric input.

    Complex values are refused (numpy would keep their real part with a warning), and so are
    ragged lists and integers beyond a float's range.
    """
    try:
        arr = value if isinstance(value, np.ndarray) else np.asarray(value)
        if arr.dtype.kind == "c":
            raise InputError(f"Expected `{name}` to be real numbers, got complex values ({shown(value)}).")
        return arr.astype(np.float64, copy=False)
    except (TypeError, ValueError, OverflowError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"Expected `{name}` to be numeric, got {type(value).__name__}: {exc}") from exc


def check_shape(arr: np.ndarray, shape: tuple[int | None, ...], name: str) -> np.ndarray:
    """Check that ``arr`` has ``shape`` (``None`` matches any size)."""
    ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InputError(f"Expected `{name}` to have shape {want}, got {arr.shape}.")
    return arr


def check_finite(arr: np.ndarray, name: str) -> np.ndarray:
    """Raise if ``arr`` holds NaN or infinity, saying where."""
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))
        at = tuple(int(i) for i in bad[0])
        raise InputError(f"Expected `{name}` to be finite, found {len(bad)} non-finite value(s), first at index {at}.")
    return arr


def check_vector3(value: Any, name: str) -> np.ndarray:
    arr = check_shape(as_float_array(value, name), (3,), name)
    return check_finite(arr, name)


#: The largest coordinate magnitude a point may have (metres): far beyond any place, and small
#: enough that the squares of a frame's coordinates, summed, stay finite (a cross-covariance of
#: points at 1e200 overflows, and no SVD converges on it).
MAX_COORDINATE = 1e100


def beyond_coordinates(arr: np.ndarray) -> bool:
    """Tell whether ``arr`` holds an infinity or a value beyond ±:data:`MAX_COORDINATE`; NaN does not count.

    Two reductions that pass over NaN (``fmax``, ``fmin``) and no temporary array: the check costs
    less than ``isinf`` on long series.
    """
    if arr.size == 0:
        return False
    return bool(np.fmax.reduce(arr, axis=None) > MAX_COORDINATE or np.fmin.reduce(arr, axis=None) < -MAX_COORDINATE)


def first_beyond(arr: np.ndarray) -> tuple[tuple[int, ...], str]:
    """Return where the first entry of ``arr`` beyond ±:data:`MAX_COORDINATE` is, and what it is.

    For the error of an array that :func:`beyond_coordinates` found: its index, and ``"infinity"``
    or ``"a value beyond ±1e+100 m"``.
    """
    at = tuple(int(i) for i in np.argwhere(np.abs(arr) > MAX_COORDINATE)[0])
    return at, "infinity" if math.isinf(arr[at]) else f"a value beyond ±{MAX_COORDINATE:g} m"


def check_coordinates(arr: np.ndarray, name: str) -> np.ndarray:
    """Raise if ``arr`` holds an infinity or a value beyond :data:`MAX_COORDINATE` (NaN: unknown, allowed)."""
    if beyond_coordinates(arr):
        at, what = first_beyond(arr)
        if what == "infinity":
            raise InputError(f"Expected `{name}` to hold finite values or NaN (unknown), found infinity at {at}.")
        raise InputError(f"Expected `{name}` within ±{MAX_COORDINATE:g} (metres), found {float(arr[at])!r} at {at}.")
    return arr


def check_path(value: Any, what: str | None = None) -> Path:
    """Return ``value`` as a Path; an InputError (naming ``what``) for anything that is not a path."""
    if not isinstance(value, (str, os.PathLike)) or not str(value):
        raise InputError(f"Expected a path{f' to the {what}' if what else ''}, got {value!r}.")
    return Path(value)


def check_points(value: Any, name: str, *, allow_nan: bool = False) -> np.ndarray:
    """Return ``value`` as a float64 ``(N, 3)`` array: NaN allowed where ``allow_nan``, never inf.

    Never beyond :data:`MAX_COORDINATE` either.
    """
    arr = check_shape(as_float_array(value, name), (None, 3), name)
    if not allow_nan:
        check_finite(arr, name)
    return check_coordinates(arr, name)


def shown(value: Any, limit: int = 60) -> str:
    """Return ``repr(value)``, cut to about ``limit`` characters (an int of 400 digits says so)."""
    r = repr(value)
    return r if len(r) <= limit else f"{r[: limit - 20]}… ({len(r)} characters)"


def check_positive(value: Any, name: str, *, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"Expected `{name}` to be a finite number, got {shown(value)}.") from exc
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        cond = ">= 0" if allow_zero else "> 0"
        raise InputError(f"Expected `{name}` to be a finite number {cond}, got {shown(value)}.")
    return x


def check_stamp(value: Any, name: str = "stamp") -> float:
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"Expected `{name}` to be finite float seconds, got {shown(value)}.") from exc
    if not math.isfinite(x):
        raise InputError(f"Expected `{name}` to be finite seconds, got {shown(value)}.")
    return x
