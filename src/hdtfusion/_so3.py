r"""Scalar kernels on unit quaternions held as Python floats ``(x, y, z, w)``.

The cluster buffer runs once per frame on a handful of numbers, where numpy's per-call overhead
would dominate; these functions keep that path in plain float arithmetic.

The key identity (used by the iterative mean): for a rotation :math:`P` and a rotation
:math:`R = P\,\mathrm{Rot}(\hat n, \theta)`, the nearest rotation to :math:`(R + W P)/(1 + W)`,
:math:`W \ge 0`, is :math:`P\,\mathrm{Rot}(\hat n, \varphi)` with
:math:`\varphi = \operatorname{atan2}(\sin\theta, W + \cos\theta)`. In the basis
:math:`(\hat n, e_1, e_2)` the matrix :math:`P^\top(R + WP) = \mathrm{Rot}(\hat n, \theta) + W I`
is :math:`\operatorname{diag}(1 + W,\; r\,\mathrm{Rot}_{2}(\varphi))` with
:math:`r = \lVert (W + \cos\theta, \sin\theta) \rVert`: a rotation times a positive diagonal, whose
polar factor (the SVD projection, determinant +1) is :math:`\mathrm{Rot}(\hat n, \varphi)`.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]


def quat_from_rows(rows: list[list[float]]) -> Quat:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix given as nested lists (Shepperd)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = rows
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * m00 - tr, 0.0))
        q = (0.25 * s, (m10 + m01) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * m11 - tr, 0.0))
        q = ((m10 + m01) / s, 0.25 * s, (m21 + m12) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * m22 - tr, 0.0))
        q = ((m02 + m20) / s, (m21 + m12) / s, 0.25 * s, (m10 - m01) / s)
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0:
        n = -n
    return (x / n, y / n, z / n, w / n)


def rows_from_quat(q: Quat) -> list[list[float]]:
    """Rotation matrix (nested lists) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def relative(a: Quat, b: Quat) -> Quat:
    """conj(a) * b with w >= 0: the rotation taking a to b, expressed in a's frame."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    x = aw * bx - ax * bw - ay * bz + az * by
    y = aw * by + ax * bz - ay * bw - az * bx
    z = aw * bz - ax * by + ay * bx - az * bw
    w = aw * bw + ax * bx + ay * by + az * bz
    if w < 0:
        return (-x, -y, -z, -w)
    return (x, y, z, w)


def angle_of(rel: Quat) -> float:
    """Rotation angle in [0, pi] of a quaternion with w >= 0 (accurate near 0 and pi)."""
    x, y, z, w = rel
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), w)


def mean_step(mean: Quat, rel: Quat, W: float) -> Quat:
    """Nearest rotation to ``(R + W * P) / (1 + W)`` where ``P = mean`` and ``R = mean * rel``."""
    x, y, z, w = rel
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        return mean
    theta = 2.0 * math.atan2(s, w)
    half = 0.5 * math.atan2(math.sin(theta), W + math.cos(theta))
    k = math.sin(half) / s
    ux, uy, uz, uw = x * k, y * k, z * k, math.cos(half)
    px, py, pz, pw = mean
    qx = pw * ux + px * uw + py * uz - pz * uy
    qy = pw * uy - px * uz + py * uw + pz * ux
    qz = pw * uz + px * uy - py * ux + pz * uw
    qw = pw * uw - px * ux - py * uy - pz * uz
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if qw < 0:
        n = -n
    return (qx / n, qy / n, qz / n, qw / n)


def blend(mean: Quat, q, W: float) -> Quat:
    """:func:`mean_step` with the relative rotation computed here: the nearest rotation to
    ``(R(q) + W * R(mean)) / (1 + W)``."""
    return mean_step(mean, relative(mean, q), W)
