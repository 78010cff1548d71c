"""What live sources deliver and what live sinks take: items, clock mappings, and the two protocols.

A *source* is a callable that takes its options (a dict from the session file, with ``name``
added) and returns an async iterator of :class:`Item`. A *sink* receives every item, every
alignment step and, when it has the method, every aligned inertial skeleton, and is closed at the
end of the session. Both may offer ``check_options(options, key)``, which the session calls for
every source and sink before it starts any of them or opens any file, so that a mistake in a
session file is refused (with the key path, e.g. ``sources[0].sped``) while nothing has been
touched. The live runtime that drives them is :mod:`hdtfusion.app.live`.

This module is part of the core: it imports no asyncio and no adapter.
"""

from __future__ import annotations

import math
from collections.abc import AsyncIterator, Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn, Protocol, runtime_checkable

__all__ = [
    "AHEAD_S",
    "CONFIRM",
    "RESTART_S",
    "ClockMapping",
    "ClockWatch",
    "Item",
    "Sink",
    "Source",
    "StampGuard",
    "arrival_rate",
    "check_options",
]


@dataclass
class Item:
    """One timestamped thing a source delivers.

    ``kind`` is ``"skeleton"`` (``payload``: a :class:`~hdtfusion.Skeleton`, ``role``: ``"reference"``
    or ``"moving"``) or ``"signal"`` (``payload``: a dict with ``sensor``, ``unit``, ``stamps``,
    ``values``, ``sample_rate`` and optionally ``sensor_stamps_ns``, ``gaps``: the keyword arguments of a
    recorder's ``write_signal``) or ``"clock"`` (``payload``: a :class:`ClockMapping`, how the source's
    own clock maps onto host time; sent when the mapping is made and whenever it changes).
    ``late`` is how many seconds a source that paces itself (a replay, the simulator) is behind
    its schedule when it delivers the item: overload, shown on the status line. ``dropped`` is how
    many messages a source that receives them (a ROS 2 topic) has dropped so far, the oldest first,
    because they came faster than the session took them.
    """

    stream: str
    kind: str
    stamp: float
    payload: Any
    role: str | None = None
    late: float = 0.0
    dropped: int = 0


@dataclass(frozen=True)
class ClockMapping:
    """``host = scale * source + offset_s``: how a source's own clock maps onto host Unix seconds.

    ``clock`` names what the source counts (the strap's clock in seconds, a sample counter, a
    recording's stamps); ``scale`` is 1 for a clock in seconds, ``1 / rate`` for a sample counter and
    ``1 / speed`` for a replay.
    """

    clock: str
    offset_s: float
    scale: float = 1.0


class ClockWatch:
    """Emit a clock item when a source's mapping is new or its offset has moved by more than ``tolerance_s``."""

    def __init__(self, clock: str, scale: float = 1.0, tolerance_s: float = 1e-4) -> None:
        self.clock, self.scale, self.tolerance_s = clock, float(scale), tolerance_s
        self._last: float | None = None

    def update(self, offset_s: float, stamp: float) -> Item | None:
        """Return the item to yield for this offset, or None when the recorded mapping still holds.

        Parameters
        ----------
        offset_s : float
            The current offset of the source's clock to the host's, seconds.
        stamp : float
            When it was measured (host seconds).

        Returns
        -------
        Item or None
            A ``clock`` item carrying the new :class:`ClockMapping`, or None.
        """
        if self._last is not None and abs(offset_s - self._last) <= self.tolerance_s:
            return None
        self._last = float(offset_s)
        return Item("clock", "clock", float(stamp), ClockMapping(self.clock, float(offset_s), self.scale))


@runtime_checkable
class Source(Protocol):
    """A live source: ``source(options)`` gives the items of one run of the device or file.

    The session restarts a source that raises (with exponential backoff), so one run ends when
    the device goes away. ``options`` holds the source's keys from the session file and ``name``.
    """

    def __call__(self, options: dict) -> AsyncIterator[Item]:
        """Yield the items of one run of the device or file."""
        ...


@runtime_checkable
class Sink(Protocol):
    """A live sink. Called on the event loop's thread, in arrival order.

    ``write_item(source, item)`` gets every item of source ``source`` (its name in the session
    file); ``write_step(step, frame_id)`` every :class:`~hdtfusion.AlignmentStep` with the frame of
    the markerless skeleton it aligned to; ``close()`` ends the sink. A sink that also defines
    ``write_aligned(source, skeleton)`` receives each inertial skeleton mapped into the markerless
    frame through the estimate in force. ``close`` is told how the session ended (``"complete"``,
    ``"stopped by the user"``, ``"interrupted"``, ``"failed: …"``), which a recording keeps.
    """

    def write_item(self, source: str, item: Item) -> None:
        """Take one item of source ``source``.

        Parameters
        ----------
        source : str
            The source's name in the session file.
        item : Item
            The item.
        """
        ...

    def write_step(self, step: Any, frame_id: str) -> None:
        """Take one alignment step, with the markerless skeleton's frame.

        Parameters
        ----------
        step : AlignmentStep
            The step.
        frame_id : str
            The frame of the markerless skeleton it aligned to.
        """
        ...

    def close(self, ended: str = "complete") -> None:
        """End the sink, told how the session ended.

        Parameters
        ----------
        ended : str
            ``"complete"``, ``"stopped by the user"``, ``"interrupted"`` or ``"failed: ..."``.
        """
        ...


