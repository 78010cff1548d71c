"""Ergonomics: joint angles of known postures, invariance, the published tables, RULA and REBA of
postures scored by hand, posture zones, time in levels."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion import ergonomics as E
from hdtfusion.ergonomics import _common
from hdtfusion.ergonomics import _tables as T

from .helpers import sweep_settings

# MVN segment ids (1-based) -> row
PELVIS, NECK, HEAD = 0, 5, 6
R_SH, R_EL, R_WR, L_SH, L_EL, L_WR = 8, 9, 10, 12, 13, 14
R_HIP, R_KNEE, R_ANK, L_HIP, L_KNEE, L_ANK = 15, 16, 17, 19, 20, 21


def _rot(axis, deg):
    a = np.radians(deg) / 2
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return hf.Transform.from_quaternion([*(np.sin(a) * axis), np.cos(a)]).rotation


def standing() -> np.ndarray:
    """An MVN skeleton standing upright at the origin, facing +x, z up, arms hanging straight."""
    p = np.full((23, 3), np.nan)
    p[PELVIS], p[NECK], p[HEAD] = [0, 0, 1.0], [0, 0, 1.5], [0, 0, 1.65]
    for side, y in ((0, 0.2), (1, -0.2)):
        sh, el, wr = (L_SH, L_EL, L_WR) if side == 0 else (R_SH, R_EL, R_WR)
        p[sh], p[el], p[wr] = [0, y, 1.45], [0, y, 1.15], [0, y, 0.9]
    for side, y in ((0, 0.1), (1, -0.1)):
        hip, knee, ank = (L_HIP, L_KNEE, L_ANK) if side == 0 else (R_HIP, R_KNEE, R_ANK)
        p[hip], p[knee], p[ank] = [0, y, 1.0], [0, y, 0.55], [0, y, 0.1]
    return p


def posture(trunk=0.0, neck=0.0, arm=0.0, abduct=0.0, elbow=0.0, knee=0.0, twist=0.0):
    """Standing, then: the upper body bent forward by ``trunk`` degrees about the pelvis and turned
    by ``twist`` about the trunk axis; the head bent by ``neck``; both upper arms raised forward by
    ``arm`` (or sideways by ``abduct``), the forearms bent by ``elbow``; both knees bent by ``knee``."""
    p = standing()
    pel = p[PELVIS].copy()
    arms = [(L_SH, L_EL, L_WR, 1.0), (R_SH, R_EL, R_WR, -1.0)]
    for sh, el, wr, side in arms:
        R = _rot([0, 1, 0], -arm) if arm else _rot([1, 0, 0], side * abduct)  # forward: about -y; out: about x
        p[el] = p[sh] + R @ (p[el] - p[sh])
        p[wr] = p[sh] + R @ (p[wr] - p[sh])
        upper = p[el] - p[sh]
        bend_axis = np.cross(upper, [0, 1, 0]) if np.linalg.norm(np.cross(upper, [0, 1, 0])) > 1e-9 else [1, 0, 0]
        Rb = _rot(np.cross(bend_axis, upper), elbow) if elbow else np.eye(3)
        fore = Rb @ (p[wr] - p[el])
        if elbow and np.dot(fore, [1, 0, 0]) < 0 and not abduct:  # bend the forearm forward and up
            fore = _rot(np.cross(bend_axis, upper), -elbow) @ (p[wr] - p[el])
        p[wr] = p[el] + fore
    head = p[HEAD] - p[NECK]
    p[HEAD] = p[NECK] + _rot([0, 1, 0], neck) @ head if neck else p[HEAD]
    upper = [NECK, HEAD, L_SH, L_EL, L_WR, R_SH, R_EL, R_WR]
    Rt = _rot([0, 0, 1], twist) if twist else np.eye(3)
    p[upper] = (p[upper] - pel) @ Rt.T + pel
    Rf = _rot([0, 1, 0], trunk) if trunk else np.eye(3)  # forward: z turns toward +x
    p[upper] = (p[upper] - pel) @ Rf.T + pel
    for kn, an in ((L_KNEE, L_ANK), (R_KNEE, R_ANK)):
        Rk = _rot([0, 1, 0], knee) if knee else np.eye(3)  # the shank swings back
        p[an] = p[kn] + Rk @ (p[an] - p[kn])
    return p


def test_an_upright_person_has_zero_angles_but_the_elbow_and_knee_straight():
    a = E.joint_angles(standing(), "xsens")
    for name in ("trunk_flexion", "trunk_lateral_bend", "trunk_twist", "neck_flexion", "neck_lateral_bend"):
        assert getattr(a, name)[0] == pytest.approx(0.0, abs=1e-9), name
    assert a.upper_arm_flexion_left[0] == pytest.approx(0.0, abs=1e-9)
    assert a.upper_arm_abduction_right[0] == pytest.approx(0.0, abs=1e-9)
    assert a.elbow_flexion_left[0] == pytest.approx(0.0, abs=1e-9) and a.knee_flexion_right[0] == pytest.approx(0.0)
    assert np.isnan(a.neck_twist[0]) and np.isnan(a.wrist_flexion_left[0])  # MVN positions cannot give them


@pytest.mark.parametrize("deg", [-15.0, 10.0, 45.0, 80.0])
def test_known_postures_give_their_angles(deg):
    a = E.joint_angles(posture(trunk=deg), "xsens")
    assert a.trunk_flexion[0] == pytest.approx(deg, abs=1e-9)
    assert a.neck_flexion[0] == pytest.approx(0.0, abs=1e-9)  # the head follows the trunk
    assert a.upper_arm_flexion_left[0] == pytest.approx(0.0, abs=1e-9)  # measured in the trunk's frame
    a = E.joint_angles(posture(neck=deg), "xsens")
    assert a.neck_flexion[0] == pytest.approx(deg, abs=1e-9)
    a = E.joint_angles(posture(arm=abs(deg)), "xsens")
    assert a.upper_arm_flexion_left[0] == pytest.approx(abs(deg), abs=1e-9)
    assert a.upper_arm_flexion_right[0] == pytest.approx(abs(deg), abs=1e-9)
    a = E.joint_angles(posture(abduct=abs(deg)), "xsens")
    assert a.upper_arm_abduction_left[0] == pytest.approx(abs(deg), abs=1e-9)
    assert a.upper_arm_abduction_right[0] == pytest.approx(abs(deg), abs=1e-9)
    a = E.joint_angles(posture(knee=abs(deg)), "xsens")
    assert a.knee_flexion_left[0] == pytest.approx(abs(deg), abs=1e-9)
    a = E.joint_angles(posture(twist=deg), "xsens")
    assert a.trunk_twist[0] == pytest.approx(deg, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(-180, 180), st.floats(-5, 5), st.floats(-5, 5), st.floats(0, 70), st.floats(0, 80))
def test_angles_do_not_depend_on_where_the_person_stands_and_faces(heading, x, y, trunk, arm):
    p = posture(trunk=trunk, arm=arm, twist=7.0, neck=12.0)
    moved = p @ _rot([0, 0, 1], heading).T + [x, y, 0.0]
    a, b = E.joint_angles(p, "xsens").as_dict(), E.joint_angles(moved, "xsens").as_dict()
    for name in a:
        np.testing.assert_allclose(b[name], a[name], atol=1e-7, err_msg=name)


def test_a_camera_frame_with_y_down_gives_the_same_angles():
    p = posture(trunk=30.0, arm=50.0)
    cam = p @ _rot([1, 0, 0], 90.0).T  # z up becomes -y
    a = E.joint_angles(p, "xsens").as_dict()
    b = E.joint_angles(cam, "xsens", up=(0.0, -1.0, 0.0)).as_dict()
    for name in a:
        np.testing.assert_allclose(b[name], a[name], atol=1e-9, err_msg=name)


def test_bad_input_is_refused():
    with pytest.raises(hf.InputError, match="system"):
        E.joint_angles(standing(), "mocap")
    with pytest.raises(hf.InputError, match="shape"):
        E.joint_angles(np.zeros((23, 2)), "xsens")
    with pytest.raises(hf.InputError, match="joint ids"):
        E.joint_angles(standing(), "xsens", ids=[1, 2])
    with pytest.raises(hf.InputError, match="up"):
        E.joint_angles(standing(), "xsens", up=(0, 0, 0))
    with pytest.raises(hf.InputError, match="up"):
        E.joint_angles(standing(), "xsens", up=(0, 1))
    inf = standing()
    inf[PELVIS, 0] = np.inf
    for frames in (inf, np.stack([inf, inf])):  # one frame and a series
        with pytest.raises(hf.InputError, match="inf"):
            E.joint_angles(frames, "xsens")
    far = standing()
    far[PELVIS, 0] = 1e200  # its cross products overflowed to inf
    with pytest.raises(hf.InputError, match="beyond"):
        E.joint_angles(far, "xsens")
    a = E.joint_angles(standing(), "xsens")
    with pytest.raises(hf.InputError, match="muscle_use"):
        E.rula(a, muscle_use=2)
    with pytest.raises(hf.InputError, match="wrist"):
        E.rula(a, wrist=np.inf)
    with pytest.raises(hf.InputError, match="activity"):
        E.reba(a, activity=[1, 2])  # one frame, two values
    fields = a.as_dict()
    fields["neck_flexion"] = np.zeros(3)  # one field of another length
    for score in (E.rula, E.reba, E.posture_zones):
        with pytest.raises(hf.InputError, match="neck_flexion"):
            score(E.JointAngles(**fields))


def test_coincident_joints_give_undefined_angles_not_arbitrary_ones():
    """A zero-length segment has no direction: its angles are NaN (one frame and a series alike)."""
    p = posture(trunk=20.0, arm=30.0)
    p[L_EL] = p[L_SH]  # upper arm of length zero
    p[HEAD] = p[NECK]
    for frames in (p, np.stack([p, p])):
        a = E.joint_angles(frames, "xsens")
        for name in ("upper_arm_flexion_left", "upper_arm_abduction_left", "elbow_flexion_left", "neck_flexion"):
            assert np.isnan(getattr(a, name)).all(), name
        assert a.trunk_flexion[0] == pytest.approx(20.0) and a.upper_arm_flexion_right[0] == pytest.approx(30.0)


@pytest.mark.parametrize("block", [333, 4096])
def test_long_series_give_the_same_scores_whatever_the_block(monkeypatch, block):
    """Long series are computed in blocks of frames; the angles and scores (muscle use and activity,
    which look across blocks, included) do not depend on the block size."""
    rng = np.random.default_rng(5)
    held = []
    for _ in range(30):  # postures held for 0.5-40 s at 60 Hz, some over a minute in total
        p = posture(
            trunk=rng.uniform(-10, 70), neck=rng.uniform(-10, 30), arm=rng.uniform(0, 120), elbow=rng.uniform(0, 120)
        )
        held.append(np.repeat(p[None], int(rng.integers(30, 2400)), axis=0))
    frames = np.concatenate(held)
    frames = frames + rng.normal(scale=0.002, size=frames.shape)
    frames[rng.random(frames.shape[0]) < 0.01, L_EL] = np.nan  # a missing joint now and then
    stamps = np.arange(frames.shape[0]) / 60.0
    assert frames.shape[0] > 2 * 4096

    def everything():
        a = E.joint_angles(frames, "xsens")
        return a.as_dict(), E.scores_to_dict(E.rula(a, stamps=stamps)), E.scores_to_dict(E.reba(a, stamps=stamps))

    monkeypatch.setattr(_common, "BLOCK", 10**9)  # one block
    whole = everything()
    monkeypatch.setattr(_common, "BLOCK", block)
    for ref, got in zip(whole, everything()):
        for name in ref:
            np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    assert whole[1]["grand"].max() >= 5 and np.any(whole[1]["score_c"] > whole[1]["score_a"])  # muscle use


# --- a frame scores the same alone and in a series ------------------------------------------------------
_EDGES = [-20.0, -10.0, -5.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0, 100.0]
_ANGLE = st.one_of(
    st.just(np.nan), st.sampled_from(_EDGES), st.sampled_from(_EDGES).map(lambda e: e + 1e-9), st.floats(-180, 180)
)


@settings(max_examples=150, deadline=None)
@given(
    values=st.lists(_ANGLE, min_size=16, max_size=16),
    load_kg=st.sampled_from([0.0, 1.9, 2.0, 5.0, 10.0, 10.5, 20.0]),
    force=st.sampled_from(["intermittent", "static", "repeated", "shock"]),
    flags=st.tuples(st.booleans(), st.booleans(), st.booleans(), st.booleans(), st.booleans()),
    wrist=st.one_of(st.none(), _ANGLE),
    wrist_twist=st.sampled_from([1, 2]),
    muscle_use=st.sampled_from([None, 0, 1]),
    coupling=st.sampled_from([0, 1, 2, 3]),
    activity=st.sampled_from([None, 0, 1, 2, 3]),
)
def test_a_frame_scores_the_same_alone_and_in_a_series(
    values, load_kg, force, flags, wrist, wrist_twist, muscle_use, coupling, activity
):
    """RULA and REBA of one frame (a live step of one) equal those of the same frame at the start of
    a series, for every field, at band edges, with angles missing, for every parameter."""
    one = E.JointAngles(*(np.array([v]) for v in values))
    two = E.JointAngles(*(np.array([v, v]) for v in values))
    arm_supported, shoulder_raised, legs_supported, shock, stamped = flags
    kw = dict(
        load_kg=load_kg,
        force=force,
        arm_supported=arm_supported,
        shoulder_raised=shoulder_raised,
        legs_supported=legs_supported,
        wrist=wrist,
        wrist_twist=wrist_twist,
        muscle_use=muscle_use,
    )
    # the first frame of a series has no time-based score either
    s1, s2 = ([0.0], [0.0, 1 / 60]) if stamped else (None, None)
    r1, r2 = E.rula(one, stamps=s1, **kw), E.rula(two, stamps=s2, **kw)
    for name, v in E.scores_to_dict(r1).items():
        assert v.shape == (1,) and v.dtype == np.int64
        assert v[0] == getattr(r2, name)[0], name
    kb = dict(load_kg=load_kg, shock=shock, coupling=coupling, activity=activity, arm_supported=arm_supported)
    b1, b2 = E.reba(one, stamps=s1, **kb), E.reba(two, stamps=s2, **kb)
    for name, v in E.scores_to_dict(b1).items():
        assert v.shape == (1,) and v.dtype == np.int64
        assert v[0] == getattr(b2, name)[0], name


def test_missing_joints_give_nan_and_scores_zero():
    p = standing()
    p[L_EL] = np.nan
    p[R_EL] = np.nan
    a = E.joint_angles(p, "xsens")
    assert np.isnan(a.elbow_flexion_left[0]) and a.trunk_flexion[0] == pytest.approx(0.0)
    r = E.rula(a)
    assert r.upper_arm[0] == 0 and r.grand[0] == 0 and r.trunk[0] == 1


# --- the tables ----------------------------------------------------------------------------------------
def test_published_cells():
    # RULA Table A (upper arm, lower arm, wrist, twist)
    assert [
        int(E.rula_table_a(*c)) for c in ((1, 1, 1, 1), (2, 3, 4, 2), (4, 3, 3, 1), (6, 3, 4, 2), (5, 1, 4, 2))
    ] == [
        1,
        5,
        5,
        9,
        7,
    ]
    # RULA Table B (neck, trunk, legs) and C
    assert [int(E.rula_table_b(*c)) for c in ((1, 1, 2), (2, 3, 1), (4, 6, 2), (6, 4, 2))] == [3, 4, 8, 9]
    assert [int(E.rula_table_c(*c)) for c in ((1, 1), (3, 7), (5, 5), (8, 2), (9, 9))] == [1, 6, 6, 5, 7]
    # REBA Tables A (trunk, neck, legs), B (upper arm, lower arm, wrist), C
    assert [int(E.reba_table_a(*c)) for c in ((1, 3, 1), (5, 3, 4), (3, 1, 2), (2, 2, 4))] == [3, 9, 4, 6]
    assert [int(E.reba_table_b(*c)) for c in ((1, 1, 1), (6, 2, 3), (4, 2, 3), (3, 1, 3))] == [1, 9, 7, 5]
    assert [int(E.reba_table_c(*c)) for c in ((1, 1), (5, 4), (8, 9), (12, 1), (6, 12))] == [1, 5, 10, 12, 10]


@pytest.mark.parametrize(
    ("table", "shape"),
    [(T.RULA_A, (6, 3, 4, 2)), (T.RULA_B, (6, 6, 2)), (T.REBA_A, (5, 3, 4)), (T.REBA_B, (6, 2, 3))],
)
def test_tables_never_decrease_along_any_axis(table, shape):
    assert table.shape == shape
    for axis in range(table.ndim):
        assert (np.diff(table, axis=axis) >= 0).all(), axis


def test_tables_c_never_decrease():
    for t in (T.RULA_C, T.REBA_C):
        assert (np.diff(t, axis=0) >= 0).all() and (np.diff(t, axis=1) >= 0).all()


def test_scores_outside_a_table_are_refused():
    with pytest.raises(hf.InputError, match="upper_arm"):
        E.rula_table_a(7, 1, 1, 1)
    with pytest.raises(hf.InputError, match="legs"):
        E.reba_table_a(1, 1, 5)
    with pytest.raises(hf.InputError, match="integer"):
        E.reba_table_c(1.5, 2)
    with pytest.raises(hf.InputError, match="score_c"):
        E.rula_table_c(0, 3)
    assert E.rula_table_a(np.array([1, 6]), 3, 4, 2).tolist() == [4, 9]  # arrays broadcast


# --- RULA and REBA of postures scored by hand -------------------------------------------------------------
def test_rula_of_a_posture_scored_by_hand():
    # trunk 30 (3), neck 15 (2), upper arm 50 (3), elbow 80 (lower arm 1), wrist 1, twist 1, legs 1
    a = E.joint_angles(posture(trunk=30.0, neck=15.0, arm=50.0, elbow=80.0), "xsens")
    r = E.rula(a)
    assert (r.trunk[0], r.neck[0], r.upper_arm[0], r.lower_arm[0], r.wrist[0], r.legs[0]) == (3, 2, 3, 1, 1, 1)
    assert (r.score_a[0], r.score_b[0]) == (3, 4)  # Table A(3, 1, 1, 1), Table B(2, 3, 1)
    assert (r.grand[0], r.action_level[0]) == (4, 2)  # Table C(3, 4)
    heavy = E.rula(a, load_kg=12.0)  # force 3: C = 6, D = 7
    assert (heavy.score_c[0], heavy.score_d[0], heavy.grand[0], heavy.action_level[0]) == (6, 7, 7, 4)


def test_reba_of_a_posture_scored_by_hand():
    # trunk 30 (3), neck 15 (1), legs straight (1), upper arm 50 (3), elbow 80 (1), wrist 1
    a = E.joint_angles(posture(trunk=30.0, neck=15.0, arm=50.0, elbow=80.0), "xsens")
    r = E.reba(a)
    assert (r.trunk[0], r.neck[0], r.legs[0], r.upper_arm[0], r.lower_arm[0], r.wrist[0]) == (3, 1, 1, 3, 1, 1)
    assert (r.score_a[0], r.score_b[0], r.final[0], r.risk_level[0]) == (2, 3, 2, 1)
    bent = E.reba(E.joint_angles(posture(trunk=70.0, knee=70.0, arm=100.0, elbow=30.0), "xsens"), load_kg=12.0)
    # trunk 4, neck 1, legs 1 + 2; Table A(4, 1, 3) = 6 + load 2 = 8; upper arm 4, lower arm 2, wrist 1:
    # Table B(4, 2, 1) = 5; Table C(8, 5) = 10
    assert (bent.score_a[0], bent.score_b[0], bent.final[0], bent.risk_level[0]) == (8, 5, 10, 3)


def test_the_worse_side_decides_and_twist_and_abduction_adjust():
    p = posture(arm=100.0)
    p[[L_EL, L_WR]] = standing()[[L_EL, L_WR]]  # only the right arm is raised
    r = E.rula(E.joint_angles(p, "xsens"))
    assert (r.upper_arm_left[0], r.upper_arm_right[0], r.upper_arm[0]) == (1, 4, 4)
    r = E.rula(E.joint_angles(posture(abduct=45.0), "xsens"))
    assert r.upper_arm_left[0] == 2  # hanging (1), abducted 45 deg (over 20): +1
    r = E.rula(E.joint_angles(posture(twist=15.0), "xsens"))
    assert r.trunk[0] == 2  # upright 1, twisted +1
    r = E.rula(E.joint_angles(posture(twist=8.0), "xsens"))
    assert r.trunk[0] == 1  # under the 10 deg threshold


def test_a_posture_held_over_a_minute_adds_muscle_use():
    frames = np.stack([posture(trunk=30.0, arm=50.0, elbow=80.0)] * 100)
    a = E.joint_angles(frames, "xsens")
    stamps = np.arange(100) * 1.0  # 99 s of the same posture
    r = E.rula(a, stamps=stamps)
    assert (r.score_c[:60] == r.score_a[:60]).all()  # held <= 60 s: no muscle use yet
    assert (r.score_c[61:] == r.score_a[61:] + 1).all()
    assert (E.rula(a).score_c == r.score_a).all()  # no stamps: 0
    reba_steady = E.reba(a, stamps=stamps)
    assert (reba_steady.final[61:] == reba_steady.score_c[61:] + 1).all()


def test_repetition_counts_postures_taken_not_one_frame_flicker():
    calm, bent = posture(trunk=10.0, arm=10.0), posture(trunk=30.0, arm=10.0)
    stamps = np.arange(60 * 60) / 60.0  # one minute at 60 Hz
    # a real repeated action: the bent posture taken for 2 s every 10 s (6 times a minute)
    real = np.stack([bent if (k / 60.0) % 10.0 < 2.0 else calm for k in range(stamps.size)])
    r = E.rula(E.joint_angles(real, "xsens"), stamps=stamps)
    assert r.score_d[-1] == r.score_b[-1] + 1  # repeated >= 4 times within the minute: muscle use
    assert r.score_d[100] == r.score_b[100]  # the first time: not yet
    # a tracker flickering across the band edge for one frame every 5 s: 12 "starts", none taken
    flicker = np.stack([bent if k % 300 == 150 else calm for k in range(stamps.size)])
    f = E.rula(E.joint_angles(flicker, "xsens"), stamps=stamps)
    assert (f.score_d == f.score_b).all()
    assert E.MIN_POSTURE_S == 0.5


# --- zones and time in levels -----------------------------------------------------------------------------
def test_iso_11226_zones():
    zones = {t: E.posture_zones(E.joint_angles(posture(trunk=t), "xsens"))["trunk"][0] for t in (10, 40, 70, -10)}
    assert zones == {10: 1, 40: 2, 70: 3, -10: 3}
    arm = {d: E.posture_zones(E.joint_angles(posture(arm=d), "xsens"))["upper_arm_left"][0] for d in (10, 40, 90)}
    assert arm == {10: 1, 40: 2, 90: 3}


def test_time_in_levels_leaves_out_what_could_not_be_scored():
    got = E.time_in_levels([1, E.NOT_SCORED, 2, 2, 2], [0.0, 1.0, 2.0, 3.0, 4.0])
    assert got == {1: (1.0, 0.25), 2: (3.0, 0.75)}
    with pytest.raises(hf.InputError, match="same length"):
        E.time_in_levels([1, 2], [0.0])


def test_trunk_flexion_of_the_real_take_agrees_between_the_two_trackers():
    """UNIPD-BPE subject 01, "bend": trunk flexion from the Xsens BVH and from the Azure Kinect CSV
    (frames the aligner flags as flipped left out), in the camera frame with up = -y as the issue
    asks, and with the camera's vertical from the alignment (the camera looks down by ~31 deg)."""
    import sys
    from pathlib import Path

    from .helpers import real_data

    folder = real_data("unipd-bpe-sbj01-bend1")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import real_data_unipd_bpe as example

    kin_all, bvh = example.load(folder)
    kin = [s for s in kin_all if s is not None]
    lag, _ = hf.estimate_time_offset(kin, bvh, max_lag=1.0)
    res = hf.align_sequence(kin, bvh, hf.AlignerConfig())
    t_b, t_k = np.array([s.stamp for s in bvh]), np.array([s.stamp for s in kin])
    xs = E.joint_angles(np.stack([s.positions for s in bvh]), "xsens", ids=bvh[0].ids).trunk_flexion
    on_kinect = np.interp(t_k, t_b + lag, xs)
    keep = ~res.flipped & (t_k >= t_b[0] + lag) & (t_k <= t_b[-1] + lag)
    Pk = np.stack([s.positions for s in kin])
    up_cam = res.rotation[res.skip_code < 0][-1] @ [0.0, 0.0, 1.0]
    figures = {}
    for name, up in (("camera -y", (0.0, -1.0, 0.0)), ("aligned vertical", up_cam)):
        k = E.joint_angles(Pk, "kinect", ids=kin[0].ids, up=up).trunk_flexion
        d = k[keep] - on_kinect[keep]
        figures[name] = (np.corrcoef(k[keep], on_kinect[keep])[0, 1], np.percentile(np.abs(d), 95), np.median(d))
    print(figures)
    assert keep.sum() >= len(kin) // 2  # the comparison covers most of the take (flips and the lag left out)
    tilt = np.degrees(np.arccos(np.clip(np.dot(up_cam, [0.0, -1.0, 0.0]) / np.linalg.norm(up_cam), -1.0, 1.0)))
    r, p95, _ = figures["camera -y"]
    assert r > 0.98 and p95 < tilt + 2.0  # with the camera's -y for up, the error is the camera's tilt
    r, p95, med = figures["aligned vertical"]
    assert r > 0.98 and p95 < 17.0 and abs(med) < 8.0  # measured: r 0.991, p95 15.7 deg, median -6.8 deg


