"""The workcell: zones from YAML with errors that name their key path, the geometry, occupancy with
hysteresis, visits, intrusions, robot distances and the indicators per zone."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion.workcell import (
    ZONE_NONE,
    ZONE_UNKNOWN,
    PostureSeries,
    Workcell,
    Zone,
    ZoneTracker,
    floor_basis,
    in_polygon,
    occupancy,
    per_zone,
    polygon_distance,
    prism_distance,
)

from .helpers import sweep_settings

SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
TRI = "[[0, 0], [1, 0], [0, 1]]"
POLY = "workcell.zones[0].polygon"
PELVIS, LHAND, RHAND, HEAD = 0, 14, 10, 6  # columns of the Xsens segments 1, 15, 11, 7


def _cell(*zones, up=(0, 0, 1), floor=0.0):
    return Workcell(tuple(zones), frame="world", up=up, floor=floor)


def _series(pelvis_xy, *, hands_z=1.0, hand_xy=None, hz=10.0):
    """(T, 23, 3) with the pelvis at pelvis_xy (z 1 m), hands beside it at hands_z, the head above."""
    xy = np.asarray(pelvis_xy, dtype=float)
    T = len(xy)
    P = np.zeros((T, 23, 3))
    P[:, :, :2] = xy[:, None, :]
    P[:, :, 2] = 1.0
    P[:, HEAD, 2] = 1.7
    P[:, [LHAND, RHAND], 2] = hands_z
    if hand_xy is not None:
        P[:, RHAND, :2] = hand_xy
    return P, np.arange(T) / hz


# --- the file -----------------------------------------------------------------------------------
def test_the_issue_layout_reads_and_round_trips(tmp_path):
    text = """
workcell:
  frame: camera
  up: [0, -1, 0]
  zones:
    - {name: station 1, kind: station, polygon: [[-0.6, -0.5], [0.6, -0.5], [0.6, 0.8], [-0.6, 0.8]]}
    - {name: cobot, kind: robot, polygon: [[1, 1], [2, 1], [2, 2], [1, 2]], height: [0.0, 2.0]}
    - {name: aisle, kind: walkway, polygon: [[-3, -3], [3, -3], [3, 3]]}
