"""The simulator: deterministic, and its streams have the statistics its parameters say."""

import math

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion.app.sim import ScenarioConfig, simulate
from hdtfusion.app.sim.body import STATURE
from hdtfusion.app.sim.scenario import BEND_DEG


@pytest.fixture(scope="module")
def session():
    return simulate(ScenarioConfig(duration_s=700.0, seed=1))


def test_deterministic_for_a_seed(session):
    again = simulate(ScenarioConfig(duration_s=700.0, seed=1))
    np.testing.assert_array_equal(again.markerless_positions, session.markerless_positions)
    np.testing.assert_array_equal(again.inertial_positions, session.inertial_positions)
    other = simulate(ScenarioConfig(duration_s=700.0, seed=2))
    assert not np.allclose(other.inertial_positions[:100], session.inertial_positions[:100])


def test_rates_shapes_and_stamps(session):
    assert session.inertial_positions.shape == (42000, 23, 3)
    assert session.markerless_positions.shape == (21000, 32, 3)
    assert np.allclose(np.diff(session.inertial_stamps), 1 / 60, atol=1e-6)  # float Unix seconds: ~0.2 us steps
    assert np.allclose(np.diff(session.markerless_stamps), 1 / 30, atol=1e-6)
    assert session.inertial_stamps[0] == pytest.approx(ScenarioConfig().start_time)


def test_body_is_an_adult_of_about_1_75_m(session):
    assert STATURE == pytest.approx(1.75, abs=0.03)
    head = session.truth_inertial_world[:, 6, 2]
    standing = session.activity == 2
    assert np.median(head[standing]) == pytest.approx(1.63, abs=0.08)
    seated = session.activity == 4
    assert np.median(session.truth_inertial_world[seated, 0, 2]) < 0.65  # pelvis on the chair


def test_inertial_noise_and_drift_are_what_the_parameters_say(session):
    cfg = session.config
    R, t = session.T_world_inertial_rotation, session.T_world_inertial_translation
    world = np.einsum("kij,knj->kni", R, session.inertial_positions) + t[:, None, :]
    resid = world - session.truth_inertial_world
    assert resid.std() == pytest.approx(cfg.inertial_noise_m, rel=0.05)
    ts = session.inertial_stamps - session.inertial_stamps[0]
    rate = np.polyfit(ts, np.linalg.norm(t, axis=1), 1)[0] * 1e3
    assert rate == pytest.approx(cfg.drift_translation_mm_s, rel=0.25)
    yaw = np.abs(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    assert np.polyfit(ts, yaw, 1)[0] * 1e3 == pytest.approx(cfg.drift_yaw_mrad_s, rel=0.25)
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-6)  # starts aligned with world


def test_markerless_noise_bias_and_events(session):
    cfg = session.config
    T_cw = session.T_world_camera.inverse()
    M = session.markerless_positions.shape[0]
    truth_cam = T_cw.apply(session.truth_markerless_world.reshape(-1, 3)).reshape(M, 32, 3)
    clean = session.markerless_has_body & ~session.markerless_flipped & ~session.markerless_outlier
    visible = clean[:, None] & (session.markerless_confidences >= 2)
    err = (session.markerless_positions - truth_cam)[visible]
    assert err.std() == pytest.approx(cfg.markerless_noise_m, rel=0.05)
    # the joint-definition bias between the trackers: 1-3 cm per joint
    from hdtfusion.app.sim.body import KINECT_POINTS, XSENS_POINTS

    by_name = {v: k for k, v in XSENS_POINTS.items()}
    kin_pelvis = session.truth_markerless_world[:, 0]
    xs_pelvis_at_m = np.stack(
        [
            np.interp(
                session.markerless_stamps,
                session.inertial_stamps,
                session.truth_inertial_world[:, by_name[KINECT_POINTS[0]] - 1, a],
            )
            for a in range(3)
        ],
        -1,
    )
    bias = np.median(np.linalg.norm(kin_pelvis - xs_pelvis_at_m, axis=1))
    assert 0.008 <= bias <= 0.032
    # rates of the events
    assert 1 - session.markerless_has_body.mean() == pytest.approx(cfg.dropout_rate + cfg.outage_s / 700, abs=0.02)
    assert session.markerless_flipped.mean() > 0.002
    # occlusions: station 4 hides knees, ankles and feet; station 1 lowers the right side
    at4 = np.interp(session.markerless_stamps, session.inertial_stamps, session.activity) == 4
    assert np.isnan(session.markerless_positions[at4 & session.markerless_has_body][:, [19, 20, 23, 24]]).all()
    at1 = np.interp(session.markerless_stamps, session.inertial_stamps, session.activity) == 1
    conf1 = session.markerless_confidences[at1 & session.markerless_has_body & ~session.markerless_flipped]
    assert (conf1[:, [12, 13, 14]] == 1).all() and (conf1[:, [5, 6, 7]] >= 2).all()


