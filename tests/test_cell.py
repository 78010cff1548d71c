"""Several operators in one cell: each suit takes its own body, none takes another's.

The simulated cell (``ScenarioConfig(operators=2)``) and the rules the cell adds to the
association: a body a trusted estimate holds is no other suit's, and a suit without one takes a
body only when its pose is clearly that suit's.
"""

import dataclasses

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion.app.demo import demo_aligner_config
from hdtfusion.app.evaluation import association_metrics
from hdtfusion.app.sim import ScenarioConfig, simulate


@pytest.fixture(scope="module")
def cell():
    s = simulate(ScenarioConfig(duration_s=240.0, seed=4, operators=2, bystanders=1))
    return s, s.align_cell(demo_aligner_config())


def test_each_suit_of_the_cell_takes_its_own_body_only(cell):
    s, results = cell
    for k, result in enumerate(results):
        a = association_metrics(s.operator(k), result, demo_aligner_config())
        assert a["wrong_body_frames"] == 0 and a["bystander_taken"] == 0 and a["co_worker_taken"] == 0, k
        assert a["operator_taken_share"] > 0.99, k
        assert a["bystander_frames"] > 100 and a["operators"] == 2


def test_each_suit_of_the_cell_follows_its_own_drift(cell):
    """Each suit's own estimate puts its pelvis where its operator is (the truth in the camera's frame)."""
    s, results = cell
    for k, result in enumerate(results):
        view = s.operator(k)
        R, t = result.transform_at(view.inertial_stamps)
        aligned = np.einsum("tij,tj->ti", R, view.inertial_positions[:, 0]) + t
        truth = view.T_world_camera.inverse().apply(view.truth_inertial_world[:, 0])
        later = view.inertial_stamps - view.inertial_stamps[0] > 30.0
        err = np.linalg.norm(aligned[later] - truth[later], axis=1)
        assert np.nanpercentile(err, 95) < 0.1 and not np.isnan(err).any(), k


def test_a_suit_whose_operator_is_out_of_view_takes_no_one_elses_body():
    """The second operator is never seen: their suit has no estimate, so only pose could decide,
    and the first operator's body, held by the first suit's trusted estimate, is not theirs to take."""
    s = simulate(ScenarioConfig(duration_s=120.0, seed=5, operators=2))
    (co,) = s.co_workers
    unseen = dataclasses.replace(co, markerless_has_body=np.zeros_like(co.markerless_has_body))
    s = dataclasses.replace(s, co_workers=(unseen,))
    first, second = s.align_cell(demo_aligner_config())
    assert (second.body < 0).all() and np.isnan(second.translation).all()  # no estimate at all
    assert first.aligned.mean() > 0.9


def test_an_operators_section_names_each_operators_streams():
    ops = hf.read_operators(
        [
            {"name": "anna", "inertial": "/xsens/skeleton", "ecg": "/polar_h10/ecg", "rr": "/polar_h10/rr"},
            {"name": " ben ", "inertial": "/xsens2/skeleton", "eda": "/plux_2/ch1_eda"},
        ]
    )
    assert [o.name for o in ops] == ["anna", "ben"]
    assert ops[0].topics() == {"inertial": "/xsens/skeleton", "ecg": "/polar_h10/ecg", "rr": "/polar_h10/rr"}
    assert ops[1].eda == "/plux_2/ch1_eda" and ops[1].ecg is None
    assert hf.read_operators(None) == ()  # one suit needs no section


@pytest.mark.parametrize(
    "data, key, match",
    [
        ([], "operators", "a list of operators"),
        ({"name": "a", "inertial": "/x"}, "operators", "a list of operators"),
        (["anna"], "operators[0]", "a mapping"),
        ([{"name": "a"}], "operators[0].inertial", "missing key"),
        ([{"inertial": "/x"}], "operators[0].name", "missing key"),
        ([{"name": "a", "inertial": "/x", "heart": "/h"}], "operators[0].heart", "unknown key"),
        ([{"name": "a", "inertial": 3}], "operators[0].inertial", "non-empty string"),
        ([{"name": "", "inertial": "/x"}], "operators[0].name", "non-empty string"),
        ([{"name": "a", "inertial": "/x"}, {"name": "a", "inertial": "/y"}], "operators[1].name", "listed twice"),
        ([{"name": "a", "inertial": "/x"}, {"name": "b", "inertial": "/y", "ecg": "/x"}], "operators[1].ecg", "a's"),
    ],
)
def test_a_bad_operators_section_names_the_key_and_the_file(data, key, match):
    with pytest.raises(hf.ConfigError, match=match) as err:
        hf.read_operators(data, path="cell.yaml")
    assert err.value.key == key and err.value.path == "cell.yaml"


