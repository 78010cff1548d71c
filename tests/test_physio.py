"""Physiological indicators against known truth, the real recordings, and neurokit2."""

import csv
import math

import neurokit2 as nk
import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion import physio
from hdtfusion.app.sim.physiology import SCR_PEAK_S, beat_series, ecg_from_beats, eda_signal
from hdtfusion.physio import clean_rr, eda_components, hrv_frequency, hrv_time, r_peaks, scr_peaks
from hdtfusion.physio.ecg import RELEARN_S
from hdtfusion.physio.evaluation import match_events

from .helpers import real_data, sweep_settings


def _lcs_matches(a_ms: np.ndarray, b_ms: np.ndarray, tol_ms: float) -> int:
    """How many of ``a`` pair, in order, with an element of ``b`` within ``tol_ms``."""
    prev = np.zeros(len(b_ms) + 1, dtype=np.int64)
    for x in a_ms:
        ok = np.abs(b_ms - x) <= tol_ms
        cur = np.zeros_like(prev)
        for j in range(len(b_ms)):
            cur[j + 1] = max(prev[j + 1], cur[j], prev[j] + 1 if ok[j] else 0)
        prev = cur
    return int(prev[-1])


# ----------------------------------------------------------------------------------- R peaks


def test_r_peaks_reproduce_the_polar_h10s_own_rr_on_a_real_recording():
    folder = real_data("polar-h10-detectpvc")
    data = np.loadtxt(folder / "ecg.csv", delimiter=",", skiprows=1)
    t, ecg = data[:, 0], data[:, 1]
    with open(folder / "hr_rr.csv") as f:
        strap = np.array([float(r["rr_ms"]) for r in csv.DictReader(f) if r["rr_ms"]])
    assert len(strap) == 798
    peaks = r_peaks(ecg, 130.0)
    share = _lcs_matches(strap, 1000 * np.diff(t[peaks]), 12.0) / len(strap)
    print(f"strap RR reproduced within 12 ms: {100 * share:.2f} % of {len(strap)}")
    assert share >= 0.99


@pytest.mark.parametrize("fs", [130.0, 200.0, 250.0, 360.0, 1000.0])
def test_the_qrs_derivative_has_pan_and_tompkins_response_in_hertz_at_every_rate(fs):
    """A sine of f Hz comes out scaled by |H(f)| = (2 sin 2πfT + sin 4πfT) / 4T (T = 5 ms) whatever
    the rate; at 200 Hz it is their difference equation on the samples."""
    from hdtfusion.physio.ecg import DERIVATIVE_S, derivative

    t = np.arange(round(20 * fs)) / fs
    inner = slice(round(5 * fs), round(15 * fs))  # away from the ends
    for f in (5.0, 15.0, 25.0, 40.0):
        if f >= 0.4 * fs:
            continue
        w = 2 * np.pi * f
        gain = (2 * np.sin(w * DERIVATIVE_S) + np.sin(2 * w * DERIVATIVE_S)) / (4 * DERIVATIVE_S)
        got = derivative(np.sin(w * t), fs)
        np.testing.assert_allclose(got[inner], gain * np.cos(w * t[inner]), atol=1e-4 * gain)
    if fs == 200.0:
        x = np.random.default_rng(0).standard_normal(round(20 * fs))
        x = np.convolve(x, np.hanning(15), mode="same")  # smooth, as a band-passed ECG is
        pt = (2 * (x[3:-1] - x[1:-3]) + x[4:] - x[:-4]) / (8 * DERIVATIVE_S)
        np.testing.assert_allclose(derivative(x, fs)[2:-2][inner], pt[inner], atol=1e-9 * np.abs(pt).max())


def test_the_qrs_derivative_refuses_what_is_not_a_signal():
    from hdtfusion.physio.ecg import derivative

    with pytest.raises(hf.InputError, match="at least 2 samples"):
        derivative([1.0], 100.0)
    with pytest.raises(hf.InputError, match="finite"):
        derivative([1.0, np.nan, 2.0], 100.0)
    with pytest.raises(hf.InputError, match="sampling_rate_hz"):
        derivative([1.0, 2.0], -1.0)


@pytest.mark.parametrize("seed", range(3))
def test_r_peaks_on_a_noisy_synthetic_ecg_with_ectopic_beats(seed):
    rng = np.random.default_rng(seed)
    beats = beat_series(300, lambda t: 75 + 15 * np.sin(2 * np.pi * t / 150), rng, ectopic_per_min=4)
    ecg = ecg_from_beats(beats, 300, rng, noise_uV=25, wander_uV=400, mains_uV=60, bursts_per_min=3, burst_uV=150)
    peaks = r_peaks(ecg, 130.0)
    f1, errors = match_events(peaks / 130.0, beats.times_s, 0.05)
    assert beats.ectopic.sum() >= 10
    assert f1 >= 0.995
    assert np.median(errors) <= 1 / 130.0


@settings(max_examples=20, deadline=None)
@given(scale=st.floats(0.05, 50), offset=st.floats(-5000, 5000))
def test_r_peaks_do_not_depend_on_gain_or_offset(scale, offset):
    rng = np.random.default_rng(7)
    beats = beat_series(30, 70, rng)
    ecg = ecg_from_beats(beats, 30, rng).astype(float)
    np.testing.assert_array_equal(r_peaks(scale * ecg + offset, 130.0), r_peaks(ecg, 130.0))


@pytest.mark.parametrize(
    ("ecg", "rate", "match"),
    [
        (np.zeros((200, 2)), 130.0, "shape"),
        (np.r_[np.zeros(100), np.nan, np.zeros(100)], 130.0, "finite"),
        (np.zeros(200), 25.0, "at least 50 Hz"),
        (np.zeros(50), 130.0, "at least 130 samples"),
        (np.zeros(200), -1.0, "sampling_rate_hz"),
    ],
)
def test_r_peaks_reject_bad_input(ecg, rate, match):
    with pytest.raises(hf.InputError, match=match):
        r_peaks(ecg, rate)


def test_r_peaks_of_a_flat_line_are_none():
    assert len(r_peaks(np.zeros(1300), 130.0)) == 0


# ----------------------------------------------------------------------------------- HRV


@pytest.mark.filterwarnings(
    "ignore:invalid value encountered in scalar divide:RuntimeWarning"
)  # neurokit2's SDNN/RMSSD
@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.integers(350, 1500), min_size=3, max_size=300),
)
def test_hrv_time_equals_neurokit2(rr_ms):
    rr_ms = np.array(rr_ms)
    ours = hrv_time(rr_ms / 1000.0)
    peaks = np.concatenate(([1000], 1000 + np.cumsum(rr_ms)))  # sample indices at 1 kHz
    ref = nk.hrv_time(peaks, sampling_rate=1000).iloc[0]
    for name, col in [
        ("mean_nn_ms", "HRV_MeanNN"),
        ("sdnn_ms", "HRV_SDNN"),
        ("rmssd_ms", "HRV_RMSSD"),
        ("sdsd_ms", "HRV_SDSD"),
        ("pnn50", "HRV_pNN50"),
        ("pnn20", "HRV_pNN20"),
    ]:
        assert getattr(ours, name) == pytest.approx(ref[col], rel=1e-9, abs=1e-9), name
    assert ours.mean_hr_bpm == pytest.approx(60000 / ref["HRV_MeanNN"])
    assert ours.n == len(rr_ms)


def test_hrv_time_definitions_by_hand():
    h = hrv_time([0.8, 0.9, 0.8, 0.7])
    assert h.mean_nn_ms == pytest.approx(800)
    assert h.rmssd_ms == pytest.approx(100)
    assert h.pnn50 == pytest.approx(75)  # 3 differences > 50 ms over 4 intervals
    assert h.mean_hr_bpm == pytest.approx(75)


def _modulated(lf_ms, hf_ms, duration=300.0, mean=0.8):
    t = [0.0]
    while t[-1] < duration:
        x = t[-1]
        t.append(x + mean + 1e-3 * (lf_ms * np.sin(2 * np.pi * 0.1 * x) + hf_ms * np.sin(2 * np.pi * 0.25 * x)))
    return np.diff(t)


@pytest.mark.parametrize("method", ["welch", "lombscargle"])
@pytest.mark.parametrize(("lf", "hf_"), [(30, 20), (10, 40), (40, 10)])
def test_hrv_frequency_recovers_sinusoidal_modulations(method, lf, hf_):
    f = hrv_frequency(_modulated(lf, hf_), method=method)
    assert f.lf_ms2 == pytest.approx(lf**2 / 2, rel=0.15)
    assert f.hf_ms2 == pytest.approx(hf_**2 / 2, rel=0.15)
    assert f.lf_nu + f.hf_nu == pytest.approx(100)
    assert f.lf_hf == pytest.approx(f.lf_ms2 / f.hf_ms2)
    assert np.isnan(f.vlf_ms2)  # 5 minutes cannot resolve 0.0033 Hz


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(("lf", "hf_"), [(30, 20), (10, 40), (40, 10)])
def test_welch_band_powers_beside_neurokit2s_with_the_nearest_settings(lf, hf_, capsys):
    """neurokit2's Welch HRV with its series resampled at our 4 Hz and its powers left in ms²
    (``normalize=False``; by default it resamples at 100 Hz and normalises, giving 0.01 for 450 ms²).
    The rest differs by design (docs/physiology.md): quadratic interpolation, the mean removed
    once instead of a line per segment, segments of half the series, nfft twice a segment. Both
    find the known powers A²/2 of the modulations."""
    rr = _modulated(lf, hf_)
    ours = hrv_frequency(rr)
    ms = np.round(rr * 1000).astype(int)  # neurokit2 takes the beats as sample indices (1 kHz)
    peaks = np.concatenate(([1000], 1000 + np.cumsum(ms)))
    ref = nk.hrv_frequency(peaks, sampling_rate=1000, psd_method="welch", interpolation_rate=4, normalize=False)
    ref = ref.iloc[0]
    with capsys.disabled():
        print(
            f"\nLF/HF ms², truth {lf**2 / 2:g}/{hf_**2 / 2:g}: hdtfusion {ours.lf_ms2:.1f}/{ours.hf_ms2:.1f}, "
            f"neurokit2 {ref['HRV_LF']:.1f}/{ref['HRV_HF']:.1f}"
        )
    for mine, theirs, truth in [(ours.lf_ms2, ref["HRV_LF"], lf**2 / 2), (ours.hf_ms2, ref["HRV_HF"], hf_**2 / 2)]:
        assert mine == pytest.approx(truth, rel=0.02)
        assert theirs == pytest.approx(truth, rel=0.03)
        assert mine == pytest.approx(theirs, rel=0.03)