# --- option checks shared by the sources and sinks ------------------------------------------------
Check = Callable[[Any, str], Any]


def arrival_rate(arrivals: Sequence[float]) -> float:
    """Items per second from their arrival times (seconds, oldest first).

    ``(n - 1) / span``, NaN before two items or over no time.

    Parameters
    ----------
    arrivals : sequence of float
        Arrival times, seconds.

    Returns
    -------
    float
        Items per second.
    """
    try:
        n = len(arrivals)
        span = float(arrivals[-1]) - float(arrivals[0]) if n > 1 else 0.0
    except (TypeError, ValueError, IndexError, KeyError):
        from .errors import InputError

        raise InputError("Expected `arrivals` as a sequence of seconds.") from None
    return (n - 1) / span if span > 0 else math.nan


#: Seconds a stream's stamps must go back to count as a restart (a replay that loops, a device
#: restarted), not as a frame out of order: the live aligner and ergonomics then start again.
RESTART_S = 1.0
#: Seconds a stamp may lie ahead of its stream's last one and still follow it at once (a tracker
#: that lost the body, a strap that lost contact); further ahead, what follows decides.
AHEAD_S = 300.0
#: Items in line with a stamp out of line that make it a clock that jumped, not an outlier.
CONFIRM = 2


class StampGuard:
    r"""Tell one absurd stamp from a clock that jumped, by what follows it.

    With :math:`L` the stream's last stamp in line, a stamp :math:`s` is *in line* when
    :math:`L - b \le s \le L + a` (:math:`b` = ``back_s``, :math:`a` = ``ahead_s``) and passes at
    once. A stamp out of line is held. If the stream goes on in line with :math:`L`, the held
    items were outliers: dropped and counted (:attr:`outliers`). If instead ``confirm`` items come
    in line with the held ones (each within :math:`[-b, a]` of the one before), the clock jumped:
    they all pass, in order, and :math:`L` follows them (:attr:`jumps`). An item is so delayed only
    when its stamp is out of line, by at most ``confirm`` items of its stream.

    A stream stamped 22 h ahead once, or 2038 on every other item, keeps its clock; a replay that
    loops, or a device whose clock was set, moves to the new one after ``confirm`` items.

    Parameters
    ----------
    ahead_s : float
        :math:`a`, seconds (default :data:`AHEAD_S`).
    back_s : float
        :math:`b`, seconds (default :data:`RESTART_S`: going back less is a frame out of order,
        which the stream's consumer handles).
    confirm : int
        Items in line with a held stamp that confirm it (default :data:`CONFIRM`).

    Examples
    --------
    >>> g = StampGuard()
    >>> [g.push(t, t) for t in (1.0, 2.0, 80000.0, 3.0, 4.0)]
    [[1.0], [2.0], [], [3.0], [4.0]]
    >>> g.outliers, [g.push(t, t) for t in (9e4, 9e4 + 1, 9e4 + 2)], g.jumps
    (1, [[], [], [90000.0, 90001.0, 90002.0]], 1)
    """

    def __init__(self, ahead_s: float = AHEAD_S, back_s: float = RESTART_S, confirm: int = CONFIRM) -> None:
        from ._validation import check_positive

        self.ahead_s = check_positive(ahead_s, "ahead_s")
        self.back_s = check_positive(back_s, "back_s", allow_zero=True)
        if isinstance(confirm, bool) or not isinstance(confirm, int) or confirm < 1:
            from .errors import InputError

            raise InputError(f"Expected `confirm` to be a whole number >= 1, got {confirm!r}.")
        self.confirm = confirm
        self.last = math.nan
        self.held: list[tuple[float, Any]] = []
        #: Items dropped as outliers, and clock jumps accepted.
        self.outliers = self.jumps = 0

    def _follows(self, stamp: float, last: float) -> bool:
        return last - self.back_s <= stamp <= last + self.ahead_s

    def push(self, stamp: float, item: Any) -> list[Any]:
        """Return the items that pass now, in order: ``[item]``, none (held), or the held ones and it.

        Parameters
        ----------
        stamp : float
            The item's stamp, seconds (a NaN one, or no number, passes: its consumer refuses it).
        item : object
            The item.

        Returns
        -------
        list
            As above.
        """
        try:
            stamp = float(stamp)
        except (TypeError, ValueError, OverflowError):  # not a stamp at all: its consumer refuses it
            return [item]
        if math.isnan(self.last) or not math.isfinite(stamp) or self._follows(stamp, self.last):
            self.outliers += len(self.held)
            self.held = []
            if math.isfinite(stamp):
                self.last = stamp if math.isnan(self.last) else max(self.last, stamp)
            return [item]
        if self.held and not self._follows(stamp, self.held[-1][0]):
            self.outliers += len(self.held)
            self.held = []
        self.held.append((stamp, item))
        if len(self.held) <= self.confirm:
            return []
        out = [i for _, i in self.held]
        self.last, self.held = self.held[-1][0], []
        self.jumps += 1
        return out

    def passing(self, stamped: Iterable[tuple[float, Any]]) -> Iterator[Any]:
        """Yield the items of ``(stamp, item)`` pairs that pass, in order; what is held at the end is dropped.

        Parameters
        ----------
        stamped : iterable of (float, object)
            A stream's items with their stamps.

        Yields
        ------
        object
            The items that pass.
        """
        for stamp, item in stamped:
            yield from self.push(stamp, item)
        self.flush()

    def flush(self) -> int:
        """Drop what is held at the stream's end (nothing confirmed it); how many items.

        Returns
        -------
        int
            As above.
        """
        n = len(self.held)
        self.outliers += n
        self.held = []
        return n


