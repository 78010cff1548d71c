r"""The lab experiment the demo imitates (docs/validation.md, section 1).

A worker walking an L-shaped line of four stations, seen by one markerless camera and wearing a
drifting inertial suit.

Everything is deterministic for a seed. :class:`ScenarioConfig` documents every parameter and its
default; the defaults are physically plausible values (the markerless noise, bias and confidence
levels of the Azure Kinect body tracker, the drift the lab measured on the Xsens suit), not values
tuned to flatter the aligner.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...errors import ConfigError
from ...fit import mirror_permutation
from ...joints import joint_ids
from ...transform import Transform
from . import body
from .body import KINECT_POINTS, XSENS_POINTS, Pose
from .physiology import SimulatedPhysiology, simulate_physiology

if TYPE_CHECKING:
    from ...skeleton import Skeleton

__all__ = [
    "CAMERA",
    "STATIONS",
    "ReferenceRows",
    "ScenarioConfig",
    "SimulatedSession",
    "demo_workcell",
    "simulate",
    "workcell_in_camera",
]

#: Station k: (x, y) where the worker stands, the heading it faces (rad), seated or not.
STATIONS = (
    ((0.0, 0.0), math.pi / 2, False),
    ((3.0, 0.0), math.pi / 2, False),
    ((6.0, 0.0), math.pi / 2, False),  # the cobot station
    ((6.8, 1.8), 0.0, True),  # after the corner of the L, seated
)
#: Camera position (world, m) and downward tilt (rad); it looks along +y, behind stations 1-3.
CAMERA = ((3.2, -3.5, 2.4), math.radians(20.0))
#: The second camera (``cameras=2``): behind the stations, tilted down 25 degrees, looking along -y.
CAMERA2 = ((3.6, 3.8, 2.6), math.radians(25.0), math.pi)
#: Where the worker stands, facing +y, to touch the tag with the straight left arm.
TAG_STAND = (1.69, -0.05)
_MASTER_HZ = 120.0


@dataclass(frozen=True)
class ScenarioConfig:
    """Parameters of the simulated session (all settable from Python and from ``hdtfusion demo``).

    Attributes
    ----------
    duration_s : float
        Length of the session (default 3840 s: 6 cycles of the lab's ~10-min assembly cycle).
    seed : int
        Seed of every random choice.
    start_time : float
        Unix time of the first sample (default 2026-01-01 08:00 UTC).
    markerless_hz, inertial_hz : float
        Sampling rates: Azure Kinect body tracking 30 Hz, Xsens MVN 60 Hz.
    markerless_offset_s : float
        Phase of the markerless samples relative to the inertial ones (the streams are not locked).
    markerless_noise_m : float
        Per-joint, per-axis Gaussian noise of visible markerless joints (2 cm).
    joint_bias_m : tuple
        Range of the constant per-joint offset between the two systems' joint definitions (1-3 cm).
    occluded_noise_m : float
        Extra noise of joints the tracker predicts under occlusion (confidence LOW).
    inertial_noise_m : float
        Frame-to-frame noise of the inertial joint positions (0.5 mm). A suit's joint positions are
        forward kinematics of filtered segment orientations, smooth from frame to frame: on the
        UNIPD-BPE take (MVN at 60 Hz) the white part of every joint's motion, estimated from its
        second differences, is 0.003-0.08 mm (an upper bound: it includes the motion). 0.5 mm
        keeps a wide margin.
    drift_translation_mm_s, drift_yaw_mrad_s, drift_tilt_mrad_s : float
        Trend of the inertial frame's drift (lab: ~1.5 mm/s and ~0.3 mrad/s on average).
    drift_walk_mm_sqrt_s, drift_yaw_walk_mrad_sqrt_s : float
        Random-walk part of the drift.
    dropout_rate : float
        Fraction of markerless frames with no body (in short runs).
    outlier_rate : float
        Fraction of markerless frames that are gross outliers (the whole skeleton misplaced).
    flips_per_min : float
        Rate of runs in which the tracker flips its front/back interpretation (left/right labels
        swapped), lasting ``flip_duration_s``.
    outage_s : float
        One long full markerless outage (no frames at all) in the second cycle; 0 disables it.
    cycle_s : float
        Nominal cycle time; station work times scale with it.
    eda_hz : float
        Rate of the simulated skin conductance (the biosignalsplux's default 1000 Hz); the ECG is
        the Polar H10's 130 Hz.
    cameras : int
        1 (default) or 2: a second body tracker behind the stations, looking back at the first
        (:data:`CAMERA2`), that sees the operator too, with its own noise; its skeletons are
        ``SimulatedSession.second_camera_positions`` (frame ``camera2_depth_camera_link``).
    bystanders : int
        People without a suit who cross between the camera and the stations now and then (default
        0; at most 5). Each walks across the cell in a pass of about 6 s, every 20-90 s, in a
        walking pose of the operator's; the tracker gives every pass of a person, and every
        return of the operator after a loss, a new body id, and lists the bodies of a frame in a
        random order.
    operators : int
        Workers with a suit each (default 1; at most 3). Every other operator works the same line
        ``cycle_s / operators`` seconds ahead in the schedule (two stations apart with two), with
        a suit, a Polar H10 and an EDA sensor of their own, and is seen by the same camera:
        ``SimulatedSession.co_workers``. The tracker gives every return of a body after a loss a
        new id.
    worker : int
        Which operator of the cell this session is (0, the default: the first). Worker ``w`` starts
        ``w * cycle_s / operators`` seconds into the line's schedule, and its random streams are
        its own; :func:`simulate` makes the co-workers itself.
    """

    duration_s: float = 3840.0
    seed: int = 0
    start_time: float = 1767254400.0
    markerless_hz: float = 30.0
    inertial_hz: float = 60.0
    markerless_offset_s: float = 0.0123
    markerless_noise_m: float = 0.02
    joint_bias_m: tuple[float, float] = (0.01, 0.03)
    occluded_noise_m: float = 0.06
    inertial_noise_m: float = 0.0005
    drift_translation_mm_s: float = 1.5
    drift_yaw_mrad_s: float = 0.3
    drift_tilt_mrad_s: float = 0.01
    drift_walk_mm_sqrt_s: float = 1.0
    drift_yaw_walk_mrad_sqrt_s: float = 0.05
    dropout_rate: float = 0.01
    outlier_rate: float = 0.001
    flips_per_min: float = 0.5
    flip_duration_s: tuple[float, float] = (0.3, 3.0)
    outage_s: float = 90.0
    cycle_s: float = 640.0
    eda_hz: float = 1000.0
    cameras: int = 1
    bystanders: int = 0
    operators: int = 1
    worker: int = 0

    def __post_init__(self) -> None:
        """Check every field."""
        if self.operators not in (1, 2, 3) or isinstance(self.operators, bool):
            raise ConfigError(f"expected 1, 2 or 3, got {self.operators!r}", key="operators")
        if self.operators > 1 and self.cameras > 1:
            raise ConfigError("a second camera is simulated for one operator only", key="cameras")
        if not isinstance(self.worker, int) or isinstance(self.worker, bool) or not 0 <= self.worker < self.operators:
            raise ConfigError(f"expected a whole number from 0 to operators - 1, got {self.worker!r}", key="worker")
        if not isinstance(self.bystanders, int) or isinstance(self.bystanders, bool) or self.bystanders > 5:
            raise ConfigError(f"expected a whole number from 0 to 5, got {self.bystanders!r}", key="bystanders")
        if self.cameras not in (1, 2) or isinstance(self.cameras, bool):
            raise ConfigError(f"expected 1 or 2, got {self.cameras!r}", key="cameras")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x) or x < 0:
                    raise ConfigError(f"expected a finite number >= 0, got {v!r}", key=f.name)
        for key in ("duration_s", "markerless_hz", "inertial_hz", "cycle_s", "eda_hz"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"expected a number > 0, got {getattr(self, key)!r}", key=key)
        if self.dropout_rate > 0.5 or self.outlier_rate > 0.5:
            raise ConfigError(
                "expected a rate <= 0.5", key="dropout_rate" if self.dropout_rate > 0.5 else "outlier_rate"
            )

    def replace(self, **changes) -> ScenarioConfig:
        """Return a copy with some fields changed (checked again).

        Parameters
        ----------
        **changes : Any
            Fields and their new values.

        Returns
        -------
        ScenarioConfig
            The copy.
        """
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class ReferenceRows:
    """Every body the camera saw (:meth:`SimulatedSession.reference_rows`), one row each.

    Attributes
    ----------
    stamps : (R,) Unix seconds
    positions : (R, 32, 3) camera frame
    confidences : (R, 32)
    body_ids : (R,) the tracker's ids
    who : (R,) 0 for the operator, b + 1 for bystander b, -(c + 1) for co-worker c (truth)
    frame : (R,) the markerless frame of each row
    """

    stamps: np.ndarray
    positions: np.ndarray
    confidences: np.ndarray
    body_ids: np.ndarray
    who: np.ndarray
    frame: np.ndarray

    @property
    def starts(self) -> np.ndarray:
        """The first row of each frame (the rows of a frame are consecutive)."""
        return np.flatnonzero(np.r_[True, self.frame[1:] != self.frame[:-1]])


@dataclass
class SimulatedSession:
    """A simulated session: the two streams as recorded, and the ground truth.

    Attributes
    ----------
    markerless_stamps : (M,) Unix seconds
    markerless_positions : (M, 32, 3) camera frame, metres; NaN for joints out of view and for
        frames without a body
    markerless_confidences : (M, 32) levels 0-3 (docs/joints.md)
    markerless_has_body : (M,) bool
    markerless_flipped, markerless_outlier : (M,) bool, what the simulator did (truth)
    inertial_stamps : (I,) Unix seconds
    inertial_positions : (I, 23, 3) in the drifting inertial frame
    truth_inertial_world : (I, 23, 3) the same joints in world (ground truth)
    truth_markerless_world : (M, 32, 3) the markerless joints' true positions in world (with the
        joint-definition bias, without noise)
    T_world_inertial_rotation : (I, 3, 3), T_world_inertial_translation : (I, 3)
        The true drift of the inertial frame.
    T_world_camera : Transform
        The static camera calibration.
    tag_position : (3,) world
    activity : (I,) int, per inertial sample: 0 walking, 1-4 working at station k, 5 touching the tag
    markerless_occluded : (I,) bool, per inertial sample: the camera does not see the pelvis then
    physiology : SimulatedPhysiology
        The worker's ECG, RR and EDA with their truth (times in s from the start; see
        :mod:`hdtfusion.app.sim.physiology`).
    markerless_body_ids : (M,) int or None
        With bystanders: the tracker's body id of the operator in each frame (a new one after
        every loss); None: no bystanders, the operator's id is 0.
    bystander_positions : (M, B, 32, 3) or None
        The bystanders in the camera frame, NaN while out of view (None: no bystanders).
    bystander_confidences : (M, B, 32) or None
    bystander_ids : (M, B) int or None
        Their body ids, -1 while out of view.
    second_camera_positions : (M, 32, 3) or None
        With ``cameras=2``: the operator seen by the second tracker, in its frame (every frame).
    second_camera_stamps : (M,) or None
        Its stamps, half a frame after the first tracker's.
    T_world_camera2 : Transform or None
        Its calibration (truth).
    co_workers : tuple of SimulatedSession
        With ``operators`` > 1: the other operators, each a session of its own (its suit, its
        physiology, its body as the camera saw it, its truth; :meth:`operator` gives the cell as
        one of them sees it).
    person : int
        This operator's index in the cell (0: the first).
    """

    config: ScenarioConfig
    markerless_stamps: np.ndarray
    markerless_positions: np.ndarray
    markerless_confidences: np.ndarray
    markerless_has_body: np.ndarray
    markerless_flipped: np.ndarray
    markerless_outlier: np.ndarray
    inertial_stamps: np.ndarray
    inertial_positions: np.ndarray
    truth_inertial_world: np.ndarray
    truth_markerless_world: np.ndarray
    T_world_inertial_rotation: np.ndarray
    T_world_inertial_translation: np.ndarray
    T_world_camera: Transform
    tag_position: np.ndarray
    activity: np.ndarray
    markerless_occluded: np.ndarray
    physiology: SimulatedPhysiology | None = None
    markerless_body_ids: np.ndarray | None = None
    bystander_positions: np.ndarray | None = None
    bystander_confidences: np.ndarray | None = None
    bystander_ids: np.ndarray | None = None
    second_camera_positions: np.ndarray | None = None
    second_camera_stamps: np.ndarray | None = None
    T_world_camera2: Transform | None = None
    co_workers: tuple[SimulatedSession, ...] = ()
    person: int = 0

    markerless_ids = joint_ids("kinect")
    inertial_ids = joint_ids("xsens")
    #: The codes of :attr:`activity` and their names.
    ACTIVITIES: ClassVar[dict[int, str]] = {
        0: "walking",
        1: "station 1",
        2: "station 2",
        3: "station 3",
        4: "station 4",
        5: "tag",
    }

    def markerless_skeletons(self):
        """Iterate the markerless frames that hold a body as :class:`~hdtfusion.Skeleton`."""
        from ...skeleton import Skeleton

        for k in np.flatnonzero(self.markerless_has_body):
            yield Skeleton(
                self.markerless_ids,
                self.markerless_positions[k],
                float(self.markerless_stamps[k]),
                "depth_camera_link",
                self.markerless_confidences[k],
                system="kinect",
            )

    def reference_rows(self) -> ReferenceRows:
        """Return every body the camera saw, one row each, the bodies of a frame together.

        Without bystanders and co-workers, the frames that hold the operator's body, in order.
        With them, every other person in view too, the bodies of each frame in a random order
        (the tracker's; the same whichever operator's :meth:`operator` view it is).

        Returns
        -------
        ReferenceRows
            The rows.
        """
        # (who, person of the cell, has body per frame, positions, confidences, body ids)
        people = [(0, self.person, self.markerless_has_body, self.markerless_positions,
                   self.markerless_confidences, self.markerless_body_ids)]  # fmt: skip
        for c, co in enumerate(self.co_workers):
            people.append((-(c + 1), co.person, co.markerless_has_body, co.markerless_positions,
                           co.markerless_confidences, co.markerless_body_ids))  # fmt: skip
        ids = self.bystander_ids
        if ids is not None:
            assert self.bystander_positions is not None and self.bystander_confidences is not None
            for b in range(ids.shape[1]):
                people.append((b + 1, 10 + b, ids[:, b] >= 0, self.bystander_positions[:, b],
                               self.bystander_confidences[:, b], ids[:, b]))  # fmt: skip
        frames = [np.flatnonzero(p[2]) for p in people]
        f = np.concatenate(frames)
        w = np.concatenate([np.full(k.size, p[0], dtype=np.int64) for p, k in zip(people, frames)])
        pos = np.concatenate([p[3][k] for p, k in zip(people, frames)])
        conf = np.concatenate([p[4][k] for p, k in zip(people, frames)])
        body_ids = np.concatenate(
            [np.zeros(k.size, np.int64) if p[5] is None else p[5][k] for p, k in zip(people, frames)]
        )
        if len(people) > 1:
            key = np.random.default_rng([self.config.seed, 12]).random((self.markerless_stamps.size, 16))
            who_of = np.concatenate([np.full(k.size, p[1], dtype=np.int64) for p, k in zip(people, frames)])
            order = np.lexsort((key[f, who_of], f))
            f, w, pos, conf, body_ids = f[order], w[order], pos[order], conf[order], body_ids[order]
        return ReferenceRows(self.markerless_stamps[f], pos, conf, body_ids, w, f)

    def operator(self, k: int) -> SimulatedSession:
        """Return the cell as operator ``k`` sees it: its own streams and truth, the others as co-workers.

        Parameters
        ----------
        k : int
            The operator (0: this session's own; ``c + 1``: co-worker ``c``).

        Returns
        -------
        SimulatedSession
            Operator ``k``'s session, with the cell's bystanders and the other operators.
        """
        everyone = [dataclasses.replace(self, co_workers=()), *self.co_workers]
        if not 0 <= k < len(everyone):
            raise ConfigError(f"expected an operator from 0 to {len(everyone) - 1}, got {k!r}", key="operator")
        if k == 0:
            return self
        me = everyone[k]
        return dataclasses.replace(
            me, co_workers=tuple(o for i, o in enumerate(everyone) if i != k),
            bystander_positions=self.bystander_positions, bystander_confidences=self.bystander_confidences,
            bystander_ids=self.bystander_ids,
        )  # fmt: skip

    def markerless_frames(self):
        """Iterate every markerless frame that holds a body as the list of its bodies (:class:`~hdtfusion.Skeleton`)."""
        from ...skeleton import Skeleton

        rows = self.reference_rows()
        starts = rows.starts
        for a, b in zip(starts.tolist(), [*starts[1:].tolist(), rows.frame.size]):
            yield [self._body(rows, r, Skeleton) for r in range(a, b)]

    def _body(self, rows: ReferenceRows, r: int, skeleton: type) -> Skeleton:
        """Row ``r`` of ``rows`` as a skeleton."""
        return skeleton(
            self.markerless_ids, rows.positions[r], float(rows.stamps[r]), "depth_camera_link",
            rows.confidences[r], int(rows.body_ids[r]), system="kinect",
        )  # fmt: skip

    def align_cell(self, config=None) -> list:
        """Align every operator's suit with :class:`hdtfusion.CellAligner`, streamed as the frames arrive.

        Parameters
        ----------
        config : AlignerConfig, optional
            The aligner's configuration (``pairing="nearest"``).

        Returns
        -------
        list of SequenceAlignment
            Operator ``k``'s steps (:meth:`operator` ``k``), one per frame set of the cell.
        """
        import heapq

        from ...batch import SequenceAlignment
        from ...operators import CellAligner

        everyone = [self, *self.co_workers]
        names = [f"operator {k + 1}" for k in range(len(everyone))]
        steps: dict[str, list] = {n: [] for n in names}
        cell = CellAligner(names, config, on_step=lambda n, st: steps[n].append(st))
        sets = ((f[0].stamp, 1, -1, f) for f in self.markerless_frames())

        def suit(k: int):
            return ((s.stamp, 0, k, s) for s in everyone[k].inertial_skeletons())

        suits = [suit(k) for k in range(len(everyone))]
        for _, is_reference, k, item in heapq.merge(sets, *suits, key=lambda e: (e[0], e[1])):
            if is_reference:
                cell.push_reference(item)
            else:
                cell.push_moving(names[k], item)
        cell.flush()
        return [SequenceAlignment.from_steps(steps[n], "depth_camera_link", "xsens") for n in names]

    def inertial_skeletons(self, frame_id: str = "xsens"):
        """Iterate the inertial frames as :class:`~hdtfusion.Skeleton`.

        Parameters
        ----------
        frame_id : str
            The suit's frame (``xsens``; the simulated recording names operator ``n``'s ``xsens<n>``).

        Yields
        ------
        Skeleton
            One inertial frame.
        """
        from ...skeleton import Skeleton

        for k in range(self.inertial_stamps.shape[0]):
            stamp = float(self.inertial_stamps[k])
            yield Skeleton(self.inertial_ids, self.inertial_positions[k], stamp, frame_id, system="xsens")

    def events(self, until: float | None = None):
        """Both streams merged as they would arrive.

        ``(stamp, is_reference, skeleton)`` in stamp order (an inertial sample first on equal stamps), up to
        the stamp ``until``.

        Parameters
        ----------
        until : float, optional
            The last stamp, exclusive.

        Returns
        -------
        iterator of (float, bool, Skeleton)
            As above.
        """
        import heapq
        import itertools

        merged: Iterator[tuple[float, int, Skeleton]] = heapq.merge(
            ((s.stamp, 1, s) for f in self.markerless_frames() for s in f),
            ((s.stamp, 0, s) for s in self.inertial_skeletons()),
            key=lambda e: (e[0], e[1]),
        )
        if until is not None:
            merged = itertools.takewhile(lambda e: e[0] < until, merged)
        return ((stamp, bool(kind), skel) for stamp, kind, skel in merged)

    def align(self, config=None, *, confidences: bool = True):
        """Align the session's arrays with :func:`hdtfusion.align_sequence`.

        :func:`hdtfusion.align_sequence` of the session's arrays (the markerless frames with a
        body as reference, the inertial ones as moving; with their confidences unless told not).

        Parameters
        ----------
        config : AlignerConfig, optional
            The aligner's configuration.
        confidences : bool
            Pass the markerless confidences.

        Returns
        -------
        SequenceAlignment
            The alignment.
        """
        from ...batch import align_sequence

        rows = self.reference_rows()
        return align_sequence(
            rows.positions,
            self.inertial_positions,
            config,
            reference_stamps=rows.stamps,
            moving_stamps=self.inertial_stamps,
            reference_confidences=rows.confidences if confidences else None,
        )


# --- schedule ---------------------------------------------------------------------------------------


@dataclass
class _Segment:
    kind: str  # "walk" | "work" | "touch" | "sit" | "stand"
    t0: float
    t1: float
    start: tuple[float, float]
    end: tuple[float, float]
    heading: float
    station: int = 0


def _seed(cfg: ScenarioConfig, *stream: int) -> list[int]:
    """Return the seed of one of a worker's random streams (the first worker's as they always were)."""
    return [cfg.seed, *stream] if cfg.worker == 0 else [cfg.seed, 1000 + cfg.worker, *stream]


def _schedule(cfg: ScenarioConfig, rng: np.random.Generator) -> list[_Segment]:
    scale = cfg.cycle_s / 640.0
    work = (140.0, 150.0, 130.0, 170.0)
    segs: list[_Segment] = []
    t = 0.0
    pos = STATIONS[0][0]
    heading = STATIONS[0][1]

    def walk_to(target, final_heading):
        nonlocal t, pos, heading
        dist = math.dist(pos, target)
        if dist > 1e-6:
            d = max(dist / rng.uniform(1.0, 1.25), 1.0)
            segs.append(_Segment("walk", t, t + d, pos, target, math.atan2(target[1] - pos[1], target[0] - pos[0])))
            t += d
        pos, heading = target, final_heading

    cycle = 0
    while t < cfg.duration_s:
        for k, (where, face, seated) in enumerate(STATIONS):
            if k == 1:  # touch the tag between stations 1 and 2, before the station-2 task
                walk_to(TAG_STAND, math.pi / 2)
                segs.append(_Segment("touch", t, t + 3.0, pos, pos, math.pi / 2))
                t += 3.0
            if k == 3:
                walk_to((6.8, 0.0), 0.0)  # the corner of the L
            walk_to(where, face)
            dur = work[k] * scale * rng.uniform(0.9, 1.1)
            if seated:
                segs.append(_Segment("sit", t, t + 2.0, pos, pos, face, k + 1))
                segs.append(_Segment("work", t + 2.0, t + 2.0 + dur, pos, pos, face, k + 1))
                segs.append(_Segment("stand", t + 2.0 + dur, t + 4.0 + dur, pos, pos, face, k + 1))
                t += dur + 4.0
            else:
                segs.append(_Segment("work", t, t + dur, pos, pos, face, k + 1))
                t += dur
        walk_to((6.8, 0.0), math.pi)
        if cfg.operators > 1:  # back along the front of the line, 0.6 m clear of those at work
            walk_to((6.8, -0.6), math.pi)
            walk_to((0.0, -0.6), math.pi / 2)
        walk_to(STATIONS[0][0], STATIONS[0][1])
        cycle += 1
    return segs


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


#: The postures the stations' tasks ask for, as episodes (period s, duration s): bending to a low
#: bin at station 1 (trunk flexion within BEND_DEG, a different depth each time), reaching above
#: the shoulder at station 2 (right upper arm 110 degrees, the head tilted back 15 degrees to look
#: up), a held twist towards the cobot at station 3 (30 degrees); station 4 is seated. Between
#: them the head looks down at the work (neck flexion about 14 degrees, moving; 7 more seated).
TASK_EPISODES = {1: (45.0, 5.0), 2: (40.0, 4.0), 3: (60.0, 12.0)}
#: Range of the trunk flexion of a bend to the low bin (degrees), drawn uniformly for each bend.
BEND_DEG = (50.0, 80.0)


def _episode(since_start: np.ndarray, period: float, duration: float, ramp: float = 0.8) -> np.ndarray:
    """0..1 envelope: an episode of ``duration`` s at the end of every ``period`` s, ramped over ``ramp`` s."""
    ph = np.mod(since_start, period) - (period - duration)
    return _smoothstep(ph / ramp) * _smoothstep((duration - ph) / ramp)


def _pose_on_grid(cfg: ScenarioConfig, rng: np.random.Generator, segs: list[_Segment], t: np.ndarray):
    """Return the pose's parameters and the activity (0 walking, 1-4 a station, 5 the touch) on the grid ``t``."""
    n = t.shape[0]
    # the depth of each bend and the head's posture: a generator of their own, so that the rest of
    # the session is the same
    bend_rng = np.random.default_rng(_seed(cfg, 1))
    P = {k: np.zeros(n) for k in Pose.__dataclass_fields__}
    P["pelvis_height"][:] = body.STANDING_PELVIS_HEIGHT
    activity = np.zeros(n, dtype=np.int8)
    motion = _WorkingMotion(rng, bend_rng, t)
    idx = np.searchsorted(t, [s.t0 for s in segs] + [segs[-1].t1])
    for k, s in enumerate(segs):
        sl = slice(idx[k], idx[k + 1])
        u = (t[sl] - s.t0) / max(s.t1 - s.t0, 1e-9)
        P["heading"][sl] = s.heading
        if s.kind == "walk":
            _walk(P, sl, s, u)
            continue
        P["x"][sl] = s.start[0]
        P["y"][sl] = s.start[1]
        if s.kind == "touch":
            _touch(P, sl, u)
            activity[sl] = 5
            continue
        seated = s.kind in ("sit", "stand") or (s.kind == "work" and STATIONS[s.station - 1][2])
        if seated:
            _seated(P, sl, s.kind, u)
        if s.kind == "work":
            motion.work(P, sl, seated)
            if s.station in TASK_EPISODES:
                motion.task(P, sl, s.station, t[sl] - s.t0)
            activity[sl] = s.station
    _smooth_angles(P)
    return P, activity