def test_hrv_rejects_milliseconds_and_short_series():
    with pytest.raises(hf.InputError, match="milliseconds"):
        hrv_time([800, 810, 790])
    with pytest.raises(hf.InputError, match="at least 2"):
        hrv_time([0.8])
    with pytest.raises(hf.InputError, match="method"):
        hrv_frequency(np.full(100, 0.8), method="fft")


# ----------------------------------------------------------------------------------- artefacts


def _inject(rr, rng, n):
    """Ectopic pairs, missed and extra beats at separated places; returns the series and marks."""
    positions = set(rng.choice(np.arange(10, len(rr) - 10, 12), n, replace=False).tolist())
    out, marks, j = [], [], 0
    while j < len(rr):
        if j in positions:
            kind = ("ectopic", "missed", "extra")[len(marks) % 3]
            marks.append((len(out), kind))
            if kind == "ectopic":
                c = rng.uniform(0.55, 0.75) * rr[j]
                out += [c, rr[j] + rr[j + 1] - c]
                j += 2
            elif kind == "missed":
                out.append(rr[j] + rr[j + 1])
                j += 2
            else:
                c = rng.uniform(0.3, 0.7)
                out += [c * rr[j], (1 - c) * rr[j]]
                j += 1
        else:
            out.append(rr[j])
            j += 1
    return np.array(out), marks


def test_clean_rr_finds_and_corrects_injected_artefacts():
    found = injected = false = total = 0
    errors = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        rr = beat_series(600, lambda t: 70 + 10 * np.sin(2 * np.pi * t / 200), rng).rr_s
        series, marks = _inject(rr, rng, 15)
        clean = clean_rr(series)
        flagged = dict(zip(clean.artefacts.tolist(), clean.kinds))
        hit = set()
        for i, kind in marks:
            near = {i, i + 1} & set(flagged)
            found += bool(near)
            hit |= near
            if i in flagged:
                assert flagged[i] == kind
        injected += len(marks)
        false += len(set(flagged) - hit)
        total += len(series)
        assert clean.nn_s.sum() == pytest.approx(series.sum(), abs=0.5)  # the beats keep their timing
        errors.append(hrv_time(clean.nn_s).rmssd_ms / hrv_time(rr).rmssd_ms - 1)
    print(
        f"found {found}/{injected}, false flags {false}/{total}, RMSSD errors {np.round(100 * np.array(errors), 1)} %"
    )
    assert found / injected >= 0.95
    assert false / total <= 0.01
    assert np.max(np.abs(errors)) <= 0.10


def test_clean_rr_leaves_a_clean_series_alone_and_short_ones_unchanged():
    rr = beat_series(300, 65, np.random.default_rng(3)).rr_s
    c = clean_rr(rr)
    assert len(c.artefacts) <= 0.01 * len(rr)
    np.testing.assert_array_equal(clean_rr([0.8, 0.9, 0.8]).nn_s, [0.8, 0.9, 0.8])
    assert "NN intervals" in repr(c)


def test_clean_rr_corrects_each_kind_as_documented():
    base = np.full(40, 0.8) + 0.01 * np.sin(np.arange(40))
    rr = base.copy()
    rr[10], rr[11] = 0.5, 1.1  # premature beat and its compensatory pause
    c = clean_rr(rr)
    assert c.artefacts.tolist() == [10] and c.kinds == ("ectopic",)
    assert c.nn_s[10] == c.nn_s[11] == pytest.approx(0.8)
    missed = np.r_[base[:20], 1.6, base[22:]]
    c = clean_rr(missed)
    assert c.kinds == ("missed",) and len(c.nn_s) == len(missed) + 1
    extra = np.r_[base[:20], 0.3, 0.5, base[21:]]
    c = clean_rr(extra)
    assert c.kinds == ("extra",) and len(c.nn_s) == len(extra) - 1


def test_clean_rr_cleans_each_run_between_breaks_on_its_own():
    """With breaks, each run of contiguous intervals is cleaned as a series of its own: the result is
    the runs' results end to end, their artefacts at the input's indices, the runs marked."""
    rng = np.random.default_rng(0)
    runs = [
        0.8 + 0.01 * rng.standard_normal(100),
        0.6 + 0.01 * rng.standard_normal(3),
        0.7 + 0.02 * rng.standard_normal(80),
    ]
    runs[0][50], runs[0][51] = 0.55, 1.05  # a premature beat and its pause
    runs[2][20] = 1.4  # a missed beat
    rr = np.concatenate(runs)
    breaks = np.zeros(rr.size, dtype=bool)
    breaks[[100, 103]] = True
    c = clean_rr(rr, breaks=breaks)
    parts = [clean_rr(r) for r in runs]
    np.testing.assert_array_equal(c.nn_s, np.concatenate([p.nn_s for p in parts]))
    assert c.kinds == sum((p.kinds for p in parts), ()) and {"ectopic", "missed"} <= set(c.kinds)
    assert c.artefacts.tolist() == [*parts[0].artefacts, *(parts[2].artefacts + 103)]
    assert c.breaks is not None and c.breaks.size == c.nn_s.size
    assert np.flatnonzero(c.breaks).tolist() == [len(parts[0].nn_s), len(parts[0].nn_s) + 3]
    assert clean_rr(rr).breaks is None and clean_rr(rr, breaks=np.zeros(rr.size, bool)).breaks is None
    with pytest.raises(hf.InputError, match="breaks"):
        clean_rr(rr, breaks=breaks[:-1])


def test_ecg_process_takes_a_stretch_without_ecg_for_a_gap():
    """Twenty seconds with no ECG at all (a flat line) in neurokit2's simulated ECG: no interval
    spans it (it used to be refused as an RR interval of 20 s, and the whole record with it), the
    heart rate is NaN across it, and the HRV is that of the two runs on either side."""
    ecg = nk.ecg_simulate(duration=180, sampling_rate=130, heart_rate=70, noise=0.02, random_state=6)
    ecg[60 * 130 : 80 * 130] = 0.0
    res = hf.physio.ecg_process(ecg, 130.0)
    gap = res.rr_s >= 5.0
    assert gap.sum() == 1 and 19.0 < res.rr_s[gap][0] < 21.0
    assert np.isnan(res.heart_rate_bpm[1:][gap]).all() and np.isnan(res.heart_rate_per_sample_bpm[70 * 130])
    assert np.isfinite(res.heart_rate_per_sample_bpm[30 * 130]) and np.isfinite(
        res.heart_rate_per_sample_bpm[120 * 130]
    )
    assert res.cleaning.breaks is not None and res.cleaning.breaks.sum() == 1
    assert res.time == hrv_time(res.nn_s, breaks=res.cleaning.breaks)
    assert 60 < res.time.mean_hr_bpm < 80


def test_ecg_process_names_an_artefact_after_a_gap_at_its_own_interval():
    """A beat lost after a gap (its QRS flattened) is a missed beat whose index is that of its
    interval in ``rr_s``, the gap counted: the runs are cleaned without the gap's interval, and their
    artefacts mapped back (unmapped, the index would name the interval before)."""
    ecg = nk.ecg_simulate(duration=180, sampling_rate=130, heart_rate=70, noise=0.02, random_state=6)
    ecg[60 * 130 : 80 * 130] = 0.0
    found = r_peaks(ecg, 130.0)
    lost = int(found[np.argmin(np.abs(found - 100 * 130))])
    ecg[lost - 20 : lost + 20] = np.median(ecg[lost - 60 : lost + 60])
    res = hf.physio.ecg_process(ecg, 130.0)
    (gap,) = np.flatnonzero(res.rr_s >= 5.0)
    assert res.peaks[gap] <= 61 * 130 and res.peaks[gap + 1] >= 79 * 130  # the flat stretch
    k = int(res.cleaning.artefacts[list(res.cleaning.kinds).index("missed")])
    assert res.peaks[k] < lost < res.peaks[k + 1]