def check_options(options: Mapping, spec: Mapping[str, Check], key: str) -> dict:
    """Check a source's or sink's options against ``spec`` (option name -> check).

    Unknown options are refused with their key path (``sources[0].sped``); each given value goes
    through its check, which raises :class:`~hdtfusion.ConfigError` naming ``key.option``.
    ``name`` and ``kind`` are always allowed. Returns the checked values.

    Parameters
    ----------
    options : mapping
        The options given.
    spec : mapping of str to callable
        Option name -> ``check(value, key)``, which returns the value checked.
    key : str
        The options' key path.

    Returns
    -------
    dict
        As above.
    """
    from .errors import ConfigError

    if not isinstance(options, Mapping):
        raise ConfigError(f"expected a mapping of options, got {type(options).__name__}", key=key)
    out = {}
    for k, v in options.items():
        if k in ("name", "kind"):
            continue
        if k not in spec:
            raise ConfigError(f"unknown key (expected some of {sorted(spec)})", key=f"{key}.{k}")
        out[k] = spec[k](v, f"{key}.{k}")
    return out


def _fail(message: str, key: str) -> NoReturn:
    from .errors import ConfigError

    raise ConfigError(message, key=key)


def boolean(value: Any, key: str) -> bool:
    """Return a real YAML boolean (``true``/``false``); a quoted ``'false'`` is refused, not truthy."""
    if not isinstance(value, bool):
        _fail(f"expected true or false, got {value!r}", key)
    return value


def number(*, low: float = -math.inf, high: float = math.inf, low_open: bool = False, integer: bool = False) -> Check:
    """Return a check for a number in ``[low, high]`` (``(low, high]`` with ``low_open``), finite."""

    def check(value: Any, key: str) -> float:
        kind = "an integer" if integer else "a number"
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and integer and isinstance(value, float) and not value.is_integer():
            ok = False
        if not ok or not math.isfinite(value) or value > high or value < low or (low_open and value == low):
            lo = "" if low == -math.inf else (f"> {low:g}" if low_open else f">= {low:g}")
            hi = "" if high == math.inf else f"<= {high:g}"
            rng = " and ".join(x for x in (lo, hi) if x)
            _fail(f"expected {kind}{' ' + rng if rng else ''}, got {value!r}", key)
        return int(value) if integer else float(value)

    return check


positive = number(low=0.0, low_open=True)
port = number(low=0, high=65535, integer=True)


def string(value: Any, key: str) -> str:
    """Return a non-empty string."""
    if not isinstance(value, str) or not value:
        _fail(f"expected a non-empty string, got {value!r}", key)
    return value


def one_of(*choices: Any) -> Check:
    """Return a check for one of ``choices``."""

    def check(value: Any, key: str) -> Any:
        if value not in choices or isinstance(value, bool) != any(isinstance(c, bool) for c in choices if c == value):
            _fail(f"expected one of {list(choices)}, got {value!r}", key)
        return value

    return check


def optional(check: Check) -> Check:
    """``check``, or None (YAML ``null``)."""

    def wrapped(value: Any, key: str) -> Any:
        return None if value is None else check(value, key)

    return wrapped


def anything(value: Any, key: str) -> Any:
    """Any value (checked later by the code that uses it)."""
    return value