def test_a_long_outage_exists():
    s = simulate(ScenarioConfig(duration_s=1400.0, seed=0))
    gaps = np.diff(s.markerless_stamps[s.markerless_has_body])
    assert gaps.max() >= s.config.outage_s - 1


def test_the_left_wrist_touches_the_tag(session):
    touching = session.activity == 5
    d = np.linalg.norm(session.truth_inertial_world[touching, 14] - session.tag_position, axis=1)
    assert d.min() < 1e-6
    assert (
        np.linalg.norm(session.truth_inertial_world[~touching, 14] - session.tag_position, axis=1) > 0.05
    ).mean() > 0.99


def test_skeleton_iterators(session):
    first = next(session.markerless_skeletons())
    assert isinstance(first, hf.Skeleton) and len(first) == 32 and first.confidences is not None
    assert sum(1 for _ in session.inertial_skeletons()) == session.inertial_stamps.size


@pytest.mark.parametrize(
    ("key", "value"), [("duration_s", 0), ("dropout_rate", 0.9), ("seed", -1), ("outage_s", math.nan)]
)
def test_bad_scenario(key, value):
    with pytest.raises(hf.ConfigError, match=key):
        ScenarioConfig(**{key: value})


def test_the_stations_ask_for_the_postures_ergonomics_is_about(session):
    """Station 1 bends to a low bin, station 2 reaches above the shoulder, station 3 holds a twist;
    the truth's angles (hdtfusion.ergonomics) show each where, and only where, it is asked for."""
    from hdtfusion import ergonomics as E

    a = E.joint_angles(session.truth_inertial_world, "xsens")
    act = session.activity
    # each bend reaches its own depth within BEND_DEG: the peaks of the bends (over 45 degrees)
    bend = (act == 1) & (a.trunk_flexion > 45.0)
    edges = np.flatnonzero(np.diff(np.r_[0, bend.astype(np.int8), 0]))
    peaks = np.array([np.nanmax(a.trunk_flexion[i:j]) for i, j in zip(edges[::2], edges[1::2])])
    assert peaks.size >= 3
    assert np.all((peaks > BEND_DEG[0] - 1.0) & (peaks < BEND_DEG[1] + 1.0)), peaks
    assert np.ptp(peaks) > 10.0  # not one depth
    assert np.nanmax(a.trunk_flexion[act != 1]) < 45.0
    assert np.nanmax(a.upper_arm_flexion_right[act == 2]) > 90.0
    assert np.nanmax(a.trunk_twist[act == 3]) == pytest.approx(30.0, abs=1.0)
    assert np.nanmax(np.abs(a.trunk_twist[act != 3])) < 1.0
    assert np.nanmin(a.knee_flexion_left[act == 4]) > 80.0  # seated
    # the head: tilted back to look up at the station-2 reach, looking down at the work elsewhere
    assert np.nanmin(a.neck_flexion[act == 2]) == pytest.approx(-15.0, abs=1.0)
    work = np.isin(act, (1, 3, 4))
    assert 8.0 < np.nanmedian(a.neck_flexion[work]) < 25.0 and np.nanmin(a.neck_flexion[work]) > -1.0


def test_the_simulated_operators_keep_apart_and_have_their_own_streams():
    s = simulate(ScenarioConfig(duration_s=700.0, seed=2, operators=2))
    (co,) = s.co_workers
    gap = np.linalg.norm(s.truth_inertial_world[:, 0, :2] - co.truth_inertial_world[:, 0, :2], axis=1)
    assert gap.min() > 0.5  # the way back runs along the front of the line, clear of those at work
    np.testing.assert_array_equal(s.inertial_stamps, co.inertial_stamps)
    assert not np.allclose(s.T_world_inertial_translation[-1], co.T_world_inertial_translation[-1])
    assert not np.array_equal(s.physiology.rr_s[:20], co.physiology.rr_s[:20])
    # half a cycle apart: while one works at station 1, the other is at another station
    at1 = s.activity == 1
    assert np.mean(co.activity[at1] == 1) < 0.05
    # either operator's view of the cell holds the same rows, the labels as each sees them
    mine, theirs = s.reference_rows(), s.operator(1).reference_rows()
    np.testing.assert_array_equal(mine.positions, theirs.positions)
    assert set(mine.who[theirs.who == 0].tolist()) == {-1} and set(theirs.who[mine.who == 0].tolist()) == {-1}
    ids = np.r_[s.markerless_body_ids[s.markerless_has_body], co.markerless_body_ids[co.markerless_has_body]]
    assert ids.min() > 0 and not set(s.markerless_body_ids[s.markerless_has_body]) & set(
        co.markerless_body_ids[co.markerless_has_body]
    )  # a new id for every appearance of anyone


@pytest.mark.parametrize(
    "changes, key",
    [({"operators": 4}, "operators"), ({"operators": 2, "cameras": 2}, "cameras"), ({"worker": 1}, "worker")],
)
def test_bad_cell_scenarios(changes, key):
    with pytest.raises(hf.ConfigError, match=key):
        ScenarioConfig(**changes)
