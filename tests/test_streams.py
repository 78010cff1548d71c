"""The stamp guard of the live streams: an isolated absurd stamp is dropped, a clock that jumped is
followed, and nothing else is touched."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion.streams import AHEAD_S, CONFIRM, StampGuard

from .helpers import sweep_settings


def _run(stamps):
    g = StampGuard()
    out = [k for k, t in enumerate(stamps) for k in g.push(t, k)]
    return g, out


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(st.floats(0.001, 5.0), min_size=5, max_size=80),
    at=st.lists(st.integers(1, 79), max_size=6, unique=True),
    offsets=st.lists(st.sampled_from([1e4, 8e4, 3e8, -5e3, -1.7e9]), min_size=6, max_size=6),
)
def test_isolated_outliers_are_dropped_and_nothing_else(steps, at, offsets):
    """Stamps in order with outliers put after some of them (one at a time, each with an in-line
    stamp after it): exactly the outliers are dropped, every other item passes in order."""
    stamps = list(1.7e9 + np.cumsum(steps))
    spots = sorted(a for a in at if a < len(stamps))
    bad = set()
    for n, a in enumerate(reversed(spots)):  # each after an in-line stamp, and followed by one
        stamps.insert(a, stamps[a - 1] + offsets[n])
        bad = {b + 1 if b >= a else b for b in bad} | {a}
    g, out = _run(stamps)
    assert out == [k for k in range(len(stamps)) if k not in bad]
    assert g.outliers == len(bad) and g.jumps == 0


@settings(max_examples=200, deadline=None)
@given(
    before=st.integers(1, 20),
    after=st.integers(CONFIRM + 1, 30),
    jump=st.sampled_from([AHEAD_S * 1.01, 1e6, -3600.0, -1.7e9 + 10]),
)
def test_a_clock_that_jumped_is_followed_and_loses_nothing(before, after, jump):
    stamps = [1.7e9 + k for k in range(before)]
    stamps += [stamps[-1] + jump + k for k in range(after)]
    g, out = _run(stamps)
    assert out == list(range(len(stamps))) and g.outliers == 0 and g.jumps == 1
    assert g.last == stamps[-1]


def test_what_is_held_at_the_end_is_dropped_and_gaps_within_ahead_pass_at_once():
    g = StampGuard()
    assert g.push(10.0, "a") == ["a"] and g.push(10.0 + AHEAD_S, "b") == ["b"]  # a gap: no delay
    assert g.push(10.0 + AHEAD_S - 0.5, "c") == ["c"]  # back less than RESTART_S: its consumer's
    assert g.push(1e12, "d") == [] and g.flush() == 1 and g.outliers == 1
    assert g.push(float("nan"), "e") == ["e"]  # not the guard's to refuse


def test_the_guard_checks_its_settings():
    for kwargs in ({"ahead_s": 0}, {"back_s": -1}, {"confirm": 0}, {"confirm": 1.5}, {"ahead_s": 10**400}):
        with pytest.raises(hf.InputError):
            StampGuard(**kwargs)


@settings(**sweep_settings(150))
@given(data=st.data())
def test_the_live_windows_behind_a_stamp_guard_take_any_stamps(data):
    """Stamps in order with forward and backward outliers (a day ahead, 2038, before 1970), NaN,
    1e300, integers beyond a float and jumps that stay, through a StampGuard into an HRV and an EDA
    window as a live session feeds them: results or hdtfusion errors, never a foreign exception or
    a numpy warning."""
    import warnings

    from hdtfusion.physio import EdaWindow, HrvWindow

    moves = st.one_of(
        st.tuples(st.just("step"), st.floats(0.2, 2.0)),
        st.tuples(st.just("odd"), st.sampled_from([86_400.0, 2.0**31, -5.0, np.nan, 1e300, 10**400, "x"])),
        st.tuples(st.just("jump"), st.sampled_from([1e6, -3600.0])),
    )
    t, stamps = 1.7e9, []
    for move, v in data.draw(st.lists(moves, min_size=1, max_size=60)):
        if move == "step":
            t += v
            stamps.append(t)
        elif move == "jump":
            t += v
            stamps.append(t)
        else:
            stamps.append(v if isinstance(v, str) or v != 86_400.0 else t + v)
    guard, hrv, eda = StampGuard(), HrvWindow(20.0, 1.0), EdaWindow(20.0, 1.0, sampling_rate_hz=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for stamp in [s for t_ in stamps for s in guard.push(t_, t_)]:
            for window, values, when in ((hrv, [0.8], stamp), (eda, [5.0, 5.1], [stamp, stamp])):
                try:
                    window.push(values, when)
                except hf.HdtfusionError:
                    pass
    held = len(guard.held)
    assert guard.flush() == held and guard.held == []
