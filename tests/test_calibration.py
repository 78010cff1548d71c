"""The static transform between two body trackers (hdtfusion.calibration, `hdtfusion calibrate cameras`)."""

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings

import hdtfusion as hf
from hdtfusion.calibration import static_transform
from hdtfusion.rotations import rotation_angle
from tests.strategies import transforms


def _pairs(T, n=600, noise=0.01, seed=0, hz=30.0, outliers=0.0):
    """``n`` frames of one random person seen by two trackers, ``T`` = reference <- moving."""
    rng = np.random.default_rng(seed)
    base = rng.normal(scale=0.3, size=(32, 3)) + [0.0, 0.0, 3.0]
    refs, movs = [], []
    for k in range(n):
        body = base + 0.1 * np.sin(0.3 * k + np.arange(32)[:, None]) + [0.01 * k, 0.0, 0.0]
        stamp = k / hz
        moved = T.inverse().apply(body) + rng.normal(scale=noise, size=body.shape)
        seen = body + rng.normal(scale=noise, size=body.shape)
        if rng.uniform() < outliers:
            seen = seen + rng.uniform(-2, 2, size=3)  # the whole skeleton misplaced
        refs.append(hf.Skeleton(np.arange(32), seen, stamp, "cam1", system="kinect"))
        movs.append(hf.Skeleton(np.arange(32), moved, stamp + 0.004, "cam2", system="kinect"))
    return refs, movs


@settings(max_examples=15, deadline=None)
@given(T=transforms(max_translation=6.0))
def test_recovers_a_known_transform(T):
    refs, movs = _pairs(T)
    cal = static_transform(refs, movs)
    assert np.linalg.norm(cal.transform.translation - T.translation) < 0.01
    assert math.degrees(rotation_angle(cal.transform.rotation, T.rotation)) < 0.5
    assert cal.frames == 600 and cal.inliers >= 594 and cal.overlap_s == 20.0


def test_outlier_frames_are_left_out_and_the_error_is_given():
    T = hf.Transform.from_quaternion([0, 0, math.sin(0.4), math.cos(0.4)], [1.0, -2.0, 0.5])
    refs, movs = _pairs(T, noise=0.02, outliers=0.2, seed=1)
    cal = static_transform(refs, movs)
    assert 0.7 * 600 < cal.inliers < 0.9 * 600
    assert np.linalg.norm(cal.transform.translation - T.translation) < 0.01
    assert 0 < cal.translation_se_m < 0.005 and 0 < cal.rotation_se_deg < 0.2


def test_too_short_an_overlap_or_fits_that_disagree_are_refused():
    T = hf.Transform.from_quaternion([0, 0, 0, 1], [1.0, 0.0, 0.0])
    refs, movs = _pairs(T, n=200)
    with pytest.raises(hf.InputError, match="saw the person together for 7 s"):
        static_transform(refs, movs)
    refs, movs = _pairs(T, n=600)
    moved = [hf.Skeleton(m.ids, m.positions + ([0.0, 0.0, 1.0] if k % 2 else 0.0), m.stamp, m.frame_id)
             for k, m in enumerate(movs)]  # fmt: skip
    with pytest.raises(hf.InputError, match="The fits disagree"):
        static_transform(refs, moved)
    with pytest.raises(hf.InputError, match="min_agreement"):
        static_transform(refs, movs, min_agreement=1.5)
    with pytest.raises(hf.InputError, match="Both trackers need frames"):
        static_transform([], movs)


def test_calibrate_cameras_recovers_the_second_camera_of_a_simulated_cell(tmp_path, capsys):
    """`hdtfusion demo`'s cell with a second tracker behind the stations (`cameras=2`): the command
    finds its transform within 1 cm and 0.5 degrees, and writes it as a session file's entry."""
    from hdtfusion.app.cli import main
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    s = simulate(ScenarioConfig(duration_s=60.0, seed=1, cameras=2, outage_s=0.0))
    rec, out = tmp_path / "cell.mcap", tmp_path / "static.yaml"
    write_session(rec, s, progress=False, markers=False)
    argv = ["calibrate", "cameras", str(rec), "--reference", "/markerless/skeleton", "--moving",
            "/markerless2/skeleton", "-o", str(out)]  # fmt: skip
    assert main(argv) == 0
    (entry,) = yaml.safe_load(out.read_text())["static_transforms"]
    assert (entry["parent"], entry["child"]) == ("depth_camera_link", "camera2_depth_camera_link")
    got = hf.Transform.from_quaternion(entry["rotation"], entry["translation"])
    truth = s.T_world_camera.inverse() @ s.T_world_camera2
    err_m = np.linalg.norm(got.translation - truth.translation)
    err_deg = math.degrees(rotation_angle(got.rotation, truth.rotation))
    assert err_m < 0.01 and err_deg < 0.5, (err_m, err_deg)
    assert "standard error" in capsys.readouterr().out
    assert main(argv) == 2  # the output exists: refused without --force
    assert "exists; pass --force" in capsys.readouterr().err
