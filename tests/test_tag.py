"""The world from an AprilTag (hdtfusion.adapters.tag, `hdtfusion calibrate tag`), on rendered images.

Each image is OpenCV's own drawing of the tag, warped onto the image plane through known intrinsics
and a known pose, then blurred and given sensor noise.
"""

import math

import cv2
import numpy as np
import pytest
import yaml
from hdtfusion.adapters.tag import CameraInfo, read_camera_info, tag_pose

import hdtfusion as hf
from hdtfusion.rotations import rotation_angle

W, H = 1920, 1080
K = np.array([[910.0, 0.0, 958.0], [0.0, 910.0, 545.0], [0.0, 0.0, 1.0]])
CAMERA = CameraInfo(K, np.zeros(5), W, H, "plumb_bob")


def render(T, size_m, tag_id=5, blur=0.8, noise=2.0, seed=0, dictionary=cv2.aruco.DICT_APRILTAG_36h11):
    """The tag ``tag_id`` of side ``size_m`` seen at ``T`` = camera <- tag, as an 8-bit image."""
    d = cv2.aruco.getPredefinedDictionary(dictionary)
    px = 800
    pad = px // 4
    tex = np.full((px + 2 * pad, px + 2 * pad), 255, np.uint8)
    tex[pad : pad + px, pad : pad + px] = cv2.aruco.generateImageMarker(d, tag_id, px)
    k = size_m / px  # texture pixel (u, v) -> the tag plane (x right, y up), pixel centres at integers
    A = np.array([[k, 0, -size_m / 2 - (pad - 0.5) * k], [0, -k, size_m / 2 + (pad - 0.5) * k], [0, 0, 1]])
    M = K @ np.column_stack([T.rotation[:, 0], T.rotation[:, 1], T.translation]) @ A
    img = cv2.warpPerspective(tex, M, (W, H), flags=cv2.INTER_AREA, borderValue=255).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), blur) + np.random.default_rng(seed).normal(scale=noise, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def facing(distance, tilt_deg, offset=(0.1, -0.05)):
    """The tag ``distance`` m ahead, facing the camera, tilted by ``tilt_deg`` (about x, half about y)."""
    a = math.radians(tilt_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    b = a / 2
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return hf.Transform(np.diag([1.0, -1.0, -1.0]) @ Rx @ Ry, [*offset, distance])


def test_the_pose_over_distances_and_tilts():
    """A 20 cm tag at 1-3 m, 0-40 degrees of tilt. Printed: the table. Asserted: within 5 mm at up to
    2 m; within 0.35 degrees at up to 2 m once the tag is tilted 20 degrees or more. A tag square to
    the camera is the hard case of any single-tag pose (its tilt barely moves its corners): 1.3
    degrees at 2 m here, so tilt the tag."""
    print("\ndistance m  tilt deg  error mm  error deg  reprojection px")
    for distance in (1.0, 2.0, 3.0):
        for tilt in (0.0, 20.0, 40.0):
            T = facing(distance, tilt)
            pose = tag_pose(render(T, 0.2), CAMERA, tag_id=5, size_m=0.2)
            err_mm = 1000 * np.linalg.norm(pose.T_camera_tag.translation - T.translation)
            err_deg = math.degrees(rotation_angle(pose.T_camera_tag.rotation, T.rotation))
            print(f"{distance:10.1f}  {tilt:8.0f}  {err_mm:8.2f}  {err_deg:9.3f}  {pose.reprojection_px:15.3f}")
            assert pose.reprojection_px < 0.5
            if distance <= 2.0:
                assert err_mm < 5.0
                assert err_deg < (0.35 if tilt >= 20 else 1.5)


def test_a_missing_a_repeated_or_a_tiny_tag_is_refused():
    T = facing(2.0, 30.0)
    with pytest.raises(hf.InputError, match=r"No tag36h11 tag 6 in the image \(tags found: \[5\];"):
        tag_pose(render(T, 0.2), CAMERA, tag_id=6, size_m=0.2)
    twice = np.minimum(render(T, 0.2), render(facing(2.0, 30.0, offset=(-0.4, 0.2)), 0.2))
    with pytest.raises(hf.InputError, match="in the image 2 times"):
        tag_pose(twice, CAMERA, tag_id=5, size_m=0.2)
    with pytest.raises(hf.InputError, match="too small to trust"):
        tag_pose(render(facing(8.0, 0.0), 0.2, noise=0.0, blur=0.3), CAMERA, tag_id=5, size_m=0.2)
    with pytest.raises(hf.InputError, match="the intrinsics are for 1920x1080"):
        tag_pose(render(T, 0.2)[:720, :1280], CAMERA, tag_id=5, size_m=0.2)
    with pytest.raises(hf.InputError, match="Unknown tag family"):
        tag_pose(render(T, 0.2), CAMERA, family="tag99", tag_id=5, size_m=0.2)


def _camera_info(path):
    path.write_text(yaml.safe_dump({
        "image_width": W, "image_height": H, "camera_name": "rgb",
        "camera_matrix": {"rows": 3, "cols": 3, "data": K.ravel().tolist()},
        "distortion_model": "plumb_bob", "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
    }))  # fmt: skip
    return path


def test_camera_info_yaml_is_read_and_its_mistakes_named(tmp_path):
    info = read_camera_info(_camera_info(tmp_path / "cam.yaml"))
    np.testing.assert_array_equal(info.K, K)
    assert (info.width, info.height, info.model) == (W, H, "plumb_bob")
    (tmp_path / "bad.yaml").write_text("image_width: 1920\nimage_height: 1080\ncamera_matrix: {data: [1, 2]}\n")
    with pytest.raises(hf.ConfigError, match="expected 9 finite numbers, got 2.*camera_matrix"):
        read_camera_info(tmp_path / "bad.yaml")
    (tmp_path / "none.yaml").write_text("image_width: 1920\n")
    with pytest.raises(hf.ConfigError, match="missing key.*camera_matrix"):
        read_camera_info(tmp_path / "none.yaml")


def test_calibrate_tag_writes_world_from_the_camera(tmp_path, capsys):
    from hdtfusion.app.cli import main

    T = facing(2.0, 30.0)
    cv2.imwrite(str(tmp_path / "view.png"), render(T, 0.2))
    cam = _camera_info(tmp_path / "cam.yaml")
    out = tmp_path / "world.yaml"
    argv = ["calibrate", "tag", str(tmp_path / "view.png"), "--camera-info", str(cam), "--id", "5",
            "--size", "0.2", "-o", str(out)]  # fmt: skip
    assert main(argv) == 0
    (entry,) = yaml.safe_load(out.read_text())["static_transforms"]
    assert (entry["parent"], entry["child"]) == ("world", "rgb_camera_link")
    got = hf.Transform.from_quaternion(entry["rotation"], entry["translation"])
    assert np.linalg.norm(got.translation - T.inverse().translation) < 0.01
    assert "reprojection" in capsys.readouterr().out
    assert main([*argv[:6], "7", *argv[7:], "--force"]) == 2  # tag 7 is not there: one line, no traceback
    assert "No tag36h11 tag 7" in capsys.readouterr().err


def test_calibrate_tag_places_the_camera_in_a_world_the_tag_lies_in(tmp_path):
    """--tag-pose: the tag 1 m along x in world, turned a quarter about z; --mcap: the same
    transform on /tf_static."""
    from hdtfusion.adapters import mcap_io
    from hdtfusion.adapters.mcap_io.reader import iter_transforms

    from hdtfusion.app.cli import main

    T = facing(2.0, 30.0)
    cv2.imwrite(str(tmp_path / "view.png"), render(T, 0.2))
    cam = _camera_info(tmp_path / "cam.yaml")
    q = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    argv = ["calibrate", "tag", str(tmp_path / "view.png"), "--camera-info", str(cam), "--id", "5", "--size", "0.2",
            "--tag-pose", "1", "0", "0", *map(str, q), "-o", str(tmp_path / "w.yaml"),
            "--mcap", str(tmp_path / "w.mcap")]  # fmt: skip
    assert main(argv) == 0
    world_tag = hf.Transform.from_quaternion(q, [1.0, 0.0, 0.0])
    expected = world_tag @ T.inverse()
    (entry,) = yaml.safe_load((tmp_path / "w.yaml").read_text())["static_transforms"]
    got = hf.Transform.from_quaternion(entry["rotation"], entry["translation"])
    assert np.linalg.norm(got.translation - expected.translation) < 0.01
    ((_, parent, child, on_tf, topic),) = list(iter_transforms(tmp_path / "w.mcap"))
    assert (parent, child, topic) == ("world", "rgb_camera_link", "/tf_static")
    assert np.linalg.norm(on_tf.translation - got.translation) < 1e-6
    assert {t.topic for t in mcap_io.topics(tmp_path / "w.mcap")} == {"/tf_static"}