class _WorkingMotion:
    """The working motion's slow random signals, drawn once for the whole grid.

    The slow random signals of working motion (sums of sines with seeded frequencies and phases),
    drawn once for the whole grid, and the stations' tasks.
    """

    def __init__(self, rng: np.random.Generator, bend_rng: np.random.Generator, t: np.ndarray) -> None:
        self.t = t
        self.bend_rng = bend_rng
        slow = self._slow
        self.sway_x, self.sway_y = slow(rng, 0.03, 5, 20), slow(rng, 0.03, 5, 20)
        self.face_jitter = slow(rng, 0.25, 4, 15)
        self.lean_w = 0.25 + slow(rng, 0.12, 3, 10)
        self.arm = {
            side: (0.9 + slow(rng, 0.45, 1.5, 6), 0.2 + np.abs(slow(rng, 0.25, 2, 8)), 1.1 + slow(rng, 0.45, 1.5, 5))
            for side in ("r", "l")
        }
        # the head looks down at the work (about 14 degrees, moving), more so seated
        self.look = 0.25 + slow(bend_rng, 0.15, 3, 12)

    def _slow(self, gen: np.random.Generator, amplitude: float, period_lo: float, period_hi: float, k: int = 3):
        out = np.zeros(self.t.shape[0])
        for _ in range(k):
            f = 1.0 / gen.uniform(period_lo, period_hi)
            out += np.sin(2 * np.pi * f * self.t + gen.uniform(0, 2 * np.pi)) / k
        return amplitude * out

    def work(self, P: dict, sl: slice, seated: bool) -> None:
        """Working at a station: sway, turning, leaning, looking down, the arms moving."""
        P["x"][sl] += self.sway_x[sl] * (0.3 if seated else 1.0)
        P["y"][sl] += self.sway_y[sl] * (0.3 if seated else 1.0)
        P["heading"][sl] += self.face_jitter[sl]
        P["lean"][sl] = self.lean_w[sl] * (0.6 if seated else 1.0)
        P["neck_flex"][sl] = self.look[sl] + (0.12 if seated else 0.0)
        for side in ("r", "l"):
            fl, ab, el = self.arm[side]
            P[f"shoulder_flex_{side}"][sl] = fl[sl]
            P[f"shoulder_abd_{side}"][sl] = ab[sl]
            P[f"elbow_flex_{side}"][sl] = el[sl]

    def task(self, P: dict, sl: slice, station: int, since: np.ndarray) -> None:
        """Add a station's task episodes (:data:`TASK_EPISODES`) to the working motion."""
        e = _episode(since, *TASK_EPISODES[station])
        if station == 1:  # bend to the low bin, both hands down to it
            period = TASK_EPISODES[1][0]
            rep = (since // period).astype(np.int64)  # 0 between two bends (e = 0)
            depth = np.radians(self.bend_rng.uniform(*BEND_DEG, size=int(rep.max(initial=0)) + 1))
            P["lean"][sl] += (depth[rep] - P["lean"][sl]) * e
            for side in ("r", "l"):
                P[f"shoulder_flex_{side}"][sl] += (math.radians(70.0) - P[f"shoulder_flex_{side}"][sl]) * e
        elif station == 2:  # reach above the shoulder with the right arm, looking up
            P["shoulder_flex_r"][sl] += (math.radians(110.0) - P["shoulder_flex_r"][sl]) * e
            P["elbow_flex_r"][sl] += (0.2 - P["elbow_flex_r"][sl]) * e
            P["neck_flex"][sl] += (math.radians(-15.0) - P["neck_flex"][sl]) * e
        else:  # turn towards the cobot and hold
            P["twist"][sl] = math.radians(30.0) * e


def _walk(P: dict, sl: slice, s: _Segment, u: np.ndarray) -> None:
    """Pose a walk between two places: the gait, and the pelvis bobbing.

    The gait moves the hips, knees and arms.
    """
    e = _smoothstep(u)
    P["x"][sl] = s.start[0] + (s.end[0] - s.start[0]) * e
    P["y"][sl] = s.start[1] + (s.end[1] - s.start[1]) * e
    dist = math.dist(s.start, s.end) * e
    phase = 2 * np.pi * dist / 1.3
    ramp = np.minimum(1.0, np.minimum(u, 1 - u) * 6)
    P["hip_flex_r"][sl] = 0.35 * np.sin(phase) * ramp
    P["hip_flex_l"][sl] = -0.35 * np.sin(phase) * ramp
    P["knee_flex_r"][sl] = 0.6 * np.maximum(0, np.sin(phase + 0.6)) * ramp
    P["knee_flex_l"][sl] = 0.6 * np.maximum(0, np.sin(phase + 0.6 + np.pi)) * ramp
    P["shoulder_flex_r"][sl] = -0.3 * np.sin(phase) * ramp
    P["shoulder_flex_l"][sl] = 0.3 * np.sin(phase) * ramp
    P["elbow_flex_r"][sl] = 0.3
    P["elbow_flex_l"][sl] = 0.3
    P["shoulder_abd_r"][sl] = 0.08
    P["shoulder_abd_l"][sl] = 0.08
    P["pelvis_height"][sl] = body.STANDING_PELVIS_HEIGHT - 0.02 * (1 - np.cos(2 * phase)) / 2 * ramp
    P["lean"][sl] = 0.05
    P["neck_flex"][sl] = 0.1  # looking ahead and a little down


def _touch(P: dict, sl: slice, u: np.ndarray) -> None:
    """Reach with the straight left arm: flexion 90 deg, held in the middle second."""
    reach = np.clip(np.minimum(u, 1 - u) * 3, 0, 1)
    P["shoulder_flex_l"][sl] = (np.pi / 2) * _smoothstep(reach)
    P["shoulder_abd_r"][sl] = 0.08
    P["elbow_flex_r"][sl] = 0.3
    P["neck_flex"][sl] = 0.1


def _seated(P: dict, sl: slice, kind: str, u: np.ndarray) -> None:
    """Sitting down, standing up, or seated work: the pelvis lowered, hips and knees bent."""
    a = _smoothstep(u) if kind == "sit" else (1 - _smoothstep(u) if kind == "stand" else 1.0)
    P["pelvis_height"][sl] = body.STANDING_PELVIS_HEIGHT + (body.SEATED_PELVIS_HEIGHT - body.STANDING_PELVIS_HEIGHT) * a
    for side in ("r", "l"):
        P[f"hip_flex_{side}"][sl] = (np.pi / 2) * a
        P[f"knee_flex_{side}"][sl] = (np.pi / 2) * a


def _smooth_angles(P: dict) -> None:
    """Smooth the joint angles over 0.4 s.

    Smooth the joint angles over 0.4 s so activity changes are continuous (not the position:
    walking already starts and stops smoothly).
    """
    w = int(0.4 * _MASTER_HZ) | 1
    kernel = np.hanning(w + 2)[1:-1]
    kernel /= kernel.sum()
    for name in P:
        if name not in ("x", "y"):
            v = np.unwrap(P[name]) if name == "heading" else P[name]
            P[name] = np.convolve(np.pad(v, w // 2, mode="edge"), kernel, mode="valid")


def _camera(where: tuple = CAMERA) -> Transform:
    position, tilt, *rest = where
    cx, cy, cz = position
    heading = float(rest[0]) if rest else 0.0
    c, s = math.cos(heading), math.sin(heading)
    z = np.array([-s * math.cos(tilt), c * math.cos(tilt), -math.sin(tilt)])  # optical axis (forward)
    x = np.array([c, s, 0.0])  # right
    y = np.cross(z, x)  # down
    return Transform(np.stack([x, y, z], axis=1), [cx, cy, cz])


def _drift(cfg: ScenarioConfig, rng: np.random.Generator, t: np.ndarray):
    """T_world_inertial on the grid t (seconds from the start): identity at t = 0."""
    dt = np.diff(t, prepend=t[0])
    direction = rng.normal(size=3) * [1.0, 1.0, 0.02]  # mostly horizontal: the suit keeps its feet on the floor
    direction /= np.linalg.norm(direction)
    walk = np.cumsum(rng.normal(size=(t.size, 3)) * np.sqrt(dt)[:, None], axis=0) * cfg.drift_walk_mm_sqrt_s
    trans = (direction[None, :] * cfg.drift_translation_mm_s * t[:, None] + walk) * 1e-3
    yaw_sign = rng.choice([-1.0, 1.0])
    yaw = (
        yaw_sign * cfg.drift_yaw_mrad_s * t
        + np.cumsum(rng.normal(size=t.size) * np.sqrt(dt)) * cfg.drift_yaw_walk_mrad_sqrt_s
    ) * 1e-3
    tilt_dir = rng.normal(size=2)
    tilt_dir /= np.linalg.norm(tilt_dir)
    roll = tilt_dir[0] * cfg.drift_tilt_mrad_s * t * 1e-3
    pitch = tilt_dir[1] * cfg.drift_tilt_mrad_s * t * 1e-3
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=1)).as_matrix()
    return R, trans


def _runs(rng, n: int, rate_per_frame: float, lo: int, hi: int) -> np.ndarray:
    """Boolean mask of ~rate*n frames in runs of lo..hi frames."""
    mask = np.zeros(n, dtype=bool)
    if rate_per_frame <= 0:
        return mask
    mean_len = (lo + hi) / 2
    starts = rng.uniform(0, n, size=rng.poisson(rate_per_frame * n / mean_len)).astype(int)
    for s in starts:
        mask[s : s + rng.integers(lo, hi + 1)] = True
    return mask


def _kinect_world(cfg: ScenarioConfig, rng: np.random.Generator, pose_m: Pose) -> np.ndarray:
    """Return the markerless tracker's joints in the world.

    Its joint definitions sit at constant offsets (per joint, in the body frame) from the inertial ones.
    """
    pts_m_body = body.points_body(pose_m)
    lo, hi = cfg.joint_bias_m
    bias_dir = rng.normal(size=(32, 3))
    bias_dir /= np.linalg.norm(bias_dir, axis=1, keepdims=True)
    bias = bias_dir * rng.uniform(lo, hi, size=(32, 1))
    for j, name in KINECT_POINTS.items():
        pts_m_body[f"k{j}"] = pts_m_body[name] + bias[j]
    return body.stack(body.to_world(pts_m_body, pose_m), {j: f"k{j}" for j in KINECT_POINTS})


def _occlude(cfg: ScenarioConfig, rng: np.random.Generator, pos: np.ndarray, conf: np.ndarray, act_m: np.ndarray):
    """Occlude the stations' hidden joints, in place.

    The stations' occlusions, in place.

    At station 1 the bench hides the right side (predicted joints: low confidence, extra error that
    drifts slowly, as a tracker extrapolating does); at station 4 the table hides the lower body (hips
    predicted, knees, ankles and feet out of view).
    """
    M = pos.shape[0]
    right = [11, 12, 13, 14, 15, 16, 17, 22, 23, 24, 25]
    lower = [18, 19, 20, 21, 22, 23, 24, 25]
    s1 = act_m == 1
    walk = cfg.occluded_noise_m / 15.0  # the drift of a predicted joint, bounded to ~±(2/3 noise)
    slow_err = np.cumsum(rng.normal(scale=walk, size=(M, len(right), 3)), axis=0)
    if walk > 0:
        span = 20.0 * walk
        slow_err -= np.round(slow_err / span) * span
    pos[np.ix_(s1, right)] += rng.normal(scale=cfg.occluded_noise_m, size=(s1.sum(), len(right), 3)) + slow_err[s1]
    conf[np.ix_(s1, right)] = 1.0
    s4 = act_m == 4
    pos[np.ix_(s4, [18, 22])] += rng.normal(scale=cfg.occluded_noise_m, size=(s4.sum(), 2, 3))
    conf[np.ix_(s4, [18, 22])] = 1.0
    hidden = [j for j in lower if j not in (18, 22)]
    pos[np.ix_(s4, hidden)] = np.nan
    conf[np.ix_(s4, hidden)] = 0.0


def _tracking_faults(
    cfg: ScenarioConfig, rng: np.random.Generator, pos: np.ndarray, conf: np.ndarray, tm: np.ndarray, segs: list
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the tracker's faults, in place.

    Left/right flips for runs of frames, whole-skeleton outliers for single frames, dropouts and one
    long outage. Returns the masks (flipped, outlier, no body).
    """
    M = pos.shape[0]
    perm = np.array(mirror_permutation("kinect", tuple(joint_ids("kinect").tolist())))
    fmin, fmax = cfg.flip_duration_s
    flipped = _runs(
        rng,
        M,
        cfg.flips_per_min / 60.0 / cfg.markerless_hz * ((fmin + fmax) / 2 * cfg.markerless_hz),
        max(1, int(fmin * cfg.markerless_hz)),
        max(1, int(fmax * cfg.markerless_hz)),
    )
    pos[flipped] = pos[flipped][:, perm]
    conf[flipped] = conf[flipped][:, perm]
    outlier = np.asarray(rng.uniform(size=M) < cfg.outlier_rate)
    pos[outlier] += rng.uniform(-1.5, 1.5, size=(outlier.sum(), 1, 3))
    no_body = _runs(rng, M, cfg.dropout_rate, 1, 10)
    if cfg.outage_s > 0:  # during the second visit of station 3 (the first if only one fits)
        s3 = [
            s for s in segs if s.kind == "work" and s.station == 3 and 0 <= s.t0 <= cfg.duration_s - 10.0 - cfg.outage_s
        ]
        if s3:
            start = s3[min(1, len(s3) - 1)].t0 + 10.0
            no_body |= (tm >= start) & (tm < start + cfg.outage_s)
    pos[no_body] = np.nan
    conf[no_body] = 0.0
    return flipped & ~no_body, outlier & ~no_body, no_body


def simulate(config: ScenarioConfig | None = None) -> SimulatedSession:
    """Simulate a session (deterministic for ``config.seed``).

    Parameters
    ----------
    config : ScenarioConfig, optional
        The scenario (the default one).

    Returns
    -------
    SimulatedSession
        The session and its truth.
    """
    cfg = config or ScenarioConfig()
    rng = np.random.default_rng(_seed(cfg))
    ahead = cfg.worker * cfg.cycle_s / cfg.operators  # where in the schedule this worker starts
    segs = _schedule(cfg.replace(duration_s=cfg.duration_s + ahead) if ahead else cfg, rng)
    if ahead:
        segs = [dataclasses.replace(x, t0=x.t0 - ahead, t1=x.t1 - ahead) for x in segs]
    grid = np.arange(0.0, cfg.duration_s + 1.0, 1.0 / _MASTER_HZ)
    P, act_grid = _pose_on_grid(cfg, rng, segs, grid)
    R_drift, t_drift = _drift(cfg, rng, grid)

    def pose_at(times):
        return Pose(**{k: np.interp(times, grid, v) for k, v in P.items()})

    # --- ground truth at both sampling grids ---------------------------------------------------------
    ti = np.arange(0.0, cfg.duration_s, 1.0 / cfg.inertial_hz)
    tm = np.arange(cfg.markerless_offset_s, cfg.duration_s, 1.0 / cfg.markerless_hz)
    pose_i, pose_m = pose_at(ti), pose_at(tm)
    xs_world = body.stack(body.to_world(body.points_body(pose_i), pose_i), XSENS_POINTS)
    kin_world = _kinect_world(cfg, rng, pose_m)

    # --- the tag: where the left wrist is at the middle of the first touch -------------------------
    touch = next(s for s in segs if s.kind == "touch")
    tp = pose_at(np.array([(touch.t0 + touch.t1) / 2]))
    tag = body.to_world(body.points_body(tp), tp)["wrist_l"][0]

    # --- inertial stream: world -> drifting frame, plus noise ----------------------------------------
    Ri = np.stack([np.interp(ti, grid, R_drift[:, a, b]) for a in range(3) for b in range(3)], -1).reshape(-1, 3, 3)
    u, _, vt = np.linalg.svd(Ri)
    Ri = u @ vt  # re-orthonormalise after interpolation
    tri = np.stack([np.interp(ti, grid, t_drift[:, a]) for a in range(3)], -1)
    noisy = xs_world + rng.normal(scale=cfg.inertial_noise_m, size=xs_world.shape)
    inertial = np.einsum("tji,tnj->tni", Ri, noisy - tri[:, None, :])  # R^T (p - t)

    # --- markerless stream ------------------------------------------------------------------------
    T_wc = _camera()
    M = tm.shape[0]
    pos = T_wc.inverse().apply(kin_world.reshape(-1, 3)).reshape(M, 32, 3)
    conf = np.full((M, 32), 2.0)
    conf[:, [0, 1, 2, 3, 26]] = 3.0
    pos += rng.normal(scale=cfg.markerless_noise_m, size=pos.shape)
    _occlude(cfg, rng, pos, conf, np.interp(tm, grid, act_grid).round().astype(int))
    flipped, outlier, no_body = _tracking_faults(cfg, rng, pos, conf, tm, segs)
    act_m = np.interp(tm, grid, act_grid).round().astype(int)
    crowd = _crowd(cfg, T_wc, kin_world, act_m, tm, no_body)

    # per inertial sample: is the markerless pelvis unavailable (occlusion or outage)?
    nb_i = np.interp(ti, tm, no_body.astype(float)) > 0.5
    act_i = np.interp(ti, grid, act_grid).round().astype(np.int8)
    occluded_i = nb_i | (act_i == 1) | (act_i == 4)

    return SimulatedSession(
        config=cfg,
        physiology=simulate_physiology(
            cfg.duration_s, cfg.cycle_s, grid, act_grid, np.random.default_rng(_seed(cfg, 7)), eda_hz=cfg.eda_hz
        ),
        markerless_stamps=tm + cfg.start_time,
        markerless_positions=pos,
        markerless_confidences=conf,
        markerless_has_body=~no_body,
        markerless_flipped=flipped,
        markerless_outlier=outlier,
        inertial_stamps=ti + cfg.start_time,
        inertial_positions=inertial,
        truth_inertial_world=xs_world,
        truth_markerless_world=kin_world,
        T_world_inertial_rotation=Ri,
        T_world_inertial_translation=tri,
        T_world_camera=T_wc,
        tag_position=tag,
        activity=act_i,
        markerless_occluded=occluded_i,
        person=cfg.worker,
        **crowd,
    )


def _crowd(cfg: ScenarioConfig, T_wc: Transform, kin_world: np.ndarray, act_m: np.ndarray, tm: np.ndarray,
           no_body: np.ndarray) -> dict:  # fmt: skip
    """Return the :class:`SimulatedSession` fields of the others in the cell and of a second camera."""
    crowd: dict = {}
    if cfg.worker == 0 and cfg.operators > 1:
        crowd["co_workers"] = tuple(simulate(cfg.replace(worker=w, bystanders=0)) for w in range(1, cfg.operators))
    if cfg.worker == 0 and (cfg.bystanders or cfg.operators > 1):
        crowd.update(_bystanders(cfg, T_wc, kin_world, act_m, tm, ~no_body, crowd.get("co_workers", ())))
    if cfg.cameras == 2:  # half a frame after the first one (the two are not synchronised)
        T_wc2 = _camera(CAMERA2)
        rng2 = np.random.default_rng(_seed(cfg, 13))
        half = 0.5
        world2 = (1 - half) * kin_world + half * np.concatenate([kin_world[1:], kin_world[-1:]])
        seen = T_wc2.inverse().apply(world2.reshape(-1, 3)).reshape(tm.size, 32, 3)
        crowd["second_camera_positions"] = seen + rng2.normal(scale=cfg.markerless_noise_m, size=seen.shape)
        crowd["second_camera_stamps"] = tm + cfg.start_time + half / cfg.markerless_hz
        crowd["T_world_camera2"] = T_wc2
    return crowd


def _bystanders(cfg: ScenarioConfig, T_wc: Transform, kin_world: np.ndarray, act_m: np.ndarray, tm: np.ndarray,
                has_body: np.ndarray, co_workers: tuple) -> dict:  # fmt: skip
    """Simulate ``cfg.bystanders`` people crossing between the camera and the stations (see ScenarioConfig).

    Returns the :class:`SimulatedSession` fields of the bystanders and the operator's body ids
    (and sets each co-worker's: a new id for every appearance of anyone, in order).
    """
    rng = np.random.default_rng([cfg.seed, 11])
    M, B = tm.size, cfg.bystanders
    pos, conf = np.full((M, B, 32, 3), np.nan), np.zeros((M, B, 32))
    ids = np.full((M, B), -1, dtype=np.int64)
    walking = np.flatnonzero(act_m == 0)
    walking = walking if walking.size else np.arange(M)
    T_cw = T_wc.inverse()
    shown: list[tuple[float, int, np.ndarray]] = []  # (from, who, frames) of each appearance
    for b in range(B):
        t, heading = rng.uniform(5.0, 40.0), 1.0
        while t < cfg.duration_s:
            dur = 8.0 / rng.uniform(1.0, 1.4)  # across the cell, x from -0.5 to 7.5 m, at a walk
            y = rng.uniform(-2.0, -1.0)  # between the camera (y = -3.5) and the stations (y = 0)
            k = np.flatnonzero((tm >= t) & (tm < t + dur))
            if k.size:
                u = (tm[k] - t) / dur
                x = 3.5 + heading * (8.0 * u - 4.0)
                src = walking[(np.arange(k.size) + rng.integers(walking.size)) % walking.size]
                p = kin_world[src].copy()
                p[..., :2] -= kin_world[src, :1, :2]
                p[..., 0] += x[:, None]
                p[..., 1] += y
                cam = T_cw.apply(p.reshape(-1, 3)).reshape(p.shape)
                pos[k, b] = cam + rng.normal(scale=cfg.markerless_noise_m, size=cam.shape)
                conf[k, b] = 2.0
                conf[np.ix_(k, np.array([b]), np.array([0, 1, 2, 3, 26]))] = 3.0
                shown.append((float(tm[k[0]]), b + 1, k))
            t += dur + rng.uniform(20.0, 90.0)
            heading = -heading
    operators = [has_body, *(co.markerless_has_body for co in co_workers)]
    for o, seen in enumerate(operators):  # an operator's every return after a loss
        edges = np.flatnonzero(np.diff(np.r_[0, seen.astype(np.int8), 0]))
        for a, z in zip(edges[::2].tolist(), edges[1::2].tolist()):
            shown.append((float(tm[a]), -o, np.arange(a, z)))
    op_ids = [np.zeros(M, dtype=np.int64) for _ in operators]
    for n, (_, who, k) in enumerate(sorted(shown, key=lambda e: (e[0], e[1]))):
        if who <= 0:
            op_ids[-who][k] = n + 1
        else:
            ids[k, who - 1] = n + 1
    for co, i in zip(co_workers, op_ids[1:]):
        co.markerless_body_ids = i
    if not B:
        return {"markerless_body_ids": op_ids[0]}
    return {"markerless_body_ids": op_ids[0], "bystander_positions": pos, "bystander_confidences": conf,
            "bystander_ids": ids}  # fmt: skip


def demo_workcell(frame: str = "world"):
    """Return the simulated line's workcell.

    A 1 m square around where the worker stands at each station, the cobot's cell beside station 3 (to 2
    m high), and the aisle along the L that joins the stations (listed last: the stations win where they
    overlap).

    ``frame="world"`` gives it in world coordinates (z up, floor at 0); ``frame="camera"`` in the
    simulated camera's frame (``depth_camera_link``, y down and tilted), as a lab would measure it
    for a live session, whose zones are in the reference skeleton's frame.

    Parameters
    ----------
    frame : {"world", "camera"}
        The zones' frame.

    Returns
    -------
    Workcell
        The workcell.
    """
    from ...workcell import Workcell, Zone

    if frame == "camera":
        return workcell_in_camera(demo_workcell("world"))
    if frame != "world":
        raise ConfigError(f"expected frame 'world' or 'camera', got {frame!r}", key="frame")

    def square(x: float, y: float, half: float = 0.5) -> list[list[float]]:
        return [[x - half, y - half], [x + half, y - half], [x + half, y + half], [x - half, y + half]]

    zones = [Zone(f"station {k + 1}", "station", square(*xy)) for k, (xy, _, _) in enumerate(STATIONS)]
    zones.insert(3, Zone("cobot", "robot", [[5.2, 0.62], [6.1, 0.62], [6.1, 1.4], [5.2, 1.4]], height=(0.0, 2.0)))
    aisle = [[-0.5, -0.7], [7.4, -0.7], [7.4, 1.3], [6.3, 1.3], [6.3, 0.5], [-0.5, 0.5]]
    zones.append(Zone("aisle", "walkway", aisle))
    return Workcell(tuple(zones), frame="world", up=(0.0, 0.0, 1.0), floor=0.0)


def workcell_in_camera(world):
    """Return a workcell given in world coordinates (z up, floor at z = 0) in the simulated camera's frame.

    Parameters
    ----------
    world : Workcell
        A workcell in world coordinates.

    Returns
    -------
    Workcell
        The same zones in the camera's frame.
    """
    from ...workcell import Workcell, Zone, floor_basis

    T_cw = _camera().inverse()
    up = T_cw.rotation @ np.array([0.0, 0.0, 1.0])
    B = floor_basis(up)

    def to_camera(poly: np.ndarray) -> list[list[float]]:
        P = np.c_[poly, np.zeros(len(poly))]
        return (T_cw.apply(P) @ B[:2].T).tolist()

    zones = tuple(Zone(z.name, z.kind, to_camera(z.polygon), z.height) for z in world.zones)
    floor = float(B[2] @ T_cw.translation)  # the world origin lies on the floor
    return Workcell(zones, frame="camera", up=up, floor=floor)