def test_a_recordings_hrv_does_not_span_a_gap_in_its_ecg_stream():
    """A recording's ECG stream with 20 s of chunks missing: the whole-record HRV of the report
    takes the intervals on either side as two runs (no successive difference across the gap)."""
    from hdtfusion.app.physiology_report import physiology_of_recording

    ecg = nk.ecg_simulate(duration=240, sampling_rate=130, heart_rate=70, noise=0.02, random_state=8)
    chunks = [
        {"values": ecg[k * 130 : (k + 1) * 130], "stamps": 1e9 + np.arange(k * 130, (k + 1) * 130) / 130.0}
        for k in range(240)
        if not 100 <= k < 120
    ]
    for c in chunks:
        c["sample_rate"] = 130.0
    res = physiology_of_recording(
        "unused.mcap", signals={"/ecg": chunks}, kinds={"ecg": "/ecg"}, progress=False, window_s=60.0
    )
    clean = res.hrv_whole["cleaning"]
    assert clean.breaks is not None and clean.breaks.sum() == 1
    assert res.hrv_whole["time"] == hrv_time(clean.nn_s, breaks=clean.breaks)
    assert 60 < res.hrv_whole["time"].mean_hr_bpm < 80


# ----------------------------------------------------------------------------------- EDA


@pytest.mark.parametrize("rate", [100, 1000])
def test_scr_and_tonic_on_synthetic_conductance(rate):
    f1s, amp_errors, tonic_errors = [], [], []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        onsets = np.cumsum(rng.uniform(4, 25, 60))
        onsets = onsets[onsets < 290]
        amps = rng.uniform(0.05, 1.0, len(onsets))
        eda, tonic = eda_signal(300, rate, onsets, amps, rng)
        scr = scr_peaks(eda, rate)
        f1, _ = match_events(scr.onset_s, onsets, 1.0)
        f1s.append(f1)
        for k, t in enumerate(onsets):
            j = np.argmin(np.abs(scr.onset_s - t))
            if abs(scr.onset_s[j] - t) <= 1.0:
                amp_errors.append(scr.amplitude_uS[j] / amps[k] - 1)
        tonic_errors.append(np.median(np.abs(eda_components(eda, rate).tonic_uS - tonic)))
    print(f"{rate} Hz: onset F1 {np.round(f1s, 3)}, median |amplitude error| {np.median(np.abs(amp_errors)):.3f}")
    assert np.mean(f1s) >= 0.93
    assert np.median(np.abs(amp_errors)) <= 0.20
    assert np.median(tonic_errors) <= 0.2


def test_an_isolated_scr_is_measured_exactly():
    rng = np.random.default_rng(0)
    eda, _ = eda_signal(60, 100, np.array([20.0]), np.array([0.5]), rng, drift_uS=0.0, noise_uS=0.0)
    scr = scr_peaks(eda, 100)
    assert len(scr) == 1
    assert scr.onset_s[0] == pytest.approx(20.0, abs=0.5)
    assert scr.peak_s[0] == pytest.approx(20.0 + SCR_PEAK_S, abs=0.3)
    assert scr.amplitude_uS[0] == pytest.approx(0.5, rel=0.05)
    assert 2.0 < scr.recovery_time_s[0] < 6.0
    parts = eda_components(eda, 100)
    np.testing.assert_allclose(parts.tonic_uS + parts.phasic_uS, eda)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(10, 5990), min_size=1, max_size=8), st.floats(-20, 20).filter(lambda v: abs(v) > 0.5))
def test_single_sample_glitches_never_become_scrs(where, jump):
    rng = np.random.default_rng(1)
    onsets = np.array([10.0, 30.0, 45.0])
    eda, _ = eda_signal(60, 100, onsets, np.array([0.3, 0.6, 0.2]), rng)
    glitched = eda.copy()
    glitched[np.array(where)] += jump
    a, b = scr_peaks(eda, 100), scr_peaks(glitched, 100)
    np.testing.assert_allclose(b.onset_s, a.onset_s, atol=0.25)  # a block median may pick a neighbour
    np.testing.assert_allclose(b.amplitude_uS, a.amplitude_uS, atol=0.01)


def test_the_hot_surface_response_is_found_and_no_glitch_is_one():
    folder = real_data("plux-opensignals-eda")
    eda = np.loadtxt(folder / "eda_hot_surface.csv", delimiter=",", skiprows=1)[:, 2]
    scr = scr_peaks(eda, 1000)
    big = np.flatnonzero(scr.amplitude_uS > 3.0)
    assert len(big) == 1
    print(f"hot surface: {scr}; the large one {scr.amplitude_uS[big[0]]:.2f} µS from {scr.onset_s[big[0]]:.2f} s")
    assert 5.0 < scr.onset_s[big[0]] < 8.0 and 10.0 < scr.peak_s[big[0]] < 12.0
    # the four single-sample glitches (to 24.9 µS and 1.2 µS) change nothing: with each replaced by
    # the mean of its neighbours, the same responses come out
    repaired = eda.copy()
    for row in (999, 9999, 10099, 10106):
        assert abs(eda[row] - eda[row - 1]) > 8.0  # (a glitch indeed)
        repaired[row] = 0.5 * (eda[row - 1] + eda[row + 1])
    again = scr_peaks(repaired, 1000)
    np.testing.assert_array_equal(again.onset_s, scr.onset_s)
    np.testing.assert_allclose(again.amplitude_uS, scr.amplitude_uS, atol=1e-4)


def test_the_slow_signal_response():
    folder = real_data("plux-opensignals-eda")
    eda = np.loadtxt(folder / "eda_slow_signal.csv", delimiter=",", skiprows=1)[:, 2]
    scr = scr_peaks(eda, 100, amplitude_min_uS=0.1)
    assert len(scr) == 1  # the 0.56 µS rise from about 22 s to 24 s
    assert scr.onset_s[0] == pytest.approx(22.0, abs=0.3) and scr.peak_s[0] == pytest.approx(24.1, abs=0.3)
    assert scr.amplitude_uS[0] == pytest.approx(0.56, abs=0.05)


def test_eda_rejects_bad_input():
    with pytest.raises(hf.InputError, match="finite"):
        scr_peaks([1.0, np.nan, 1.0, 1.0], 10)
    with pytest.raises(hf.InputError, match="amplitude_min_uS"):
        scr_peaks(np.ones(100), 10, amplitude_min_uS=0)
    with pytest.raises(hf.InputError, match="sampling_rate_hz"):
        eda_components(np.ones(100), 0.5)


# ----------------------------------------------------------------------------------- windows


def test_hrv_window_steps_and_values():
    rng = np.random.default_rng(2)
    beats = beat_series(400, 70, rng, ectopic_per_min=2)
    w = hf.physio.HrvWindow(window_s=60, step_s=5)
    out = []
    for end, rr in zip(beats.times_s[1:], beats.rr_s):
        out += w.push(rr, end)
    stamps = np.array([r.stamp for r in out])
    np.testing.assert_allclose(np.diff(stamps), 5.0)
    last = out[-1]
    inside = (beats.times_s[1:] > last.stamp - 60) & (beats.times_s[1:] <= last.stamp)
    truth = hrv_time(clean_rr(beats.rr_s[inside]).nn_s)
    assert last.rmssd_ms == pytest.approx(truth.rmssd_ms)
    assert last.heart_rate_bpm == pytest.approx(truth.mean_hr_bpm)
    assert last.n_beats == inside.sum()
    assert np.isfinite(last.lf_ms2) and np.isfinite(last.hf_ms2)


def test_hrv_window_notifications_with_several_intervals_and_gaps():
    w = hf.physio.HrvWindow(window_s=30, step_s=5)
    assert w.push([], 0.0) == []
    out = w.push([0.8, 0.8], 4.0) + w.push([0.8] * 5, 7.9)
    assert [r.stamp for r in out] == [5.0]
    # the boundary at 5 s takes the beats that ended by then: 3.2 and 4.0 s, and 4.7 s of the later
    # notification (whose last interval ends at 7.9 s); 5 s of data in a 30 s window give no indicator
    assert out[0].n_beats == 3 and np.isnan(out[0].heart_rate_bpm)
    sparse = hf.physio.HrvWindow(window_s=30, step_s=5)
    out = sparse.push([0.8], 1.0) + sparse.push([0.8], 6.5)
    assert out[0].n_beats == 1 and np.isnan(out[0].heart_rate_bpm)  # too few beats: NaN, not nothing
    out = w.push([0.8] * 30, 60.0)  # a gap: one result per boundary passed
    assert [r.stamp for r in out] == [10.0 + 5 * k for k in range(11)]
    with pytest.raises(hf.InputError, match="back in time"):
        w.push([0.8], 10.0)


def test_eda_window_matches_the_offline_scrs():
    rng = np.random.default_rng(4)
    onsets = np.arange(5.0, 175.0, 12.0)
    eda, _ = eda_signal(180, 1000, onsets, np.full(len(onsets), 0.4), rng)
    w = hf.physio.EdaWindow(window_s=60, step_s=5, sampling_rate_hz=1000)
    out = []
    for k in range(0, len(eda), 100):
        out += w.push(eda[k : k + 100], (k + min(100, len(eda) - k) - 1) / 1000)
    last = out[-1]
    assert last.scr_rate_per_min == pytest.approx(5.0, abs=1.01)  # one every 12 s
    assert last.scr_amplitude_uS == pytest.approx(0.4, rel=0.2)
    assert 3.0 < last.tonic_uS < 5.5
    with pytest.raises(hf.InputError, match="sampling_rate_hz"):
        hf.physio.EdaWindow().push(np.ones(10), 1.0)


# ----------------------------------------------------------------------------------- the simulated worker


