"""A second camera in the simulated cell (`hdtfusion demo --scenario cameras=2`)."""

from collections import Counter

import numpy as np
import pytest

from hdtfusion.app.demo import run_demo
from hdtfusion.app.sim import ScenarioConfig


def test_a_second_camera_calibrated_from_the_session_covers_the_first_ones_occlusions(tmp_path):
    """The second tracker, placed by calibrate cameras' own function on the first 60 s, feeds the
    same estimate: fresh fits nearly all the time, and the pelvis known while the first camera
    does not see it; the one-camera figures are those of the scenario without it."""

    def demo(n):
        cfg = ScenarioConfig(duration_s=900.0, seed=0, cameras=n)
        return run_demo(cfg, out=tmp_path / str(n), plots=False, progress=False).metrics

    runs = {n: demo(n) for n in (1, 2)}
    c = runs[2]["cameras"]
    assert "cameras" not in runs[1]
    assert c["calibration"]["error_mm"] < 10.0 and c["calibration"]["error_deg"] < 0.5
    assert c["two"]["fresh_fit_share"] > 0.999 > c["one"]["fresh_fit_share"]
    assert c["two"]["aligned_pelvis_occluded_p95_m"] < 0.05 < c["one"]["aligned_pelvis_occluded_p95_m"]
    assert c["one"]["aligned_pelvis_p95_m"] == runs[1]["error_m"]["aligned_pelvis"]["p95"]
    assert "Two cameras: the second placed by `calibrate cameras`" in (tmp_path / "2" / "report.md").read_text()


def test_align_takes_several_cameras_placed_by_calibrate_cameras(tmp_path, capsys):
    """`hdtfusion align --reference-topic A --reference-topic B --config cam2.yaml`: the second
    tracker, placed by `calibrate cameras`' static_transforms entry, feeds the one estimate; /tf
    goes on through the first camera's outage, the steps name the camera they came from, and a
    camera that nothing places is refused, saying how to place it."""
    from hdtfusion.adapters import mcap_io
    from hdtfusion.adapters.mcap_io.reader import iter_transforms
    from hdtfusion.adapters.mcap_io.typed import codec_for

    from hdtfusion.app.cli import main
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    s = simulate(ScenarioConfig(duration_s=420.0, seed=2, cameras=2, outage_s=30.0))
    rec = tmp_path / "cams.mcap"
    write_session(rec, s, progress=False, markers=False)
    cam2 = tmp_path / "cam2.yaml"
    cal = ["calibrate", "cameras", str(rec), "--reference", "/markerless/skeleton", "--moving",
           "/markerless2/skeleton", "-o", str(cam2)]  # fmt: skip
    assert main(cal) == 0
    refs = ["--reference-topic", "/markerless/skeleton", "--reference-topic", "/markerless2/skeleton"]
    with pytest.raises(mcap_io.RecordingError, match="calibrate cameras"):
        from hdtfusion.app.align_job import align_recording

        align_recording(rec, tmp_path / "x.mcap", reference_topic=refs[1::2], progress=False)
    assert main(["align", str(rec), "-o", str(tmp_path / "one.mcap"), *refs[:2], "-q"]) == 0
    assert main(["align", str(rec), "-o", str(tmp_path / "two.mcap"), "--config", str(cam2), *refs, "-q"]) == 0
    capsys.readouterr()

    def tf(name):
        got = [(stamp, T) for stamp, _, _, T, _ in iter_transforms(tmp_path / name, ("/tf",))]
        return np.array([g[0] for g in got]), np.array([g[1].translation for g in got])

    (st1, t1), (st2, t2) = tf("one.mcap"), tf("two.mcap")
    gap = lambda st: float(np.diff(st).max())  # noqa: E731
    assert gap(st1) > 25.0 and gap(st2) < 2.0  # the outage: the second camera still sees the operator
    k = np.searchsorted(st2, st1)
    both = k < st2.size
    assert np.percentile(np.linalg.norm(t2[k[both]] - t1[both], axis=1), 95) < 0.03  # one estimate, the same place
    codec = codec_for("hdtfusion_msgs/msg/AlignmentStep")
    frames = Counter(
        codec.decode("hdtfusion_msgs/AlignmentStep", m.data)["header"]["frame_id"]
        for _, _, m in mcap_io.iter_raw(tmp_path / "two.mcap", {"/hdtfusion/alignment"})
    )
    assert set(frames) == {"depth_camera_link", "camera2_depth_camera_link"}
    assert min(frames.values()) > 10_000


def test_a_cell_seen_by_two_cameras_names_each_steps_camera_for_every_suit(tmp_path):
    """Two suits and two cameras: every suit's diagnostics name the camera each step came from
    (the cell reads the cameras, and each suit's job writes its steps)."""
    import dataclasses

    from hdtfusion.adapters import mcap_io
    from hdtfusion.adapters.mcap_io.typed import codec_for

    import hdtfusion as hf
    from hdtfusion.app.align_job import align_recording
    from hdtfusion.app.sim import simulate
    from hdtfusion.app.sim.record import write_session

    s = simulate(ScenarioConfig(duration_s=30.0, seed=2, operators=2, outage_s=0.0))
    T = hf.Transform.from_quaternion([0, 0, np.sin(0.3), np.cos(0.3)], [1.0, 0.5, 0.0])  # camera <- camera 2
    pos = s.markerless_positions
    pos2 = T.inverse().apply(np.nan_to_num(pos).reshape(-1, 3)).reshape(pos.shape)
    pos2[np.isnan(pos)] = np.nan  # the second camera sees the first operator, half a frame later
    s = dataclasses.replace(s, second_camera_positions=pos2, second_camera_stamps=s.markerless_stamps + 1 / 60)
    write_session(tmp_path / "cell.mcap", s, progress=False, markers=False)
    align_recording(
        tmp_path / "cell.mcap", tmp_path / "out.mcap", progress=False,
        reference_topic=["/markerless/skeleton", "/markerless2/skeleton"],
        static_transforms=[("depth_camera_link", "camera2_depth_camera_link", T)],
    )  # fmt: skip
    codec = codec_for("hdtfusion_msgs/msg/AlignmentStep")
    for n in (1, 2):
        frames = Counter(
            codec.decode("hdtfusion_msgs/AlignmentStep", m.data)["header"]["frame_id"]
            for _, _, m in mcap_io.iter_raw(tmp_path / "out.mcap", {f"/hdtfusion/operator_{n}/alignment"})
        )
        assert set(frames) == {"depth_camera_link", "camera2_depth_camera_link"}, (n, frames)
