"""No command ever loses an input: an output that is, holds or lies above an input or the working
folder is refused, ``--force`` or not, and ``--force`` replaces only what hdtfusion wrote."""

import os
import shutil

import pytest

import hdtfusion as hf
from hdtfusion.outputs import MARK, SafeFolder, SafeOutput, check_apart

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io

from hdtfusion.app.cli import main
from hdtfusion.app.sim import ScenarioConfig, simulate
from hdtfusion.app.sim.record import write_session


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A 20 s simulated session as an MCAP recording, copied into each test's folder."""
    path = tmp_path_factory.mktemp("src") / "session_A.mcap"
    write_session(path, simulate(ScenarioConfig(duration_s=20.0, seed=4, outage_s=0)), progress=False)
    return path


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _refused(argv, capsys, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    return err


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_an_output_folder_holding_the_recording_is_refused(source, tmp_path, capsys, force):
    """``wellbeing data/session_A.mcap -o data --force`` deleted the recording and its notes; now
    it is refused naming both, and ``batch recs -o recs`` likewise."""
    data = tmp_path / "data"
    data.mkdir()
    rec = data / "session_A.mcap"
    shutil.copy(source, rec)
    (data / "notes.txt").write_text("the operator's notes")
    before = _snapshot(data)
    _refused(["wellbeing", str(rec), "-o", str(data), "-q", "--no-plots", *force], capsys, "holds the input", str(rec))
    _refused(["batch", str(data), "-o", str(data), "-q", *force], capsys, f"is the input {data}")
    _refused(["batch", str(data), "-o", str(tmp_path), "-q", *force], capsys, "holds the input", str(data))
    assert _snapshot(data) == before
    assert not list(tmp_path.glob("*.partial*"))


@pytest.mark.parametrize("command", ["align", "recover"])
def test_a_file_command_never_writes_over_its_recording(source, tmp_path, capsys, command):
    rec = tmp_path / "s.mcap"
    shutil.copy(source, rec)
    before = rec.read_bytes()
    _refused([command, str(rec), "-o", str(rec), "-q", "--force"], capsys, f"the output {rec} is the input {rec}")
    link = tmp_path / "same.mcap"
    os.link(rec, link)  # the same file under another name
    _refused([command, str(rec), "-o", str(link), "-q", "--force"], capsys, "is the input")
    assert rec.read_bytes() == before and not list(tmp_path.glob("*.partial*"))


def test_convert_never_replaces_the_labrecorder_original(tmp_path, capsys):
    pytest.importorskip("pyxdf", reason="the [xdf] extra is not installed")
    xdf = tmp_path / "session.xdf"
    assert main(["demo", "--duration", "10", "--no-plots", "--out", str(tmp_path / "d"), "--xdf", str(xdf)]) == 0
    capsys.readouterr()
    before = xdf.read_bytes()
    _refused(["convert", str(xdf), "-o", str(xdf), "--force"], capsys, "is the input")
    assert xdf.read_bytes() == before


def test_recovering_a_partial_file_keeps_it(source, tmp_path, capsys):
    """``recover s.partial.mcap -o s.mcap``: the complete output removed the partial files earlier
    runs left, the input among them."""
    partial = tmp_path / "s.partial.mcap"
    shutil.copy(source, partial)
    assert main(["recover", str(partial), "-o", str(tmp_path / "s.mcap"), "-q"]) == 0
    assert partial.read_bytes() == source.read_bytes()
    assert mcap_io.recording_status(tmp_path / "s.mcap")["ended"] == "complete"


@pytest.mark.parametrize("where", [".", "..", "/"])
def test_the_working_folder_and_those_above_it_are_never_an_output(source, tmp_path, capsys, monkeypatch, where):
    """``demo --out . --force`` ended in a ValueError traceback and ``wellbeing ... -o .. --force``
    tried to rename the parent folder."""
    work = tmp_path / "a" / "work"
    work.mkdir(parents=True)
    shutil.copy(source, work / "here.mcap")
    monkeypatch.chdir(work)
    before = _snapshot(tmp_path)
    _refused(["demo", "--duration", "5", "--no-plots", "--out", where, "--force"], capsys, "the working folder")
    argv = ["wellbeing", "here.mcap", "-o", where, "-q", "--no-plots", "--force"]
    _refused(argv, capsys, "the output")
    assert _snapshot(tmp_path) == before


def test_a_live_session_never_records_over_the_recording_it_replays(source, tmp_path, capsys):
    rec = tmp_path / "shift.mcap"
    shutil.copy(source, rec)
    cfg = tmp_path / "session.yaml"
    cfg.write_text(f"session: {{output: {rec}, status: false}}\nsources:\n  - {{kind: mcap_replay, path: {rec}}}\n")
    before = rec.read_bytes()
    _refused(["live", "--config", str(cfg), "--force", "--duration", "2"], capsys, "is the input")
    _refused(["live", "--config", str(cfg), "-o", str(cfg), "--force", "--duration", "2"], capsys, "is the input")
    assert rec.read_bytes() == before


def test_force_replaces_a_folder_hdtfusion_wrote_and_nothing_else(source, tmp_path, capsys):
    out = tmp_path / "wb"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    argv = ["wellbeing", str(source), "-o", str(out), "-q", "--no-plots", "--force"]
    _refused(argv, capsys, "was not written by hdtfusion", MARK)
    assert (out / "thesis.tex").read_text() == "years of work"
    (out / "thesis.tex").unlink()
    assert main(argv) == 0 and (out / MARK).is_file()
    assert main(argv) == 0 and (out / "report.md").is_file()  # an earlier run's folder: replaced


def test_check_apart_holds_for_the_library_as_for_the_commands(tmp_path):
    rec = tmp_path / "d" / "r.mcap"
    rec.parent.mkdir()
    rec.write_bytes(b"x")
    for output, says in [(rec, "is the input"), (rec.parent, "holds the input"), (tmp_path, "lies above the input")]:
        with pytest.raises(hf.OutputExistsError, match=says):
            check_apart(output, [rec])
        with pytest.raises(hf.OutputExistsError, match=says):
            SafeFolder(output, force=True, inputs=[rec]) if output != rec else SafeOutput(
                output, force=True, inputs=[rec]
            )
    assert check_apart(tmp_path / "elsewhere", [rec]) == tmp_path / "elsewhere"
    assert check_apart(tmp_path / "d" / "r.mcap.out", [rec, None]).name == "r.mcap.out"
    with pytest.raises(hf.InputError, match="path to the input"):
        check_apart(tmp_path / "o", [3])
