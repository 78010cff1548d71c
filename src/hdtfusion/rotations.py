r"""Pure numpy kernels on rotation matrices and quaternions (batched over leading axes).

Quaternions are ``(x, y, z, w)`` (the ROS and scipy order) and returned with ``w >= 0``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "matrix_from_quat_xyzw",
    "project_to_so3",
    "quat_xyzw_from_matrix",
    "rotation_angle",
]


def quat_xyzw_from_matrix(rotation: np.ndarray) -> np.ndarray:
    r"""Unit quaternions ``(..., 4)`` in ``(x, y, z, w)`` order, ``w >= 0``, of rotations ``(..., 3, 3)``.

    Uses Shepperd's method: of the four candidates
    :math:`4q_w^2 = 1 + \operatorname{tr} R` and :math:`4q_i^2 = 1 + 2R_{ii} - \operatorname{tr} R`
    it takes the largest, so the division is always by a number :math:`\geq 1/2`.
    """
    R = np.asarray(rotation, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([1 + 2 * m00 - tr, 1 + 2 * m11 - tr, 1 + 2 * m22 - tr, 1 + tr], axis=-1)
    k = np.argmax(cand, axis=-1)
    s21, s12 = R[..., 2, 1], R[..., 1, 2]
    s02, s20 = R[..., 0, 2], R[..., 2, 0]
    s10, s01 = R[..., 1, 0], R[..., 0, 1]
    # Rows: (x, y, z, w) scaled by 4*q_k for each choice of the largest component k.
    choices = np.stack(
        [
            np.stack([cand[..., 0], s10 + s01, s02 + s20, s21 - s12], -1),
            np.stack([s10 + s01, cand[..., 1], s21 + s12, s02 - s20], -1),
            np.stack([s02 + s20, s21 + s12, cand[..., 2], s10 - s01], -1),
            np.stack([s21 - s12, s02 - s20, s10 - s01, cand[..., 3]], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(choices, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def matrix_from_quat_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (normalised first)."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def project_to_so3(matrix: np.ndarray) -> np.ndarray:
    r"""Nearest proper rotation (Frobenius norm) to each ``(..., 3, 3)`` matrix.

    With :math:`M = U \Sigma V^\top`, the result is :math:`U \operatorname{diag}(1, 1, d) V^\top`,
    :math:`d = \operatorname{sign}\det(U V^\top)`.
    """
    M = np.asarray(matrix, dtype=np.float64)
    u, _, vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def rotation_angle(rotation_a: np.ndarray, rotation_b: np.ndarray) -> np.ndarray:
    r"""Shortest-path angle in :math:`[0, \pi]` between rotations (batched).

    For :math:`Q = R_a^\top R_b` with angle :math:`\theta`, :math:`\operatorname{tr} Q = 1 + 2\cos\theta`
    and the skew part :math:`(Q_{21}-Q_{12}, Q_{02}-Q_{20}, Q_{10}-Q_{01}) = 2\sin\theta\,\hat a`, so
    :math:`\theta = \operatorname{atan2}(\lVert\text{skew}\rVert, \operatorname{tr} Q - 1)`. This equals
    :math:`2\arccos\lvert\langle q_a, q_b\rangle\rvert` and stays accurate near 0 and :math:`\pi`.
    """
    Q = np.swapaxes(np.asarray(rotation_a, dtype=np.float64), -1, -2) @ np.asarray(rotation_b, dtype=np.float64)
    tr = Q[..., 0, 0] + Q[..., 1, 1] + Q[..., 2, 2]
    sx = Q[..., 2, 1] - Q[..., 1, 2]
    sy = Q[..., 0, 2] - Q[..., 2, 0]
    sz = Q[..., 1, 0] - Q[..., 0, 1]
    return np.arctan2(np.sqrt(sx * sx + sy * sy + sz * sz), tr - 1.0)
