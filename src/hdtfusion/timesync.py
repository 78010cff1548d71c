r"""Time offset between two skeleton streams that share no clock.

Both streams are reduced to signals that do not depend on their frames: for the Azure Kinect and
Xsens MVN joint sets, the distance from the head to the midpoint of the ankles, from the pelvis to
each wrist, and between the wrists (bending and arm work move them); otherwise the RMS distance
of the joints from their centroid. Each signal is standardised; the lag maximising the Pearson
correlation of the stacked signals, :math:`r(t) \approx m(t - \text{lag})`, is searched on a fine
grid within ``±max_lag`` and refined by a parabola through the peak.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import InputError
from .skeleton import Skeleton, skeleton_stream

__all__ = ["estimate_time_offset", "extent_signal"]

# (head, left ankle, right ankle, pelvis, left wrist, right wrist)
_JOINTS = {"kinect": (26, 20, 24, 0, 7, 14), "xsens": (7, 22, 18, 1, 15, 11)}


def _system(s: Skeleton) -> str | None:
    ids = set(s.ids.tolist())
    if {26, 20, 24} <= ids and (0 in ids or max(ids) > 23):
        return "kinect"
    if {7, 18, 22} <= ids and min(ids) >= 1 and max(ids) <= 23:
        return "xsens"
    return None


def extent_signal(frames: Sequence[Skeleton | None], signals: str = "extent") -> tuple[np.ndarray, np.ndarray]:
    """``(stamps (T,), signals (T, K))`` of a skeleton stream (None frames dropped; NaN where joints are missing).

    ``signals="extent"``: head to ankles only; ``"limbs"``: also pelvis to each wrist and wrist to
    wrist.

    Parameters
    ----------
    frames : sequence of Skeleton or None
        A skeleton stream.
    signals : {"extent", "limbs"}
        Which distances.

    Returns
    -------
    stamps : ndarray, shape (T,)
        The frames' stamps.
    signals : ndarray, shape (T, K)
        Their distances, metres.
    """
    skels = skeleton_stream(frames, "frames")
    if not skels:
        raise InputError("Expected at least one skeleton, got none.")
    system = _system(skels[0])
    stamps = np.array([s.stamp for s in skels])
    if system is not None:
        ids = list(_JOINTS[system])
        P = np.stack([s.position_of(ids) for s in skels])
        head, la, ra, pelvis, lw, rw = (P[:, k] for k in range(6))

        def d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return np.linalg.norm(a - b, axis=1)

        cols = [d(head, (la + ra) / 2)]
        if signals == "limbs":
            cols += [d(pelvis, lw), d(pelvis, rw), d(lw, rw)]
        return stamps, np.stack(cols, axis=1)
    return stamps, np.array([_spread(s.positions) for s in skels])[:, None]


def _spread(points: np.ndarray) -> float:
    """Root mean square distance of the known points to their centroid; NaN when none is known."""
    known = points[np.isfinite(points).all(axis=1)]
    if not len(known):
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((known - known.mean(axis=0)) ** 2, axis=1))))


def estimate_time_offset(
    reference_frames: Sequence[Skeleton | None],
    moving_frames: Sequence[Skeleton | None],
    max_lag: float = 1.0,
    resolution: float = 0.001,
    signals: str = "extent",
) -> tuple[float, float]:
    """Lag ``lag_s`` such that ``moving time + lag_s = reference time``, and its correlation.

    Parameters
    ----------
    reference_frames, moving_frames : sequences of Skeleton (None entries are skipped)
    max_lag : float
        Largest |lag| searched, seconds.
    resolution : float
        Step of the lag grid before the parabolic refinement, seconds.
    signals : {"extent", "limbs"}
        The frame-invariant signals correlated (see :func:`extent_signal`); "extent" (head to
        ankles) suits takes with bending, "limbs" adds arm work.

    Returns
    -------
    (lag_s, correlation)
    """
    if not max_lag > 0:
        raise InputError(f"Expected `max_lag` > 0, got {max_lag!r}.")
    if signals not in ("extent", "limbs"):
        raise InputError(f"Expected `signals` to be 'extent' or 'limbs', got {signals!r}.")
    tr, r = extent_signal(reference_frames, signals)
    tm, m = extent_signal(moving_frames, signals)
    if r.shape[1] != m.shape[1]:
        raise InputError(
            "The two streams do not have comparable joints (need Azure Kinect / Xsens MVN ids or both generic)."
        )
    okr, okm = np.isfinite(r).all(axis=1), np.isfinite(m).all(axis=1)
    tr, r, tm, m = tr[okr], r[okr], tm[okm], m[okm]
    if r.shape[0] < 5 or m.shape[0] < 5:
        raise InputError("Expected at least 5 frames with the needed joints in each stream.")
    lags = np.arange(-max_lag, max_lag + resolution / 2, resolution)
    corr = np.full(lags.size, np.nan)
    for k, lag in enumerate(lags):
        t = tr - lag  # reference time t shows the moving pose at t - lag
        inside = (t >= tm[0]) & (t <= tm[-1])
        if inside.sum() < 5:
            continue
        mi = np.stack([np.interp(t[inside], tm, m[:, c]) for c in range(m.shape[1])], axis=1)
        ri = r[inside]
        sr, sm = ri.std(axis=0), mi.std(axis=0)
        if (sr == 0).any() or (sm == 0).any():
            continue
        corr[k] = float(np.mean(((ri - ri.mean(axis=0)) / sr) * ((mi - mi.mean(axis=0)) / sm)))
    if np.all(np.isnan(corr)):
        raise InputError("The two streams do not overlap in time within max_lag.")
    k = int(np.nanargmax(corr))
    lag = lags[k]
    if 0 < k < lags.size - 1 and np.isfinite(corr[k - 1]) and np.isfinite(corr[k + 1]):
        a, b, c = corr[k - 1], corr[k], corr[k + 1]
        denom = a - 2 * b + c
        if denom < 0:
            lag += 0.5 * (a - c) / denom * resolution
    return float(lag), float(corr[k])