def test_the_simulated_worker_meets_the_demo_targets():
    from hdtfusion.app.evaluation import evaluate_physiology
    from hdtfusion.app.sim.physiology import simulate_physiology

    t = np.arange(0.0, 700.0, 0.5)
    activity = ((t // 50) % 6).astype(int)
    ph = simulate_physiology(700.0, 640.0, t, activity, np.random.default_rng(11), eda_hz=100.0)
    assert len(ph.stress_s) == 1 and ph.beats.ectopic.sum() >= 5
    m, series = evaluate_physiology(ph)
    print({k: v for k, v in m.items() if not isinstance(v, dict)})
    assert m["r_peak_f1"] >= 0.995
    assert abs(m["rmssd_error_pct"]) <= 5.0
    assert m["scr_f1"] >= 0.9
    assert m["stress"]["heart_rate_bpm"] > m["rest"]["heart_rate_bpm"] + 5
    assert m["stress"]["rmssd_ms"] < m["rest"]["rmssd_ms"]
    assert m["stress"]["scr_rate_per_min"] > m["rest"]["scr_rate_per_min"]
    assert len(series["hrv_t"]) == len(series["rmssd_ms"]) > 100


def test_match_events():
    f1, err = match_events([1.0, 2.02, 5.0], [1.01, 2.0, 3.0], 0.05)
    assert f1 == pytest.approx(2 / 3) and np.allclose(sorted(err), [0.01, 0.02])
    assert match_events([], [1.0], 0.1)[0] == 0.0
    with pytest.raises(hf.InputError, match="tolerance"):
        match_events([1.0], [1.0], 0.0)


@pytest.mark.parametrize("duration", [1.0, 5.0, 30.0])
def test_short_simulated_sessions_have_physiology_of_their_length(duration):
    from hdtfusion.app.sim.physiology import simulate_physiology

    t = np.arange(0.0, duration, 0.5)
    ph = simulate_physiology(duration, 640.0, t, np.zeros(len(t), dtype=int), np.random.default_rng(0), eda_hz=100.0)
    assert len(ph.ecg_uV) == int(duration * 130) and len(ph.eda_uS) == int(duration * 100)
    assert np.all(ph.rr_notified_s < duration) and len(ph.stress_s) == 0


@settings(max_examples=25, deadline=None)
@given(st.integers(5, 60))
def test_an_artefact_at_either_end_is_judged_against_the_beats_that_exist(n):
    base = 0.8 + 0.01 * np.sin(np.arange(n))
    for series, where in ((np.r_[base, 0.45], -1), (np.r_[0.45, base], 0)):
        c = clean_rr(series)
        assert (len(series) + where) % len(series) in c.artefacts.tolist()


def test_the_live_monitor_logs_a_bad_chunk_and_goes_on(caplog):
    from hdtfusion.app.indicators import PhysioMonitor
    from hdtfusion.streams import Item

    mon = PhysioMonitor(window_s=10, step_s=2)

    def rr(stamp, values):
        fields = {"sensor": "polar_h10_rr", "unit": "s", "stamps": [stamp] * len(values), "values": values}
        return Item("rr", "signal", stamp, dict(fields, sample_rate=0.0))

    out = []
    for k in range(30):
        out += mon.push("polar", rr(100.0 + 0.8 * k, [0.8]))
    bad = mon.push("polar", rr(124.5, [800.0]))  # milliseconds where seconds belong
    assert bad == [] and "chunk skipped" in caplog.text and "milliseconds" in caplog.text
    for k in range(31, 40):
        out += mon.push("polar", rr(100.0 + 0.8 * k, [0.8]))
    assert [o.stream for o in out] == ["hrv"] * len(out) and len(out) >= 12
    assert out[-1].payload["values"][0] == pytest.approx(75.0)  # heart rate, after the bad chunk
    assert mon.push("polar", Item("ecg", "signal", 1.0, {"unit": "uV", "stamps": [], "values": []})) == []


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.3, 2.0), min_size=5, max_size=200))
def test_clean_rr_keeps_the_beats_timing_except_for_long_or_short_intervals(values):
    rr = np.array(values)
    c = clean_rr(rr)
    assert len(c.artefacts) == len(c.kinds) and set(c.kinds) <= set(hf.physio.KINDS)
    assert np.all(np.diff(c.artefacts) > 0) and np.all((c.artefacts >= 0) & (c.artefacts < len(rr)))
    assert np.all(c.nn_s > 0)
    if not {"long", "short"} & set(c.kinds):
        assert c.nn_s.sum() == pytest.approx(rr.sum())


# ----------------------------------------------------------------------------------- bounded windows


@pytest.mark.parametrize("make", [lambda: hf.physio.HrvWindow(), lambda: hf.physio.EdaWindow(sampling_rate_hz=10.0)])
def test_a_stamp_that_jumps_or_is_not_seconds_is_refused_and_the_window_goes_on(make):
    """A device clock that jumps (1970, then network time) or stamps in milliseconds or nanoseconds
    made the windows step through every 5 s in between, or never return (t + 5 == t at 1e18)."""
    w = make()

    def push(stamp):
        return w.push(0.8, stamp) if isinstance(w, hf.physio.HrvWindow) else w.push(np.full(10, 2.0), stamp)

    push(100.0)
    for bad, says in ((1.7e9, "max_jump_s"), (1.7e12, "milliseconds"), (1.7e18, "nanoseconds"), (math.nan, "finite")):
        with pytest.raises(hf.InputError, match=says):
            push(bad)
    out = push(101.0)  # the window was left as it was
    assert out == [] or all(not r.gap for r in out)


@settings(max_examples=30, deadline=None)
@given(gap=st.floats(61.0, 86_000.0), step=st.sampled_from([1.0, 5.0]))
def test_after_a_gap_longer_than_the_window_one_result_says_so_and_the_steps_go_on(gap, step):
    """The windows of a long gap hold nothing: one result (gap, NaN) says so, and the steps go on
    at their cadence from the new data, whatever the length of the gap."""
    w = hf.physio.HrvWindow(60.0, step)
    out = [r for k in range(100) for r in w.push(0.8, 0.8 * (k + 1))]
    t = 80.0 + gap
    after = w.push(0.8, t)
    assert len(after) <= 60.0 / step + 2  # what the data before the gap still covers, and one gap
    assert [r.gap for r in after].count(True) == 1 and after[-1].gap and math.isnan(after[-1].rmssd_ms)
    nxt = [r for k in range(1, 20) for r in w.push(0.8, t + 0.8 * k)]
    assert nxt and t < nxt[0].stamp <= t + step and not any(r.gap for r in nxt)
    assert all((r.stamp - 0.8) / step == pytest.approx(round((r.stamp - 0.8) / step)) for r in nxt)  # t0 = 0.8
    assert out and not any(r.gap for r in out)


def test_the_live_monitor_logs_and_skips_an_rr_item_ten_years_ahead(caplog):
    from hdtfusion.app.indicators import PhysioMonitor
    from hdtfusion.streams import Item

    mon = PhysioMonitor()
    t0 = 1.7e9
    items = []
    for k in range(100):
        stamp = t0 + 0.8 * k + (3.2e8 if k == 50 else 0.0)
        items += mon.push("polar_h10", Item("rr", "signal", stamp, {"values": [0.8], "stamps": [stamp], "unit": "s"}))
    assert 10 <= len(items) <= 80 / 5 + 1
    assert all(i.stamp < t0 + 100 for i in items)
    assert "chunk skipped" in caplog.text and "max_jump_s" in caplog.text


def test_no_indicator_comes_from_a_window_the_data_do_not_yet_cover():
    """The first row of hrv.csv held 7 beats (RMSSD 254 ms against about 24): a window gives
    indicators once its data span MIN_COVERAGE of it, NaN before."""
    from hdtfusion.physio.windows import MIN_COVERAGE

    w = hf.physio.HrvWindow(60.0, 5.0)
    rr = 0.8 + 0.02 * np.sin(np.arange(400))
    out = [r for k, x in enumerate(rr) for r in w.push(x, float(np.sum(rr[: k + 1])))]
    covered = np.array([r.stamp - 0.0 >= MIN_COVERAGE * 60.0 for r in out])
    hr = np.array([r.heart_rate_bpm for r in out])
    assert np.isnan(hr[~covered]).all() and np.isfinite(hr[covered]).all() and covered.sum() >= 20
    e = hf.physio.EdaWindow(60.0, 5.0, sampling_rate_hz=20.0)
    eout = [r for k in range(200) for r in e.push(np.full(20, 3.0), float(k + 1))]
    tonic = np.array([r.tonic_uS for r in eout])
    early = np.array([r.stamp - 0.05 < MIN_COVERAGE * 60.0 for r in eout])
    assert np.isnan(tonic[early]).all() and np.allclose(tonic[~early], 3.0)


# ------------------------------------------------------- signals from an independent source (neurokit2)


@pytest.mark.parametrize(("heart_rate", "seed"), [(60, 1), (75, 2), (95, 3)])
def test_r_peaks_on_neurokit2s_simulated_ecg(heart_rate, seed):
    """ECGSYN (McSharry et al. 2003) as neurokit2 simulates it, at the strap's 130 Hz: the beats
    hdtfusion finds are neurokit2's own beats on the clean signal, and give the simulated rate."""
    ecg = nk.ecg_simulate(duration=120, sampling_rate=130, heart_rate=heart_rate, noise=0.02, random_state=seed)
    mine = r_peaks(ecg, 130.0)
    _, info = nk.ecg_peaks(nk.ecg_clean(ecg, sampling_rate=130), sampling_rate=130)
    theirs = np.asarray(info["ECG_R_Peaks"])
    f1, _ = match_events(mine / 130.0, theirs / 130.0, 0.05)
    assert f1 >= 0.99
    assert 60.0 / np.median(np.diff(mine) / 130.0) == pytest.approx(heart_rate, rel=0.03)


