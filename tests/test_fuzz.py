"""Fuzzing every parser with a seeded mutator under a time budget: only hdtfusion's errors come out,
and no input takes long. (The figures of a longer run are in docs/validation.md.)"""

import warnings
from pathlib import Path

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion.app.live import LiveConfig

from .fake_polar import acc_frame, ecg_frame
from .fuzzing import fuzz
from .test_xsens_stream import frame as mvn_frame

N = 400  # mutations per target here; the longer run uses 20,000
BUDGET_S = 8.0


def _file_parser(tmp: Path, fn, suffix: str):
    def parse(data: bytes):
        p = tmp / f"input{suffix}"
        p.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return fn(p)

    return parse


def _targets(tmp: Path) -> dict:
    from hdtfusion.adapters import kinect, mcap_io, xsens, xsens_stream
    from hdtfusion.adapters.plux import opensignals
    from hdtfusion.adapters.polar_h10 import heart_rate, protocol

    rng = np.random.default_rng(0)
    bvh = (
        b"HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
        b"Yrotation\n JOINT Chest\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n"
        b"   OFFSET 0 5 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.01\n0 90 0 0 0 0 0 0 0\n1 90 0 5 0 0 0 3 0\n"
    )
    kcsv = b"time,PelvisPosX,PelvisPosY,PelvisPosZ,PelvisConf\n1000,1,2,3,2\n1033,1.1,2,3,2\n"
    kjson = b'{"frames": [{"timestamp_usec": 1000, "bodies": [{"body_id": 1, "joint_positions": [[1, 2, 3]]}]}]}'
    mvnx = (
        b'<?xml version="1.0"?><mvnx><subject><segments><segment label="Pelvis" id="1"/></segments>'
        b'<frames><frame type="normal" time="0" ms="1000"><position>0 0 1</position></frame></frames>'
        b"</subject></mvnx>"
    )
    eda = (
        b'# OpenSignals Text File Format\n# {"00:07:80:4D:2E:76": {"sensor": ["EDA"], "column": ["nSeq", "DI", '
        b'"A1"], "resolution": [16], "sampling rate": 100, "label": ["A1"], "device": "biosignalsplux", '
        b'"date": "2021-10-26", "time": "23:10:06.820"}}\n# EndOfHeader\n0\t0\t32768\n1\t0\t32770\n'
    )
    mcap = tmp / "seed.mcap"
    with mcap_io.Recorder(mcap, chunk_size=1024) as rec:
        for k in range(10):
            rec.write_skeleton("/k", hf.Skeleton(np.arange(32), rng.normal(size=(32, 3)), 1000 + k / 30, "cam"))
            rec.write_skeleton("/x", hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), 1000 + k / 30, "xsens"))
        rec.write_transforms([("world", "cam", hf.Transform.identity())], 1000.0, static=True)

    def read_mcap(p):
        list(mcap_io.read_skeletons(p, "/k"))
        mcap_io.topics(p)
        mcap_io.read_frame_tree(p)
        mcap_io.recording_status(p)

    def mvn(data):
        d = xsens_stream.parse_datagram(data)
        return xsens_stream.pose_items(d.payload)

    aligner_yaml = b"weight: 0.9\nrotation_ids:\n  kinect: [0, 12, 13, 14]\n  xsens: [1, 9, 10, 11]\nmax_skew: 0.05\n"
    live_yaml = b"session: {duration: 5, status: false}\nsources:\n  - {kind: sim, speed: 2.0, duration_s: 30}\n"
    return {
        "XDF": (_file_parser(tmp, _read_xdf, ".xdf"), [_xdf_seed(tmp, rng)]),
        "BVH": (_file_parser(tmp, xsens.read_bvh, ".bvh"), [bvh]),
        "MVNX": (_file_parser(tmp, xsens.read_mvnx, ".mvnx"), [mvnx]),
        "Kinect CSV": (_file_parser(tmp, kinect.read_csv, ".csv"), [kcsv]),
        "Kinect JSON": (_file_parser(tmp, kinect.read_json, ".json"), [kjson]),
        "OpenSignals": (_file_parser(tmp, opensignals.read_opensignals, ".txt"), [eda]),
        "MCAP": (_file_parser(tmp, read_mcap, ".mcap"), [mcap.read_bytes()]),
        "aligner YAML": (_file_parser(tmp, hf.AlignerConfig.from_yaml, ".yaml"), [aligner_yaml]),
        "session YAML": (
            _file_parser(tmp, LiveConfig.from_yaml, ".yaml"),
            [live_yaml],
        ),
        "Polar PMD": (
            lambda d: protocol.parse_data_frame(d, sample_rate_hz=100),
            [ecg_frame(10**15, list(range(73))), acc_frame(10**15, [(1, 2, 3)] * 36)],
        ),
        "Polar HR": (heart_rate.parse_measurement, [bytes([0x10, 60, 0x00, 0x04, 0x10, 0x04])]),
        "MVN datagram": (mvn, [_mvn_datagram(rng)]),
    }


def _read_xdf(path):
    pytest.importorskip("pyxdf", reason="the [xdf] extra is not installed")
    from hdtfusion.adapters import xdf

    rec = xdf.read_xdf(path)
    for s in rec.streams:
        if s.is_skeleton:
            s.skeletons()


def _xdf_seed(tmp: Path, rng) -> bytes:
    """A small XDF: a MoCap stream of two joints and a numeric and a string stream, clock offsets."""
    from hdtfusion.adapters.xdf.writer import XdfWriter

    w = XdfWriter()
    chans = [{"label": f"Pelvis_{a}", "marker": "Pelvis", "type": f"Position{a.upper()}", "unit": "m"} for a in "xyz"]
    w.add_stream(1, "mocap", "MoCap", 3, 60.0, "float32", {"channels": {"channel": chans}})
    w.samples(1, 100.0 + np.arange(6) / 60, rng.normal(size=(6, 3)))
    w.add_stream(
        2, "ecg", "ECG", 1, 130.0, "float32", {"channels": {"channel": [{"label": "ECG", "unit": "microvolts"}]}}
    )
    w.samples(2, 100.0 + np.arange(8) / 130, rng.normal(size=(8, 1)))
    w.add_stream(3, "marks", "Markers", 1, 0.0, "string")
    w.samples(3, [100.5], [["go"]])
    for sid in (1, 2, 3):
        w.clock_offset(sid, 100.0, 0.25)
    path = tmp / "seed.xdf"
    w.save(path)
    return path.read_bytes()


def _mvn_datagram(rng) -> bytes:
    from .test_xsens_stream import datagram

    return datagram("02", 7, 0, True, mvn_frame(1, rng)[2], 23, 100)


@pytest.fixture(scope="module")
def targets(tmp_path_factory):
    return _targets(tmp_path_factory.mktemp("fuzz"))


@pytest.mark.parametrize(
    "name",
    [
        "XDF",
        "BVH",
        "MVNX",
        "Kinect CSV",
        "Kinect JSON",
        "OpenSignals",
        "MCAP",
        "aligner YAML",
        "session YAML",
        "Polar PMD",
        "Polar HR",
        "MVN datagram",
    ],
)
def test_only_our_errors(targets, name):
    parse, seeds = targets[name]
    for s in seeds:
        parse(s)  # the seeds themselves are valid
    report = fuzz(parse, seeds, n=N, seed=len(name), budget_s=BUDGET_S)
    assert report.tried >= 50
    assert report.foreign == [], report.foreign[0][2]
    # how long the slowest input took is measured, not asserted: `python benchmarks/fuzz.py` prints it
