r"""Evaluation of an alignment against ground truth: position and heading errors, drift, latency.

Pure functions on arrays; the demo's evaluation of a simulated session against its truth is in
the application (``hdtfusion.app.evaluation``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._validation import as_float_array, check_shape
from .errors import InputError
from .rotations import rotation_angle
from .transform import Transform

__all__ = [
    "aligned_positions",
    "angle_difference",
    "apply_transforms",
    "distance_from_identity",
    "heading",
    "linear_rate",
    "position_error",
    "smooth_positions",
    "summary",
]


def summary(values: Any, percentiles: tuple[float, ...] = (50, 95)) -> dict[str, float]:
    """``{"p50": ..., "p95": ..., "max": ...}`` of the finite values (NaN entries ignored; all NaN if none).

    Parameters
    ----------
    values : array_like
        Any numbers.
    percentiles : tuple of float
        The percentiles to give.

    Returns
    -------
    dict of str to float
        ``p<k>`` for each percentile, and ``max``.

    Examples
    --------
    >>> summary([1.0, 2.0, 3.0, float("nan")])
    {'p50': 2.0, 'p95': 2.9, 'max': 3.0}
    """
    v = as_float_array(values, "values").ravel()
    v = v[np.isfinite(v)]
    keys = [f"p{p:g}" for p in percentiles] + ["max"]
    if v.size == 0:
        return dict.fromkeys(keys, math.nan)
    out = {f"p{p:g}": float(np.percentile(v, p)) for p in percentiles}
    out["max"] = float(v.max())
    return out


def position_error(estimate: Any, truth: Any) -> np.ndarray:
    """Euclidean distance between corresponding points ``(..., 3)`` (NaN where either is NaN).

    Parameters
    ----------
    estimate, truth : array_like, shape (..., 3)
        Corresponding points.

    Returns
    -------
    ndarray, shape (...)
        Distances.
    """
    a, b = _point_pair(estimate, truth, ("estimate", "truth"))
    return np.linalg.norm(a - b, axis=-1)


def heading(left_hip: Any, right_hip: Any) -> np.ndarray:
    r"""Yaw (rad) of the body's forward direction from the hip line, in a z-up frame.

    With :math:`l = p_{left} - p_{right}` (pointing left), forward is :math:`(l_y, -l_x)`.

    Parameters
    ----------
    left_hip, right_hip : array_like, shape (..., 3)
        The hip joints.

    Returns
    -------
    ndarray, shape (...)
        Yaw, radians.

    Examples
    --------
    >>> float(heading([0.0, 0.1, 1.0], [0.0, -0.1, 1.0])) == 0.0   # hips along y: facing +x
    True
    """
    lh, rh = _point_pair(left_hip, right_hip, ("left_hip", "right_hip"))
    lat = lh - rh
    return np.arctan2(-lat[..., 0], lat[..., 1])


def angle_difference(a: Any, b: Any) -> np.ndarray:
    """Smallest signed difference ``a - b`` of angles, in (-pi, pi].

    Parameters
    ----------
    a, b : array_like
        Angles, radians.

    Returns
    -------
    ndarray
        ``a - b`` wrapped into (-pi, pi].
    """
    x, y = as_float_array(a, "a"), as_float_array(b, "b")
    try:
        d = x - y
    except ValueError:  # shapes that do not broadcast
        raise InputError(f"Expected angles that broadcast together, got {x.shape} and {y.shape}.") from None
    return np.pi - np.mod(np.pi - d, 2 * np.pi)


def distance_from_identity(rotation: Any, translation: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return the translation norm and rotation angle of a stack of transforms.

    Parameters
    ----------
    rotation : array_like, shape (K, 3, 3)
        Rotations.
    translation : array_like, shape (K, 3)
        Translations, metres.

    Returns
    -------
    translation_m : ndarray, shape (K,)
        The translations' norms.
    rotation_rad : ndarray, shape (K,)
        The rotations' angles.
    """
    R = check_shape(as_float_array(rotation, "rotation"), (None, 3, 3), "rotation")
    t = check_shape(as_float_array(translation, "translation"), (None, 3), "translation")
    return np.linalg.norm(t, axis=1), rotation_angle(np.broadcast_to(np.eye(3), R.shape), R)


def linear_rate(times: Any, values: Any) -> tuple[float, float]:
    """Least-squares line ``values ≈ slope * times + intercept`` over the finite samples.

    Parameters
    ----------
    times, values : array_like, shape (n,)
        The samples.

    Returns
    -------
    slope : float
        Value units per time unit.
    intercept : float
        The value at time 0.

    Examples
    --------
    >>> linear_rate([0, 1, 2, 3], [1.0, 3.0, 5.0, 7.0])
    (2.0, 1.0)
    """
    t, v = as_float_array(times, "times").ravel(), as_float_array(values, "values").ravel()
    if t.shape != v.shape:
        raise InputError(f"Expected times and values of the same length, got {t.shape} and {v.shape}.")
    ok = np.isfinite(t) & np.isfinite(v)
    if ok.sum() < 2 or np.ptp(t[ok]) == 0:  # fewer than two times: no line
        return math.nan, math.nan
    if not (np.abs(t[ok]).max() < 1e150 and np.abs(v[ok]).max() < 1e150):
        raise InputError("Expected times and values below 1e150 in magnitude (their squares overflow).")
    slope, intercept = np.polyfit(t[ok], v[ok], 1)
    return float(round(slope, 12)), float(round(intercept, 12))


