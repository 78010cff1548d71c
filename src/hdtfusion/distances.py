r"""Distances between rigid transforms (docs/method.md, section 2).

- translation distance :math:`d_t = \lVert t_a - t_b \rVert` (metres);
- rotation distance :math:`d_r = 2\arccos\lvert\langle q_a, q_b\rangle\rvert \in [0, \pi]` (radians),
  computed as :math:`2\operatorname{atan2}(\lVert v\rVert, w)` of the relative quaternion
  :math:`(v, w) = \pm\bar q_a q_b`, :math:`w \ge 0`: the same angle without the loss of precision
  of ``arccos`` near 0;
- normalized distance :math:`\max(\min(d_t/t_{max}, 1), \min(d_r/r_{max}, 1)) \in [0, 1]`.

:func:`normalized_distance` is the distance the cluster buffer decides with, by the same two
functions (``hdtfusion._so3.translation_term`` and ``rotation_term``) on the transforms'
quaternions and translations as floats (:meth:`hdtfusion.ClusterBuffer.distance`).
"""

from __future__ import annotations

import math

import numpy as np

from ._so3 import angle_of, normalized, relative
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
    return math.dist(a.as_translation_tuple(), b.as_translation_tuple())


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
    return angle_of(relative(a.as_quat_tuple(), b.as_quat_tuple()))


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
    return normalized(
        a.as_quat_tuple(), a.as_translation_tuple(), b.as_quat_tuple(), b.as_translation_tuple(), 1 / mt, 1 / mr
    )