@pytest.mark.parametrize("gain", [0.25, 0.1, 4.0])
def test_r_peaks_follow_the_ecg_when_its_amplitude_changes(gain):
    """An electrode's contact or the body's posture can change a lead's amplitude for good. After
    two minutes the simulated ECG keeps a quarter or a tenth of its amplitude (or four times it):
    the beats after the change are found as before it. (The levels were out of reach: a quarter of
    the amplitude is a sixteenth of the QRS energy, under even the search-back's threshold, so
    every later beat was lost until the levels were learnt again after RELEARN_S without a beat.)"""
    ecg = nk.ecg_simulate(duration=300, sampling_rate=130, heart_rate=70, noise=0.02, random_state=4)
    _, info = nk.ecg_peaks(nk.ecg_clean(ecg, sampling_rate=130), sampling_rate=130)
    theirs = np.asarray(info["ECG_R_Peaks"]) / 130.0
    mine = r_peaks(ecg * np.where(np.arange(ecg.size) < 120 * 130, 1.0, gain), 130.0) / 130.0
    late = theirs > 120.0 + RELEARN_S
    f1, _ = match_events(mine[mine > 120.0 + RELEARN_S], theirs[late], 0.05)
    assert late.sum() > 150 and f1 >= 0.99
    assert match_events(mine, theirs, 0.05)[0] >= 0.99


@pytest.mark.parametrize("seed", range(3))
def test_scr_peaks_on_neurokit2s_simulated_eda(seed):
    """neurokit2's EDA simulator (Bach et al. 2010 response shapes) with a known number of
    responses over a drifting level: each one is found, and nothing else."""
    eda = nk.eda_simulate(duration=60, sampling_rate=100, scr_number=3, drift=-0.01, noise=0.0, random_state=seed)
    scr = scr_peaks(eda, 100.0)
    assert len(scr) == 3


# ------------------------------------------------------------------------------------- bounded cost


@settings(**sweep_settings(150))
@given(data=st.data())
def test_the_physiology_functions_raise_only_their_own_errors(data):
    """Any array and any rate: a result or an hdtfusion error, never a foreign exception (47 of 5,000
    cases were OverflowError, LinAlgError or MemoryError), and a rate over 100 kHz is refused before
    anything is allocated (fs = 1e7 took 27 s and 1.6 GB for 6,000 samples)."""
    from hypothesis.extra.numpy import arrays

    name = data.draw(
        st.sampled_from(["r_peaks", "scr_peaks", "eda_components", "clean_rr", "hrv_time", "hrv_frequency"])
    )
    n = data.draw(st.integers(0, 2000))
    finite = st.floats(-1e6, 1e6, allow_nan=False)
    x = data.draw(arrays(np.float64, n, elements=st.one_of(finite, st.sampled_from([np.nan, np.inf, 0.8, 1e300]))))
    fs = data.draw(st.sampled_from([130.0, 1000.0, 1e5, 1e5 + 1, 1e7, 1e300, 0.0, -1.0, np.nan, np.inf, 20.0]))
    calls = {
        "r_peaks": lambda: r_peaks(x, fs),
        "scr_peaks": lambda: scr_peaks(np.abs(x) % 20, fs),
        "eda_components": lambda: eda_components(np.abs(x) % 20, fs),
        "clean_rr": lambda: clean_rr(
            np.abs(x) % 2, breaks=data.draw(st.one_of(st.none(), arrays(np.bool_, data.draw(st.sampled_from([n, 3])))))
        ),
        "hrv_time": lambda: hrv_time(np.abs(x) % 2),
        "hrv_frequency": lambda: hrv_frequency(
            np.abs(x) % 2 + 0.3, method=data.draw(st.sampled_from(["welch", "lombscargle"]))
        ),
    }
    try:
        with np.errstate(invalid="ignore"):  # the test's own % of an infinite value
            calls[name]()
    except hf.HdtfusionError:
        pass
    if 1e5 < fs < np.inf and name in ("r_peaks", "scr_peaks", "eda_components"):
        with pytest.raises(hf.InputError, match="at most"), np.errstate(invalid="ignore"):
            calls[name]()


def _ours_or_result(label: str, fn, *args, **kwargs) -> None:
    """Call ``fn``: a result or an hdtfusion error are both fine; anything else fails the test."""
    try:
        fn(*args, **kwargs)
    except hf.HdtfusionError as exc:
        event(f"{label}: {type(exc).__name__}")
    else:
        event(f"{label}: a result")


def _stamp(kind: str, k: int) -> float:
    """The ``k``-th chunk's stamp: seconds, milliseconds, going back, NaN, or jumping by decades."""
    return {"seconds": 1.7e9 + k, "ms": 1.7e12 + 1e3 * k, "back": 1.7e9 - k, "nan": np.nan, "jump": 1e9 * k}[kind]


def _feed_hrv_window(data, nn: np.ndarray, stamps: str) -> None:
    w = hf.physio.HrvWindow(window_s=data.draw(st.sampled_from([60.0, 1.0, 0.0])), step_s=5.0)
    for k, part in enumerate(np.array_split(nn, 8)):
        q = data.draw(st.sampled_from([None, np.full(part.size, 0.9), np.full(part.size + 1, 0.9), [np.nan]]))
        _ours_or_result("HrvWindow.push", w.push, part, _stamp(stamps, k), quality=q)


def _feed_eda_window(data, eda: np.ndarray, stamps: str) -> None:
    w = hf.physio.EdaWindow(sampling_rate_hz=data.draw(st.sampled_from([None, 10.0, 0.0])))
    for k, part in enumerate(np.array_split(eda, 8)):
        first = _stamp(stamps, k)
        at = data.draw(st.sampled_from([first, first + np.arange(part.size) / 10, [first] * 2]))
        _ours_or_result("EdaWindow.push", w.push, part, at)


@settings(**sweep_settings(150))
@given(data=st.data())
def test_the_pipelines_nonlinear_hrv_quality_and_windows_raise_only_their_own_errors(data):
    """The later functions too: ``ecg_process``, ``eda_process``, ``ecg_quality`` with any peaks,
    ``hrv_nonlinear`` and the time and frequency domains with any breaks, and the live windows fed
    any chunks, stamps and qualities: a result or an hdtfusion error, never a foreign exception."""
    from hypothesis.extra.numpy import arrays

    name = data.draw(st.sampled_from(["ecg_process", "eda_process", "ecg_quality", "hrv", "hrv_window", "eda_window"]))
    n = data.draw(st.integers(0, 1500))
    finite = st.floats(-1e6, 1e6, allow_nan=False)
    dirty = data.draw(st.booleans())  # values no signal has, or only plausible ones
    el = st.one_of(finite, st.sampled_from([np.nan, np.inf, 0.8, 1e300])) if dirty else finite
    x = data.draw(arrays(np.float64, n, elements=el, fill=st.nothing()))
    fs = data.draw(st.sampled_from([130.0, 1000.0, 130.0, 50.0, 20.0, 0.0, np.nan, 1e300]))
    with np.errstate(invalid="ignore"):  # the test's own % of an infinite value
        eda, nn = np.abs(x) % 20, (np.abs(x) % 2 if dirty else 0.3 + np.abs(x) % 1.2)
    breaks = data.draw(
        st.sampled_from(
            [None, np.arange(n) % 7 == 3, np.ones(n, dtype=bool), np.zeros(max(n - 1, 0), dtype=bool), np.full(n, 0.5)]
        )
    )
    peaks = data.draw(
        st.one_of(
            arrays(np.int64, st.integers(0, 40), elements=st.integers(-5, n + 5)),
            st.sampled_from([np.arange(0, n, 100), np.arange(n, 0, -100), np.array([0.5, 1.5]), "peaks"]),
        )
    )
    stamps = data.draw(st.sampled_from(["seconds", "ms", "back", "nan", "jump"]))
    method = data.draw(st.sampled_from(["welch", "lombscargle"]))
    calls = {
        "ecg_process": [("ecg_process", hf.physio.ecg_process, x, fs)],
        "eda_process": [("eda_process", hf.physio.eda_process, eda, fs)],
        "ecg_quality": [("ecg_quality", hf.physio.ecg_quality, x, fs, peaks)],
        "hrv": [
            ("hrv_nonlinear", lambda: hf.physio.hrv_nonlinear(nn, breaks=breaks)),
            ("hrv_time", lambda: hrv_time(nn, breaks=breaks)),
            ("hrv_frequency", lambda: hrv_frequency(nn + 0.3, method=method, breaks=breaks)),
        ],
        "hrv_window": [("HrvWindow", _feed_hrv_window, data, nn, stamps)],
        "eda_window": [("EdaWindow", _feed_eda_window, data, eda, stamps)],
    }
    for label, fn, *args in calls[name]:
        _ours_or_result(label, fn, *args)


# ------------------------------------------------------- nonlinear HRV, gaps (neurokit2 as the reference)


