r"""Several operators in one cell: each suit gets its own body, its own estimate.

A cell with :math:`N` suits and a camera that sees :math:`M` bodies at a stamp: each suit
:math:`n` has its own :class:`~hdtfusion.SkeletonAligner` (its own cluster buffer, gate, drift),
and every frame set is shared out among them one to one. For each suit the bodies' costs
:math:`c_{nb}` are those of :mod:`hdtfusion.association` (fit residual :math:`r_{nb}` plus the
distance from where that suit's estimate puts it; :math:`\infty` for a body that is no candidate
of that suit). A body within the gate of a suit whose estimate is trusted
(:func:`~hdtfusion.association.trusted`) is that suit's candidate only. The assignment minimises
the total cost over the pairs with a finite cost (the Hungarian method,
:func:`scipy.optimize.linear_sum_assignment`). Each suit then decides as a lone suit does, among
its assigned body and the bodies no other suit was given, and keeps its body :math:`m` only when
no other suit :math:`n'` could claim it: :math:`c_{n'm} \ge c_{nm} + \text{body\_margin}` for a
suit whose estimate is trusted, :math:`r_{n'm} \ge r_{nm} + \text{suit\_margin}` for one without,
which only the pose can guide. Two people in similar working postures fit either suit with about
the same residual, but one body against two suits is told apart far better: the two fits share
the body's noise, and only the wearer's suit has its pose. A body another suit could claim is
refused as "bodies too close to tell apart". With one suit the rule is
:func:`hdtfusion.association.pick` itself. A body no suit took at its stamp is counted in
:attr:`CellAligner.bystanders`: the bystanders, and an operator's own body at a step that
refused it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .aligner import SKIP_REASONS, AlignmentStep, SkeletonAligner, frame_set
from .association import body_costs, decide, trusted
from .config import AlignerConfig
from .errors import ConfigError, InputError
from .pairing import interpolate_moving
from .skeleton import Skeleton

__all__ = ["OPERATOR_KEYS", "CellAligner", "Operator", "operator_slug", "read_operators"]

_NO_MOVING = SKIP_REASONS.index("no moving skeleton within max_skew")
_OUT_OF_ORDER = SKIP_REASONS.index("out-of-order reference stamp")
_AMBIGUOUS = SKIP_REASONS.index("bodies too close to tell apart")
_BIG = 1e12  # stands for "no candidate" in the assignment

#: The keys of one entry of an ``operators:`` section.
OPERATOR_KEYS = ("name", "inertial", "ecg", "rr", "eda")


@dataclass(frozen=True)
class Operator:
    """One operator of a cell and the streams that are theirs (an entry of an ``operators:`` section).

    Attributes
    ----------
    name : str
        How the operator is called in outputs and reports.
    inertial : str
        Their suit's skeleton topic (or stream name).
    ecg, rr, eda : str or None
        Their ECG, RR-interval and EDA streams, when they wear the sensors.
    """

    name: str
    inertial: str
    ecg: str | None = None
    rr: str | None = None
    eda: str | None = None

    @property
    def slug(self) -> str:
        """The name as a folder or topic word: lower case, every character but ``a-z0-9_`` made ``_``."""
        return operator_slug(self.name)

    def sensor_topics(self) -> dict[str, str]:
        """Return this operator's physiological streams by kind (``ecg``, ``rr``, ``eda``; those set).

        Returns
        -------
        dict of str to str
            :meth:`topics` without ``inertial``.
        """
        return {k: v for k, v in self.topics().items() if k != "inertial"}

    def topics(self) -> dict[str, str]:
        """Return the streams that are this operator's, by key (``inertial`` first).

        Returns
        -------
        dict of str to str
            The keys of :data:`OPERATOR_KEYS` but ``name`` that are set.
        """
        return {k: getattr(self, k) for k in OPERATOR_KEYS[1:] if getattr(self, k) is not None}


def operator_slug(name: str) -> str:
    """Return an operator's name as a folder or topic word (the outputs named after them).

    Parameters
    ----------
    name : str
        The name.

    Returns
    -------
    str
        Lower case, every character but ``a-z``, ``0-9`` and ``_`` made ``_``; ``"operator"`` for
        an empty name.

    Examples
    --------
    >>> operator_slug("Anna B.")
    'anna_b_'
    """
    import re

    return re.sub(r"[^a-z0-9_]", "_", str(name).strip().lower()) or "operator"


def read_operators(data: Any, path: str | None = None, key: str = "operators") -> tuple[Operator, ...]:
    """Read an ``operators:`` section: a list of ``{name, inertial, ecg, rr, eda}`` mappings.

    ``name`` and ``inertial`` are required, the others optional. Names, and every stream, belong to
    one operator only. None (no section) gives no operators: a recording of one suit needs none.

    Parameters
    ----------
    data : list of mapping or None
        The section's value.
    path : str, optional
        The file it came from, named by an error.
    key : str
        The section's key, named by an error.

    Returns
    -------
    tuple of Operator
        In the section's order.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> hf.read_operators([{"name": "anna", "inertial": "/xsens/skeleton", "ecg": "/polar_h10/ecg"}])
    (Operator(name='anna', inertial='/xsens/skeleton', ecg='/polar_h10/ecg', rr=None, eda=None),)
    """
    if data is None:
        return ()
    if isinstance(data, (str, bytes, Mapping)) or not isinstance(data, Sequence) or not data:
        raise ConfigError(f"expected a list of operators, each with a name and an inertial topic, got {data!r}",
                          key=key, path=path)  # fmt: skip
    out: list[Operator] = []
    streams: dict[str, str] = {}  # every stream (and name) named so far, and whose it is
    for i, item in enumerate(data):
        where = f"{key}[{i}]"
        values = _operator_entry(item, where, path)
        for k, v in values.items():
            owner = streams.get(("name:" if k == "name" else "") + v)
            if owner is not None:
                said = f"operator {v!r} is listed twice" if k == "name" else f"{v} is already {owner}'s"
                raise ConfigError(said, key=f"{where}.{k}", path=path)
            streams[("name:" if k == "name" else "") + v] = values["name"]
        out.append(Operator(**values))
    return tuple(out)


def _operator_entry(item: Any, where: str, path: str | None) -> dict[str, str]:
    """Check one entry of an ``operators:`` section; return its keys and (stripped) values."""
    if not isinstance(item, Mapping):
        raise ConfigError(f"expected a mapping with {', '.join(OPERATOR_KEYS)}", key=where, path=path)
    unknown = next((k for k in item if k not in OPERATOR_KEYS), None)
    if unknown is not None:
        raise ConfigError(f"unknown key (expected some of {list(OPERATOR_KEYS)})", key=f"{where}.{unknown}", path=path)
    values = {}
    for k in OPERATOR_KEYS:
        v = item.get(k)
        if v is None and k not in ("name", "inertial"):
            continue
        if k not in item:
            raise ConfigError("missing key", key=f"{where}.{k}", path=path)
        if not isinstance(v, str) or not v.strip():
            raise ConfigError(f"expected a non-empty string, got {v!r}", key=f"{where}.{k}", path=path)
        values[k] = v.strip()
    return values


class _SuitFit(NamedTuple):
    """One suit's fits of a frame set's bodies and what :func:`~hdtfusion.association.body_costs` made of them."""

    name: str
    aligner: SkeletonAligner
    fits: Any
    cols: list
    flipped: np.ndarray
    costs: list[float]
    beyond: bool
    mirrored: int
    skew: float
    sure: bool  # the suit's estimate is trusted (it says where the suit is)
    pose: list[float]  # the fit residual of each body (inf: not fitted)


class CellAligner:
    """Align several suits to one camera, sharing out the bodies of each frame set (see the module).

    Parameters
    ----------
    suits : sequence of str
        The suits' names (for example their inertial topics), at least one, distinct.
    config : AlignerConfig, optional
        Every suit's aligner configuration (default ``AlignerConfig()``); ``pairing="nearest"``.
    on_step : callable, optional
        Called with ``(suit, step)`` for every step of every suit.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> cell = hf.CellAligner(["anna", "ben"])
    >>> sorted(cell.aligners)
    ['anna', 'ben']
    """

    def __init__(
        self,
        suits: Sequence[str],
        config: AlignerConfig | None = None,
        on_step: Callable[[str, AlignmentStep], Any] | None = None,
    ) -> None:
        if isinstance(suits, str) or not isinstance(suits, Sequence) or not suits:
            raise InputError(f"Expected a non-empty sequence of suit names, got {suits!r}.")
        names = [str(s) for s in suits]
        if len(set(names)) != len(names) or not all(names):
            raise InputError(f"Expected distinct, non-empty suit names, got {names}.")
        config = config or AlignerConfig()
        if not isinstance(config, AlignerConfig):
            raise InputError(f"Expected an hdtfusion.AlignerConfig, got {type(config).__name__}.")
        if config.pairing != "nearest":
            raise InputError('A cell of several suits pairs by stamp: use pairing="nearest".')
        self.config = config
        self.on_step = on_step
        #: Each suit's aligner (its buffer, gate and counters).
        self.aligners: dict[str, SkeletonAligner] = {n: SkeletonAligner(config) for n in names}
        #: Bodies no suit took, over every frame set so far (bystanders, and bodies refused at a step).
        self.bystanders = 0
        self._pending: deque[tuple[Skeleton, ...]] = deque()
        self._last_ref = -math.inf

    # --- streams -------------------------------------------------------------------------------
    def push_moving(self, suit: str, skeleton: Skeleton) -> dict[str, AlignmentStep]:
        """Accept one suit's inertial skeleton; returns the steps of the frame sets it completes.

        Parameters
        ----------
        suit : str
            The suit's name.
        skeleton : Skeleton
            Its skeleton.

        Returns
        -------
        dict of str to AlignmentStep
            The last step of each suit that the push completed (every one goes to ``on_step``).
        """
        al = self.aligners.get(suit)
        if al is None:
            raise InputError(f"Unknown suit {suit!r}; expected one of {sorted(self.aligners)}.")
        al.push_moving(skeleton)  # its own pending queue is empty: this only keeps the sample
        return self._resolve_ready()

    def push_reference(self, bodies: Skeleton | Sequence[Skeleton]) -> dict[str, AlignmentStep]:
        """Accept the bodies the camera saw at one stamp (one call per stamp).

        Parameters
        ----------
        bodies : Skeleton or sequence of Skeleton
            The frame set.

        Returns
        -------
        dict of str to AlignmentStep
            The last step of each suit that the push completed.
        """
        fs = frame_set(bodies)
        stamp = fs[0].stamp
        if stamp <= self._last_ref:
            return self._emit({n: al._skip(stamp, SKIP_REASONS[_OUT_OF_ORDER], 0, 0.0, n_bodies=len(fs))
                               for n, al in self.aligners.items()})  # fmt: skip
        self._last_ref = stamp
        out: dict[str, AlignmentStep] = {}
        horizon = stamp - self.config.max_skew  # older sets get no later moving sample any more
        while self._pending and self._pending[0][0].stamp < horizon:
            out.update(self._resolve(self._pending.popleft()))
        self._pending.append(fs)
        out.update(self._resolve_ready())
        return out

    def flush(self) -> dict[str, AlignmentStep]:
        """Resolve every pending frame set with the moving samples received (end of stream).

        Returns
        -------
        dict of str to AlignmentStep
            The last step of each suit.
        """
        out: dict[str, AlignmentStep] = {}
        while self._pending:
            out.update(self._resolve(self._pending.popleft()))
        return out

    def _resolve_ready(self) -> dict[str, AlignmentStep]:
        out: dict[str, AlignmentStep] = {}
        while self._pending and all(
            al._mov_stamps and al._mov_stamps[-1] >= self._pending[0][0].stamp for al in self.aligners.values()
        ):
            out.update(self._resolve(self._pending.popleft()))
        return out

    def _emit(self, steps: dict[str, AlignmentStep]) -> dict[str, AlignmentStep]:
        if self.on_step is not None:
            for n, st in steps.items():
                self.on_step(n, st)
        return steps

    # --- one frame set --------------------------------------------------------------------------
    def _resolve(self, bodies: tuple[Skeleton, ...]) -> dict[str, AlignmentStep]:
        """Share the bodies of one frame set out among the suits and step every suit."""
        stamp, B = bodies[0].stamp, len(bodies)
        first = next(iter(self.aligners.values()))
        P = first._points(bodies)  # one configuration: the same reference rows for every suit
        steps: dict[str, AlignmentStep] = {}
        live: list[_SuitFit] = []
        for name, al in self.aligners.items():
            Q, skew = interpolate_moving(al._mov_stamps, al._mov_points, stamp, self.config.max_skew)
            if Q is None:
                steps[name] = al._skip(stamp, SKIP_REASONS[_NO_MOVING], 0, skew, n_bodies=B)
                continue
            fits, Qb, skip, flipped, cols = al._fit_set(P, Q)
            known = trusted(al.buffer)
            costs, beyond, mirrored = body_costs(
                fits, 0, B, cols, P, Qb, al.fitter.mirror, al.buffer.estimate, al.gate.width, skip, flipped, known,
                self.config.body_residual,
            )  # fmt: skip
            pose = [r if k < 0 else math.inf for r, k in zip(cols[7], skip.tolist())]
            live.append(_SuitFit(name, al, fits, cols, flipped, costs, beyond, mirrored, skew, known, pose))
        sure = [x.sure for x in live]
        claimed = [any(x.sure and x.costs[j] < math.inf for x in live) for j in range(B)]
        # a body a trusted estimate puts where its suit is can be no other suit's
        all_costs = [x.costs if x.sure else [math.inf if claimed[j] else c for j, c in enumerate(x.costs)]
                     for x in live]  # fmt: skip
        owner = self._assign(all_costs, B)
        poses = [x.pose for x in live]
        torn = self._contested(all_costs, poses, sure, owner, self.config.body_margin, self.config.suit_margin)
        taken = 0
        for n, (name, al, fits, cols, flipped, costs, beyond, mirrored, skew, _, _) in enumerate(live):
            free = [c if owner[j] in (-1, n) else math.inf for j, c in enumerate(all_costs[n])]
            lost = any(f != c for f, c in zip(free, costs))  # a candidate is another suit's
            k, code = decide(free, 0, self.config.body_margin, beyond or lost, mirrored, int(fits.skip[0]))
            if n in torn and code < 0:
                k, code = 0, _AMBIGUOUS
            steps[name] = al._commit(stamp, fits, cols, flipped, k, code, skew)
            taken += code < 0
        self.bystanders += B - taken
        return self._emit(steps)

    @staticmethod
    def _contested(
        costs: list[list[float]], poses: list[list[float]], sure: list[bool], owner: list[int], margin: float,
        suit_margin: float,
    ) -> set[int]:  # fmt: skip
        r"""Return the suits whose body another suit could claim.

        Suit :math:`n` given body :math:`m` keeps it only when, for every other suit :math:`n'`,
        :math:`c_{n'm} \ge c_{nm} + \text{body\_margin}` (costs; a suit whose estimate says where
        it is), or :math:`r_{n'm} \ge r_{nm} + \text{suit\_margin}` (fit residuals; a suit
        without one, which only the pose can guide): the body must be clearly this suit's.
        """
        torn: set[int] = set()
        for m, n in enumerate(owner):
            if n < 0:
                continue
            by, least = (costs, margin) if sure[n] else (poses, suit_margin)
            if any(row[m] < by[n][m] + least for k, row in enumerate(by) if k != n):
                torn.add(n)
        return torn

    @staticmethod
    def _assign(costs: list[list[float]], n_bodies: int) -> list[int]:
        """Return the suit each body is given to (-1: none), minimising the total finite cost."""
        owner = [-1] * n_bodies
        if not costs:
            return owner
        C = np.array(costs, dtype=np.float64)
        finite = np.isfinite(C)
        if len(costs) == 1:  # one suit: its cheapest candidate (the assignment of one row)
            if finite.any():
                owner[int(np.argmin(np.where(finite, C, np.inf)))] = 0
            return owner
        from scipy.optimize import linear_sum_assignment

        rows, cols = linear_sum_assignment(np.where(finite, C, _BIG))
        for r, c in zip(rows.tolist(), cols.tolist()):
            if finite[r, c]:
                owner[c] = r
        return owner
