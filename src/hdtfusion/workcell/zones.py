r"""Zones of a workcell and their geometry on the floor plane.

A zone is a simple polygon on the floor (metres), optionally bounded in height: its **prism** is
the set of points whose floor projection lies in the polygon and whose height above the floor lies
in ``height`` (unbounded when ``height`` is None).

**The floor plane.** The workcell's frame is that of the skeleton it is applied to (the
markerless camera's, or a frame ``/tf_static`` defines). With the unit vertical :math:`\hat u`
(``up``), a point :math:`p` has floor coordinates and height

.. math::

    a = p \cdot \hat e_1, \qquad b = p \cdot \hat e_2, \qquad h = p \cdot \hat u - f,

where :math:`\hat e_1` is the first axis of the frame (in the order x, y, z) other than the one
most aligned with :math:`\hat u`, made orthogonal to :math:`\hat u` and normalised,
:math:`\hat e_2 = \hat u \times \hat e_1`, and :math:`f` the height of the floor along
:math:`\hat u` (``floor``). For ``up = [0, 0, 1]`` the floor coordinates are (x, y); for the Azure
Kinect camera frame (``up = [0, -1, 0]``) they are (x, z).

**Distances.** The signed distance of a floor point to a polygon is the Euclidean distance to its
nearest edge, negative inside. For a prism, with :math:`d_h` the signed floor distance and
:math:`d_v = \max(h_0 - h, h - h_1)` the signed distance to the height range, the signed distance
is :math:`\sqrt{\max(d_h,0)^2 + \max(d_v,0)^2}` outside and :math:`\max(d_h, d_v) \le 0` (minus the
depth to the nearest face) inside: the exact distance to a product of two sets.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import MAX_COORDINATE, as_float_array, beyond_coordinates, check_coordinates
from ..errors import ConfigError, InputError

__all__ = [
    "MAX_VERTICES",
    "ZONE_KINDS",
    "Workcell",
    "Zone",
    "floor_basis",
    "in_polygon",
    "polygon_distance",
    "prism_distance",
    "unit_up",
]

#: The kinds of zone. Intrusions are reported for ``robot`` and ``restricted`` zones.
ZONE_KINDS = ("station", "robot", "restricted", "walkway")
#: The most corners a zone's polygon may have: a floor plan drawn by hand or exported from CAD has
#: tens; more is a mistake (a point cloud, a curve sampled finely), refused with its count. The
#: simplicity check at the limit takes 15 ms on a circle and 0.65 s at worst (a star of 1,000
#: spikes, every edge beside every other in x).
MAX_VERTICES = 2_000


@dataclass(frozen=True)
class Zone:
    """A zone of the workcell.

    Parameters
    ----------
    name : str
        How reports name it (unique in a workcell).
    kind : {"station", "robot", "restricted", "walkway"}
    polygon : array_like, shape (K, 3 <= K)
        Its outline on the floor plane, floor coordinates in metres (see the module), in order
        around the zone; a simple polygon (no edge crosses another), of non-zero area. A point
        repeated at once (as a closed ring's last point repeats its first) is one corner.
    height : (low, high) or None
        The heights above the floor (m) the zone's prism spans; None: all heights.
    """

    name: str
    kind: str
    polygon: Any  # array_like in, (K, 2) float ndarray after construction
    height: tuple[float, float] | None = None
    #: (min a, min b, max a, max b) of the polygon.
    bounds: tuple[float, ...] = field(init=False, repr=False, compare=False)
    #: The edges ((a0, b0), (a1, b1)), from each point to the next.
    edges: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Check the zone's name, kind, polygon and height."""
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"expected a non-empty name, got {self.name!r}", key="name")
        if not isinstance(self.kind, str) or self.kind not in ZONE_KINDS:
            raise ConfigError(f"unknown zone kind {self.kind!r}; expected one of {list(ZONE_KINDS)}", key="kind")
        object.__setattr__(self, "polygon", _check_polygon(self.polygon))
        P = self.polygon
        # the geometry kernels' constants, computed once: the bounding box and the edges as floats
        object.__setattr__(self, "bounds", (*P.min(axis=0).tolist(), *P.max(axis=0).tolist()))
        object.__setattr__(self, "edges", tuple(zip(P.tolist(), np.roll(P, -1, axis=0).tolist())))
        if self.height is not None:
            h = _numbers(self.height, "height", 2)
            if not h[0] < h[1]:
                raise ConfigError(f"expected [low, high] with low < high, got {list(self.height)}", key="height")
            object.__setattr__(self, "height", (float(h[0]), float(h[1])))

    @property
    def guarded(self) -> bool:
        """Whether a hand or the head inside the zone is an intrusion (``robot`` and ``restricted``)."""
        return self.kind in ("robot", "restricted")

    @property
    def area_m2(self) -> float:
        """The polygon's area (shoelace formula)."""
        x, y = self.polygon[:, 0], self.polygon[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, as in a workcell YAML file.

        Returns
        -------
        dict
            As above.
        """
        d: dict[str, Any] = {"name": self.name, "kind": self.kind, "polygon": self.polygon.tolist()}
        if self.height is not None:
            d["height"] = list(self.height)
        return d


@dataclass(frozen=True)
class Workcell:
    """The zones of a workcell, in the frame of the skeleton they apply to.

    Parameters
    ----------
    zones : sequence of Zone
        At least one; where zones overlap, the first listed wins.
    frame : str
        The frame the polygons are measured in (``"camera"``: the reference skeleton's frame).
    up : (3,) array_like or None
        The vertical in that frame; None: the vertical the alignment estimates (the inertial
        suit's z axis mapped into the frame), which the caller passes to
        :func:`~hdtfusion.workcell.occupancy`.
    floor : float or None
        Height of the floor along ``up`` in the frame (m); None: estimated from the feet of the
        skeleton series (:func:`~hdtfusion.workcell.occupancy`).
    """

    zones: tuple[Zone, ...]
    frame: str = "camera"
    up: Any = None  # array_like in, a unit (3,) ndarray or None after construction
    floor: float | None = None

    def __post_init__(self) -> None:
        """Check the zones, frame, vertical and floor."""
        if isinstance(self.zones, (str, bytes)) or not hasattr(self.zones, "__iter__"):
            raise ConfigError(f"expected a list of zones, got {type(self.zones).__name__}", key="zones")
        zones = tuple(self.zones)
        if not zones:
            raise ConfigError("expected at least one zone", key="zones")
        for i, z in enumerate(zones):
            if not isinstance(z, Zone):
                raise ConfigError(f"expected a Zone, got {type(z).__name__}", key=f"zones[{i}]")
        names = [z.name for z in zones]
        dup = sorted(n for n, k in Counter(names).items() if k > 1)
        if dup:
            raise ConfigError(f"zone names must be unique; repeated: {dup}", key="zones")
        object.__setattr__(self, "zones", zones)
        if not isinstance(self.frame, str) or not self.frame:
            raise ConfigError(f"expected a frame name, got {self.frame!r}", key="frame")
        if self.up is not None:
            object.__setattr__(self, "up", unit_up(self.up, key="up"))
        if self.floor is not None:
            object.__setattr__(self, "floor", float(_numbers([self.floor], "floor", 1)[0]))

    @property
    def robots(self) -> tuple[int, ...]:
        """Indices of the ``robot`` zones (the columns of ``Occupancy.robot_distance_m``)."""
        return tuple(i for i, z in enumerate(self.zones) if z.kind == "robot")

    def index(self, name: str) -> int:
        """Return the index of the zone called ``name``.

        Parameters
        ----------
        name : str
            A zone's name.

        Returns
        -------
        int
            Its index in :attr:`zones`.
        """
        for i, z in enumerate(self.zones):
            if z.name == name:
                return i
        raise InputError(f"no zone called {name!r}; the workcell has {[z.name for z in self.zones]}")

    # --- files ----------------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, source: str | Path) -> Workcell:
        """Read a workcell from a YAML file, or from YAML text (a string holding a newline or a ``:``).

        The text is either the workcell mapping itself or a document with a ``workcell:`` key
        (a session file). Every mistake is a :class:`~hdtfusion.ConfigError` naming the key path
        (``workcell.zones[2].polygon``) and the file.

        Parameters
        ----------
        source : str or os.PathLike
            A YAML file, or YAML text.
        """
        from ..config import load_yaml, parse_yaml

        path: str | None = None
        if not isinstance(source, str) and not isinstance(source, os.PathLike):
            raise InputError(f"Expected a workcell file or YAML text, got {source!r}.")
        if not isinstance(source, str) or _names_a_file(source):
            path = str(source)
            data = load_yaml(source, "workcell file")
        else:
            data = parse_yaml(source)
        if isinstance(data, Mapping) and "workcell" in data:
            return cls.from_dict(data["workcell"], path=path)
        return cls.from_dict(data, path=path, prefix="workcell")

    @classmethod
    def from_dict(cls, data: Any, *, path: str | None = None, prefix: str = "workcell") -> Workcell:
        """Build from plain data (the ``workcell:`` mapping); errors name ``prefix.<key>``.

        Parameters
        ----------
        data : mapping
            The ``workcell:`` mapping.
        path : str, optional
            The file it came from, named by an error.
        prefix : str
            The key path the errors start with.
        """
        if not isinstance(data, Mapping):
            got = "nothing" if data is None else type(data).__name__
            raise ConfigError(f"expected a mapping with 'zones', got {got}", key=prefix, path=path)
        known = {"frame", "up", "floor", "zones"}
        for key in data:
            if key not in known:
                raise ConfigError(f"unknown key (expected some of {sorted(known)})", key=f"{prefix}.{key}", path=path)
        raw = data.get("zones")
        if not isinstance(raw, Sequence) or isinstance(raw, str) or not raw:
            raise ConfigError("expected a list of at least one zone", key=f"{prefix}.zones", path=path)
        zones = [_zone_from(z, f"{prefix}.zones[{i}]", path) for i, z in enumerate(raw)]
        try:
            return cls(tuple(zones), frame=data.get("frame", "camera"), up=data.get("up"), floor=data.get("floor"))
        except ConfigError as exc:
            raise ConfigError(exc.message, key=f"{prefix}.{exc.key}", path=path) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (the ``workcell:`` mapping).

        Returns
        -------
        dict
            As above.
        """
        d: dict[str, Any] = {"frame": self.frame}
        if self.up is not None:
            d["up"] = self.up.tolist()
        if self.floor is not None:
            d["floor"] = self.floor
        d["zones"] = [z.to_dict() for z in self.zones]
        return d


def _zone_from(raw: Any, key: str, path: str | None) -> Zone:
    if not isinstance(raw, Mapping):
        raise ConfigError(
            f"expected a mapping with name, kind and polygon, got {type(raw).__name__}", key=key, path=path
        )
    known = {"name", "kind", "polygon", "height"}
    for k in raw:
        if k not in known:
            raise ConfigError(f"unknown key (expected some of {sorted(known)})", key=f"{key}.{k}", path=path)
    for k in ("name", "kind", "polygon"):
        if k not in raw:
            raise ConfigError("missing key", key=f"{key}.{k}", path=path)
    try:
        return Zone(raw["name"], raw["kind"], raw["polygon"], raw.get("height"))
    except ConfigError as exc:
        raise ConfigError(exc.message, key=f"{key}.{exc.key}", path=path) from None


def _numbers(value: Any, key: str, n: int | None = None, *, metres: bool = True) -> np.ndarray:
    """``value`` as a 1-D float array of finite numbers (of length ``n`` when given).

    Lengths (``metres``) lie within ±:data:`~hdtfusion._validation.MAX_COORDINATE`, as a
    skeleton's coordinates do.
    """
    if (
        isinstance(value, (str, bytes))
        or not isinstance(value, (Sequence, np.ndarray))
        or getattr(value, "ndim", 1) == 0
    ):
        raise ConfigError(f"expected a list of numbers, got {value!r}", key=key)
    vals = list(value)
    if any(isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) for v in vals):
        raise ConfigError(f"expected numbers, got {vals!r}", key=key)
    try:
        arr = np.asarray(vals, dtype=np.float64)
    except OverflowError:  # an int beyond a float's range (10**400)
        raise ConfigError(f"expected finite numbers, got a number beyond ±1.8e308 in {key}", key=key) from None
    if (n is not None and arr.shape != (n,)) or not np.isfinite(arr).all():
        want = f"{n} finite numbers" if n is not None else "finite numbers"
        raise ConfigError(f"expected {want}, got {vals!r}", key=key)
    if metres and beyond_coordinates(arr):
        raise ConfigError(f"expected metres within ±{MAX_COORDINATE:g}, got {vals!r}", key=key)
    return arr


def _names_a_file(text: str) -> bool:
    """Whether ``text`` is a file's name rather than YAML text: no newline, and no ``:`` or an existing file."""
    if "\n" in text:
        return False
    try:
        return ":" not in text or Path(text).exists()
    except (OSError, ValueError):  # too long for a name, or a NUL in it: text
        return False


def unit_up(value: Any, *, key: str = "up") -> np.ndarray:
    """``value`` as a unit 3-vector (a :class:`~hdtfusion.ConfigError` for a zero or malformed one).

    Parameters
    ----------
    value : array_like, shape (3,)
        A vector.
    key : str
        The configuration key named by an error.

    Returns
    -------
    ndarray, shape (3,)
        As above.
    """
    v = _numbers(value, key, 3, metres=False)
    big = float(np.abs(v).max())
    if not big > 1e-9:
        raise ConfigError(f"expected a non-zero vector, got {v.tolist()}", key=key)
    v = v / big  # the largest component 1: the norm cannot overflow (up: [1e308, 0, 1] gave [0, 0, 0])
    return v / float(np.linalg.norm(v))


def _check_polygon(value: Any) -> np.ndarray:
    if isinstance(value, np.ndarray):
        rows = value.tolist()
    elif isinstance(value, Sequence) and not isinstance(value, str):
        rows = list(value)
    else:
        raise ConfigError(f"expected a list of [x, y] points, got {value!r}", key="polygon")
    if len(rows) > MAX_VERTICES:
        raise ConfigError(f"expected at most {MAX_VERTICES:,} points, got {len(rows):,}", key="polygon")
    pts = []
    for i, p in enumerate(rows):
        pts.append(_numbers(p, f"polygon[{i}]", 2))
    P = np.array(pts, dtype=np.float64).reshape(-1, 2)
    if len(P) >= 2:
        # a point repeated at once is one corner (a closed ring's last point repeats its first)
        P = P[np.r_[True, (P[1:] != P[:-1]).any(axis=1)]]
        while len(P) >= 2 and (P[-1] == P[0]).all():
            P = P[:-1]
    if len(P) < 3:
        raise ConfigError(f"expected at least 3 points, got {len(P)}", key="polygon")
    crossing = _first_crossing(P)  # before the area: a bow-tie's two halves cancel out
    if crossing is not None:
        i, j = crossing
        raise ConfigError(f"the polygon is not simple: edge {i} crosses edge {j}", key="polygon")
    x, y = P[:, 0], P[:, 1]
    area = 0.5 * (float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if not abs(area) > 1e-9:
        raise ConfigError("the polygon has no area (its points are on a line or repeated)", key="polygon")
    return P


def _first_crossing(P: np.ndarray) -> tuple[int, int] | None:
    """Return the first pair ``(i, j)``, ``i < j``, of non-adjacent edges that meet (edge i joins points i and i+1).

    Only pairs whose x ranges overlap are tested (edges sorted by their left end, each against
    those that start before it ends), all at once with the orientation predicates, in blocks of
    :data:`_PAIRS_PER_BLOCK`: a polygon of :data:`MAX_VERTICES` corners costs milliseconds, not
    the quadratic loop in Python it was (2,000 corners took 40 s).
    """
    K = len(P)
    A, B = P, np.roll(P, -1, axis=0)
    lo, hi = np.minimum(A[:, 0], B[:, 0]), np.maximum(A[:, 0], B[:, 0])
    order = np.argsort(lo, kind="stable")
    ends = np.searchsorted(lo[order], hi[order], side="right")  # edges order[r+1 : ends[r]] start in time
    counts = np.maximum(ends - np.arange(K) - 1, 0)
    best: tuple[int, int] | None = None
    for r0, r1 in _blocks(counts):
        rows = np.repeat(np.arange(r0, r1), counts[r0:r1])
        first = np.cumsum(counts[r0:r1]) - counts[r0:r1]
        cols = rows + 1 + np.arange(rows.size) - np.repeat(first, counts[r0:r1])
        i, j = np.minimum(order[rows], order[cols]), np.maximum(order[rows], order[cols])
        keep = (j - i >= 2) & ~((i == 0) & (j == K - 1))  # adjacent edges share a corner
        i, j = i[keep], j[keep]
        hit = _segments_meet(A[i], B[i], A[j], B[j])
        if hit.any():
            k = np.lexsort((j[hit], i[hit]))[0]
            pair = (int(i[hit][k]), int(j[hit][k]))
            best = pair if best is None or pair < best else best
    return best


#: Candidate edge pairs tested at once by :func:`_first_crossing` (a few tens of megabytes).
_PAIRS_PER_BLOCK = 1 << 20


def _blocks(counts: np.ndarray) -> list[tuple[int, int]]:
    """Cut the rows into runs of at most about :data:`_PAIRS_PER_BLOCK` pairs (a row is never split)."""
    out, r0, total = [], 0, 0
    for r, c in enumerate(counts.tolist()):
        if total and total + c > _PAIRS_PER_BLOCK:
            out.append((r0, r))
            r0, total = r, 0
        total += c
    out.append((r0, len(counts)))
    return out


def _segments_meet(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Whether segments ``pq`` and ``rs`` (rows of ``(n, 2)`` arrays) meet: cross, or touch at a point."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    def on(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (np.minimum(a, b) <= c).all(axis=1) & (c <= np.maximum(a, b)).all(axis=1)

    d1, d2, d3, d4 = orient(r, s, p), orient(r, s, q), orient(p, q, r), orient(p, q, s)
    proper = ((d1 > 0) != (d2 > 0)) & ((d3 > 0) != (d4 > 0)) & (d1 != 0) & (d2 != 0) & (d3 != 0) & (d4 != 0)
    touch = ((d1 == 0) & on(r, s, p)) | ((d2 == 0) & on(r, s, q))
    touch |= ((d3 == 0) & on(p, q, r)) | ((d4 == 0) & on(p, q, s))
    return proper | touch


# --- geometry -------------------------------------------------------------------------------------
def floor_basis(up: Any) -> np.ndarray:
    r"""Return the rows :math:`\hat e_1, \hat e_2, \hat u` of the floor frame for the vertical ``up`` (see the module).

    Parameters
    ----------
    up : array_like, shape (3,)
        The vertical, any length.

    Returns
    -------
    ndarray, shape (3, 3)
        As above.

    Examples
    --------
    >>> (floor_basis([0, -1, 0]).round(6) + 0.0).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
    """
    u = unit_up(up)
    drop = int(np.argmax(np.abs(u)))
    axis = np.eye(3)[0 if drop != 0 else 1]
    e1 = axis - np.dot(axis, u) * u
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    return np.stack([e1, e2, u])


def in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Tell whether each floor point lies inside a polygon.

    Whether each floor point ``(..., 2)`` lies inside ``polygon`` ``(K, 2)`` (crossing number;
    NaN points are outside).

    Parameters
    ----------
    points : ndarray, shape (..., 2)
        Floor points.
    polygon : ndarray, shape (K, 2)
        The polygon's corners.

    Returns
    -------
    ndarray of bool, shape (...)
        As above.
    """
    x, y = _components(points)
    return inside_xy(x, y, polygon)


def polygon_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance (m) of floor points ``(..., 2)`` to ``polygon``: negative inside, NaN for NaN.

    Parameters
    ----------
    points : ndarray, shape (..., 2)
        Floor points.
    polygon : ndarray, shape (K, 2)
        The polygon's corners.

    Returns
    -------
    ndarray, shape (...)
        As above.
    """
    x, y = _components(points)
    return distance_xy(x, y, polygon)


def prism_distance(floor_xy: np.ndarray, height: np.ndarray, zone: Zone) -> np.ndarray:
    """Return the signed distance of points to a zone's prism.

    Signed distance (m) of points (floor coordinates ``(..., 2)``, heights ``(...)``) to
    ``zone``'s prism (see the module): negative inside.

    Parameters
    ----------
    floor_xy : ndarray, shape (..., 2)
        Floor coordinates.
    height : ndarray, shape (...)
        Heights above the floor.
    zone : Zone
        The zone.

    Returns
    -------
    ndarray, shape (...)
        As above.
    """
    if not isinstance(zone, Zone):
        raise InputError(f"Expected a Zone, got {type(zone).__name__}.")
    x, y = _components(floor_xy)
    h = as_float_array(height, "height")
    if h.shape != x.shape:
        raise InputError(f"Expected a height per floor point, shape {x.shape}, got {h.shape}.")
    return prism_distance_xyh(x, y, h, zone)


# --- the kernels, on contiguous component arrays ---------------------------------------------------
def _components(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    P = as_float_array(points, "points")
    if P.ndim == 0 or P.shape[-1] != 2:
        raise InputError(f"Expected floor points of shape (..., 2), got {P.shape}.")
    check_coordinates(P, "points")  # NaN is a missing point; an infinity or 1e300 m is none
    return np.ascontiguousarray(P[..., 0]), np.ascontiguousarray(P[..., 1])


def _shape(polygon: np.ndarray | Zone) -> Zone:
    if isinstance(polygon, Zone):
        return polygon
    try:
        return Zone("polygon", "station", polygon)
    except ConfigError as exc:
        raise InputError(f"Expected a Zone or a polygon (K, 2): {exc.message}") from None


def inside_xy(x: np.ndarray, y: np.ndarray, polygon: np.ndarray | Zone) -> np.ndarray:
    """Apply :func:`in_polygon` to points given by their coordinate arrays.

    :func:`in_polygon` of points given by their coordinate arrays (the crossing-number rule: a
    rightward ray from the point crosses the outline an odd number of times). Only the points in
    the polygon's bounding box are tested.
    """
    z = _shape(polygon)
    x0, y0, x1, y1 = z.bounds
    inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    k = np.flatnonzero(inside)
    if not k.size:
        return inside
    xs, ys = x[k], y[k]
    odd = np.zeros(k.size, dtype=bool)
    for (xi, yi), (xj, yj) in z.edges:
        if yi == yj:
            continue  # a horizontal edge is never crossed by the rightward ray
        straddles = (ys < yi) != (ys < yj)
        odd ^= straddles & (xs < xi + (ys - yi) * ((xj - xi) / (yj - yi)))
    inside[k] = odd
    return inside


def distance_xy(
    x: np.ndarray, y: np.ndarray, polygon: np.ndarray | Zone, inside: np.ndarray | None = None
) -> np.ndarray:
    """Apply :func:`polygon_distance` to points given by their coordinate arrays.

    :func:`polygon_distance` of points given by their coordinate arrays (``inside``: their
    :func:`inside_xy`, when known): the distance to the nearest edge, negative inside.
    """
    z = _shape(polygon)
    best = np.full(x.shape, np.inf)
    for (ax, ay), (bx, by) in z.edges:
        dx, dy = bx - ax, by - ay
        rx, ry = x - ax, y - ay
        length2 = dx * dx + dy * dy  # 0 for an edge too short to square (1e-200 m): its first point
        t = (rx * dx + ry * dy) * (1.0 / length2 if length2 > 0.0 else 0.0)
        np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
        rx -= t * dx
        ry -= t * dy
        np.minimum(best, rx * rx + ry * ry, out=best)
    d = np.sqrt(best, out=best)
    d[np.isnan(x) | np.isnan(y)] = np.nan
    if inside is None:
        inside = inside_xy(x, y, z)
    return np.where(inside, -d, d)


def prism_distance_xyh(
    x: np.ndarray, y: np.ndarray, h: np.ndarray, zone: Zone, inside_floor: np.ndarray | None = None
) -> np.ndarray:
    """Apply :func:`prism_distance` to coordinate arrays.

    :func:`prism_distance` on coordinate arrays (``inside_floor``: :func:`inside_xy` of the
    points and the zone's polygon, when known).
    """
    dh = distance_xy(x, y, zone, inside_floor)
    if zone.height is None:
        return dh
    lo, hi = zone.height
    dv = np.maximum(lo - h, h - hi)
    outside = np.hypot(np.maximum(dh, 0.0), np.maximum(dv, 0.0))
    return np.where((dh <= 0) & (dv <= 0), np.maximum(dh, dv), outside)


def in_height(h: np.ndarray, zone: Zone) -> np.ndarray | bool:
    """Whether heights lie within the zone's height range (True when it has none)."""
    if zone.height is None:
        return True
    return (h >= zone.height[0]) & (h <= zone.height[1])
