"""The simulated cell with bystanders: `hdtfusion demo --scenario bystanders=N` and its recording."""

import numpy as np
import pytest

import hdtfusion as hf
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


def test_the_demo_of_two_operators_and_a_bystander_gives_each_their_twin(tmp_path):
    """`hdtfusion demo --scenario operators=2 --scenario bystanders=1`: each operator's suit takes
    their own body only, each gets the full evaluation, and the report shows them side by side."""
    from hdtfusion.app.cli import main

    out = tmp_path / "cell"
    args = ["demo", "--duration", "240", "--seed", "2", "--scenario", "operators=2", "--scenario", "bystanders=1"]
    assert main([*args, "--out", str(out), "--no-plots", "--json"]) == 0
    import json

    m = json.loads((out / "metrics.json").read_text())
    ops = m["operators"]
    assert [o["operator"] for o in ops] == [1, 2]
    for o in ops:
        a = o["association"]
        assert a["wrong_body_frames"] == 0 and a["bystander_taken"] == 0 and a["co_worker_taken"] == 0
        assert a["operator_taken_share"] >= 0.99 and a["operators"] == 2 and a["bystanders"] == 1
        assert o["station_accuracy_fused"] > 0.95 and o["aligned_pelvis_p95_m"] < 0.1
    assert m["targets"]["operator 2: wrong_body_frames_eq_0"] and m["targets"]["wrong_body_frames_eq_0"]
    assert ops[0]["r_peak_f1"] > 0.99 and ops[1]["r_peak_f1"] > 0.99
    report = (out / "report.md").read_text()
    assert "## 2 operators, each with a suit" in report and "operator 2: a bystander" not in report
    assert "- met: operator 2: " in report


@pytest.mark.slow
def test_half_an_hour_of_two_operators_meets_the_cells_targets(tmp_path):
    """Half an hour (three cycles) of two operators and a bystander: for both operators the
    association's targets (own body >= 99.9 % of the steps it can be taken at, no wrong body in a
    fit, no bystander taken) and the alignment's and zones' targets are met. (The hour-long run,
    which meets every target, is quoted in docs/operators.md.)"""
    import json

    from hdtfusion.app.cli import main

    out = tmp_path / "cell"
    assert main(["demo", "--duration", "1920", "--scenario", "operators=2", "--scenario", "bystanders=1",
                 "--out", str(out), "--no-plots", "--json"]) == 0  # fmt: skip
    m = json.loads((out / "metrics.json").read_text())
    wanted = ["operator_taken_share_ge_0.999", "wrong_body_frames_eq_0", "bystander_taken_eq_0",
              "aligned_pelvis_p95_le_0.05m", "station_accuracy_fused_ge_0.99", "r_peak_f1_ge_0.995"]  # fmt: skip
    for prefix in ("", "operator 2: "):
        assert all(m["targets"][prefix + k] for k in wanted), prefix


def test_align_of_a_cell_recording_gives_every_suit_its_own_tf(tmp_path, capsys):
    """A recording of two operators with suits and a bystander: `hdtfusion align` takes every
    inertial topic, writes one /tf transform per suit (world <- xsens, world <- xsens2) equal to
    CellAligner's streamed steps, each suit's outputs under its name, and --force replaces all of
    them; naming the suits with --moving-topic gives the same."""
    from hdtfusion.adapters.mcap_io import topics
    from hdtfusion.adapters.mcap_io.reader import iter_transforms

    from hdtfusion.app.align_job import suit_topics
    from hdtfusion.app.cli import main
    from hdtfusion.app.sim.record import operator_topics, write_session

    s = simulate(ScenarioConfig(duration_s=90.0, seed=4, operators=2, bystanders=1))
    rec = tmp_path / "cell.mcap"
    write_session(rec, s, progress=False, markers=False)
    (tmp_path / "lab.yaml").write_text("min_confidence: 2\n")
    out = tmp_path / "aligned.mcap"
    common = ["--config", str(tmp_path / "lab.yaml"), "-q"]
    assert main(["align", str(rec), "-o", str(out), *common]) == 0
    assert "2 suits in one cell" in capsys.readouterr().out
    tf: dict = {}
    for stamp, parent, child, T, _ in iter_transforms(out, ("/tf",)):
        tf.setdefault((parent, child), []).append((stamp, T.translation))
    assert set(tf) == {("world", "xsens"), ("world", "xsens2")}
    cfg = hf.AlignerConfig(min_confidence=2)  # what --config lab.yaml gives
    for k, result in enumerate(s.align_cell(cfg)):
        ok = result.aligned
        world = s.T_world_camera.apply(result.translation[ok])  # T_world_cam @ T_cam_suit, translation
        got = np.array([t for _, t in tf[("world", "xsens" if k == 0 else "xsens2")]])
        assert got.shape == world.shape and np.abs(got - world).max() < 1e-6, k  # (the messages' float rounding)
    held = {t.topic for t in topics(out, time_ranges=False)}  # the recording names its operators
    assert set(suit_topics(operator_topics(2)["inertial"], "operator 2")) <= held and "/polar_h10_2/ecg" in held
    assert "/hdtfusion/operator_1/alignment" in held
    again = tmp_path / "again.mcap"
    names = ["--moving-topic", "/xsens/skeleton", "--moving-topic", "/xsens2/skeleton"]
    assert main(["align", str(out), "-o", str(again), *common, *names, "--force"]) == 0
    tf2 = [(p, c) for _, p, c, _, _ in iter_transforms(again, ("/tf",))]
    assert len(tf2) == sum(len(v) for v in tf.values())  # the earlier run's transforms replaced, not stacked
    held = {t.topic for t in topics(again, time_ranges=False)}
    assert "/hdtfusion/xsens2/alignment" in held and "/hdtfusion/operator_2/alignment" not in held
    capsys.readouterr()
    # an operators: section names the suits (and who they are) in the configuration
    (tmp_path / "cell.yaml").write_text(
        "min_confidence: 2\noperators:\n"
        "  - {name: Anna, inertial: /xsens2/skeleton, ecg: /polar_h10_2/ecg}\n"
        "  - {name: Ben, inertial: /xsens/skeleton}\n"
    )
    named = tmp_path / "named.mcap"
    assert main(["align", str(rec), "-o", str(named), "--config", str(tmp_path / "cell.yaml"), "-q"]) == 0
    printed = capsys.readouterr().out
    assert "aligned /xsens2/skeleton (Anna)" in printed and "aligned /xsens/skeleton (Ben)" in printed
    held = {t.topic for t in topics(named, time_ranges=False)}
    assert {"/hdtfusion/anna/alignment", "/hdtfusion/ben/aligned_skeleton"} <= held
