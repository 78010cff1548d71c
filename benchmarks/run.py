"""hdtfusion benchmarks: per-call latency (median, p99, max) and throughput.

Run ``python benchmarks/run.py`` (``--quick`` for fewer calls, ``--only NAME`` to select). Speed is
measured here, never asserted in the test suite.
"""

from __future__ import annotations

import argparse
import gc
import math
import platform
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import hdtfusion as hf
from hdtfusion.joints import LAB_ROTATION_IDS

RESULTS: list[tuple[str, str, float, float, float, str]] = []


def timed(name: str, fn: Callable[[int], object], n: int, unit_note: str = "") -> np.ndarray:
    """Call ``fn(i)`` n times, timing each call; record median/p99/max in microseconds."""
    for i in range(min(200, n)):  # warm-up
        fn(i)
    gc.collect()
    gc.disable()
    out = np.empty(n)
    clock = time.perf_counter_ns
    try:
        for i in range(n):
            t0 = clock()
            fn(i)
            out[i] = clock() - t0
    finally:
        gc.enable()
    us = out / 1e3
    record(name, us, f"{1e6 / np.median(us):,.0f} /s {unit_note}")
    return us


def record(name: str, us: np.ndarray, note_text: str = "") -> None:
    """One latency row: median, p99 and max of ``us`` (microseconds)."""
    RESULTS.append((name, "latency", np.median(us), np.percentile(us, 99), us.max(), note_text.strip()))


def throughput(name: str, count: int, seconds: float, unit: str) -> None:
    RESULTS.append((name, "throughput", math.nan, math.nan, math.nan, f"{count / seconds:,.0f} {unit}/s"))


def note(name: str, text: str) -> None:
    RESULTS.append((name, "note", math.nan, math.nan, math.nan, text))


# --- the in-run baseline: a plain numpy Kabsch, as anyone would write it ---------------------------
def plain_numpy_kabsch(moving: np.ndarray, reference: np.ndarray):
    cm, cr = moving.mean(axis=0), reference.mean(axis=0)
    H = (moving - cm).T @ (reference - cr)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cr - R @ cm


def lab_pairs(n: int, seed: int = 0):
    """n (reference, moving) skeleton pairs with the lab mapping, noise and a slow drift."""
    rng = np.random.default_rng(seed)
    kin, xs = np.array(LAB_ROTATION_IDS["kinect"]), np.array(LAB_ROTATION_IDS["xsens"])
    pairs = []
    for k in range(n):
        mov = rng.normal(scale=0.4, size=(23, 3)) + [0, 0, 1]
        a = 1e-4 * k
        T = hf.Transform.from_quaternion([0, 0, math.sin(a / 2), math.cos(a / 2)], [1e-4 * k, 0, 0])
        ref = np.full((32, 3), np.nan)
        ref[kin] = T.apply(mov[xs - 1]) + rng.normal(scale=0.02, size=(13, 3))
        pairs.append(
            (hf.Skeleton(np.arange(32), ref, k / 30.0, "camera"), hf.Skeleton(np.arange(1, 24), mov, k / 30.0, "xsens"))
        )
    return pairs


def bench_people(pairs: list, n: int) -> None:
    """The association: three bodies at a stamp, one suit and two (hf.CellAligner)."""
    import scipy.optimize  # noqa: F401  (CellAligner imports it on its first frame set: not timed)

    def crowd(r: hf.Skeleton, stamp: float) -> list[hf.Skeleton]:
        far = hf.Skeleton(r.ids, r.positions + [1.5, 0.0, 0.0], stamp, r.frame_id)
        other = hf.Skeleton(r.ids, r.positions[::-1] + [0.0, 0.0, 1.0], stamp, r.frame_id)
        return [far, hf.Skeleton(r.ids, r.positions, stamp, r.frame_id), other]

    L = len(pairs)
    sets = [crowd(r, r.stamp) for r, _ in pairs]
    one = hf.SkeletonAligner()
    timed("align_pair, 3 bodies at the stamp", lambda i: one.align_pair(sets[i % L], pairs[i % L][1]), n)
    # two suits, three bodies: a stream of frames (stamps increase), each frame set timed
    frames = [(crowd(r, k / 30.0), hf.Skeleton(m.ids, m.positions, k / 30.0, "xsens")) for k, (r, m) in
              enumerate(pairs)]  # fmt: skip
    other = [hf.Skeleton(m.ids, m.positions[::-1].copy(), m.stamp, "xsens") for _, m in frames]
    out: list[float] = []
    clock = time.perf_counter_ns
    while len(out) < n:
        cell = hf.CellAligner(["a", "b"])
        for (bodies, mov), mov_b in zip(frames, other):
            cell.push_moving("a", mov)
            cell.push_moving("b", mov_b)
            t0 = clock()
            cell.push_reference(bodies)
            out.append((clock() - t0) / 1e3)
    us = np.array(out[:n])
    record("CellAligner.push_reference, 2 suits, 3 bodies", us, f"{1e6 / np.median(us):,.0f} /s")