def _series_with_a_gap(seed: int):
    rng = np.random.default_rng(seed)
    rr = 0.8 + 0.04 * np.sin(np.arange(300) / 6) + rng.normal(0, 0.03, 300)
    keep = np.ones(rr.size, dtype=bool)
    keep[120:135] = False  # fifteen intervals lost: the recording has a gap there
    breaks = np.zeros(keep.sum(), dtype=bool)
    breaks[120] = True
    return rr[keep], np.cumsum(rr)[keep], breaks


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("seed", range(3))
def test_hrv_nonlinear_equals_neurokit2(seed):
    rr, _, _ = _series_with_a_gap(seed)
    ms = np.round(rr * 1000).astype(int)
    ours = hf.physio.hrv_nonlinear(ms / 1000.0)
    peaks = np.concatenate(([1000], 1000 + np.cumsum(ms)))
    ref = nk.hrv_nonlinear(peaks, sampling_rate=1000, dfa_windows=[(4, 16), (17, None)]).iloc[0]
    for name, col in [
        ("sd1_ms", "HRV_SD1"),
        ("sd2_ms", "HRV_SD2"),
        ("sd1_sd2", "HRV_SD1SD2"),
        ("dfa_alpha1", "HRV_DFA_alpha1"),
        ("sample_entropy", "HRV_SampEn"),
    ]:
        assert getattr(ours, name) == pytest.approx(ref[col], rel=1e-6), name


@settings(max_examples=30, deadline=None)
@given(
    st.integers(3, 1400),
    st.integers(1, 3),
    st.sampled_from([0.5, 1.0, 2.0, 3.0]),
    st.integers(0, 2**32 - 1),
)
def test_sample_entropy_counts_the_template_pairs_of_its_definition(n, m, r, seed):
    """Against the definition on the whole distance matrix: pairs of distinct templates of length
    m within r (Chebyshev), and of those the pairs still within r at length m + 1. Small integer
    values make distances equal to r common; more than 512 templates cross the kernel's blocks."""
    from hdtfusion.physio.nonlinear import sample_entropy

    x = np.random.default_rng(seed).integers(0, 8, n).astype(float)
    k = n - m
    if k < 2:
        assert math.isnan(sample_entropy(x, m, r))
        return
    emb = np.stack([x[i : i + k] for i in range(m + 1)], axis=1)
    d = np.abs(emb[:, None, :] - emb[None, :, :])
    off = ~np.eye(k, dtype=bool)
    b = int(((d[..., :m].max(axis=2) <= r) & off).sum())
    a = int(((d.max(axis=2) <= r) & off).sum())
    want = math.nan if b == 0 else (math.inf if a == 0 else -math.log(a / b))
    got = sample_entropy(x, m, r)
    assert (math.isnan(got) and math.isnan(want)) or got == pytest.approx(want, rel=1e-12)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_successive_differences_never_cross_a_gap():
    """Fifteen intervals lost mid-series: with the gap marked, RMSSD, SDSD, pNN50, SD1 and SD2 take
    differences only within the two runs, as neurokit2 does given the intervals' times."""
    rr, t, breaks = _series_with_a_gap(0)
    ours, ours_nl = hrv_time(rr, breaks=breaks), hf.physio.hrv_nonlinear(rr, breaks=breaks)
    ref = nk.hrv_time({"RRI": rr * 1000, "RRI_Time": t}).iloc[0]
    ref_nl = nk.hrv_nonlinear({"RRI": rr * 1000, "RRI_Time": t}).iloc[0]
    for mine, col in [(ours.rmssd_ms, "HRV_RMSSD"), (ours.sdsd_ms, "HRV_SDSD"), (ours.pnn50, "HRV_pNN50")]:
        assert mine == pytest.approx(ref[col], rel=1e-9), col
    assert ours_nl.sd1_ms == pytest.approx(ref_nl["HRV_SD1"], rel=1e-9)
    assert ours_nl.sd2_ms == pytest.approx(ref_nl["HRV_SD2"], rel=1e-9)
    d = np.r_[np.diff(rr[:120]), np.diff(rr[120:])] * 1000  # by hand: the two runs' differences
    assert ours.rmssd_ms == pytest.approx(np.sqrt(np.mean(d**2)))
    assert hrv_time(rr).rmssd_ms != pytest.approx(ours.rmssd_ms, rel=1e-6)  # across the gap: another number
    assert hrv_time(clean_rr(rr)).n == clean_rr(rr).nn_s.size  # the cleaning's result goes in as it is


def test_hrv_nonlinear_by_hand_and_bad_input():
    h = hf.physio.hrv_nonlinear([0.8, 0.9, 0.8, 0.9, 0.8])
    # pairs (800, 900), (900, 800), ...: across the identity line +-70.7 ms, along it 1202.1 ms each
    assert h.sd1_ms == pytest.approx(np.std([-100, 100, -100, 100] / np.sqrt(2), ddof=1))
    assert h.sd2_ms == pytest.approx(0.0, abs=1e-9) and math.isnan(h.sd1_sd2)
    assert math.isnan(h.dfa_alpha1)  # fewer than 32 intervals
    with pytest.raises(hf.InputError, match="at least 3"):
        hf.physio.hrv_nonlinear([0.8, 0.9])
    with pytest.raises(hf.InputError, match="breaks"):
        hf.physio.hrv_nonlinear([0.8, 0.9, 0.8], breaks=[0, 1, 0])


# ------------------------------------------------------- signal quality and the one-call pipelines


def _clean_ecg(seconds: float = 120.0, seed: int = 4):
    rng = np.random.default_rng(seed)
    beats = beat_series(seconds, 70, rng)
    return ecg_from_beats(beats, seconds, rng, noise_uV=10).astype(float), beats


def test_ecg_quality_is_high_on_clean_beats_and_low_where_noise_replaced_them():
    ecg, _ = _clean_ecg()
    peaks = r_peaks(ecg, 130.0)
    clean = hf.physio.ecg_quality(ecg, 130.0, peaks)
    assert np.nanmedian(clean.quality) >= 0.95 and clean.share_good() >= 0.98
    noisy = ecg.copy()
    k = slice(40 * 130, 50 * 130)  # ten seconds of electrode noise, as loud as the QRS
    noisy[k] = np.random.default_rng(0).normal(0, np.std(ecg) * 2, k.stop - k.start)
    q = hf.physio.ecg_quality(noisy, 130.0, peaks)
    inside = (peaks >= k.start + 40) & (peaks < k.stop - 40)
    assert np.nanmax(q.quality[inside]) < hf.physio.quality.GOOD
    far = peaks < k.start - 20 * 130  # beats whose 30-beat templates hold no noisy beat
    np.testing.assert_allclose(q.quality[far], clean.quality[far], atol=1e-3)
    starts, shares = q.windows(10.0)
    assert shares[4] < 0.2 and shares[0] == 1.0
    off = (peaks < round(0.25 * 130)) | (peaks + round(0.40 * 130) >= ecg.size)  # segments off either end
    assert np.isnan(q.quality[off]).all() and np.isfinite(q.quality[~off]).all()


def test_ecg_quality_refuses_peaks_it_cannot_use():
    ecg, _ = _clean_ecg(10)
    with pytest.raises(hf.InputError, match="increasing"):
        hf.physio.ecg_quality(ecg, 130.0, np.array([200, 100]))
    with pytest.raises(hf.InputError, match="sample indices"):
        hf.physio.ecg_quality(ecg, 130.0, np.array([0.5, 10.0]))


def test_ecg_process_puts_the_steps_together():
    ecg, beats = _clean_ecg()
    res = hf.physio.ecg_process(ecg, 130.0)
    assert res.polarity == "positive"
    np.testing.assert_array_equal(res.peaks, r_peaks(ecg, 130.0))
    np.testing.assert_allclose(res.rr_s, np.diff(res.peaks) / 130.0)
    np.testing.assert_allclose(res.nn_s, clean_rr(res.rr_s).nn_s)
    assert res.time == hrv_time(res.nn_s) and res.nonlinear == hf.physio.hrv_nonlinear(res.nn_s)
    np.testing.assert_equal(res.frequency.as_dict(), hrv_frequency(res.nn_s).as_dict())  # NaN VLF: 2 min
    assert res.heart_rate_per_sample_bpm.shape == ecg.shape
    assert res.heart_rate_per_sample_bpm[res.peaks[5]] == pytest.approx(res.heart_rate_bpm[5])
    assert 65 < np.median(res.heart_rate_bpm[1:]) < 75
    inverted = hf.physio.ecg_process(-ecg, 130.0)
    assert inverted.polarity == "negative" and np.abs(inverted.peaks - res.peaks).max() <= 2


def test_ecg_process_agrees_with_neurokit2s_on_the_same_beats():
    """neurokit2's ecg_process on the same ECG: the same beats within 50 ms, and its heart rate."""
    ecg = nk.ecg_simulate(duration=120, sampling_rate=250, heart_rate=72, noise=0.02, random_state=5)
    ours = hf.physio.ecg_process(ecg, 250.0)
    signals, info = nk.ecg_process(ecg, sampling_rate=250)
    f1, _ = match_events(ours.peaks / 250.0, np.asarray(info["ECG_R_Peaks"]) / 250.0, 0.05)
    assert f1 >= 0.99
    assert np.median(ours.heart_rate_per_sample_bpm) == pytest.approx(np.median(signals["ECG_Rate"]), rel=0.02)