"""
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    cell = Workcell.from_yaml(path)
    assert [z.name for z in cell.zones] == ["station 1", "cobot", "aisle"]
    assert cell.frame == "camera" and cell.up.tolist() == [0.0, -1.0, 0.0]
    assert cell.zones[1].height == (0.0, 2.0) and cell.robots == (1,)
    assert cell.zones[0].area_m2 == pytest.approx(1.2 * 1.3)
    again = Workcell.from_dict(cell.to_dict())
    assert again.to_dict() == cell.to_dict()
    assert Workcell.from_yaml(text).to_dict() == cell.to_dict()  # text as well as a path


@pytest.mark.parametrize(
    ("zones", "key", "says"),
    [
        ("[{name: a, kind: station, polygon: [[0, 0], [1, 0]]}]", "workcell.zones[0].polygon", "at least 3"),
        (
            "[{name: a, kind: station, polygon: [[0, 0], [2, 2], [2, 0], [0, 1]]}]",
            "workcell.zones[0].polygon",
            "not simple",
        ),
        ("[{name: a, kind: station, polygon: [[0, 0], [1, 0], [2, 0]]}]", "workcell.zones[0].polygon", "no area"),
        ("[{name: a, kind: station, polygon: [[0, 0], [1, .nan], [0, 1]]}]", "workcell.zones[0].polygon[1]", "finite"),
        ("[{name: a, kind: station, polygon: [[0, 0], [1, 0], [0, x]]}]", "workcell.zones[0].polygon[2]", "numbers"),
        (f"[{{name: a, kind: lab, polygon: {TRI}}}]", "workcell.zones[0].kind", "unknown zone kind"),
        (
            f"[{{name: a, kind: robot, polygon: {TRI}, height: [2, 1]}}]",
            "workcell.zones[0].height",
            "low < high",
        ),
        ("[{name: a, kind: station}]", "workcell.zones[0].polygon", "missing"),
        (
            f"[{{name: a, kind: station, polygon: {TRI}, colour: red}}]",
            "workcell.zones[0].colour",
            "unknown key",
        ),
        ("[]", "workcell.zones", "at least one"),
        (
            f"[{{name: a, kind: station, polygon: {TRI}}}, {{name: a, kind: station, polygon: {TRI}}}]",
            "workcell.zones",
            "unique",
        ),
    ],
)
def test_every_mistake_names_its_key_path_and_file(tmp_path, zones, key, says):
    path = tmp_path / "cell.yaml"
    path.write_text(f"workcell:\n  frame: camera\n  zones: {zones}\n")
    with pytest.raises(hf.ConfigError) as err:
        Workcell.from_yaml(path)
    assert err.value.key == key and says in err.value.message and err.value.path == str(path)


def test_a_point_repeated_at_once_is_one_corner():
    """A closed ring and a corner written twice give the square itself (not 'edge 1 crosses edge 4',
    which the repeated corner's zero-length edge touching its neighbours gave)."""
    square = Zone("s", "station", SQUARE).polygon
    for outline in (
        [*SQUARE, SQUARE[0]],
        [SQUARE[0], *SQUARE],
        [SQUARE[0], SQUARE[1], SQUARE[1], SQUARE[2], SQUARE[3]],
        [*SQUARE, SQUARE[3], SQUARE[0], SQUARE[0]],
    ):
        np.testing.assert_array_equal(Zone("s", "station", outline).polygon, square)
    with pytest.raises(hf.ConfigError, match="at least 3 points, got 2"):
        Zone("s", "station", [[0, 0], [0, 0], [1, 1], [0, 0]])


def test_an_edge_too_short_to_square_is_a_point():
    """An edge of 1e-197 m (its squared length underflows to 0): distances are to its first point."""
    cell = Zone("r", "robot", [[1.0, 0.0], [1.0, 1e-197], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    d = polygon_distance(np.array([[3.0, 0.0], [0.0, 0.0]]), cell.polygon)
    np.testing.assert_allclose(d, [2.0, -math.sqrt(0.5)])


def test_an_empty_series_has_no_frames_and_no_visits():
    occ = occupancy(np.zeros((0, 23, 3)), np.zeros(0), _cell(Zone("s", "station", SQUARE)), system="xsens")
    assert occ.zone.shape == (0,) and occ.visits == [] and occ.intrusions == [] and occ.time_in(0) == 0.0


def test_a_zero_vertical_and_unknown_keys_are_refused():
    with pytest.raises(hf.ConfigError, match="non-zero") as err:
        Workcell.from_dict({"up": [0, 0, 0], "zones": [{"name": "a", "kind": "station", "polygon": SQUARE}]})
    assert err.value.key == "workcell.up"
    with pytest.raises(hf.ConfigError) as err:
        Workcell.from_dict({"zone": []})
    assert err.value.key == "workcell.zone"


# --- geometry -----------------------------------------------------------------------------------
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_the_floor_basis_is_orthonormal_and_right_handed(x, y, z):
    if math.hypot(x, y, z) < 1e-3:
        return
    B = floor_basis([x, y, z])
    np.testing.assert_allclose(B @ B.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(B) == pytest.approx(1.0)
    np.testing.assert_allclose(B[2], np.array([x, y, z]) / math.hypot(x, y, z), atol=1e-12)


def test_the_camera_frame_floor_is_x_and_z():
    np.testing.assert_allclose(floor_basis([0, -1, 0]), [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-15)
    np.testing.assert_allclose(floor_basis([0, 0, 1]), np.eye(3), atol=1e-15)


def test_distances_to_a_square_and_its_prism():
    sq = np.array(SQUARE)
    pts = np.array([[0.5, 0.5], [2.0, 0.5], [2.0, 2.0], [0.1, 0.5], [np.nan, 0.0]])
    d = polygon_distance(pts, sq)
    np.testing.assert_allclose(d[:4], [-0.5, 1.0, math.sqrt(2), -0.1])
    assert np.isnan(d[4])
    assert in_polygon(pts, sq).tolist() == [True, False, False, True, False]
    zone = Zone("cell", "robot", sq, height=(0.0, 2.0))
    h = np.array([1.0, 1.0, 3.0, 1.9, 1.0])
    np.testing.assert_allclose(prism_distance(pts, h, zone)[:4], [-0.5, 1.0, math.sqrt(3), -0.1])
    # above the prism, over its inside: the vertical distance
    assert prism_distance(np.array([[0.5, 0.5]]), np.array([2.5]), zone)[0] == pytest.approx(0.5)


# --- occupancy ----------------------------------------------------------------------------------
track_points = st.lists(st.tuples(st.floats(0.05, 0.95), st.floats(0.05, 0.95)), min_size=2, max_size=60)


@given(track_points)
def test_a_track_that_stays_inside_a_zone_has_one_visit(pts):
    P, t = _series(pts)
    occ = occupancy(P, t, _cell(Zone("bench", "station", SQUARE)), system="xsens")
    assert len(occ.visits) == 1 and occ.visits[0].zone == 0
    assert occ.visits[0].start_s == t[0] and occ.visits[0].duration_s == pytest.approx(len(t) / 10.0)
    assert (occ.zone == 0).all()


@given(
    st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=2, max_size=80),
    st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
    st.floats(0, 2 * math.pi),
)
def test_moving_the_track_and_the_zones_together_changes_nothing(pts, shift, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    R2 = np.array([[c, -s], [s, c]])

    def moved(xy):
        return (np.asarray(xy) @ R2.T + shift).tolist()

    zones = [
        Zone("a", "station", [[-1, -1], [0.5, -1], [0.5, 0.5], [-1, 0.5]]),
        Zone("robot", "robot", [[0.6, 0.6], [2, 0.6], [2, 2], [0.6, 2]], height=(0.0, 2.0)),
    ]
    moved_zones = [Zone(z.name, z.kind, moved(z.polygon), z.height) for z in zones]
    P, t = _series(pts, hand_xy=np.asarray(pts) + 0.4)
    Q = P.copy()
    Q[..., :2] = P[..., :2] @ R2.T + shift
    a = occupancy(P, t, _cell(*zones), system="xsens")
    b = occupancy(Q, t, _cell(*moved_zones), system="xsens")
    near_edge = np.min(np.abs([polygon_distance(P[:, PELVIS, :2], z.polygon) for z in zones]), axis=0) < 1e-9
    assert (a.raw_zone == b.raw_zone)[~near_edge].all()
    if not near_edge.any():
        assert a.zone.tolist() == b.zone.tolist()
        assert [(v.zone, v.start_s, v.end_s) for v in a.visits] == [(v.zone, v.start_s, v.end_s) for v in b.visits]
        np.testing.assert_allclose([v.walked_m for v in a.visits], [v.walked_m for v in b.visits], atol=1e-9)
    # a hand on the robot zone's boundary is in or out by the rounding of the move (the hand at
    # (1.4, 0.6) on the edge y = 0.6 turned by 1 rad was, once, an intrusion on one side only)
    touching = np.nanmin(np.abs(a.robot_distance_m)) < 1e-9
    if not near_edge.any() and not touching:
        assert [x.start_s for x in a.intrusions] == [x.start_s for x in b.intrusions]
    np.testing.assert_allclose(a.robot_distance_m, b.robot_distance_m, atol=1e-9)


def test_hysteresis_holds_the_zone_through_short_excursions_and_gaps():
    xy = np.full((100, 2), 0.5)  # 10 s inside at 10 Hz
    xy[30:33] = [2.0, 0.5]  # 0.3 s outside: held
    xy[50:53] = np.nan  # 0.3 s without a pelvis: held
    xy[70:] = [3.0, 3.0]  # 3 s outside: left, dated at its first frame
    P, t = _series(xy)
    P[50:53, PELVIS] = np.nan
    occ = occupancy(P, t, _cell(Zone("bench", "station", SQUARE)), system="xsens", dwell_s=0.5)
    assert occ.raw_zone[30] == ZONE_NONE and occ.raw_zone[50] == ZONE_UNKNOWN
    assert (occ.zone[:70] == 0).all() and (occ.zone[70:] == ZONE_NONE).all()
    assert len(occ.visits) == 1 and occ.visits[0].end_s == pytest.approx(7.0)
    assert occ.time_in("bench") == pytest.approx(7.0) and occ.time_in(-1) == pytest.approx(3.0)
    # without hysteresis every excursion is its own change
    raw = occupancy(P, t, _cell(Zone("bench", "station", SQUARE)), system="xsens", dwell_s=0)
    assert len(raw.visits) == 3


def test_overlapping_zones_go_to_the_first_listed_and_walks_skip_the_aisle():
    a = Zone("s1", "station", SQUARE)
    b = Zone("s2", "station", [[3, 0], [4, 0], [4, 1], [3, 1]])
    aisle = Zone("aisle", "walkway", [[-1, -1], [5, -1], [5, 2], [-1, 2]])
    xy = np.r_[np.full((20, 2), 0.5), np.c_[np.linspace(0.5, 3.5, 30), np.full(30, 0.5)], np.full((20, 2), [3.5, 0.5])]
    P, t = _series(xy)
    occ = occupancy(P, t, _cell(a, b, aisle), system="xsens")
    assert [occ.names[v.zone] for v in occ.visits] == ["s1", "aisle", "s2"]
    s2 = occ.visits[2]
    # s1's last frame to s2's first: the walk through the aisle
    first = int(np.searchsorted(t, s2.start_s))
    last = int(np.searchsorted(t, occ.visits[0].end_s)) - 1
    assert s2.walked_m == pytest.approx(xy[first, 0] - xy[last, 0])
    assert math.isnan(occ.visits[0].walked_m)


def test_an_intrusion_shorter_than_a_frame_is_still_reported():
    robot = Zone("cobot", "robot", [[2, 0], [3, 0], [3, 1], [2, 1]], height=(0.0, 2.0))
    xy = np.full((30, 2), 0.5)
    hand = np.full((30, 2), 0.7)
    hand[12] = [2.1, 0.5]  # one frame, 0.1 m inside
    P, t = _series(xy, hand_xy=hand)
    occ = occupancy(P, t, _cell(Zone("s", "station", SQUARE), robot), system="xsens")
    assert len(occ.intrusions) == 1
    x = occ.intrusions[0]
    assert x.zone == 1 and x.start_s == t[12] and x.end_s == pytest.approx(t[13])
    assert x.min_distance_m == pytest.approx(-0.1)
    assert occ.robot_distance_m.shape == (30, 1)
    assert occ.robot_distance_m[12, 0] == pytest.approx(-0.1) and occ.robot_distance_m[0, 0] == pytest.approx(1.3)
    # the same hand above the prism is no intrusion
    P2, _ = _series(xy, hand_xy=hand, hands_z=2.5)
    assert not occupancy(P2, t, _cell(robot), system="xsens").intrusions


def test_the_floor_comes_from_the_feet_when_not_given():
    P, t = _series(np.full((20, 2), 0.5))
    P += [0, 0, 5.0]  # everything 5 m up: the floor moves with the feet
    P[:, [17, 18, 21, 22], 2] = 5.0  # feet and toes on the floor
    robot = Zone("cobot", "robot", SQUARE, height=(0.0, 2.0))
    occ = occupancy(P, t, Workcell((robot,), up=(0, 0, 1)), system="xsens")
    assert occ.floor == pytest.approx(5.0) and len(occ.intrusions) == 1


def test_kinect_skeletons_in_the_camera_frame():
    cell = Workcell((Zone("bench", "station", [[-0.5, 1.5], [0.5, 1.5], [0.5, 2.5], [-0.5, 2.5]]),), up=(0, -1, 0))
    P = np.full((5, 32, 3), np.nan)
    P[:, 0] = [0.0, 0.3, 2.0]  # pelvis 2 m in front of the camera, below its centre (y down)
    P[:, [8, 15, 26]] = [0.0, -0.2, 2.0]
    occ = occupancy(P, np.arange(5.0), cell, system="kinect")
    assert (occ.zone == 0).all()


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        ({"positions": np.zeros((3, 23))}, "shape"),
        ({"stamps": [0.0, 2.0, 1.0]}, "non-decreasing"),
        ({"stamps": [0.0, np.nan, 1.0]}, "finite"),
        ({"stamps": [0.0, 1.0]}, "match"),
        ({"system": "vicon"}, "Unknown joint system"),
        ({"ids": np.arange(2, 25)}, "Pelvis"),
        ({"dwell_s": -1}, "dwell_s"),
        ({"positions": np.full((3, 23, 3), np.inf)}, "infinity"),
        ({"positions": np.full((3, 23, 3), 1e200)}, "beyond"),
    ],
)
def test_bad_input_is_named(kwargs, says):
    args = {"positions": np.zeros((3, 23, 3)), "stamps": [0.0, 1.0, 2.0], "system": "xsens"}
    args.update(kwargs)
    with pytest.raises(hf.InputError, match=says):
        occupancy(args.pop("positions"), args.pop("stamps"), _cell(Zone("s", "station", SQUARE)), **args)


def test_the_vertical_must_be_known():
    P, t = _series(np.full((3, 2), 0.5))
    with pytest.raises(hf.ConfigError, match="vertical"):
        occupancy(P, t, Workcell((Zone("s", "station", SQUARE),)), system="xsens")
    assert occupancy(P, t, Workcell((Zone("s", "station", SQUARE),)), system="xsens", up=(0, 0, 1)).zone[0] == 0


# --- per zone -----------------------------------------------------------------------------------
def test_per_zone_weights_frames_by_time_and_windows_by_overlap():
    a, b = Zone("a", "station", SQUARE), Zone("b", "station", [[3, 0], [4, 0], [4, 1], [3, 1]])
    xy = np.r_[np.full((600, 2), 0.5), np.full((600, 2), [3.5, 0.5])]  # 60 s in a, then 60 s in b (10 Hz)
    P, t = _series(xy)
    occ = occupancy(P, t, _cell(a, b), system="xsens")
    angles = hf.ergonomics.joint_angles(P, "xsens")
    rula = hf.ergonomics.rula(angles, stamps=t)
    reba = hf.ergonomics.reba(angles, stamps=t)
    level = np.where(np.arange(1200) < 300, 4, 1)  # the first half of the time in a: level 4
    rula = dataclasses.replace(rula, action_level=level, grand=np.where(level == 4, 7, 1))
    hrv = {"stamp": np.array([60.0, 120.0]), "heart_rate_bpm": np.array([70.0, 90.0]), "rmssd_ms": [40.0, 20.0]}
    eda = {"stamp": np.array([90.0]), "scr_rate_per_min": np.array([3.0])}  # half in a, half in b
    table = per_zone(occ, ergonomics=PostureSeries(t, angles, rula, reba), hrv=hrv, eda=eda)
    assert table["zone"].tolist() == ["a", "b", "outside"]
    np.testing.assert_allclose(table["time_s"], [60.0, 60.0, 0.0])
    assert table["visits"].tolist() == [1, 1, 0]
    np.testing.assert_allclose(table["rula_high_share"][:2], [0.5, 0.0])
    np.testing.assert_allclose(table["heart_rate_bpm"][:2], [70.0, 90.0])
    np.testing.assert_allclose(table["rmssd_ms"][:2], [40.0, 20.0])
    np.testing.assert_allclose(table["scr_rate_per_min"][:2], [3.0, 3.0])
    assert math.isnan(table["heart_rate_bpm"][2])


def test_per_zone_refuses_what_it_cannot_read():
    P, t = _series(np.full((3, 2), 0.5))
    occ = occupancy(P, t, _cell(Zone("s", "station", SQUARE)), system="xsens")
    with pytest.raises(hf.InputError, match="ergonomics"):
        per_zone(occ, ergonomics=object())
    with pytest.raises(hf.InputError, match="hrv"):
        per_zone(occ, hrv={"stamp": [1.0]})
    with pytest.raises(hf.InputError, match="Occupancy"):
        per_zone("occupancy")


# --- live -----------------------------------------------------------------------------------------
@given(
    st.tuples(st.integers(0, 2), st.integers(6, 12)),
    st.lists(st.tuples(st.integers(0, 2), st.integers(1, 12)), max_size=25),
)
def test_the_live_tracker_confirms_the_same_visits_dwell_later(first, rest):
    """Runs of frames (10 Hz) in zone a, zone b or outside, the first long enough to be confirmed:
    the tracker confirms the visits the offline rule finds, in the same order, each at most dwell_s
    after it began (offline dates a change at the run's first frame, live when it has lasted)."""
    runs = [first, *rest]
    where = {0: [0.5, 0.5], 1: [3.5, 0.5], 2: [2.0, 3.0]}
    xy = np.concatenate([np.tile(where[k], (n, 1)) for k, n in runs])
    P, t = _series(xy)
    cell = _cell(Zone("a", "station", SQUARE), Zone("b", "station", [[3, 0], [4, 0], [4, 1], [3, 1]]))
    offline = occupancy(P, t, cell, system="xsens", dwell_s=0.45)  # between frame multiples: no ties
    tracker = ZoneTracker(cell, dwell_s=0.45)
    states = [tracker.push(P[k], t[k]) for k in range(len(t))]
    live = np.array([s.zone for s in states])
    changes = [k for k in range(len(t)) if live[k] != (live[k - 1] if k else ZONE_UNKNOWN)]
    live_zones = [int(live[k]) for k in changes]
    off_starts = np.flatnonzero(np.r_[True, offline.zone[1:] != offline.zone[:-1]])
    assert live_zones == [int(offline.zone[k]) for k in off_starts]
    for k_live, k_off in zip(changes, off_starts):
        assert 0 <= t[k_live] - t[k_off] <= 0.45


def test_the_live_tracker_reports_an_intrusion_on_its_first_frame():
    robot = Zone("cobot", "robot", [[2, 0], [3, 0], [3, 1], [2, 1]], height=(0.0, 2.0))
    hand = np.full((20, 2), 0.7)
    hand[8:11] = [2.2, 0.5]
    P, t = _series(np.full((20, 2), 0.5), hand_xy=hand)
    tracker = ZoneTracker(_cell(Zone("s", "station", SQUARE), robot))
    states = [tracker.push(P[k], t[k]) for k in range(20)]
    assert [k for k, s in enumerate(states) if s.entered] == [8]
    assert [k for k, s in enumerate(states) if s.inside] == [8, 9, 10]
    tracker2 = ZoneTracker(_cell(Zone("s", "station", SQUARE), robot))
    tracker2.push(P[0], t[0])
    assert tracker2.robot_distance_m() == pytest.approx(1.3)
    tracker2.push(P[8], t[8])
    assert tracker2.robot_distance_m() == pytest.approx(-0.2)
    assert states[-1].zone == 0 and states[-1].dwell_s == pytest.approx(1.9)


def test_the_live_tracker_refuses_bad_frames():
    tracker = ZoneTracker(_cell(Zone("s", "station", SQUARE)))
    with pytest.raises(hf.InputError, match="shape"):
        tracker.push(np.zeros((22, 3)), 0.0)
    tracker.push(np.zeros((23, 3)), 1.0)
    with pytest.raises(hf.InputError, match="non-decreasing"):
        tracker.push(np.zeros((23, 3)), 0.5)


# --- bounded behaviour on any input --------------------------------------------------------------
@settings(**sweep_settings(150))
@given(data=st.data())
def test_the_workcell_functions_raise_only_their_own_errors(data):
    """Any zones (degenerate, crossing, huge, a kind or a height that is not one), any positions (NaN,
    infinities, 1e300, wrong shapes), any stamps, verticals, dwell times and window results: a
    result or an hdtfusion error, never a foreign exception."""
    from hypothesis.extra.numpy import arrays

    coord = st.one_of(
        st.floats(-5, 5, allow_nan=False), st.sampled_from([0.0, 1e300, -1e300, np.nan, np.inf, 10**400, 1 + 1j])
    )
    point = st.lists(coord, min_size=2, max_size=2) | st.sampled_from([[0.0], "xy", [0.0, 0.0, 0.0]])
    # a star-shaped outline about a centre (simple, with area), or points of any kind
    star = st.builds(
        lambda c, r, angles: [[c[0] + r * math.cos(a), c[1] + r * math.sin(a)] for a in sorted(set(angles))],
        st.tuples(st.floats(-1, 4), st.floats(-1, 2)),
        st.floats(0.2, 2.0),
        st.lists(st.floats(0, 2 * math.pi - 0.01), min_size=3, max_size=8),
    )
    kinds = ["station", "robot", "restricted", "walkway"]
    height = st.sampled_from([[0.0, 2.0], [0.5, 1.5], [1.0, 0.5], [0.0], [np.nan, 1.0], "tall", None])
    good = st.fixed_dictionaries(
        {"name": st.sampled_from(["a", "b", "c", "d"]), "kind": st.sampled_from(kinds), "polygon": star},
        optional={"height": st.sampled_from([[0.0, 2.0], [0.5, 1.5], None])},
    )
    anything = st.fixed_dictionaries(
        {
            "name": st.sampled_from(["a", "b", "", 3]),
            "kind": st.sampled_from([*kinds, "kitchen"]),
            "polygon": star | st.lists(point, min_size=0, max_size=7) | st.just(SQUARE),
        },
        optional={"height": height},
    )
    raw = {
        "zones": st.lists(good, min_size=1, max_size=4, unique_by=lambda z: z["name"])
        | st.lists(anything, min_size=0, max_size=4),
        "up": st.sampled_from([[0, 0, 1]] * 3 + [[0, -1, 0], [0, 0, 0], [1, 2], [np.inf, 0, 1], None]),
        "floor": st.sampled_from([0.0] * 3 + [None, np.nan, "low", 1e300]),
    }
    try:
        cell = Workcell.from_dict(data.draw(st.fixed_dictionaries(raw)))
        event("workcell: drawn")
    except hf.HdtfusionError:
        event("workcell: refused, a valid one instead")
        cell = _cell(Zone("s", "station", SQUARE), Zone("r", "robot", [[2, 0], [3, 0], [3, 1]], (0.0, 2.0)))
    system = data.draw(
        st.sampled_from(["xsens", "kinect", "other"] if data.draw(st.integers(0, 9)) == 3 else ["xsens"])
    )
    n_j = {"xsens": 23, "kinect": 32, "other": 5}[system]
    T = data.draw(st.integers(0, 60))
    # a body that walks about the zones (the pelvis a track on the floor, the joints around it),
    # with joints missing, now and then a value no skeleton has, or a shape that is not a series
    track = data.draw(arrays(np.float64, (T, 2), elements=st.floats(-1, 4, allow_nan=False), fill=st.nothing()))
    around = data.draw(arrays(np.float64, (n_j, 3), elements=st.floats(-0.7, 0.7, allow_nan=False), fill=st.nothing()))
    P = np.c_[track, np.ones(T)][:, None, :] + around[None]
    P[data.draw(arrays(np.bool_, P.shape[:2]))] = np.nan
    if P.size and data.draw(st.integers(0, 5)) == 3:
        P.flat[data.draw(st.integers(0, P.size - 1))] = data.draw(st.sampled_from([np.inf, -np.inf, 1e300]))
    P = data.draw(st.sampled_from([P] * 5 + [P[0] if T else P, P[..., :2], np.concatenate([P, P[:, :1]], axis=1)]))
    base = np.arange(T) / 10.0
    stamps = data.draw(
        st.sampled_from(
            [base] * 4
            + [base[::-1], np.where(np.arange(T) == T // 2, np.nan, base), base + 1.7e9, base[: max(T - 1, 0)]]
        )
    )
    up = data.draw(st.sampled_from([None, None, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (np.nan, 0, 1), (1, 2)]))
    dwell = data.draw(st.sampled_from([0.0, 0.5, 0.5, 2.0, -1.0, np.nan, "1", 1e300]))
    ids = data.draw(st.sampled_from([None, None, None, list(range(n_j)), [1] * n_j, ["x"] * n_j]))
    try:
        occ = occupancy(P, stamps, cell, system=system, ids=ids, dwell_s=dwell, up=up)
    except hf.HdtfusionError as exc:
        occ = None
        event(f"occupancy: {type(exc).__name__}")
    else:
        event(f"occupancy: {min(len(occ.visits), 2)}+ visits, {min(len(occ.intrusions), 1)}+ intrusions")
    if occ is not None:
        occ.zone_at(data.draw(st.sampled_from([base, [np.nan], [], [1e300], [-5.0]])))
        for z in (0, -1, 99, "s", "nowhere"):
            try:
                occ.time_in(z)
            except hf.HdtfusionError:
                pass
        windows = st.sampled_from(
            [
                None,
                {"stamp": base, "heart_rate_bpm": base * 0 + 70, "rmssd_ms": base * 0 + 30, "scr_rate_per_min": base},
                {
                    "stamp": [np.nan, 1e300],
                    "heart_rate_bpm": [np.inf, 1],
                    "rmssd_ms": [1, 2],
                    "scr_rate_per_min": [1, 2],
                },
                {"stamp": [1.0]},
                [],
                "windows",
            ]
        )
        try:
            per_zone(
                occ,
                hrv=data.draw(windows),
                eda=data.draw(windows),
                window_s=data.draw(st.sampled_from([60.0, 0.0, np.nan])),
            )
        except hf.HdtfusionError:
            pass
    try:
        tracker = ZoneTracker(cell, system=system, dwell_s=dwell)
    except hf.HdtfusionError:
        return
    for k in range(min(T, 20)):
        try:
            tracker.push(P[k] if P.ndim == 3 else P, float(stamps[k]) if k < len(stamps) else np.nan, up=up)
        except hf.HdtfusionError:
            pass
        assert isinstance(tracker.robot_distance_m(), float)


def test_an_absurd_foot_or_zone_coordinate_is_refused_not_overflowed():
    """The floor is found from the feet: a foot at 1e200 m is an error naming its column (it
    overflowed to inf quietly); a zone's corner beyond ±1e100 m is a ConfigError."""
    robot = Zone("r", "robot", [[2, 2], [3, 2], [3, 3]], height=(0.0, 2.0))
    cell = _cell(Zone("s", "station", SQUARE), robot, floor=None)  # the floor from the feet
    P, t = _series(np.full((3, 2), 0.5))
    P[1, 21] = [0.0, 0.0, -1e200]  # Xsens MVN's LeftFoot (id 22)
    with pytest.raises(hf.InputError, match=r"beyond ±1e\+100 m in column 21"):
        occupancy(P, t, cell, system="xsens")
    with pytest.raises(hf.ConfigError, match="within"):
        Zone("far", "station", [[0, 0], [1e200, 0], [0, 1]])
    with pytest.raises(hf.ConfigError, match="within"):
        Zone("tall", "robot", SQUARE, height=(0.0, 1e200))


def _crossing_by_loops(P):
    """The first pair of non-adjacent edges that meet, by testing every pair in turn (exact rationals)."""
    from fractions import Fraction

    Q = [(Fraction(x), Fraction(y)) for x, y in P.tolist()]
    K = len(Q)

    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    def on(a, b, c):
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    for i in range(K):
        for j in range(i + 2, K):
            if i == 0 and j == K - 1:
                continue
            p, q, r, s = Q[i], Q[(i + 1) % K], Q[j], Q[(j + 1) % K]
            d = [orient(r, s, p), orient(r, s, q), orient(p, q, r), orient(p, q, s)]
            if (d[0] > 0) != (d[1] > 0) and (d[2] > 0) != (d[3] > 0) and all(d):
                return i, j
            if any(v == 0 and on(*e) for v, e in zip(d, [(r, s, p), (r, s, q), (p, q, r), (p, q, s)])):
                return i, j
    return None


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(-4, 4), st.integers(-4, 4)), min_size=3, max_size=14))
def test_the_simplicity_check_finds_the_pair_a_loop_over_every_pair_finds(points):
    """The crossing check tests only the pairs whose x ranges overlap, all at once: on small integer
    polygons (collinear and touching edges common) it names the same first pair as the loop over
    every pair it replaced, whose cost was quadratic in Python (2,000 corners: 40 s)."""
    from hdtfusion.workcell.zones import _first_crossing

    P = np.array(points, dtype=float)
    assert _first_crossing(P) == _crossing_by_loops(P)


def test_a_bow_tie_is_named_as_crossing_and_a_polygon_has_at_most_max_vertices():
    from hdtfusion.workcell.zones import MAX_VERTICES

    bow = {"zones": [{"name": "a", "kind": "station", "polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}]}
    with pytest.raises(hf.ConfigError, match="edge 0 crosses edge 2"):  # it was 'no area': the halves cancel
        Workcell.from_dict(bow)
    th = np.linspace(0, 2 * np.pi, MAX_VERTICES, endpoint=False)
    circle = np.c_[np.cos(th), np.sin(th)].tolist()
    assert len(Workcell.from_dict({"zones": [{"name": "c", "kind": "station", "polygon": circle}]}).zones[0].polygon)
    big = np.c_[np.cos(th), np.sin(th)].tolist() + [[0.0, 0.0]]
    with pytest.raises(hf.ConfigError, match=f"at most {MAX_VERTICES:,} points, got {MAX_VERTICES + 1:,}"):
        Workcell.from_dict({"zones": [{"name": "c", "kind": "station", "polygon": big}]})