def apply_transforms(rotation: np.ndarray, translation: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply per-sample transforms ``(K, 3, 3)``, ``(K, 3)`` to points ``(K, J, 3)``.

    Parameters
    ----------
    rotation : ndarray, shape (K, 3, 3)
        Rotations.
    translation : ndarray, shape (K, 3)
        Translations.
    points : ndarray, shape (K, J, 3)
        Points, one set per transform.

    Returns
    -------
    ndarray, shape (K, J, 3)
        :math:`R_k p + t_k`.
    """
    R = check_shape(as_float_array(rotation, "rotation"), (None, 3, 3), "rotation")
    t = check_shape(as_float_array(translation, "translation"), (R.shape[0], 3), "translation")
    p = check_shape(as_float_array(points, "points"), (R.shape[0], None, 3), "points")
    return np.einsum("kij,knj->kni", R, p) + t[:, None, :]


def aligned_positions(
    result: Any, stamps: np.ndarray, positions: np.ndarray, T_world_reference: Transform | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map moving-stream positions by the estimate in force, into the world.

    Moving-stream positions ``(K, J, 3)`` at ``stamps`` mapped by the estimate in force then
    (causal: the last step at or before each stamp), and then into world by ``T_world_reference``.
    NaN before the first estimate.

    Parameters
    ----------
    result : SequenceAlignment
        The alignment.
    stamps : ndarray, shape (K,)
        The moving frames' stamps, seconds.
    positions : ndarray, shape (K, J, 3)
        Their positions in the moving frame.
    T_world_reference : Transform, optional
        Maps the reference frame into the world (identity by default).

    Returns
    -------
    aligned : ndarray, shape (K, J, 3)
        The positions in the world.
    rotation : ndarray, shape (K, 3, 3)
        ``T_world_moving``'s rotation per frame.
    translation : ndarray, shape (K, 3)
        Its translation.
    """
    if not hasattr(result, "transform_at"):
        raise InputError(f"Expected a SequenceAlignment, got {type(result).__name__}.")
    if T_world_reference is not None and not isinstance(T_world_reference, Transform):
        raise InputError(f"Expected `T_world_reference` to be an hdtfusion.Transform, got {T_world_reference!r}.")
    R, t = result.transform_at(as_float_array(stamps, "stamps"))
    if T_world_reference is not None:
        Rw, tw = T_world_reference.rotation, T_world_reference.translation
        R = Rw @ R
        t = t @ Rw.T + tw
    return apply_transforms(R, t, positions), R, t


def smooth_positions(positions: np.ndarray, stamps: np.ndarray, window_s: float) -> np.ndarray:
    """Smooth ``(T, J, 3)`` positions with a centred moving average.

    Centred moving average of ``(T, J, 3)`` positions over ``window_s`` seconds (NaN-aware: a
    missing value is left out of its neighbours' means and stays missing).

    Parameters
    ----------
    positions : ndarray, shape (T, J, 3)
        The positions.
    stamps : ndarray, shape (T,)
        Their stamps, seconds.
    window_s : float
        The averaging window, seconds.

    Returns
    -------
    ndarray, shape (T, J, 3)
        The smoothed positions.
    """
    from scipy.ndimage import uniform_filter1d

    positions = check_shape(as_float_array(positions, "positions"), (None, None, 3), "positions")
    stamps = check_shape(as_float_array(stamps, "stamps"), (positions.shape[0],), "stamps")
    dt = float(np.median(np.diff(stamps))) if stamps.size > 1 else 1.0
    if not (isinstance(window_s, (int, float)) and math.isfinite(window_s) and window_s >= 0):
        raise InputError(f"Expected `window_s` to be a finite number of seconds >= 0, got {window_s!r}.")
    if not (math.isfinite(dt) and dt > 0):
        raise InputError("Expected finite, increasing stamps.")
    w = max(1, round(window_s / dt))
    if w == 1:
        return positions
    ok = np.isfinite(positions)
    num = uniform_filter1d(np.where(ok, positions, 0.0), w, axis=0, mode="nearest")
    den = uniform_filter1d(ok.astype(np.float64), w, axis=0, mode="nearest")
    out = num / np.where(den > 0, den, np.nan)
    out[~ok] = np.nan
    return out


def _point_pair(a: Any, b: Any, names: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
    """Return two arrays of points of the same shape ``(..., 3)``; an InputError otherwise."""
    x, y = as_float_array(a, names[0]), as_float_array(b, names[1])
    if x.shape != y.shape or x.ndim == 0 or x.shape[-1] != 3:
        raise InputError(f"Expected two arrays of the same shape (..., 3), got {x.shape} and {y.shape}.")
    return x, y