def test_eda_process_and_the_plots(tmp_path):
    pytest.importorskip("matplotlib", reason="the [plots] extra is not installed")
    rng = np.random.default_rng(3)
    onsets = np.array([5.0, 20.0, 41.0])
    eda, _ = eda_signal(60.0, 100.0, onsets, np.full(3, 0.3), rng)
    res = hf.physio.eda_process(eda, 100.0)
    np.testing.assert_array_equal(res.scr.onset_s, scr_peaks(eda, 100.0).onset_s)
    assert all(np.min(np.abs(res.scr.onset_s - t)) < 1.0 for t in onsets)  # the three injected
    assert res.scr_rate_per_min == pytest.approx(len(res.scr))  # a minute of signal
    np.testing.assert_allclose(res.tonic_uS + res.phasic_uS, eda)
    res.plot(tmp_path / "eda.png")
    ecg, _ = _clean_ecg(30)
    hf.physio.ecg_process(ecg, 130.0).plot(tmp_path / "ecg.png")
    assert (tmp_path / "eda.png").stat().st_size > 10_000 and (tmp_path / "ecg.png").stat().st_size > 10_000


def test_hrv_windows_give_no_hrv_where_the_beats_are_not_clean():
    """Intervals with their ECG quality: the share of good ones is published, and under
    MIN_GOOD_SHARE the window's indicators are NaN (the beats still counted)."""
    from hdtfusion.physio.windows import MIN_GOOD_SHARE

    def run(bad_share: float):
        w = hf.physio.HrvWindow(60, 5)
        rng = np.random.default_rng(0)
        out = []
        for k in range(150):
            q = 0.3 if rng.random() < bad_share else 0.95
            out += w.push(0.8, 0.8 * (k + 1), quality=[q])
        return out[-1]

    clean, noisy = run(0.0), run(0.4)
    assert clean.quality == 1.0 and math.isfinite(clean.rmssd_ms)
    assert noisy.quality < MIN_GOOD_SHARE and math.isnan(noisy.rmssd_ms) and math.isnan(noisy.heart_rate_bpm)
    assert noisy.n_beats == clean.n_beats
    plain = hf.physio.HrvWindow(60, 5)
    last = [r for k in range(150) for r in plain.push(0.8, 0.8 * (k + 1))][-1]
    assert math.isnan(last.quality) and math.isfinite(last.rmssd_ms)  # the strap's RR: no quality known
    with pytest.raises(hf.InputError, match="quality"):
        plain.push([0.8, 0.8], 200.0, quality=[1.0])


def test_the_live_monitor_grades_the_straps_hrv_with_its_ecg():
    """A live session's HRV from the strap's RR takes the share of good beats of the same strap's
    ECG over the window: clean ECG, numbers; ECG buried in noise, NaN."""
    from hdtfusion.app.indicators import PhysioMonitor
    from hdtfusion.streams import Item

    rng = np.random.default_rng(1)
    beats = beat_series(120.0, 70, rng)
    ecg = ecg_from_beats(beats, 120.0, rng, noise_uV=10).astype(float)

    def session(ecg_uV):
        m = PhysioMonitor(60.0, 5.0)
        out = []
        t0 = 1000.0
        for k in range(0, ecg_uV.size, 130):
            v = ecg_uV[k : k + 130]
            stamps = t0 + (k + np.arange(v.size)) / 130.0
            m.push(
                "strap",
                Item(
                    "ecg",
                    "signal",
                    stamps[-1],
                    {"values": v, "stamps": stamps, "unit": "uV", "sample_rate": 130.0, "sensor": "H10"},
                ),
            )
            done = beats.times_s[(beats.times_s > k / 130.0) & (beats.times_s <= (k + v.size) / 130.0)]
            for b in done:
                i = int(np.searchsorted(beats.times_s, b))
                if i:
                    rr = beats.times_s[i] - beats.times_s[i - 1]
                    out += m.push(
                        "strap",
                        Item(
                            "rr",
                            "signal",
                            t0 + b,
                            {"values": [rr], "stamps": [t0 + b], "unit": "s", "sample_rate": 0.0},
                        ),
                    )
        return [dict(zip(o.payload["names"], o.payload["values"])) for o in out]

    clean = session(ecg)[-1]
    assert clean["quality"] >= 0.9 and np.isfinite(clean["rmssd_ms"])
    noisy_ecg = ecg + rng.normal(0, 5 * ecg.std(), ecg.size)
    noisy = session(noisy_ecg)[-1]
    assert noisy["quality"] < 0.8 and np.isnan(noisy["rmssd_ms"])


def test_scr_peaks_give_each_responses_prominence():
    rng = np.random.default_rng(0)
    onsets = np.array([5.0, 25.0, 45.0])  # far apart: each decays before the next
    eda, _ = eda_signal(60.0, 100.0, onsets, np.array([0.1, 0.3, 0.6]), rng)
    scr = scr_peaks(eda, 100.0)
    assert len(scr.prominence_uS) == len(scr) == 3
    assert np.all(scr.prominence_uS > 0) and np.all(scr.prominence_uS <= 1.05 * scr.amplitude_uS)
    assert np.all(scr.prominence_uS >= 0.75 * scr.amplitude_uS)  # an isolated response: about its rise
    clear = scr.prominence_uS >= 0.05  # how a user keeps the clear ones
    assert clear.all()


def test_what_the_long_sweep_found_stays_fixed():
    """``benchmarks/fuzz.py --sweeps 3000`` found two foreign exceptions the suite's 150 cases had not:
    intervals of 2.5e-16 s beside one of 1 s made a "missed beat" split into 4e15 parts
    (MemoryError), and a Lomb-Scargle grid of 257 frequencies left a last block of one, which
    scipy returns 0-d (ValueError)."""
    from hdtfusion.physio._checks import MIN_INTERVAL_S
    from hdtfusion.physio.rr import MAX_MISSED

    with pytest.raises(hf.InputError, match=r"each in \[0.0001, 5\) s"):  # no interval between two beats
        clean_rr([1.0, 2.5e-16, 2.5e-16, 2.5e-16, 2.5e-16])
    c = clean_rr([1.0, *[MIN_INTERVAL_S] * 4])
    assert c.nn_s.size <= 5 * (MAX_MISSED + 1)
    k = np.arange(101)
    rr = 0.8 + 0.02 * np.sin(k / 3.0)
    rr *= 80.0 / rr[1:].sum()  # 80 s between the first beat and the last: 257 frequencies
    f = hrv_frequency(rr, method="lombscargle")
    assert np.isfinite(f.hf_ms2) and f.hf_ms2 > 0


# ------------------------------------------------------- responses independent of their context
def _plux_eda(name: str) -> tuple[np.ndarray, float]:
    folder = real_data("plux-opensignals-eda")
    rate = {"eda_slow_signal": 100.0, "eda_hot_surface": 1000.0}[name]
    return np.loadtxt(folder / f"{name}.csv", delimiter=",", skiprows=1)[:, 2], rate


@pytest.mark.parametrize("name", ["eda_slow_signal", "eda_hot_surface"])
def test_a_response_is_found_alike_in_the_recording_and_in_any_excerpt_of_it(name):
    """Every SCR of 0.05 µS or more that the whole recording has is found in any excerpt that holds
    its onset and 10 s before it (and its peak and 3 s after), at random sample offsets, onset
    within 0.2 s; and each such SCR an excerpt finds (10 s in, its peak 3 s from the end) is one
    of the recording's. Neither direction held with the tonic-directed amplitude baseline."""
    eda, fs = _plux_eda(name)
    T = len(eda) / fs
    whole = scr_peaks(eda, fs)
    rng = np.random.default_rng(5)
    checked = 0
    for on, pk, amp in zip(whole.onset_s, whole.peak_s, whole.amplitude_uS):
        if amp < 0.05 or on < 10.0 or pk + 3.0 > T:
            continue
        for _ in range(10):
            i0 = int(rng.integers(0, int((on - 10.0) * fs) + 1))
            i1 = int(rng.integers(int((pk + 3.0) * fs), len(eda) + 1))
            part = scr_peaks(eda[i0:i1], fs)
            assert np.any(np.abs(part.onset_s + i0 / fs - on) <= 0.2), (on, i0, i1)
            checked += 1
    assert checked >= 10  # (the recording has responses to check)
    found = 0
    for _ in range(150):
        i0 = int(rng.integers(0, int((T - 14.0) * fs)))
        i1 = int(rng.integers(i0 + int(14.0 * fs), len(eda) + 1))
        part = scr_peaks(eda[i0:i1], fs)
        for on, pk, amp in zip(part.onset_s, part.peak_s, part.amplitude_uS):
            if amp >= 0.05 and on >= 10.0 and pk <= (i1 - i0) / fs - 3.0:
                assert np.any(np.abs(whole.onset_s - (on + i0 / fs)) <= 0.2), (on + i0 / fs, i0, i1)
                found += 1
    assert found >= 5


def test_the_hot_surface_responses_are_those_neurokit2_finds():
    """neurokit2's ``eda_process`` (its default pipeline) on the same file: nearly all of its SCR
    peaks are ours within 0.3 s, the recovery's fast responses included."""
    eda, fs = _plux_eda("eda_hot_surface")
    _, info = nk.eda_process(eda, sampling_rate=int(fs))
    theirs = np.asarray(info["SCR_Peaks"], dtype=float) / fs
    ours = scr_peaks(eda, fs).peak_s
    matched = sum(bool(np.any(np.abs(ours - p) <= 0.3)) for p in theirs)
    print(f"hot surface: {matched} of neurokit2's {len(theirs)} SCR peaks within 0.3 s of ours ({len(ours)})")
    assert len(theirs) >= 15 and matched >= 0.85 * len(theirs)


