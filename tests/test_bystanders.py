"""The simulated cell with bystanders: `hdtfusion demo --scenario bystanders=N` and its recording."""

import numpy as np

from hdtfusion.app.sim import ScenarioConfig, simulate
from tests.test_association import _tf


def test_the_demo_with_bystanders_keeps_the_one_person_figures(tmp_path):
    """`hdtfusion demo --scenario bystanders=2`: two people without a suit cross the cell with new
    body ids at every pass; no bystander enters a fit, the suit's body is taken wherever it can
    be, and the alignment's figures are those of the same session without them."""
    import json

    from hdtfusion.app.demo import run_demo

    def demo(n):
        cfg = ScenarioConfig(duration_s=240.0, seed=3, bystanders=n)
        return run_demo(cfg, out=tmp_path / str(n), plots=False, progress=False).metrics

    runs = {n: demo(n) for n in (0, 2)}
    a = runs[2]["association"]
    assert a["bystander_frames"] > 500 and a["bystanders_seen"] >= 4
    assert a["wrong_body_frames"] == 0 and a["operator_taken_share"] >= 0.999
    assert runs[2]["targets"]["wrong_body_frames_eq_0"] and "wrong_body_frames_eq_0" not in runs[0]["targets"]
    for key in ("error_m", "workcell", "ergonomics"):
        assert json.dumps(runs[2][key], sort_keys=True) == json.dumps(runs[0][key], sort_keys=True), key
    assert "People in view: 2 bystander(s)" in (tmp_path / "2" / "report.md").read_text()


def test_a_simulated_recording_with_bystanders_aligns_as_without(tmp_path):
    """The simulator's recording writes every body of a frame as its own StampedSkeleton; `align`
    of it gives the /tf of the same session without bystanders."""
    from hdtfusion.app.align_job import align_recording
    from hdtfusion.app.sim.record import write_session

    tf = {}
    for n in (0, 1):
        s = simulate(ScenarioConfig(duration_s=90.0, seed=5, bystanders=n, outage_s=0.0))
        write_session(tmp_path / f"{n}.mcap", s, progress=False, markers=False)
        align_recording(tmp_path / f"{n}.mcap", tmp_path / f"{n}_aligned.mcap", progress=False, markers=False)
        tf[n] = _tf(tmp_path / f"{n}_aligned.mcap")
    assert np.array_equal(tf[0][0], tf[1][0]) and tf[0][0].size > 2000
    assert np.linalg.norm(tf[0][1] - tf[1][1], axis=1).max() < 0.01
