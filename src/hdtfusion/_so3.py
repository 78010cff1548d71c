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
:func:`blend` computes it as a slerp from the previous mean towards the new rotation.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]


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


def translation_term(a: tuple[float, float, float], b: tuple[float, float, float], inv_t: float) -> float:
    """Return ``min(|a - b| / max_translation, 1)``, ``inv_t = 1 / max_translation``: the distance's first term."""
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz) * inv_t
    return d if d < 1.0 else 1.0


def rotation_term(a: Quat, b: Quat, inv_r: float) -> float:
    """Return ``min(angle(a, b) / max_rotation, 1)``, the angle by :func:`angle_of` (accurate near 0 and pi)."""
    d = angle_of(relative(a, b)) * inv_r
    return d if d < 1.0 else 1.0


def normalized(
    qa: Quat, ta: tuple[float, float, float], qb: Quat, tb: tuple[float, float, float], inv_t: float, inv_r: float
) -> float:
    """Return the normalized distance ``max(translation_term, rotation_term)`` of two transforms as floats."""
    return max(translation_term(ta, tb, inv_t), rotation_term(qa, qb, inv_r))


def blend(mean: Quat, q: Quat, W: float) -> Quat:
    r"""Nearest rotation to ``(R(q) + W R(mean)) / (1 + W)``: :func:`mean_step` written as a slerp.

    With :math:`c = \lvert\langle p, q\rangle\rvert = \cos\Omega` (:math:`\theta = 2\Omega` the angle
    between the rotations), :math:`q' = \pm q` on :math:`p`'s side and :math:`d = q' - c\,p`
    (:math:`\lVert d\rVert = \sin\Omega`, computed from the difference for precision), the result is
    :math:`\cos(\varphi/2)\,p + \sin(\varphi/2)\,d/\lVert d\rVert` with
    :math:`\varphi = \operatorname{atan2}(\sin\theta, W + \cos\theta)` from the half-angle formulas.
    An exact tie (:math:`W = 1`, the rotations half a turn apart) has no unique nearest rotation;
    it keeps ``mean`` (:math:`\varphi = \operatorname{atan2}(0, 0) = 0`).
    """
    px, py, pz, pw = mean
    qx, qy, qz, qw = q
    c = px * qx + py * qy + pz * qz + pw * qw
    if c < 0:
        c, qx, qy, qz, qw = -c, -qx, -qy, -qz, -qw
    dx, dy, dz, dw = qx - c * px, qy - c * py, qz - c * pz, qw - c * pw
    s = math.sqrt(dx * dx + dy * dy + dz * dz + dw * dw)
    if s == 0.0:
        return mean
    a = W + 2.0 * c * c - 1.0  # W + cos(theta)
    b = 2.0 * s * c  # sin(theta) >= 0
    rho = math.sqrt(a * a + b * b)
    if rho == 0.0:
        return mean  # W = 1 and half a turn apart: no nearest rotation is unique (atan2(0, 0) = 0)
    cphi = a / rho
    ch = math.sqrt(max(0.0, 0.5 * (1.0 + cphi)))  # cos(phi / 2)
    # sin(phi / 2) >= 0: from sin(phi) / (2 cos(phi / 2)) while that is well conditioned
    sh = b / (2.0 * rho * ch) if ch > 0.5 else math.sqrt(max(0.0, 0.5 * (1.0 - cphi)))
    f = sh / s
    rx, ry, rz, rw = ch * px + f * dx, ch * py + f * dy, ch * pz + f * dz, ch * pw + f * dw
    n = math.sqrt(rx * rx + ry * ry + rz * rz + rw * rw)
    if rw < 0:
        n = -n
    return (rx / n, ry / n, rz / n, rw / n)


def rotate(q: Quat, v: tuple[float, float, float]) -> tuple[float, float, float]:
    r"""Rotate the vector ``v`` by the unit quaternion ``q``: :math:`v + 2w\,(u \times v) + 2\,u \times (u \times v)`.

    With :math:`q = (u, w)`; the same as ``R(q) @ v`` in plain floats.
    """
    x, y, z, w = q
    vx, vy, vz = v
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx  # u x v
    dx, dy, dz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx  # u x (u x v)
    return (vx + 2.0 * (w * cx + dx), vy + 2.0 * (w * cy + dy), vz + 2.0 * (w * cz + dz))