@settings(max_examples=30, deadline=None)
@given(st.floats(2.0, 15.0), st.floats(0.1, 3.0), st.integers(0, 2**31 - 1))
def test_the_tonic_level_never_lies_above_the_signal(decay_s, height, seed):
    """On a convex decay (where the window's average of the opening alone lies above the signal)
    and with responses on it, the tonic level is a lower envelope: never above the input's
    smoothed signal, so the phasic part is never negative beyond the smoothing's ripple."""
    from hdtfusion.physio.eda import analysis_grid, tonic_level

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 90.0, 0.01)
    eda = 4.0 + height * np.exp(-t / decay_s)
    eda += 0.3 * np.exp(-np.clip(t - 40.0, 0, None) / 3.0) * (t >= 40.0)
    eda += 0.002 * rng.standard_normal(t.size)
    _, s, fa, _ = analysis_grid(eda, 100.0)
    assert np.all(tonic_level(s, fa) <= s)
    assert eda_components(eda, 100.0).phasic_uS.min() > -0.02


def _modulated_nn(mean_s: float, duration_s: float, rng: np.random.Generator, t0: float = 0.0) -> np.ndarray:
    """NN intervals whose length follows a 0.1 Hz (LF) and a 0.25 Hz (HF) wave at the beats' times."""
    t, nn = t0, []
    while t < t0 + duration_s:
        x = mean_s + 0.02 * np.sin(2 * np.pi * 0.1 * t) + 0.015 * np.sin(2 * np.pi * 0.25 * t + 1)
        x += 0.003 * rng.standard_normal()
        nn.append(x)
        t += x
    return np.array(nn)


@pytest.mark.parametrize("method", ["welch", "lombscargle"])
def test_the_spectrum_does_not_span_a_gap(method):
    """Two 5-minute runs, 0.85 s and 0.70 s mean NN, with a gap between them (the strap lost for a
    while, the heart rate changed meanwhile). Joined as if contiguous, the step between them puts
    power in LF; with ``breaks`` each run's spectrum is taken alone and averaged: LF and HF are
    those of the runs themselves."""
    rng = np.random.default_rng(1)
    a, b = _modulated_nn(0.85, 300, rng), _modulated_nn(0.70, 300, rng, t0=400)
    alone = [hrv_frequency(x, method=method) for x in (a, b)]
    lf_runs = (alone[0].lf_ms2 * 300 + alone[1].lf_ms2 * 300) / 600
    hf_runs = (alone[0].hf_ms2 * 300 + alone[1].hf_ms2 * 300) / 600
    both = np.concatenate([a, b])
    breaks = np.zeros(both.size, dtype=bool)
    breaks[a.size] = True
    joined, apart = hrv_frequency(both, method=method), hrv_frequency(both, method=method, breaks=breaks)
    print(f"{method}: runs LF {lf_runs:.0f} HF {hf_runs:.0f}; joined {joined.lf_ms2:.0f} {joined.hf_ms2:.0f}; "
          f"with breaks {apart.lf_ms2:.0f} {apart.hf_ms2:.0f} ms²")  # fmt: skip
    assert apart.lf_ms2 == pytest.approx(lf_runs, rel=0.03) and apart.hf_ms2 == pytest.approx(hf_runs, rel=0.04)
    assert abs(joined.lf_ms2 / lf_runs - 1) > 2 * abs(apart.lf_ms2 / lf_runs - 1)  # (the gap's harm, undone)
    # a series without breaks is what it was; a mask of the wrong shape is refused
    same = hrv_frequency(both, method=method, breaks=np.zeros(both.size, dtype=bool))
    np.testing.assert_array_equal(list(vars(same).values()), list(vars(joined).values()))
    with pytest.raises(hf.InputError, match="breaks"):
        hrv_frequency(both, method=method, breaks=breaks[:-1])


def test_a_gap_that_leaves_no_long_enough_run_gives_nan_lf():
    """Runs of 40 s cannot resolve LF (two cycles of 0.04 Hz take 50 s): NaN, not a number."""
    rng = np.random.default_rng(2)
    runs = [_modulated_nn(0.8, 40, rng, t0=60.0 * k) for k in range(6)]
    both = np.concatenate(runs)
    breaks = np.zeros(both.size, dtype=bool)
    breaks[np.cumsum([r.size for r in runs])[:-1]] = True
    f = hrv_frequency(both, breaks=breaks)
    assert math.isnan(f.lf_ms2) and f.hf_ms2 > 0


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(1, 3000), min_size=3, max_size=40), st.integers(0, 2**31 - 1))
def test_an_eda_window_gives_the_same_results_however_its_samples_are_cut(cuts, seed):
    """After its first push, an ``EdaWindow`` gives the same results for contiguous samples pushed in
    any cut (the whole-recording report pushes runs of contiguous chunks at once)."""
    rng = np.random.default_rng(seed)
    onsets = np.sort(rng.uniform(5, 170, 10))
    eda, _ = eda_signal(180, 100, onsets, rng.uniform(0.05, 0.5, 10), rng)
    stamps = 1767254400.0 + np.arange(eda.size) / 100
    bounds = np.unique(np.clip(np.cumsum(cuts), 1, eda.size - 1))
    chunks = np.split(np.arange(eda.size), bounds)
    one, joined = (hf.physio.EdaWindow(30, 5, sampling_rate_hz=100) for _ in range(2))
    a = [r for c in chunks for r in one.push(eda[c], stamps[c])]
    rest = np.concatenate(chunks[1:])
    b = joined.push(eda[chunks[0]], stamps[chunks[0]]) + joined.push(eda[rest], stamps[rest])
    assert len(a) == len(b) > 20
    np.testing.assert_equal([vars(r) for r in a], [vars(r) for r in b])  # (NaN equal to NaN)


@given(
    hr=st.lists(st.floats(30, 220), min_size=1, max_size=20),
    rest=st.floats(35, 90),
    reserve=st.floats(40, 150),
)
def test_the_relative_heart_rate_is_the_share_of_the_reserve(hr, rest, reserve):
    top = rest + reserve
    if top > 300:
        return
    got = physio.relative_heart_rate(hr, hr_rest=rest, hr_max=top)
    np.testing.assert_allclose(got, [100 * (h - rest) / (top - rest) for h in hr], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(physio.relative_heart_rate([rest, top], hr_rest=rest, hr_max=top), [0, 100], atol=1e-9)
    assert physio.cardiovascular_load(got) == pytest.approx(float(np.mean(got)))


def test_resting_and_maximal_heart_rates_and_their_refusals():
    assert physio.max_heart_rate(40) == 180.0 and physio.max_heart_rate(20) == pytest.approx(194.0)
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 3600.0, 5.0)
    hr = 80 + 10 * np.sin(t / 600) + rng.normal(0, 2, t.size)
    hr[rng.uniform(size=t.size) < 0.1] = np.nan
    brute = min(
        float(np.nanmedian(hr[(t > s - 300) & (t <= s)])) for s in t if s - t[0] >= 300
    )  # every trailing span that ends at a sample 5 minutes or more into the recording
    assert physio.resting_heart_rate(hr, t) == brute
    assert math.isnan(physio.resting_heart_rate(hr[:10], t[:10]))  # under 5 minutes
    for bad in (
        lambda: physio.relative_heart_rate([70], hr_rest=80, hr_max=80),
        lambda: physio.relative_heart_rate([70], hr_rest=60, hr_max=400),
        lambda: physio.relative_heart_rate([np.inf], hr_rest=60, hr_max=180),
        lambda: physio.max_heart_rate(5),
        lambda: physio.resting_heart_rate([70, 70], [1.0, 0.0]),
    ):
        with pytest.raises(hf.InputError):
            bad()


def test_the_ecg_figure_draws_as_poor_only_the_beats_its_title_counts_poor():
    """Its title said "100.0 % good" while a beat was drawn as poor: the beats with no quality
    (before a template exists) were drawn red. They are grey now, and the red ones are exactly the
    scored beats under the threshold."""
    pytest.importorskip("matplotlib", reason="the [plots] extra is not installed")
    from .helpers import figure_troubles

    ecg, _ = _clean_ecg(30)
    res = hf.physio.ecg_process(ecg, 130.0)
    fig = res.plot()
    q = res.quality.quality
    drawn = {c.get_label(): len(c.get_offsets()) for c in fig.axes[0].collections}
    assert drawn.get("beat, poor", 0) == int((np.isfinite(q) & (q < hf.physio.quality.GOOD)).sum())
    assert drawn.get("beat, not scored", 0) == int((~np.isfinite(q)).sum())
    share = 100 * res.quality.share_good()
    assert fig.axes[0].get_title().startswith(f"{len(res.peaks)} beats, {share:.1f} % of the scored good")
    assert figure_troubles("ecg", fig) == []


@given(st.lists(st.floats(0.5, 20.0), min_size=50, max_size=400), st.sampled_from([10.0, 20.0]))
def test_the_tonic_never_lies_above_the_smoothed_signal_at_its_samples(values, fa):
    """What the docstring says holds (#41: it said "never above the signal", which the input's noise
    and the interpolation between the analysis samples break by up to 0.02 µS on real files)."""
    from hdtfusion.physio.eda import tonic_level

    s = np.asarray(values)
    assert (tonic_level(s, fa) <= s).all()
