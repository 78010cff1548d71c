r"""Which of the bodies a camera sees at one stamp is the suit's operator.

A body tracker reports everybody in view: the operator, a co-worker, a passer-by. Its body ids
are per track (a person who was occluded comes back with a new id) and the order of the bodies in
a message means nothing, so neither can say which body wears the suit. The suit can: the operator's
body must have the suit's pose, and once an estimate :math:`\hat T = (\hat R, \hat t)` of
``T_ref_mov`` exists, it must stand where the estimate puts the suit.

For each body :math:`b` of a frame set (every body seen at one reference stamp) the aligner fits
the body to the suit as it fits a lone body (:mod:`hdtfusion.fit`), which gives the fit's residual
:math:`r_b` (metres; it does not depend on where the body stands) and the centroids
:math:`p_b` and :math:`m_b` of the translation joints known in both (the body's and the suit's
pelvis). With an estimate that has :data:`MIN_SUPPORT` frames behind it (:func:`trusted`), the
body's distance from the suit is

.. math:: d_b = \lVert p_b - (\hat R\, m_b + \hat t) \rVert,

the fitted pelvis against where the estimate predicts it. A body is a *candidate* when its fit
is not skipped and, with an estimate, :math:`d_b \le g(\Delta)`, the gate

.. math:: g(\Delta) = g_0 + \dot g\, \Delta,

with :math:`\Delta` the seconds over which bodies were seen but none was within the gate, since
the last frame entered the cluster buffer (:class:`Gate`; ``AlignerConfig.body_gate``
:math:`g_0`, ``body_gate_rate`` :math:`\dot g`). The gate widens while the suit's operator is in
view and refused, so that the estimate follows a suit whose frame jumped (a reset), at the price
of taking a stranger who stays in view, away from the suit, for :math:`(d - g_0)/\dot g`
seconds (:math:`d`: their distance) while the operator is not seen. Each candidate costs

.. math:: c_b = r_b + d_b \quad (d_b = 0 \text{ before an estimate has that support}),

and the cheapest is taken when every other candidate costs at least ``body_margin`` more. Else no
body is taken at that stamp and the step says why: ``"bodies too close to tell apart"`` (two
candidates within the margin) or ``"no body where the suit is"`` (bodies were fitted, none within
the gate). A body that is not taken never enters the cluster buffer; the tracker's ids are not
used at all. Both aligners, the streaming :class:`~hdtfusion.SkeletonAligner` and the batch
:func:`~hdtfusion.align_sequence`, decide with :func:`pick`, a lone body included (for one body
the rule reduces to the gate).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._so3 import rotate
from .fit import SKIP_AMBIGUOUS, SKIP_MIRRORED, SKIP_NOT_THERE, SKIP_REASONS, FrameFits, estimate_flip

__all__ = [
    "MIN_SUPPORT",
    "REFUSAL_RUN_S",
    "SKIP_AMBIGUOUS",
    "SKIP_NOT_THERE",
    "Gate",
    "body_costs",
    "decide",
    "fit_columns",
    "pick",
    "trusted",
]

_AMBIGUOUS = SKIP_REASONS.index(SKIP_AMBIGUOUS)
_NOT_THERE = SKIP_REASONS.index(SKIP_NOT_THERE)
_MIRRORED = SKIP_REASONS.index(SKIP_MIRRORED)


#: Refusals ("no body where the suit is") at most this many seconds apart make one run, whose
#: length widens the gate; a longer silence (nobody in view, the camera off) does not.
REFUSAL_RUN_S = 1.0


class Gate:
    r"""The gate :math:`g = g_0 + \dot g\,\Delta` and its state, :math:`\Delta` the seconds of refusals.

    :math:`\Delta` counts the time over which bodies were seen and none was where the suit is
    (consecutive refusals at most :data:`REFUSAL_RUN_S` apart), since the last frame entered the
    cluster buffer. It grows while the suit's frame has jumped away from its operator, who is in
    view, and hardly while nobody is in view or a passer-by crosses.

    Parameters
    ----------
    base : float
        :math:`g_0`, metres (``math.inf`` switches the gate off).
    rate : float
        :math:`\dot g`, metres per second of refusals.
    """

    __slots__ = ("_last", "base", "rate", "refused_s")

    def __init__(self, base: float, rate: float) -> None:
        self.base, self.rate = float(base), float(rate)
        #: Seconds of refusals since the last push (:math:`\Delta`).
        self.refused_s = 0.0
        self._last = -math.inf

    @property
    def width(self) -> float:
        """The gate in force, metres."""
        return self.base + self.rate * self.refused_s if self.refused_s > 0.0 else self.base

    def update(self, stamp: float, code: int) -> None:
        """Record one step's outcome: a push (``code < 0``) closes the gate again, a refusal widens it.

        Parameters
        ----------
        stamp : float
            The step's stamp, seconds.
        code : int
            Its skip code (-1: a body was taken).
        """
        if code < 0:
            self.refused_s, self._last = 0.0, -math.inf
        elif code == _NOT_THERE:
            gap = stamp - self._last
            if 0.0 < gap <= REFUSAL_RUN_S:
                self.refused_s += gap
            self._last = stamp


#: Frames the estimate's cluster must hold before it says where the suit is: a first estimate made
#: of one bad frame (a gross outlier, a flipped skeleton the flip test could not yet catch) must not
#: lock every later body out; until then, pose alone decides.
MIN_SUPPORT = 10


def trusted(buffer: Any) -> bool:
    """Return whether a cluster buffer's estimate has :data:`MIN_SUPPORT` frames behind it.

    Parameters
    ----------
    buffer : ClusterBuffer
        The buffer.

    Returns
    -------
    bool
        As above.
    """
    return bool(buffer.support >= MIN_SUPPORT)


def fit_columns(fits: FrameFits) -> list[list[float]]:
    """Return the columns :func:`pick` reads, as lists of Python floats (one conversion per batch).

    Parameters
    ----------
    fits : FrameFits
        The fits of every row.

    Returns
    -------
    list of 14 lists
        Quaternion x, y, z, w, translation x, y, z, residual, reference centre x, y, z and moving
        centre x, y, z of every row.
    """
    return [
        *fits.quat_xyzw.T.tolist(),
        *fits.translation.T.tolist(),
        fits.rms.tolist(),
        *fits.reference_centre.T.tolist(),
        *fits.moving_centre.T.tolist(),
    ]


def pick(
    fits: FrameFits,
    start: int,
    stop: int,
    cols: list[list[float]],
    P: np.ndarray,
    Q: np.ndarray,
    mirror: np.ndarray | None,
    estimate: Any,
    gate: float,
    margin: float,
    skip: np.ndarray,
    flipped: np.ndarray,
    trusted: bool = True,
    residual: float = math.inf,
) -> tuple[int, int]:
    """Choose the operator's body among the rows ``start:stop`` of one frame set (the module's rule).

    :func:`body_costs`, then :func:`decide`: the estimate-based flip test runs on each fitted row
    within the gate (a row it finds mirrored is marked in ``skip`` and ``flipped``, in place, and
    is no candidate); a row beyond the gate is no candidate either, whatever its labelling.

    Parameters
    ----------
    fits : FrameFits
        The fits of every row (:func:`hdtfusion.fit.fit_frames`).
    start, stop : int
        The frame set's rows.
    cols : list of lists
        :func:`fit_columns` of ``fits``.
    P, Q : ndarray, shape (rows, k, 3)
        The reference and moving rows the fits were made of (for the flip test).
    mirror : ndarray or None
        The flip test's row permutation (None: no flip detection).
    estimate : tuple of (quaternion, translation) or None
        The estimate in force, as floats.
    gate, margin : float
        The gate in force (:attr:`Gate.width`) and ``body_margin``, metres.
    skip, flipped : ndarray, shape (rows,)
        Every row's skip code (-1: fitted) and flip mark; updated in place.
    trusted : bool
        Whether the estimate has the support to say where the suit is (:func:`trusted`): when
        not, only pose decides (the flip test still uses the estimate).
    residual : float
        ``body_residual``: a row whose fit residual exceeds it is no candidate (it has not the
        suit's pose), and counts as a body that is not where the suit is.

    Returns
    -------
    row : int
        The row taken; for a skipped step, the row the step reports (its residual, pairs and
        flip mark): the body within the gate found mirrored, else the set's first row.
    code : int
        The step's skip code: -1 when a row is taken, else an index into ``SKIP_REASONS``:
        "mirrored reference skeleton" when a body within the gate was found mirrored, "no body
        where the suit is" when a fitted body lay beyond the gate, else the first row's own
        reason (no row could be fitted).
    """
    costs, beyond, mirrored = body_costs(
        fits, start, stop, cols, P, Q, mirror, estimate, gate, skip, flipped, trusted, residual
    )
    return decide(costs, start, margin, beyond, mirrored, int(skip[start]))


def body_costs(
    fits: FrameFits,
    start: int,
    stop: int,
    cols: list[list[float]],
    P: np.ndarray,
    Q: np.ndarray,
    mirror: np.ndarray | None,
    estimate: Any,
    gate: float,
    skip: np.ndarray,
    flipped: np.ndarray,
    trusted: bool = True,
    residual: float = math.inf,
) -> tuple[list[float], bool, int]:
    """Return the cost :math:`c_b` of each row ``start:stop`` as one suit's body (``inf``: no candidate).

    Parameters
    ----------
    fits, start, stop, cols, P, Q, mirror, estimate, gate, skip, flipped, trusted, residual
        As :func:`pick` takes them.

    Returns
    -------
    costs : list of float
        One per row, ``math.inf`` for a row that is no candidate.
    beyond : bool
        A fitted row lay beyond the gate.
    mirrored : int
        The first row within the gate found mirrored, -1 for none.
    """
    qx, qy, qz, qw, _, _, _, rms, px, py, pz, mx, my, mz = cols
    inf = math.inf
    costs = [inf] * (stop - start)
    beyond = False
    mirrored = -1
    where = trusted and estimate is not None

    def distance(i: int) -> float:
        """Return how far row ``i``'s pelvis lies from where the estimate puts the suit's."""
        ex, ey, ez = rotate(estimate[0], (mx[i], my[i], mz[i]))
        t = estimate[1]
        dx, dy, dz = px[i] - ex - t[0], py[i] - ey - t[1], pz[i] - ez - t[2]
        return math.sqrt(dx * dx + dy * dy + dz * dz)

    for i in range(start, stop):
        if skip[i] >= 0:
            if skip[i] == _MIRRORED and where and mirrored < 0 and distance(i) <= gate:
                mirrored = i  # found mirrored by the fit itself, where the suit is
            continue
        cost = rms[i]
        if cost > residual:
            beyond = True
            continue
        if estimate is not None:
            d = 0.0
            if where:
                d = distance(i)
                if d > gate:
                    beyond = True
                    continue
            q = (qx[i], qy[i], qz[i], qw[i])
            if mirror is not None and estimate_flip(fits, i, q, cost, P, Q, mirror, estimate[0]):
                skip[i], flipped[i] = _MIRRORED, True
                mirrored = i if mirrored < 0 else mirrored
                continue
            cost += d
        costs[i - start] = cost
    return costs, beyond, mirrored


def decide(
    costs: list[float], start: int, margin: float, beyond: bool, mirrored: int, first_skip: int
) -> tuple[int, int]:
    """Take the cheapest candidate when every other costs ``margin`` more; else say why not.

    A body within the gate that the flip test found mirrored is the operator with its labels
    swapped: no other body is taken at that stamp.

    Parameters
    ----------
    costs : list of float
        :func:`body_costs` of a frame set's rows (``inf``: no candidate).
    start : int
        The set's first row.
    margin : float
        ``body_margin``, metres.
    beyond, mirrored : bool, int
        As :func:`body_costs` gives them.
    first_skip : int
        The first row's own skip code.

    Returns
    -------
    row, code : int, int
        As :func:`pick` gives them.
    """
    best = second = math.inf
    k = -1
    for j, c in enumerate(costs):
        if c < best:
            best, second, k = c, best, j
        elif c < second:
            second = c
    if mirrored >= 0:  # a body where the suit is, its labels mirrored: the operator, mislabelled
        return mirrored, _MIRRORED
    if k < 0:
        return start, _NOT_THERE if beyond else first_skip
    if second - best < margin:
        return start, _AMBIGUOUS
    return start + k, -1