def bench_core(n: int) -> None:
    pairs = lab_pairs(2000)
    kin, xs = np.array(LAB_ROTATION_IDS["kinect"]), np.array(LAB_ROTATION_IDS["xsens"])
    sets = [(m.positions[xs - 1].copy(), r.positions[kin].copy()) for r, m in pairs]
    L = len(sets)
    base = timed("plain numpy Kabsch (baseline, 13 pts)", lambda i: plain_numpy_kabsch(*sets[i % L]), n)
    timed("hf.kabsch (13 pts, validated)", lambda i: hf.kabsch(*sets[i % L]), n)

    buf = hf.ClusterBuffer(0.95, max_rotation=math.pi)
    Ts = [hf.SkeletonAligner().align_pair(r, m).frame_transform for r, m in pairs[:L]]
    timed("ClusterBuffer.push", lambda i: buf.push(Ts[i % L], i / 30.0), n)

    plain = hf.SkeletonAligner(hf.AlignerConfig(detect_flips=False))
    timed("align_pair, lab mapping without flip detection", lambda i: plain.align_pair(*pairs[i % L]), n)
    flips = hf.SkeletonAligner(hf.AlignerConfig())
    ap = timed(
        "align_pair, AlignerConfig() (lab default: flip detection)", lambda i: flips.align_pair(*pairs[i % L]), n
    )
    note("align_pair (lab default) / plain numpy Kabsch", f"{np.median(ap) / np.median(base):.2f}x (median)")
    bench_people(pairs, n)

    # memory growth over many buffer pushes
    pushes = 10**6 if n >= 10_000 else 10**5
    buf = hf.ClusterBuffer(0.95, max_rotation=math.pi)
    rng = np.random.default_rng(1)
    raw = [(T.as_quat_tuple(), tuple(T.translation.tolist())) for T in Ts]
    jumps = [hf.Transform.from_quaternion([0, 0, 0, 1], rng.uniform(-5, 5, 3)) for _ in range(50)]
    tracemalloc.start()
    for i in range(2000):
        buf.push_quat(*raw[i % L], i / 30.0)
    before = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    for i in range(2000, pushes):
        if i % 997 == 0:
            J = jumps[i % 50]
            buf.push_quat(J.as_quat_tuple(), tuple(J.translation.tolist()), i / 30.0)
        else:
            buf.push_quat(*raw[i % L], i / 30.0)
    dt = time.perf_counter() - t0
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    note(f"memory growth over {pushes:,} pushes", f"{(after - before) / 1024:.1f} KiB (traced, after warm-up)")
    throughput("ClusterBuffer pushes (under tracemalloc)", pushes - 2000, dt, "pushes")


def bench_sequence(n: int) -> None:
    """Batch alignment of the default simulated 64-minute session (the demo's input)."""
    from hdtfusion.app.demo import demo_aligner_config
    from hdtfusion.app.sim import ScenarioConfig, simulate

    session = simulate(ScenarioConfig(duration_s=3840.0 if n >= 10_000 else 600.0))
    for label, cfg, conf in (
        ("align_sequence, AlignerConfig()", hf.AlignerConfig(), False),
        ("align_sequence, demo config (flips, confidences)", demo_aligner_config(), True),
    ):
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            res = session.align(cfg, confidences=conf)
            times.append(time.perf_counter() - t0)
        throughput(f"{label} [{len(res):,} pairs, median of 5]", len(res), float(np.median(times)), "pairs")