def test_a_recording_says_whose_streams_are_whose(tmp_path):
    from hdtfusion.adapters import mcap_io

    from hdtfusion.app.sim.record import operator_topics, write_session

    s = simulate(ScenarioConfig(duration_s=20.0, seed=1, operators=2, outage_s=0.0))
    write_session(tmp_path / "cell.mcap", s, progress=False, markers=False)
    ops = mcap_io.read_operators(tmp_path / "cell.mcap")
    assert [o.name for o in ops] == ["operator 1", "operator 2"]
    assert ops[1].inertial == operator_topics(2)["inertial"] and ops[1].eda == "/plux_2/ch1_eda"
    write_session(tmp_path / "one.mcap", simulate(ScenarioConfig(duration_s=20.0)), progress=False, markers=False)
    assert mcap_io.read_operators(tmp_path / "one.mcap") == ()
    with mcap_io.Recorder(tmp_path / "bad.mcap") as rec:
        with pytest.raises(ValueError, match="recorder itself"):
            rec.add_metadata("hdtfusion.recording", {})
        with pytest.raises(TypeError, match="strings"):
            rec.add_metadata("hdtfusion.operators", {"a": 1})
        rec.add_metadata("hdtfusion.operators", {"a": "[1]"})
    with pytest.raises(mcap_io.RecordingError, match="not a JSON object"):
        mcap_io.read_operators(tmp_path / "bad.mcap")


def test_wellbeing_of_a_cell_writes_one_report_per_operator(tmp_path, capsys):
    """`hdtfusion wellbeing` of a recording that names two operators: a report each, from their own
    suit and their own sensors (not the first ECG of the file for both), and an index."""
    from hdtfusion.app.cli import main
    from hdtfusion.app.sim.record import write_session

    s = simulate(ScenarioConfig(duration_s=180.0, seed=1, operators=2))
    rec = tmp_path / "cell.mcap"
    write_session(rec, s, progress=False, markers=False)
    out = tmp_path / "wb"
    assert main(["wellbeing", str(rec), "-o", str(out), "--no-plots", "-q"]) == 0
    printed = capsys.readouterr().out
    index = (out / "report.md").read_text()
    assert "[operator 1](operator_1/report.md)" in index and "ecg `/polar_h10_2/ecg`" in index
    one, two = ((out / f"operator_{n}" / "report.md").read_text() for n in (1, 2))
    assert "/xsens/skeleton" in one and "/xsens2/skeleton" in two
    assert "`/polar_h10/rr`" in one and "`/polar_h10_2/rr`" in two and "/polar_h10/rr" not in two
    assert "operator 2: " in printed and "RULA" in printed
    hrv = [(out / f"operator_{n}" / "hrv.csv").read_text() for n in (1, 2)]
    assert hrv[0] != hrv[1]  # two hearts
    (tmp_path / "ops.yaml").write_text("operators:\n  - {name: Ben, inertial: /xsens2/skeleton, rr: /polar_h10_2/rr}\n")
    assert main(["wellbeing", str(rec), "-o", str(tmp_path / "ben"), "--operators", str(tmp_path / "ops.yaml"),
                 "--no-plots", "-q"]) == 0  # fmt: skip
    ben = (tmp_path / "ben" / "ben" / "report.md").read_text()
    assert "/polar_h10_2/rr" in ben and "Electrodermal" not in ben


