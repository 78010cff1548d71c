"""A second camera in the simulated cell (`hdtfusion demo --scenario cameras=2`)."""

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
