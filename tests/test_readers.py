"""Recorded-file readers (Xsens MVN BVH/MVNX, Azure Kinect CSV/JSON), the time offset, and the
validation on a real UNIPD-BPE take (read from ../shared/data when it exists)."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hdtfusion.adapters import kinect, xsens

import hdtfusion as hf
from hdtfusion.rotations import project_to_so3, rotation_angle

from .helpers import real_data

BVH = """HIERARCHY
ROOT Hips
{
 OFFSET 0 0 0
 CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
 JOINT Chest
 {
  OFFSET 0 0.5 0
  CHANNELS 3 Yrotation Xrotation Zrotation
  JOINT RightShoulder
  {
   OFFSET -0.2 0 0
   CHANNELS 3 Yrotation Xrotation Zrotation
   End Site
   {
    OFFSET -0.3 0 0
   }
  }
 }
}
MOTION
Frames: 3
Frame Time: 0.5
0 1 0 0 0 0 0 0 0 0 0 0
1 1 0 90 0 0 0 0 0 0 0 0
0 1 0 0 0 0 0 0 90 0 0 0
"""


def test_bvh_forward_kinematics_on_known_angles(tmp_path):
    p = tmp_path / "t.bvh"
    p.write_text(BVH)
    s = xsens.read_bvh(p, start_time=10.0, z_up=False)
    assert len(s) == 2  # frame 0, the reference pose, is skipped
    assert s[0].ids.tolist() == [1, 2, 9]  # Hips, Chest, RightShoulder: MVN segment ids by BVH name
    assert s[0].system == "xsens"  # a subset of 1..23 that the reader, not a guess, names
    # frame 1: hips at (1, 1, 0) turned 90 deg about +y: the chest offset (0, 0.5, 0) stays vertical,
    # the shoulder offset (-0.2, 0, 0) turns to (0, 0, 0.2)
    np.testing.assert_allclose(s[0].positions, [[1, 1, 0], [1, 1.5, 0], [1, 1.5, 0.2]], atol=1e-12)
    # frame 2: the chest rolls 90 deg about its z: the shoulder offset turns to (0, -0.2, 0)
    np.testing.assert_allclose(s[1].positions[2], [0, 1.3, 0], atol=1e-12)
    assert [k.stamp for k in s] == [10.0, 10.5]
    z = xsens.read_bvh(p, z_up=True, include_reference_pose=True)
    assert len(z) == 3 and z[0].frame_id == "xsens_bvh_zup"
    np.testing.assert_allclose(z[2].positions[2], [0, 0, 1.3], atol=1e-12)  # (x, -z, y)


def test_bvh_errors(tmp_path):
    p = tmp_path / "bad.bvh"
    p.write_text(BVH.replace("Frames: 3", "Frames: 4"))
    with pytest.raises(hf.ProtocolError, match="expected 4 frames x 12 channels"):
        xsens.read_bvh(p)
    p.write_text("nothing here")
    with pytest.raises(hf.ProtocolError, match="HIERARCHY"):
        xsens.read_bvh(p)


def test_mvnx(tmp_path):
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(3, 23, 3))
    segs = "".join(f'<segment label="{name}" id="{i}"/>' for i, name in hf.joints.XSENS_SEGMENTS.items())
    frames = '<frame time="0" index="" type="identity"><position>0</position></frame>'
    for k in range(3):
        frames += (
            f'<frame time="{k * 16.667:.3f}" index="{k}" ms="{1635261006820 + k * 17}" type="normal">'
            f"<position>{' '.join(f'{v:.9f}' for v in pos[k].ravel())}</position></frame>"
        )
    p = tmp_path / "t.mvnx"
    p.write_text(
        f'<?xml version="1.0"?><mvnx xmlns="http://www.xsens.com/mvn/mvnx"><subject><segments>{segs}'
        f'</segments><frames segmentCount="23">{frames}</frames></subject></mvnx>'
    )
    s = xsens.read_mvnx(p)
    assert len(s) == 3 and s[0].ids.tolist() == list(range(1, 24)) and s[0].system == "xsens"
    np.testing.assert_allclose(s[2].positions, pos[2], atol=1e-9)
    assert s[1].stamp == pytest.approx(1635261006.837)
    assert xsens.read_mvnx(p, start_time=5.0)[1].stamp == pytest.approx(5.016667)


def _kinect_csv(tmp_path, with_conf=False):
    names = ["Pelvis", "SpineNaval", "ShoulderRight", "HandTipLeft", "EarRight"]
    header = ["time"] + [f"{n}Pos{a}" for n in names for a in "XYZ"]
    if with_conf:
        header += [f"{n}Conf" for n in names]
    rows = [[1635261006820.0] + list(np.arange(15) * 0.1 + 1)]
    rows.append([1635261006853.0] + [0.0] * 15)  # no body
    rows.append([1635261006886.0] + list(np.arange(15) * 0.1 + 2))
    if with_conf:
        rows = [r + [3, 2, 1, 1, 0] for r in rows]
    p = tmp_path / "k.csv"
    p.write_text("\n".join(",".join(map(str, r)) for r in [header, *rows]) + "\n")
    return p


def test_kinect_csv(tmp_path):
    s = kinect.read_csv(_kinect_csv(tmp_path))
    assert s[1] is None and len(s) == 3
    assert s[0].ids.tolist() == [0, 1, 9, 12, 31]  # K4ABT indices from the CSV names
    assert s[0].system == "kinect"
    assert s[0].stamp == pytest.approx(1635261006.820) and s[0].frame_id == "depth_camera_link"
    np.testing.assert_allclose(s[2].positions[0], [2.0, 2.1, 2.2])
    c = kinect.read_csv(_kinect_csv(tmp_path, with_conf=True))
    assert c[0].confidences.tolist() == [3, 2, 1, 1, 0]


def test_kinect_csv_errors(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("time,TailPosX,TailPosY,TailPosZ\n1,2,3,4\n")
    with pytest.raises(hf.ProtocolError, match="TailPosX"):
        kinect.read_csv(p)
    p.write_text("PelvisPosX,PelvisPosY,PelvisPosZ\n1,2,3\n")
    with pytest.raises(hf.ProtocolError, match="no 'time' column"):
        kinect.read_csv(p)


def test_kinect_json(tmp_path):
    names = [hf.joints.KINECT_JOINTS[i] for i in range(32)]
    pos = np.arange(96, dtype=float).reshape(32, 3)
    doc = {
        "joint_names": names,
        "frames": [
            {"frame_id": 0, "timestamp_usec": 0, "bodies": [{"body_id": 1, "joint_positions": pos.tolist()}]},
            {"frame_id": 1, "timestamp_usec": 33333, "bodies": []},
        ],
    }
    p = tmp_path / "k.json"
    p.write_text(json.dumps(doc))
    s = kinect.read_json(p, start_time=100.0)
    assert s[1] is None and s[0].skeleton_id == 1 and s[0].stamp == 100.0
    np.testing.assert_allclose(s[0].positions, pos / 1000.0)
    assert kinect.read_json(p, body_id=7)[0] is None


def test_kinect_json_gives_every_body_of_a_frame(tmp_path):
    """Two people in a frame: read_json keeps one (the first, or the id asked), read_json_bodies
    both, in the file's order, with their ids, at the frame's stamp."""
    names = [hf.joints.KINECT_JOINTS[i] for i in range(32)]
    pos = np.arange(96, dtype=float).reshape(32, 3)
    bodies = [{"body_id": 4, "joint_positions": (pos + 500).tolist()}, {"body_id": 9, "joint_positions": pos.tolist()}]
    doc = {
        "joint_names": names,
        "frames": [{"timestamp_usec": 2_000_000, "bodies": bodies}, {"timestamp_usec": 2_033_333}],
    }
    p = tmp_path / "k.json"
    p.write_text(json.dumps(doc))
    frames = kinect.read_json_bodies(p, start_time=10.0)
    assert [[b.skeleton_id for b in f] for f in frames] == [[4, 9], []]
    assert {b.stamp for b in frames[0]} == {12.0}
    np.testing.assert_allclose(frames[0][1].positions, pos / 1000.0)
    assert kinect.read_json(p)[0].skeleton_id == 4 and kinect.read_json(p, body_id=9)[0].skeleton_id == 9
    bodies[1]["joint_positions"] = [[1, 2]]
    p.write_text(json.dumps(doc))
    with pytest.raises(hf.ProtocolError, match="frame 0: joint_positions"):
        kinect.read_json_bodies(p)


# --- the real take -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real():
    folder = real_data("unipd-bpe-sbj01-bend1")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import real_data_unipd_bpe as example

    return example, example.validate(folder)


def _deg(R_ref, R):
    return np.degrees(rotation_angle(np.broadcast_to(R_ref, R.shape), R))


def test_real_readers(real):
    example, _ = real
    kin, bvh = example.load(real_data("unipd-bpe-sbj01-bend1"))
    assert len(bvh) == 838 and len(kin) == 357 and sum(s is None for s in kin) == 2
    assert bvh[0].ids.tolist() == list(range(1, 24)) and bvh[0].stamp == 0.0
    assert kin[0].stamp == 0.0 and len(kin[0]) == 32


def test_real_time_offset(real):
    _, v = real
    assert v.lag_s == pytest.approx(-0.075, abs=0.040)  # the cross-correlation peak of the data's README
    assert v.correlation > 0.95


def test_real_residual_and_two_groups(real):
    _, v = real
    assert v.median_rms_m < 0.08
    assert sorted([len(v.group_a), len(v.group_b)]) == [127, 228]  # the Kinect flipped 127 of 355 frames
    mean_a, mean_b = project_to_so3(v.group_a.mean(0)), project_to_so3(v.group_b.mean(0))
    assert _deg(mean_a, mean_b[None])[0] > 170


def _nearest_member(v, R):
    members = np.concatenate([v.group_a, v.group_b])
    return np.array([_deg(r, members).min() for r in R])


def test_real_buffer_output_never_lies_between_the_groups(real):
    _, v = real
    for name, must_pass in (("lab_default()", True), ("original()", False)):
        r = v.results[name]
        out = r.rotation[~np.isnan(r.rotation[:, 0, 0])]
        near = _nearest_member(v, out)
        if must_pass:
            assert near.max() < 10.0, name
            # and once the estimate rests on several frames, it is within 10 degrees of a group's mean
            mean_a, mean_b = project_to_so3(v.group_a.mean(0)), project_to_so3(v.group_b.mean(0))
            steady = out[5:]
            assert np.minimum(_deg(mean_a, steady), _deg(mean_b, steady)).max() < 10.0
        else:
            assert near.max() > 30.0, name  # the reference defaults average the flips in


def test_real_flip_detection_keeps_the_output_steady(real):
    _, v = real
    r = v.results["lab_default()"]
    assert r.flipped.sum() == 127
    ok = ~np.isnan(r.rotation[:, 0, 0])
    late = ok & (r.stamps > r.stamps[0] + 2.0)
    R, t = r.rotation[late], r.translation[late]
    med_R = project_to_so3(np.median(R, axis=0))
    assert _deg(med_R, R).max() < 5.0
    assert np.linalg.norm(t - np.median(t, axis=0), axis=1).max() < 0.05