def test_joint_angles_and_occupancy_take_a_series_as_it_is():
    """A SkeletonSeries brings its stamps, joint ids and system: the same results as its arrays."""
    from hdtfusion.app.sim import demo_workcell
    from hdtfusion.ergonomics import joint_angles
    from hdtfusion.workcell import occupancy

    s = simulate(ScenarioConfig(duration_s=60.0, seed=3))
    P = s.truth_inertial_world
    series = hf.SkeletonSeries(s.inertial_stamps, s.inertial_ids, P, np.full(P.shape[:2], np.nan), "world", "xsens")
    a, b = joint_angles(series), joint_angles(P, "xsens")
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)
    cell = demo_workcell()
    got, want = occupancy(series, cell), occupancy(P, s.inertial_stamps, cell, system="xsens")
    np.testing.assert_array_equal(got.zone, want.zone)
    assert got.visits == want.visits
    for call, match in (
        (lambda: joint_angles(series, "kinect"), "system 'xsens'"),
        (lambda: joint_angles(series, ids=s.inertial_ids), "own joint ids"),
        (lambda: occupancy(series, s.inertial_stamps, cell), "own stamps"),
        (lambda: occupancy(P, s.inertial_stamps, cell), "`system`"),
    ):
        with pytest.raises(hf.InputError, match=match):
            call()


def test_wellbeing_of_a_cell_places_each_operator_in_the_zones(tmp_path, capsys):
    """`wellbeing --workcell` of a cell: the recording is aligned once (both suits), and each
    operator's report places their own aligned skeleton in the zones: their visits are where the
    simulator put them (half a cycle apart: at the start one works at station 1, the other at 3)."""
    import yaml

    from hdtfusion.app.cli import main
    from hdtfusion.app.sim import demo_workcell
    from hdtfusion.app.sim.record import write_session

    s = simulate(ScenarioConfig(duration_s=120.0, seed=1, operators=2))
    rec = tmp_path / "cell.mcap"
    write_session(rec, s, progress=False, markers=False)
    (tmp_path / "cell.yaml").write_text(yaml.safe_dump({"workcell": demo_workcell().to_dict()}))
    out = tmp_path / "wb"
    assert main(["wellbeing", str(rec), "-o", str(out), "--workcell", str(tmp_path / "cell.yaml"), "--no-plots",
                 "-q"]) == 0  # fmt: skip
    printed = capsys.readouterr()
    assert printed.err.count("aligning it first") == 1  # one alignment of the cell, for both
    first = {n: (out / f"operator_{n}" / "visits.csv").read_text().splitlines()[1].split(",")[0] for n in (1, 2)}
    assert first[1] == "station 1" and first[2] == "station 3", first
    assert "visits" in printed.out


def test_batch_gives_a_row_per_operator_of_a_cell(tmp_path):
    """A cell's recording in `hdtfusion batch`: one summary row per operator, each with their own
    suit's alignment (as `align` gives it) and their own well-being report and zones."""
    import yaml

    from hdtfusion.app.align_job import align_recording
    from hdtfusion.app.batch_runner import COLUMNS, process_recording
    from hdtfusion.app.sim import demo_workcell
    from hdtfusion.app.sim.record import write_session

    s = simulate(ScenarioConfig(duration_s=90.0, seed=1, operators=2))
    rec = tmp_path / "cell.mcap"
    write_session(rec, s, progress=False, markers=False)
    cell = yaml.safe_load(yaml.safe_dump(demo_workcell().to_dict()))
    row = process_recording(str(rec), str(tmp_path / "out"), workcell=cell)
    rows = row["operators"]
    assert [r["operator"] for r in rows] == ["operator 1", "operator 2"] and all(r["ok"] for r in rows)
    direct = align_recording(rec, tmp_path / "direct.mcap", progress=False)
    for r, suit in zip(rows, direct.suits.values()):
        assert set(COLUMNS) <= set(r)
        assert r["steps"] == suit.steps and r["residual_median_m"] == suit.residual_median_m
        assert 60 < r["heart_rate_bpm"] < 100 and {z["operator"] for z in r["zones"]} == {r["operator"]}
    assert rows[0]["heart_rate_bpm"] != rows[1]["heart_rate_bpm"]  # two hearts
    for n in (1, 2):
        assert (tmp_path / "out" / "wellbeing" / f"operator_{n}" / "report.md").is_file()
