"""hdtfusion demo end to end on a short session."""

import json
import subprocess
import sys

import pytest

from hdtfusion.app.cli import main

KEYS = {
    "scenario": {"duration_s", "seed", "markerless_hz", "inertial_hz"},
    "frames": {"markerless", "inertial", "aligned_steps", "skipped"},
    "error_m": {"raw_pelvis", "aligned_pelvis", "aligned_pelvis_occluded", "aligned_wrist_left"},
    "heading_error_deg": {"aligned"},
    "drift": {"translation_rate_mm_s", "rotation_rate_mrad_s", "translation_max_m", "rotation_max_rad"},
    "timing": {"align_us", "pairs_per_s"},
    "ergonomics": {"rula_agreement_fused", "rula_agreement_markerless", "reba_agreement_fused"},
    "physiology": {"r_peak_f1", "rmssd_error_pct", "scr_f1", "stress", "rest"},
    "workcell": {"station_accuracy_fused", "station_accuracy_inertial_only", "station_accuracy_markerless"},
}


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--duration", "120", "--out", str(out), "--seed", "3"]) == 0
    return out


def test_writes_report_metrics_and_figures(demo_dir):
    for name in (
        "metrics.json",
        "report.md",
        "path.png",
        "wrist_tag.png",
        "drift.png",
        "latency.png",
        "ergonomics.png",
        "ergonomics_angles.png",
        "physiology.png",
        "floor_plan.png",
    ):
        assert (demo_dir / name).stat().st_size > 0, name
    m = json.loads((demo_dir / "metrics.json").read_text())
    for section, keys in KEYS.items():
        assert keys <= set(m[section]), section
    for k in ("raw_pelvis", "aligned_pelvis", "aligned_wrist_left"):
        assert set(m["error_m"][k]) == {"p50", "p95", "max"}
    assert set(m["timing"]["align_us"]) == {"p50", "p99", "max"}
    assert m["scenario"]["duration_s"] == 120 and m["scenario"]["seed"] == 3
    assert m["frames"]["inertial"] == 7200
    # two minutes: the drift is still small, but the alignment is already within centimetres
    assert m["error_m"]["aligned_pelvis"]["p95"] < 0.1
    assert m["frames"]["aligned_steps"] > 3000
    report = (demo_dir / "report.md").read_text()
    assert "![path](path.png)" in report and "## Targets" in report and "## Ergonomics" in report
    assert m["ergonomics"]["trunk_flexion_error_p95_deg"] < 5.0
    assert "## Physiology" in report
    assert "## Workcell: where the worker was" in report and "![floor_plan](floor_plan.png)" in report
    w = m["workcell"]
    assert w["zones"] == ["station 1", "station 2", "station 3", "cobot", "station 4", "aisle"]
    assert w["station_accuracy_fused"] >= 0.99  # two minutes at station 1 and the walk to station 2
    assert m["ergonomics"]["rula_agreement_inertial_only"] > 0.9  # posture does not need the alignment
    assert m["physiology"]["r_peak_f1"] >= 0.99 and m["targets"]["r_peak_f1_ge_0.995"] == (
        m["physiology"]["r_peak_f1"] >= 0.995
    )


def test_json_and_scenario_options(tmp_path, capsys):
    out = tmp_path / "d"
    code = main(
        [
            "demo",
            "--duration",
            "60",
            "--out",
            str(out),
            "--no-plots",
            "--json",
            "--scenario",
            "drift_translation_mm_s=3",
            "--scenario",
            "flip_duration_s=0.5,1",
        ]
    )
    assert code == 0
    m = json.loads(capsys.readouterr().out)
    assert m["scenario"]["duration_s"] == 60
    assert not (out / "path.png").exists()
    assert m["drift"]["simulated_translation_rate_mm_s"] > 2.0


def test_bad_option_is_a_clear_error(tmp_path, capsys):
    assert main(["demo", "--duration", "10", "--out", str(tmp_path), "--scenario", "nope=1"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err


def test_help_explains():
    out = subprocess.run([sys.executable, "-m", "hdtfusion", "demo", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--duration" in out.stdout and "simulator parameter" in out.stdout


def test_a_workcell_file_replaces_the_built_in_one(tmp_path, capsys):
    cell = tmp_path / "cell.yaml"
    cell.write_text(
        "workcell:\n  frame: world\n  up: [0, 0, 1]\n  zones:\n"
        "    - {name: bench, kind: station, polygon: [[-1, -1], [1, -1], [1, 1], [-1, 1]]}\n"
    )
    out = tmp_path / "demo"
    assert main(["demo", "--duration", "30", "--out", str(out), "--no-plots", "--workcell", str(cell)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["workcell"]["zones"] == ["bench"] and m["workcell"]["station_accuracy_fused"] >= 0.99
    assert "in the true zone: fused" in capsys.readouterr().out
    cell.write_text("workcell:\n  zones:\n    - {name: bench, kind: bench, polygon: [[0, 0], [1, 0], [0, 1]]}\n")
    assert main(["demo", "--duration", "30", "--out", str(tmp_path / "again"), "--workcell", str(cell)]) == 2
    err = capsys.readouterr().err
    assert "workcell.zones[0].kind" in err and str(cell) in err
    assert not (tmp_path / "again").exists()  # refused before any work


@pytest.mark.slow
def test_the_default_demo_meets_every_target(tmp_path):
    """The README's first command, as it runs: every target of metrics.json met."""
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--no-plots"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    missed = [k for k, ok in m["targets"].items() if not ok and k != "runtime_le_60s"]  # the time: benchmarks
    assert not missed
    w = m["workcell"]
    assert w["station_accuracy_fused"] >= 0.99
    assert w["station_accuracy_fused"] > max(w["station_accuracy_inertial_only"], w["station_accuracy_markerless"])
    assert w["rula_high_share_error_max_pp"] <= 2.0


def test_every_figure_of_the_demo_says_what_it_shows(tmp_path, monkeypatch):
    """Looked at one by one: the demo's ergonomics.png had no title and no key to its band colours,
    the top panel of wrist_tag.png no x label, and panels of ergonomics.png, ergonomics_angles.png
    and physiology.png no y label. Each figure now has a title, every panel its axis labels, and a
    legend wherever it holds several series."""
    pytest.importorskip("matplotlib", reason="the [plots] extra is not installed")
    from hdtfusion.app.cli import main

    from .helpers import capture_figures, figure_troubles

    saved = capture_figures(monkeypatch)
    assert main(["demo", "--duration", "120", "--out", str(tmp_path / "d"), "--json"]) == 0
    assert {"ergonomics.png", "physiology.png", "wrist_tag.png", "ergonomics_angles.png", "floor_plan.png"} <= set(
        saved
    )
    assert [t for name, fig in saved.items() for t in figure_troubles(name, fig)] == []
    legend = saved["ergonomics.png"].axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()][-4:] == [f"action level {k}" for k in range(1, 5)]
