r"""Iterative weighted least-squares mean of rigid transforms (docs/method.md, section 3).

The weighted mean of :math:`T_0, \dots, T_k` with weights :math:`w^{k-i}` (the newest weighs 1)
solves the stacked least-squares system :math:`\sqrt{w^{k-i}}\, x = \sqrt{w^{k-i}}\, b_i`, where
:math:`b_i` is the top :math:`3\times 4` block of :math:`T_i`; its solution is the weighted average
of the blocks, whose rotation part is projected back onto SO(3). The recursion

.. math::

    \mu_0 = T_0, \quad W_0 = 0, \qquad
    W_k = W_{k-1} + w^k, \qquad
    \mu_k = \Pi_{SO(3)}\!\left(\frac{T_k + W_k\,\mu_{k-1}}{1 + W_k}\right)

needs no history. For the translation it equals the explicit weighted mean exactly. For the rotation
it re-projects at every step, as the reference implementation does, which differs slightly from
projecting the explicit mean once (see ``docs/method.md`` for measured sizes). The projection of
the blend of a rotation and the previous mean has a closed form (:mod:`hdtfusion._so3`), so no SVD
is computed: the state is a unit quaternion, the translation, :math:`W_k` and :math:`w^k`.
"""

from __future__ import annotations

from ._so3 import blend
from ._validation import check_positive
from .errors import InputError
from .transform import Transform

__all__ = ["TransformMean"]


def check_weight(weight: float) -> float:
    """Return a forgetting factor in (0, 1], or InputError."""
    w = check_positive(weight, "weight")
    if w > 1.0:
        raise InputError(f"Expected `weight` in (0, 1], got {weight!r}.")
    return w


class TransformMean:
    r"""Recursive exponentially weighted mean of transforms.

    Parameters
    ----------
    weight : float
        The forgetting factor :math:`w \in (0, 1]`: the transform pushed :math:`j` steps ago weighs
        :math:`w^j`. With :math:`w = 1` all samples weigh the same forever.

    Examples
    --------
    >>> import numpy as np, hdtfusion as hf
    >>> mean = hf.TransformMean(0.5)
    >>> mean.push(hf.Transform.from_quaternion([0, 0, 0, 1], [0.0, 0, 0]))
    >>> mean.push(hf.Transform.from_quaternion([0, 0, 0, 1], [3.0, 0, 0]))
    >>> mean.mean.translation   # (0.5 * 0 + 1 * 3) / 1.5
    array([2., 0., 0.])
    >>> mean.size, mean.cumulative_weight
    (2, 1.5)
    """

    __slots__ = ("_W", "_pow", "_q", "_size", "_t", "_w")

    def __init__(self, weight: float) -> None:
        self._w = check_weight(weight)
        self._q: tuple[float, float, float, float] | None = None
        self._t: tuple[float, float, float] | None = None
        self._W = 0.0
        self._pow = 1.0
        self._size = 0

    @property
    def weight(self) -> float:
        """The forgetting factor ``w``."""
        return self._w

    def push(self, transform: Transform) -> None:
        """Add a transform; it gets weight 1 and every earlier one is multiplied by ``w``.

        Parameters
        ----------
        transform : Transform
            The transform to add.
        """
        if not isinstance(transform, Transform):
            raise InputError(f"Expected an hdtfusion.Transform, got {type(transform).__name__}.")
        self.push_quat(transform.as_quat_tuple(), tuple(transform.translation.tolist()))

    def push_quat(self, q: tuple[float, float, float, float], t: tuple[float, float, float]) -> None:
        """Push a rotation and a translation given as floats.

        Push a rotation ``q`` (unit quaternion ``(x, y, z, w)``, ``w >= 0``, 4 floats) and a
        translation ``t`` (3 floats), unchecked: the fast path for values the caller computed.

        Parameters
        ----------
        q : tuple of 4 float
            Unit quaternion ``(x, y, z, w)``, ``w >= 0``.
        t : tuple of 3 float
            Translation, metres.
        """
        if self._q is None or self._t is None:
            self._q, self._t = q, t
        else:
            self._pow *= self._w
            W = self._W = self._W + self._pow
            a = 1.0 / (1.0 + W)
            self._q = blend(self._q, q, W)
            m = self._t
            self._t = ((t[0] + W * m[0]) * a, (t[1] + W * m[1]) * a, (t[2] + W * m[2]) * a)
        self._size += 1

    @property
    def mean(self) -> Transform | None:
        """The current mean, or None before the first push."""
        if self._q is None or self._t is None:
            return None
        return Transform.from_quaternion(self._q, self._t, check=False)

    @property
    def mean_quat(self) -> tuple[tuple[float, float, float, float], tuple[float, float, float]] | None:
        """The current mean as ``(quat_xyzw, translation)`` float tuples, or None before the first push."""
        return None if self._q is None or self._t is None else (self._q, self._t)

    @property
    def size(self) -> int:
        """Number of transforms pushed."""
        return self._size

    @property
    def cumulative_weight(self) -> float:
        r"""Total weight of the history, :math:`\sum_{i=0}^{k} w^{k-i} = 1 + W_k` (0 before any push)."""
        return 0.0 if self._size == 0 else 1.0 + self._W

    def __repr__(self) -> str:
        """Show the weight, the count and the mean."""
        return f"{type(self).__name__}(weight={self._w}, size={self._size}, mean={self.mean!r})"