def bench_codecs(n: int) -> None:
    """MCAP skeleton codec and Polar PMD frame parsing (pure codecs, no I/O)."""
    try:
        from hdtfusion.adapters.mcap_io import messages as M
        from hdtfusion.adapters.mcap_io.cdr import Codec
        from hdtfusion.adapters.mcap_io.ros2msg import parse_schema
    except ImportError:
        note("MCAP codec", "skipped: the [mcap] extra is not installed")
    else:
        rng = np.random.default_rng(0)
        pos = rng.normal(size=(32, 3))
        conf = rng.integers(0, 4, 32).astype(float)
        ids = np.arange(32)
        data = M.encode_stamped_skeleton(1767254400.0, "depth_camera_link", ids, pos, conf)
        timed(
            "StampedSkeleton encode (32 markers)",
            lambda i: M.encode_stamped_skeleton(1767254400.0 + i, "depth_camera_link", ids, pos, conf),
            n,
        )
        timed("StampedSkeleton decode, fast path (32 markers)", lambda i: M.decode_stamped_skeleton_fast(data), n)
        name = M.ROS_NAMES["StampedSkeleton"]
        codec = Codec(parse_schema(name, M.schema_for(name)))
        timed(
            "StampedSkeleton decode, generic codec",
            lambda i: codec.decode("hiros_skeleton_msgs/StampedSkeleton", data),
            max(n // 10, 200),
        )
    from hdtfusion.adapters.polar_h10 import protocol as pmd

    ecg = bytes([0]) + (10**18).to_bytes(8, "little") + bytes([0]) + bytes(range(219))
    timed(
        "Polar PMD ECG frame parse (73 samples)",
        lambda i: pmd.parse_data_frame(ecg, previous_timestamp_ns=10**18 - 561_538_461),
        n,
    )
    acc = bytes([2]) + (10**18).to_bytes(8, "little") + bytes([1]) + bytes(216)
    timed(
        "Polar PMD ACC frame parse (36 samples)",
        lambda i: pmd.parse_data_frame(acc, previous_timestamp_ns=10**18 - 180_000_000),
        n,
    )


def bench_live(n: int) -> None:
    from live_session import run

    run(record, note, seconds=20.0 if n >= 20_000 else 8.0)


def bench_ros2(n: int) -> None:
    from ros2_session import run

    run(record, note, seconds=30.0 if n >= 20_000 else 10.0)


def bench_ergonomics(n: int) -> None:
    """Joint angles + RULA + REBA: a whole recording in batch, and one live step (60 frames, 1 s of
    MVN, with stamps) at a time, as the live monitor scores it."""
    from hdtfusion import ergonomics as E
    from hdtfusion.app.sim import ScenarioConfig, simulate

    session = simulate(ScenarioConfig(duration_s=3840.0 if n >= 10_000 else 600.0))
    P = session.truth_inertial_world
    stamps = session.inertial_stamps
    for label, kw in (("", {}), (", with stamps (muscle use, activity)", {"stamps": stamps})):
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            a = E.joint_angles(P, "xsens")
            E.rula(a, **kw)
            E.reba(a, **kw)
            times.append(time.perf_counter() - t0)
        throughput(
            f"joint_angles + rula + reba, batch{label} [{len(P):,} frames]", len(P), float(np.median(times)), "frames"
        )
    step = 60
    steps = (len(P) - step) // step

    def one(i: int) -> None:
        k = (i % steps) * step
        a = E.joint_angles(P[k : k + step], "xsens")
        E.rula(a, stamps=stamps[k : k + step])
        E.reba(a, stamps=stamps[k : k + step])

    timed("joint_angles + rula + reba, one live step (60 frames)", one, min(n, 2_000), "steps")


def bench_physio(n: int) -> None:
    """R peaks, RR cleaning, HRV and SCRs on ten simulated minutes; the live windows' steps."""
    from hdtfusion import physio
    from hdtfusion.app.sim.physiology import beat_series, ecg_from_beats, eda_signal

    rng = np.random.default_rng(0)
    beats = beat_series(600.0, 72.0, rng, ectopic_per_min=2.0)
    ecg = ecg_from_beats(beats, 600.0, rng)
    onsets = np.arange(5.0, 595.0, 12.0)
    eda, _ = eda_signal(600.0, 1000.0, onsets, np.full(onsets.size, 0.3), rng)
    reps = 20 if n >= 10_000 else 5
    for label, fn, count, unit in (
        ("r_peaks, 10 min of 130 Hz ECG", lambda: physio.r_peaks(ecg, 130.0), ecg.size, "samples"),
        ("scr_peaks, 10 min of 1000 Hz EDA", lambda: physio.scr_peaks(eda, 1000.0), eda.size, "samples"),
        ("eda_components, 10 min of 1000 Hz EDA", lambda: physio.eda_components(eda, 1000.0), eda.size, "samples"),
    ):
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        t = float(np.median(times))
        note(label, f"{count / t:,.0f} {unit}/s: {1e3 * t:.1f} ms, {600.0 / t:,.0f} x real time")
    try:
        import neurokit2 as nk

        t0 = time.perf_counter()
        nk.ecg_peaks(ecg, sampling_rate=130)
        note("neurokit2.ecg_peaks, the same ECG (reference)", f"{1e3 * (time.perf_counter() - t0):.1f} ms")
    except ImportError:
        note("neurokit2.ecg_peaks (reference)", "neurokit2 not installed")
    _ecg_process_against_neurokit2(beats)
    rr = beats.rr_s
    m = min(n, 2_000)
    timed(f"clean_rr, 10 min [{rr.size} intervals]", lambda i: physio.clean_rr(rr), m // 4)
    timed("clean_rr + hrv_time, one 60 s window", lambda i: physio.hrv_time(physio.clean_rr(rr[:75]).nn_s), m)
    timed("hrv_frequency (Welch), 5 min", lambda i: physio.hrv_frequency(rr[:375]), m)
    timed("hrv_frequency (Lomb-Scargle), 5 min", lambda i: physio.hrv_frequency(rr[:375], method="lombscargle"), m // 4)
    for label, make, feed in (
        ("HrvWindow step (60 s, every 5 s)", physio.HrvWindow, zip(beats.rr_s, beats.times_s[1:])),
        (
            "EdaWindow step (60 s, every 5 s, 1000 Hz)",
            lambda: physio.EdaWindow(sampling_rate_hz=1000.0),
            ((eda[k : k + 100], (k + 99) / 1000.0) for k in range(0, eda.size, 100)),
        ),
    ):
        window = make()
        steps = []
        for value, stamp in feed:
            t0 = time.perf_counter_ns()
            if window.push(value, stamp):
                steps.append((time.perf_counter_ns() - t0) / 1e3)
        record(label, np.array(steps), f"{len(steps)} steps")


def bench_workcell(n: int) -> None:
    """Occupancy (zone per frame with hysteresis, visits, intrusions, robot distances) and the
    per-zone table on the demo's fused-length series, with the demo's workcell."""
    from hdtfusion.app.sim import ScenarioConfig, demo_workcell, simulate
    from hdtfusion.workcell import occupancy, per_zone

    session = simulate(ScenarioConfig(duration_s=3840.0 if n >= 10_000 else 600.0))
    P, stamps, cell = session.truth_inertial_world, session.inertial_stamps, demo_workcell()
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        occ = occupancy(P, stamps, cell, system="xsens")
        times.append(time.perf_counter() - t0)
    throughput(f"occupancy, 6 zones [{len(P):,} frames]", len(P), float(np.median(times)), "frames")
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        per_zone(occ)
        times.append(time.perf_counter() - t0)
    note("per_zone (time, visits, intrusions)", f"{1e3 * float(np.median(times)):.1f} ms")
    # live: every aligned frame through the monitor, as a session calls it on arrival; the frames
    # that begin an intrusion give their alert (the LSL marker) in that same call
    from hdtfusion.app.workcell_live import WorkcellMonitor

    monitor = WorkcellMonitor(cell)
    ids = np.arange(1, 24)
    frames = min(len(P), 60 * 600)
    every, alerts = [], []
    for k in range(frames):
        skel = hf.Skeleton(ids, P[k], float(stamps[k]), "world")
        t0 = time.perf_counter_ns()
        out = monitor.push(skel, rula_level=1)
        dt = (time.perf_counter_ns() - t0) / 1e3
        every.append(dt)
        if any(item.kind == "marker" for item in out):
            alerts.append(dt)
    record(f"WorkcellMonitor.push, one aligned frame [{frames:,}]", np.array(every))
    if alerts:
        record(f"  frame that begins an intrusion: to its alert [{len(alerts)}]", np.array(alerts))


def _ecg_process_against_neurokit2(beats) -> None:
    """``physio.ecg_process`` and neurokit2's ``ecg_process`` on the same 30 minutes at 360 Hz (a
    MIT-BIH record from the shared data when present, else the simulated ECG resampled), in turn."""
    from scipy.signal import resample_poly

    from hdtfusion import physio

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from wfdb_records import read_signal

    record = Path(__file__).resolve().parents[2] / "shared" / "data" / "mitbih-arrhythmia-3" / "106"
    if record.with_suffix(".dat").exists():
        ecg, fs, what = *read_signal(record), "MIT-BIH 106"
    else:
        from hdtfusion.app.sim.physiology import beat_series, ecg_from_beats

        rng = np.random.default_rng(1)
        ecg = resample_poly(ecg_from_beats(beat_series(1800.0, 72.0, rng), 1800.0, rng), 36, 13)
        fs, what = 360.0, "simulated"
    t0 = time.perf_counter()
    physio.ecg_process(ecg, fs)
    ours = time.perf_counter() - t0
    try:
        import neurokit2 as nk
    except ImportError:
        note(f"ecg_process, 30 min at 360 Hz ({what})", f"{1e3 * ours:.0f} ms; neurokit2 not installed")
        return
    t0 = time.perf_counter()
    nk.ecg_process(ecg, sampling_rate=int(fs))
    theirs = time.perf_counter() - t0
    note(
        f"ecg_process, 30 min at 360 Hz ({what})",
        f"{1e3 * ours:.0f} ms; neurokit2.ecg_process {1e3 * theirs:.0f} ms; ratio {ours / theirs:.3f}",
    )


def bench_offline(n: int) -> None:
    """Offline jobs against a plain read of the same file with the ``mcap`` package (every message,
    each payload touched), in turn, on a simulated recording (10 min, 2 min with --quick, or
    ``--offline-minutes``): reading a skeleton topic per message and as arrays, ``align`` and
    ``wellbeing``; then ``hdtfusion align`` and ``hdtfusion wellbeing`` as processes of their own
    (with their peak memory), and ``hdtfusion batch`` with two workers over four 10-minute
    recordings (2 with --quick) against ``align`` on them one after another. Medians of three runs
    (one with --quick)."""
    import tempfile

    from hdtfusion.adapters import mcap_io

    from hdtfusion.app.align_job import align_recording
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session
    from hdtfusion.app.wellbeing import score_recording

    batch_minutes = 10.0 if n >= 10_000 else 2.0
    minutes = OFFLINE_MINUTES or batch_minutes
    runs = 3 if n >= 10_000 else 1
    with tempfile.TemporaryDirectory() as d:
        rec = Path(d) / "session.mcap"
        write_session(rec, simulate(ScenarioConfig(duration_s=60 * minutes)), progress=False)

        def plain() -> None:
            from mcap.reader import make_reader

            with open(rec, "rb") as f:
                for _s, _c, m in make_reader(f).iter_messages():
                    len(m.data)

        def median_s(fn) -> float:
            out = []
            for _ in range(runs):
                t0 = time.perf_counter()
                fn()
                out.append(time.perf_counter() - t0)
            return float(np.median(out))

        base = median_s(plain)
        note(f"plain read, mcap package [{minutes:.0f} min recording]", f"{base:.2f} s (the unit below)")
        jobs = [
            (
                "read_skeletons /xsens/skeleton (objects)",
                lambda: sum(1 for _ in mcap_io.read_skeletons(rec, "/xsens/skeleton")),
            ),
            (
                "read_skeleton_series /xsens/skeleton (arrays)",
                lambda: mcap_io.read_skeleton_series(rec, "/xsens/skeleton"),
            ),
            (
                "align (batch, the default)",
                lambda: align_recording(rec, Path(d) / "a.mcap", progress=False, replace=True),
            ),
            ("wellbeing (ergonomics and physiology)", lambda: score_recording(rec, progress=False)),
        ]
        for label, fn in jobs:
            t = median_s(fn)
            note(label, f"{t:.2f} s, {t / base:.1f}x the plain read")
        cli = [sys.executable, "-m", "hdtfusion"]
        runs_of = [
            _child(cli + ["align", str(rec), "-o", str(Path(d) / "c.mcap"), "--force", "-q"]) for _ in range(runs)
        ]
        t, rss = float(np.median([r[0] for r in runs_of])), max(r[1] for r in runs_of)
        note(
            "hdtfusion align (a process of its own)",
            f"{t:.2f} s, {t / base:.1f}x the plain read, peak RSS {rss:.0f} MB",
        )
        well = [str(rec), "-o", str(Path(d) / "w"), "--no-plots", "--force", "-q"]
        runs_of = [_child(cli + ["wellbeing", *well]) for _ in range(runs)]
        t, rss = float(np.median([r[0] for r in runs_of])), max(r[1] for r in runs_of)
        note(
            "hdtfusion wellbeing --no-plots (a process)",
            f"{t:.2f} s, {t / base:.1f}x the plain read, peak RSS {rss:.0f} MB",
        )
        _bench_batch(Path(d), batch_minutes, cli)


#: Runs a command from a small interpreter and prints its wall time and peak RSS: a process forked
#: from this one would count this process's memory at the fork in its own peak (Linux keeps the
#: high-water mark across exec), and this one holds the simulated recordings.
_LAUNCH = (
    "import resource, subprocess, sys, time\n"
    "t0 = time.perf_counter()\n"
    "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL)\n"
    "print(time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    "sys.exit(r.returncode)\n"
)


def _child(cmd: list[str]) -> tuple[float, float]:
    """Run a command; return its wall time (s) and its peak resident memory (MB, Linux and macOS)."""
    import subprocess

    proc = subprocess.run([sys.executable, "-c", _LAUNCH, *cmd], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr}")
    wall, rss = proc.stdout.split()
    return float(wall), float(rss) / (1e6 if sys.platform == "darwin" else 1e3)


def _bench_batch(d: Path, minutes: float, cli: list[str]) -> None:
    """``hdtfusion batch`` with 2 workers over four recordings against ``align`` on them one after another."""
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    folder = d / "four"
    folder.mkdir()
    for k in range(4):
        write_session(
            folder / f"r{k}.mcap", simulate(ScenarioConfig(duration_s=60 * minutes, seed=20 + k)), progress=False
        )
    serial = sum(
        _child(cli + ["align", str(p), "-o", str(d / "s.mcap"), "--force", "-q"])[0]
        for p in sorted(folder.glob("*.mcap"))
    )
    batch, _ = _child(
        cli + ["batch", str(folder), "-o", str(d / "out"), "--workers", "2", "--no-wellbeing", "--force", "-q"]
    )
    note(
        f"hdtfusion batch --workers 2, four {minutes:.0f}-min recordings",
        f"{batch:.1f} s against {serial:.1f} s for align one after another: {batch / serial:.2f}x",
    )


#: The offline group's single recording, in minutes (``--offline-minutes``; None: 10, 2 with --quick).
OFFLINE_MINUTES: float | None = None

BENCHES: dict[str, Callable[[int], None]] = {
    "core": bench_core,
    "sequence": bench_sequence,
    "codecs": bench_codecs,
    "ergonomics": bench_ergonomics,
    "physio": bench_physio,
    "workcell": bench_workcell,
    "offline": bench_offline,
    "live": bench_live,
    "ros2": bench_ros2,
}


def print_table() -> None:
    print(f"\n{'operation':<52} {'median µs':>10} {'p99 µs':>9} {'max µs':>9}  rate / note")
    print("-" * 110)
    for name, kind, med, p99, mx, extra in RESULTS:
        if kind == "latency":
            print(f"{name:<52} {med:>10.1f} {p99:>9.1f} {mx:>9.1f}  {extra}")
        else:
            print(f"{name:<52} {'':>10} {'':>9} {'':>9}  {extra}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="2,000 calls per operation instead of 20,000")
    parser.add_argument("--only", action="append", choices=sorted(BENCHES), help="run only these groups")
    parser.add_argument(
        "--offline-minutes",
        type=float,
        metavar="M",
        help="the offline group's recording lasts M minutes (64: the hour-long session); batch keeps four of 10",
    )
    args = parser.parse_args(argv)
    global OFFLINE_MINUTES
    OFFLINE_MINUTES = args.offline_minutes
    n = 2_000 if args.quick else 20_000
    print(
        f"hdtfusion {hf.__version__} | Python {platform.python_version()} | numpy {np.__version__} | "
        f"{platform.machine()} | {n:,} calls per operation"
    )
    for name in args.only or list(BENCHES):
        BENCHES[name](n)
    print_table()
    return 0


if __name__ == "__main__":
    sys.exit(main())
