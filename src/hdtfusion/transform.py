r"""The rigid transform value type.

A :class:`Transform` ``T_a_b`` maps coordinates in frame ``b`` into frame ``a``:
:math:`p_a = R\,p_b + t`. Compose right to left: ``T_a_c = T_a_b @ T_b_c``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import as_float_array, check_coordinates, check_finite, check_shape, check_vector3
from .errors import InputError
from .rotations import matrix_from_quat_xyzw, project_to_so3, quat_xyzw_from_matrix

__all__ = ["Transform"]

#: Tolerance on ``|R^T R - I|`` and ``|det R - 1|`` for a matrix to count as a proper rotation.
ROTATION_TOLERANCE = 1e-6


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


class Transform:
    r"""An immutable rigid transform: a proper rotation and a translation in metres.

    Parameters
    ----------
    rotation : array_like, shape (3, 3)
        A proper rotation matrix (orthonormal, determinant +1, within ``1e-6``).
    translation : array_like, shape (3,)
        Translation in metres.
    orthonormalize : bool, optional
        If True, project ``rotation`` onto SO(3) (nearest rotation, by SVD) instead of rejecting a
        matrix that is not a proper rotation.
    check : bool, optional
        Validate (the default). ``check=False`` is the fast path for values computed by code that
        guarantees them: ``rotation`` a float64 (3, 3) proper rotation, ``translation`` a float64
        (3,) array, used as they are (made read-only, not copied).

    Raises
    ------
    InputError
        On a wrong shape, a non-finite value, or a matrix that is not a proper rotation.

    Examples
    --------
    >>> import numpy as np, hdtfusion as hf
    >>> T = hf.Transform(np.eye(3), [1.0, 0.0, 0.0])
    >>> T.apply([0.0, 2.0, 0.0])
    array([1., 2., 0.])
    >>> (T @ T.inverse()).translation
    array([0., 0., 0.])
    """

    __slots__ = ("_q", "_rot", "_t3", "_tr")
    _q: tuple[float, float, float, float] | None
    _rot: np.ndarray | None
    _t3: tuple[float, float, float] | None
    _tr: np.ndarray | None

    def __init__(self, rotation: Any, translation: Any, *, orthonormalize: bool = False, check: bool = True) -> None:
        if not check:
            object.__setattr__(self, "_rot", _readonly(rotation))
            object.__setattr__(self, "_q", None)
            object.__setattr__(self, "_tr", _readonly(translation))
            object.__setattr__(self, "_t3", None)
            return
        R = check_finite(check_shape(as_float_array(rotation, "rotation"), (3, 3), "rotation"), "rotation")
        t = check_vector3(translation, "translation")
        if orthonormalize:
            R = project_to_so3(R)
        else:
            with np.errstate(all="ignore"):  # huge entries give inf or NaN here, refused below
                ortho = float(np.abs(R.T @ R - np.eye(3)).max())
                det = float(np.linalg.det(R))
            if not (ortho <= ROTATION_TOLERANCE and abs(det - 1.0) <= ROTATION_TOLERANCE):  # NaN: refused
                raise InputError(
                    "Expected `rotation` to be a proper rotation matrix (R^T R = I, det R = +1), "
                    f"got max |R^T R - I| = {ortho:.3g} and det R = {det:.6g}; "
                    "pass orthonormalize=True to project it onto SO(3)."
                )
        object.__setattr__(self, "_rot", _readonly(np.array(R)))
        object.__setattr__(self, "_q", None)
        object.__setattr__(self, "_tr", _readonly(np.array(t)))
        object.__setattr__(self, "_t3", None)

    @classmethod
    def _unchecked(cls, rotation: np.ndarray, translation: np.ndarray) -> Transform:
        """Build without validation, for values the package computed itself (hot paths)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "_rot", _readonly(rotation))
        object.__setattr__(obj, "_q", None)
        object.__setattr__(obj, "_tr", _readonly(translation))
        object.__setattr__(obj, "_t3", None)
        return obj

    @classmethod
    def _lazy(
        cls,
        rotation: np.ndarray | None,
        quat_xyzw: tuple[float, float, float, float] | None,
        translation3: tuple[float, float, float] | None,
    ) -> Transform:
        """Build a transform without checks, from floats a kernel computed.

        Build from a rotation matrix or a unit quaternion (Python floats, w >= 0) and a translation
        given as 3 floats; the missing arrays are made when first read (hot paths).
        """
        obj = object.__new__(cls)
        object.__setattr__(obj, "_rot", rotation)
        object.__setattr__(obj, "_q", quat_xyzw)
        object.__setattr__(obj, "_tr", None)
        object.__setattr__(obj, "_t3", translation3)
        return obj

    @property
    def _rotation(self) -> np.ndarray:
        R = self._rot
        if R is None:
            assert self._q is not None  # a transform holds a matrix or a quaternion
            R = _readonly(matrix_from_quat_xyzw(np.array(self._q)))
            object.__setattr__(self, "_rot", R)
        return R

    @property
    def _translation(self) -> np.ndarray:
        t = self._tr
        if t is None:
            t = _readonly(np.array(self._t3, dtype=np.float64))
            object.__setattr__(self, "_tr", t)
        return t

    def __setattr__(self, name: str, value: Any) -> None:
        """Refuse: a transform is immutable."""
        raise AttributeError("Transform is immutable")

    # --- constructors -------------------------------------------------------------------------
    @classmethod
    def identity(cls) -> Transform:
        """Return the identity transform."""
        return cls._unchecked(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, matrix: Any, *, orthonormalize: bool = False) -> Transform:
        """From a homogeneous ``(4, 4)`` matrix whose last row is ``[0, 0, 0, 1]``.

        Parameters
        ----------
        matrix : array_like, shape (4, 4)
            Homogeneous matrix.
        orthonormalize : bool
            Project the rotation block onto SO(3) first (for a matrix rounded by a file).
        """
        m = check_finite(check_shape(as_float_array(matrix, "matrix"), (4, 4), "matrix"), "matrix")
        if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
            raise InputError(f"Expected the last row of `matrix` to be [0, 0, 0, 1], got {m[3].tolist()}.")
        return cls(m[:3, :3], m[:3, 3], orthonormalize=orthonormalize)

    @classmethod
    def from_quaternion(cls, quat_xyzw: Any, translation: Any = (0.0, 0.0, 0.0), *, check: bool = True) -> Transform:
        """From a quaternion ``(x, y, z, w)`` (normalised here; must not be zero) and a translation.

        ``check=False`` is the fast path for a unit quaternion with ``w >= 0`` and a translation
        given as tuples of Python floats by code that guarantees them: nothing is checked, and the
        arrays are made when first read.

        Parameters
        ----------
        quat_xyzw : array_like, shape (4,)
            Quaternion ``(x, y, z, w)``; normalised.
        translation : array_like, shape (3,)
            Metres.
        check : bool
            Validate (the default); see above.
        """
        if not check:  # tuples of floats, used as they are
            return cls._lazy(None, quat_xyzw, translation)
        q = check_finite(check_shape(as_float_array(quat_xyzw, "quat_xyzw"), (4,), "quat_xyzw"), "quat_xyzw")
        m = float(np.abs(q).max())
        if m == 0 or m * float(np.linalg.norm(q / m)) < 1e-12:  # the norm, without overflow
            raise InputError(f"Expected `quat_xyzw` to be a non-zero quaternion, got {q.tolist()}.")
        return cls._unchecked(matrix_from_quat_xyzw(q), np.array(check_vector3(translation, "translation")))

    # --- accessors ----------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix, shape (3, 3), read-only."""
        return self._rotation

    @property
    def translation(self) -> np.ndarray:
        """Translation in metres, shape (3,), read-only."""
        return self._translation

    @property
    def quat_xyzw(self) -> np.ndarray:
        """Unit quaternion ``(x, y, z, w)`` with ``w >= 0``, shape (4,)."""
        return _readonly(np.array(self.as_quat_tuple()))

    def as_translation_tuple(self) -> tuple[float, float, float]:
        """Return the translation ``(x, y, z)`` in Python floats, metres (cached; no array is made).

        Returns
        -------
        tuple of 3 float
            ``(x, y, z)``.
        """
        t = self._t3
        if t is None:
            x, y, z = self._translation.tolist()
            t = (x, y, z)
            object.__setattr__(self, "_t3", t)
        return t

    def as_quat_tuple(self) -> tuple[float, float, float, float]:
        """Return the rotation as a unit quaternion ``(x, y, z, w)`` in Python floats.

        The rotation as a unit quaternion ``(x, y, z, w)``, ``w >= 0``, in Python floats (cached;
        no array is made).

        Returns
        -------
        tuple of 4 float
            ``(x, y, z, w)``, ``w >= 0``.
        """
        q = self._q
        if q is None:
            x, y, z, w = quat_xyzw_from_matrix(self._rotation).tolist()
            q = (x, y, z, w)
            object.__setattr__(self, "_q", q)
        return q

    @property
    def matrix(self) -> np.ndarray:
        """Homogeneous matrix, shape (4, 4) (a new array)."""
        m = np.eye(4)
        m[:3, :3] = self._rotation
        m[:3, 3] = self._translation
        return m

    # --- group operations ---------------------------------------------------------------------
    def inverse(self) -> Transform:
        r"""Return the inverse :math:`(R^\top, -R^\top t)`.

        Returns
        -------
        Transform
            The inverse transform.
        """
        Rt = self._rotation.T.copy()
        return Transform._unchecked(Rt, -(Rt @ self._translation))

    def __matmul__(self, other: Transform) -> Transform:
        """Compose: ``(A @ B).apply(p) == A.apply(B.apply(p))``."""
        if not isinstance(other, Transform):
            return NotImplemented
        return Transform._unchecked(
            self._rotation @ other._rotation, self._rotation @ other._translation + self._translation
        )

    def apply(self, points: Any) -> np.ndarray:
        """Map points ``(N, 3)`` or one point ``(3,)``: :math:`p' = R p + t`. NaN rows stay NaN.

        Parameters
        ----------
        points : array_like, shape (N, 3) or (3,)
            Points in the source frame.

        Returns
        -------
        ndarray
            The mapped points, of the same shape.

        Raises
        ------
        InputError
            If the points are not of shape ``(N, 3)`` or ``(3,)``, or hold an infinity or a
            coordinate beyond ±1e100 m (NaN is unknown and allowed).
        """
        p = check_coordinates(as_float_array(points, "points"), "points")
        if p.shape == (3,):
            return self._rotation @ p + self._translation
        check_shape(p, (None, 3), "points")
        return p @ self._rotation.T + self._translation

    # --- comparison and display ---------------------------------------------------------------
    def allclose(self, other: Transform, *, atol: float = 1e-9) -> bool:
        """Tell whether rotation and translation agree element-wise within ``atol``.

        Parameters
        ----------
        other : Transform
            The transform to compare with.
        atol : float
            Absolute tolerance.

        Returns
        -------
        bool
            Whether they agree.
        """
        return bool(
            np.allclose(self._rotation, other._rotation, rtol=0, atol=atol)
            and np.allclose(self._translation, other._translation, rtol=0, atol=atol)
        )

    def __eq__(self, other: object) -> bool:
        """Compare rotation and translation exactly."""
        if not isinstance(other, Transform):
            return NotImplemented
        return bool(
            np.array_equal(self._rotation, other._rotation) and np.array_equal(self._translation, other._translation)
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        """Show the quaternion and the translation."""
        q = ", ".join(f"{v:.6g}" for v in self.quat_xyzw)
        t = ", ".join(f"{v:.6g}" for v in self._translation)
        return f"Transform(quat_xyzw=[{q}], translation=[{t}])"

    def __reduce__(self) -> tuple[type[Transform], tuple[np.ndarray, np.ndarray]]:
        """Pickle as the rotation matrix and the translation."""
        return (Transform, (np.array(self._rotation), np.array(self._translation)))
