r"""Pure numpy kernels on rotation matrices and quaternions (batched over leading axes).

Quaternions are ``(x, y, z, w)`` (the ROS and scipy order) and returned with ``w >= 0``.
"""

from __future__ import annotations

import numpy as np

from ._validation import as_float_array, check_finite
from .errors import InputError

__all__ = [
    "matrix_from_quat_xyzw",
    "project_to_so3",
    "quat_xyzw_from_matrix",
    "rotation_angle",
]


def quat_xyzw_from_matrix(rotation: np.ndarray) -> np.ndarray:
    r"""Convert rotation matrices ``(..., 3, 3)`` to unit quaternions ``(x, y, z, w)``, ``w >= 0``.

    Unit quaternions ``(..., 4)`` in ``(x, y, z, w)`` order, ``w >= 0``, of rotations ``(..., 3, 3)``.

    Uses Shepperd's method: of the four candidates
    :math:`4q_w^2 = 1 + \operatorname{tr} R` and :math:`4q_i^2 = 1 + 2R_{ii} - \operatorname{tr} R`
    it takes the largest, so the division is always by a number :math:`\geq 1/2`. Each candidate
    row :math:`4 q_k q` is a linear function of the nine entries of :math:`R` (one matrix product
    for all four).

    Parameters
    ----------
    rotation : ndarray, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions, ``w >= 0``.
    """
    R = _stack(rotation, "rotation", (3, 3))
    lead = R.shape[:-2]
    m = R.reshape(-1, 9)
    rows = (m @ _SHEPPERD + _SHEPPERD_ONE).reshape(-1, 4, 4)  # row k: 4 q_k (x, y, z, w)
    k = np.argmax(rows[:, _DIAGONAL[:, 0], _DIAGONAL[:, 1]], axis=1)
    q = rows[np.arange(rows.shape[0]), k]
    q /= np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q.reshape(*lead, 4)


def _shepperd_map() -> tuple[np.ndarray, np.ndarray]:
    """Return the linear map from the entries ``m[3 i + j] = R_ij`` to the four rows of 4 q_k q (x, y, z, w)."""
    A = np.zeros((9, 4, 4))
    one = np.zeros((4, 4))
    e = {(i, j): 3 * i + j for i in range(3) for j in range(3)}
    # the diagonal: 4 q_k^2 = 1 + 2 R_kk - tr R (k = x, y, z), 1 + tr R (k = w)
    for k in range(3):
        one[k, k] = 1.0
        for i in range(3):
            A[e[i, i], k, k] = 1.0 if i == k else -1.0
    one[3, 3] = 1.0
    for i in range(3):
        A[e[i, i], 3, 3] = 1.0
    # the rest: 4 q_x q_y = R10 + R01, 4 q_x q_z = R02 + R20, 4 q_y q_z = R21 + R12,
    # 4 q_w q_x = R21 - R12, 4 q_w q_y = R02 - R20, 4 q_w q_z = R10 - R01
    sym = {(0, 1): ((1, 0), (0, 1)), (0, 2): ((0, 2), (2, 0)), (1, 2): ((2, 1), (1, 2))}
    for (a, b), (p1, p2) in sym.items():
        for r, c in ((a, b), (b, a)):
            A[e[p1], r, c] = A[e[p2], r, c] = 1.0
    skew = {0: ((2, 1), (1, 2)), 1: ((0, 2), (2, 0)), 2: ((1, 0), (0, 1))}
    for a, (plus, minus) in skew.items():
        for r, c in ((a, 3), (3, a)):
            A[e[plus], r, c] = 1.0
            A[e[minus], r, c] = -1.0
    return A.reshape(9, 16), one.reshape(16)


_SHEPPERD, _SHEPPERD_ONE = _shepperd_map()
_DIAGONAL = np.array([[0, 0], [1, 1], [2, 2], [3, 3]])


def matrix_from_quat_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (normalised first).

    Parameters
    ----------
    quat_xyzw : ndarray, shape (..., 4)
        Quaternions ``(x, y, z, w)``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rotation matrices.

    Raises
    ------
    InputError
        If the array is not of shape ``(..., 4)``, holds a NaN or an infinity, or a quaternion is
        zero (no rotation).
    """
    q = check_finite(_stack(quat_xyzw, "quat_xyzw", (4,)), "quat_xyzw")
    scale = np.max(np.abs(q), axis=-1, keepdims=True)  # first to the order of 1: no overflow, no underflow
    if not scale.all():
        at = tuple(int(i) for i in np.argwhere(scale[..., 0] == 0)[0])
        where = f" at {at}" if at else ""
        raise InputError(f"Expected `quat_xyzw` to hold rotations; the quaternion{where} is zero.")
    q = q / scale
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

    Parameters
    ----------
    matrix : ndarray, shape (..., 3, 3)
        Any matrices.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Proper rotations.
    """
    M = _stack(matrix, "matrix", (3, 3))
    if not np.isfinite(M).all():
        raise InputError("Expected finite matrices to project onto SO(3).")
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

    Parameters
    ----------
    rotation_a, rotation_b : ndarray, shape (..., 3, 3)
        Rotations (broadcast).

    Returns
    -------
    ndarray, shape (...)
        Radians (NaN where a matrix holds NaN).

    Raises
    ------
    InputError
        If the shapes do not broadcast or a matrix has an entry beyond ±1 (beyond rounding), which
        no rotation has.
    """
    a, b = _stack(rotation_a, "rotation_a", (3, 3)), _stack(rotation_b, "rotation_b", (3, 3))
    check_entries(a, "rotation_a")
    check_entries(b, "rotation_b")
    try:
        Q = np.swapaxes(a, -1, -2) @ b
    except ValueError:
        raise InputError(f"Expected rotations that broadcast together, got {a.shape} and {b.shape}.") from None
    tr = Q[..., 0, 0] + Q[..., 1, 1] + Q[..., 2, 2]
    sx = Q[..., 2, 1] - Q[..., 1, 2]
    sy = Q[..., 0, 2] - Q[..., 2, 0]
    sz = Q[..., 1, 0] - Q[..., 0, 1]
    return np.arctan2(np.sqrt(sx * sx + sy * sy + sz * sz), tr - 1.0)


def check_entries(matrices: np.ndarray, name: str) -> np.ndarray:
    """Raise if a matrix of ``matrices (..., 3, 3)`` has an entry beyond ±1 (beyond rounding).

    No rotation has one; NaN (an unknown rotation) compares false and passes.
    """
    beyond = np.abs(matrices) > 1.0 + 1e-6
    if beyond.any():
        at = tuple(int(i) for i in np.argwhere(beyond)[0])
        raise InputError(f"Expected `{name}` to hold rotations; entry {at} is {float(matrices[at])!r}.")
    return matrices


def _stack(value: np.ndarray, name: str, tail: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a float array ``(..., *tail)``; an InputError for another shape or kind."""
    arr = as_float_array(value, name)
    if arr.ndim < len(tail) or arr.shape[-len(tail) :] != tail:
        want = ", ".join(str(t) for t in tail)
        raise InputError(f"Expected `{name}` of shape (..., {want}), got {arr.shape}.")
    return arr
