r"""Distances between rigid transforms (docs/method.md, section 2).

- translation distance :math:`d_t = \lVert t_a - t_b \rVert` (metres);
- rotation distance :math:`d_r = 2\arccos\lvert\langle q_a, q_b\rangle\rvert \in [0, \pi]` (radians),
  computed as :math:`\operatorname{atan2}(\lVert\text{skew}(R_a^\top R_b)\rVert, \operatorname{tr}(R_a^\top R_b) - 1)`,
  the same angle without the loss of precision of ``arccos`` near 0;
- normalized distance :math:`\max(\min(d_t/t_{max}, 1), \min(d_r/r_{max}, 1)) \in [0, 1]`.
"""

from __future__ import annotations

import math

import numpy as np

from ._validation import check_positive
from .errors import InputError
from .transform import Transform

__all__ = ["normalized_distance", "rotation_distance", "translation_distance"]


def _check_transform(value: object, name: str) -> Transform:
    if not isinstance(value, Transform):
        raise InputError(f"Expected `{name}` to be an hdtfusion.Transform, got {type(value).__name__}.")
    return value


def translation_distance(a: Transform, b: Transform) -> float:
    """Euclidean distance between the translations of ``a`` and ``b``, in metres.

    Parameters
    ----------
    a, b : Transform
        The transforms.

    Returns
    -------
    float
        Metres.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> hf.translation_distance(hf.Transform.identity(), hf.Transform.from_quaternion([0, 0, 0, 1], [3, 4, 0]))
    5.0
    """
    a, b = _check_transform(a, "a"), _check_transform(b, "b")
    return _translation_distance(a.translation, b.translation)


def rotation_distance(a: Transform, b: Transform) -> float:
    """Shortest-path angle between the rotations of ``a`` and ``b``, in radians, in ``[0, pi]``.

    Parameters
    ----------
    a, b : Transform
        The transforms.

    Returns
    -------
    float
        Radians, in ``[0, pi]``.

    Examples
    --------
    >>> import numpy as np, hdtfusion as hf
    >>> half_turn = hf.Transform.from_quaternion([0, 0, 1, 0])
    >>> round(hf.rotation_distance(hf.Transform.identity(), half_turn), 12) == round(np.pi, 12)
    True
    """
    a, b = _check_transform(a, "a"), _check_transform(b, "b")
    return _rotation_distance(a.rotation, b.rotation)


def normalized_distance(
    a: Transform, b: Transform, max_translation: float = 2.0, max_rotation: float = 2 * np.pi
) -> float:
    """Return the larger of the translation and rotation distances, each divided by its maximum and capped at 1.

    Parameters
    ----------
    a, b : Transform
    max_translation : float
        Metres that count as distance 1 (default 2.0, the reference value).
    max_rotation : float
        Radians that count as distance 1 (default 2*pi, the reference value; since the rotation
        distance is at most pi, the rotation term then never exceeds 0.5 — see docs/method.md, section 4).

    Returns
    -------
    float
        In ``[0, 1]``.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> far = hf.Transform.from_quaternion([0, 0, 0, 1], [1.0, 0, 0])
    >>> hf.normalized_distance(hf.Transform.identity(), far)
    0.5
    """
    a, b = _check_transform(a, "a"), _check_transform(b, "b")
    mt = check_positive(max_translation, "max_translation")
    mr = check_positive(max_rotation, "max_rotation")
    return _normalized(a.rotation, a.translation, b.rotation, b.translation, 1.0 / mt, 1.0 / mr)


# --- fast kernels on raw arrays (no validation) ---------------------------------------------------


def _translation_distance(ta: np.ndarray, tb: np.ndarray) -> float:
    x, y, z = (ta - tb).tolist()
    return math.sqrt(x * x + y * y + z * z)


def _rotation_distance(Ra: np.ndarray, Rb: np.ndarray) -> float:
    (q00, q01, q02), (q10, q11, q12), (q20, q21, q22) = (Ra.T @ Rb).tolist()
    sx, sy, sz = q21 - q12, q02 - q20, q10 - q01
    return math.atan2(math.sqrt(sx * sx + sy * sy + sz * sz), q00 + q11 + q22 - 1.0)


def _normalized(Ra: np.ndarray, ta: np.ndarray, Rb: np.ndarray, tb: np.ndarray, inv_mt: float, inv_mr: float) -> float:
    dt = _translation_distance(ta, tb) * inv_mt
    dr = _rotation_distance(Ra, Rb) * inv_mr
    return max(min(dt, 1.0), min(dr, 1.0))