@pytest.mark.parametrize("load", [float("nan"), -1.0, float("inf"), "5", True, None])
def test_a_load_that_is_not_kilograms_is_refused(load):
    """NaN scored the heaviest band, a negative load none, "5" raised a TypeError."""
    a = E.joint_angles(standing(), "xsens")
    with pytest.raises(hf.InputError, match="load_kg"):
        E.rula(a, load_kg=load)
    with pytest.raises(hf.InputError, match="load_kg"):
        E.reba(a, load_kg=load)


def test_joint_ids_that_are_not_integers_are_refused():
    with pytest.raises(hf.InputError, match="integer joint ids"):
        E.joint_angles(np.zeros((3, 3)), "xsens", ids=["x", "y", "z"])


# ----------------------------------------------------------------------------------------- bounded cost
@settings(**sweep_settings(200))
@given(data=st.data())
def test_the_ergonomics_functions_raise_only_their_own_errors(data):
    """Any positions (NaN, infinities, 1e300, wrong shapes), any stamps (unsorted, repeated, NaN,
    ten years apart, nanoseconds), any ids, loads and overrides: a result or an hdtfusion error,
    never a foreign exception, and the time-based scores cost what the frames cost (a window of a
    minute over stamps a decade apart allocates nothing per second)."""
    from hypothesis.extra.numpy import arrays

    system = data.draw(st.sampled_from(["xsens", "kinect", "xsens", "other"]))
    n_j = {"xsens": 23, "kinect": 32, "other": 5}[system]
    T = data.draw(st.integers(0, 120))
    el = st.one_of(st.floats(-3, 3, allow_nan=False), st.sampled_from([np.nan, np.inf, -np.inf, 1e300, 0.0]))
    shape = data.draw(st.sampled_from([(T, n_j, 3), (n_j, 3), (T, n_j, 2), (T, n_j + 1, 3)]))
    P = data.draw(arrays(np.float64, shape, elements=el))
    ids = data.draw(st.sampled_from([None, None, list(range(1, n_j + 1)), ["x"] * n_j, [1] * n_j, list(range(n_j))]))
    up = data.draw(st.sampled_from([(0.0, 0.0, 1.0), (0.0, -1.0, 0.0), (0.0, 0.0, 0.0), (np.nan, 0, 1), (1, 2)]))
    kind = data.draw(st.sampled_from(["sorted", "unsorted", "nan", "decade", "ns", "none", "short"]))
    base = np.arange(T) / 60.0
    stamps = {
        "sorted": base,
        "unsorted": base[::-1],
        "nan": np.where(np.arange(T) == T // 2, np.nan, base),
        "decade": base + np.where(np.arange(T) > T // 2, 3.2e8, 0.0),
        "ns": 1.7e18 + base * 1e9,
        "none": None,
        "short": base[: max(T - 1, 0)],
    }[kind]
    load = data.draw(st.sampled_from([0.0, 7.5, 20.0, np.nan, -1.0, "5", 1e300, np.inf]))
    try:
        angles = E.joint_angles(P, system, ids=ids, up=up)
    except hf.HdtfusionError:
        return
    for score in (E.rula, E.reba):
        try:
            s = score(angles, stamps=stamps, load_kg=load)
            E.time_in_levels(s.action_level if score is E.rula else s.risk_level, base[: len(angles)])
        except hf.HdtfusionError:
            pass
    E.posture_zones(angles)
    if isinstance(load, str) or not (np.isfinite(load) and load >= 0):
        with pytest.raises(hf.InputError, match="load"):
            E.rula(angles, load_kg=load)
