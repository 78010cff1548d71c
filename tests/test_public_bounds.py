"""Every public function and class of the library, of the file and protocol adapters and of the
application's whole-recording API (``hdtfusion.app``), given arguments of the wrong kind (None, a
string, a negative number, NaN, an infinity, a list, arrays of the wrong shape, a mapping, bytes,
1e300), raises an hdtfusion error or returns: never a foreign exception. The kernels of the fit and
the pairing (``hdtfusion.fit``, ``hdtfusion.pairing``) check nothing by design and are left out: the
entry points that call them are in. Adapters that open a network or a device (LSL, ROS 2, Bluetooth,
the PLUX hub) are left to their own tests."""

from __future__ import annotations

import importlib
import inspect
import itertools
import re
import warnings

import numpy as np
import pytest

import hdtfusion as hf

ODD = [None, "x", -1, 0, 1.5, np.nan, np.inf, [1, 2], np.zeros((2, 2)), np.zeros(0), {}, (1,), b"\x00", 1e300]
#: Beyond a float (an OverflowError from float()), complex (a real part silently kept), ragged.
ODD += [10**400, -(10**400), 1 + 1j, np.array([1 + 1j, 2]), [[1.0], [1.0, 2.0]]]

#: The modules of kernels that check nothing by design (their callers do).
KERNELS = ("hdtfusion.fit", "hdtfusion.pairing")

MODULES = [
    "hdtfusion",
    "hdtfusion.ergonomics",
    "hdtfusion.physio",
    "hdtfusion.workcell",
    "hdtfusion.rotations",
    "hdtfusion.distances",
    "hdtfusion.transform",
    "hdtfusion.frames",
    "hdtfusion.drift",
    "hdtfusion.timesync",
    "hdtfusion.config",
    "hdtfusion.outputs",
    "hdtfusion.checks",
    "hdtfusion.streams",
    "hdtfusion.evaluation",
    "hdtfusion.cluster",
    "hdtfusion.mean",
    "hdtfusion.kabsch",
    "hdtfusion.skeleton",
    "hdtfusion.batch",
    "hdtfusion.aligner",
    "hdtfusion.joints",
    "hdtfusion.physio.ecg",
    "hdtfusion.physio.rr",
    "hdtfusion.physio.hrv",
    "hdtfusion.physio.eda",
    "hdtfusion.physio.windows",
    "hdtfusion.physio.quality",
    "hdtfusion.physio.nonlinear",
    "hdtfusion.physio.workload",
    "hdtfusion.physio.evaluation",
    "hdtfusion.ergonomics.angles",
    "hdtfusion.ergonomics.rula",
    "hdtfusion.ergonomics.reba",
    "hdtfusion.ergonomics.levels",
    "hdtfusion.ergonomics.iso11226",
]


#: The adapters that read and write files and parse protocol bytes.
ADAPTERS = [
    "hdtfusion.adapters.mcap_io",
    "hdtfusion.adapters.xdf",
    "hdtfusion.adapters.xdf.writer",
    "hdtfusion.adapters.xsens",
    "hdtfusion.adapters.xsens_stream",
    "hdtfusion.adapters.kinect",
    "hdtfusion.adapters.plux.opensignals",
    "hdtfusion.adapters.polar_h10.protocol",
    "hdtfusion.adapters.polar_h10.heart_rate",
    "hdtfusion.app",  # the whole-recording functions for scripts and notebooks
]


def _public_callables(modules=MODULES):
    seen, out = set(), []
    for name in modules:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            f = getattr(module, attr)
            if id(f) in seen or not callable(f) or getattr(f, "_is_protocol", False):
                continue
            if inspect.iscoroutinefunction(f):
                continue
            if getattr(f, "__module__", "") in KERNELS:  # re-exported kernels too
                continue
            if inspect.isclass(f) and issubclass(f, BaseException):
                continue
            seen.add(id(f))
            out.append(pytest.param(f, id=f"{name}.{attr}"))
    return out


def _calls(f):
    """Argument lists of odd values: every combination for up to two required arguments, each odd
    value in every place for more."""
    params = inspect.signature(f).parameters.values()
    positional = [p for p in params if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    keywords = [p.name for p in params if p.default is p.empty and p.kind is p.KEYWORD_ONLY]
    k = len(positional)
    if k <= 2:
        combos = list(itertools.product(ODD, repeat=k))
    else:
        combos = [tuple(ODD[(i + j) % len(ODD)] for j in range(k)) for i in range(len(ODD))]
    return [(c, dict.fromkeys(keywords, c[0] if c else None)) for c in combos]


def _call_every_way(f):
    for args, kwargs in _calls(f):
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            try:
                out = f(*args, **kwargs)
                if inspect.isgenerator(out):  # a lazy reader: its checks run as it is read
                    list(out)
            except hf.HdtfusionError:
                pass
            except Exception as exc:  # the defect this looks for
                raise AssertionError(f"{f.__qualname__}{args!r}: {type(exc).__name__}: {exc}") from exc


@pytest.mark.parametrize("f", _public_callables())
def test_arguments_of_the_wrong_kind_give_our_errors(f, tmp_path, monkeypatch):
    """In an empty folder: ``SafeFolder("x")`` made ``x.partial/`` in the checkout at every run."""
    monkeypatch.chdir(tmp_path)
    _call_every_way(f)


@pytest.mark.parametrize("f", _public_callables(ADAPTERS))
def test_the_adapters_given_arguments_of_the_wrong_kind_give_our_errors(f, tmp_path, monkeypatch):
    """In an empty folder: a path such as 'x' names no file there (or one a writer makes and keeps)."""
    monkeypatch.chdir(tmp_path)
    _call_every_way(f)


def _examples():
    """Valid calls of the public functions with numeric arguments: ``(name, f, args, kwargs)``."""
    from hdtfusion import ergonomics as E
    from hdtfusion import physio as P
    from hdtfusion import workcell as W
    from hdtfusion.ergonomics._common import trailing_span

    rng = np.random.default_rng(0)
    ecg = rng.normal(size=1300)
    rr = 0.8 + rng.normal(0, 0.02, 120)
    eda = 5 + rng.normal(0, 0.01, 2000)
    angles = E.joint_angles(np.zeros((4, 23, 3)), "xsens")
    cell = W.Workcell.from_dict({"zones": [{"name": "a", "kind": "station", "polygon": [[0, 0], [1, 0], [1, 1]]}]})
    stamps = np.arange(4.0)
    return [
        ("r_peaks", P.r_peaks, (ecg, 130.0), {}),
        ("ecg_process", P.ecg_process, (ecg, 130.0), {}),
        ("ecg_quality", P.ecg_quality, (ecg, 130.0, [100, 300]), {}),
        ("eda_process", P.eda_process, (eda, 100.0), {}),
        ("scr_peaks", P.scr_peaks, (eda, 100.0), {}),
        ("eda_components", P.eda_components, (eda, 100.0), {}),
        ("clean_rr", P.clean_rr, (rr,), {}),
        ("hrv_time", P.hrv_time, (rr,), {}),
        ("hrv_frequency", P.hrv_frequency, (rr,), {}),
        ("hrv_nonlinear", P.hrv_nonlinear, (rr,), {}),
        ("HrvWindow", P.HrvWindow, (60.0, 5.0), {}),
        ("EdaWindow", P.EdaWindow, (60.0, 5.0), {}),
        ("HrvWindow.push", P.HrvWindow(60.0, 5.0).push, (rr[:3], 10.0), {}),
        ("EdaWindow.push", P.EdaWindow(60.0, 5.0).push, (eda[:3], [1.0, 1.1, 1.2]), {}),
        ("rula", E.rula, (angles,), {"load_kg": 1.0}),
        ("reba", E.reba, (angles,), {"load_kg": 1.0}),
        ("trailing_span", trailing_span, (np.zeros(4), stamps, 2.0), {}),
        ("occupancy", W.occupancy, (np.zeros((4, 23, 3)), stamps, cell), {"system": "xsens", "dwell_s": 0.5}),
        ("ZoneTracker", W.ZoneTracker, (cell,), {"dwell_s": 0.5}),
        ("in_polygon", W.in_polygon, (np.zeros((2, 2)), np.array([[0, 0], [1, 0], [1, 1.0]])), {}),
        ("polygon_distance", W.polygon_distance, (np.zeros((2, 2)), np.array([[0, 0], [1, 0], [1, 1.0]])), {}),
    ]


#: What item 8 and 11 of the input-safety review put in numeric arguments.
HOSTILE = [10**400, -(10**400), 1 + 1j, np.inf, 1e308, "1.0", [1.0, "x"], [[1.0], [1.0, 2.0]]]


@pytest.mark.parametrize("example", _examples(), ids=lambda e: e[0])
def test_huge_integers_complex_numbers_and_ragged_lists_give_our_errors(example):
    """Each numeric argument of a valid call replaced in turn by an int beyond a float (10**400
    gave OverflowError tracebacks), a complex number or array (cut to its real part, silently),
    an infinity, 1e308, a string or a ragged list: the result or an hdtfusion error, and no numpy
    warning."""
    name, f, args, kwargs = example
    slots = [("arg", k) for k in range(len(args))] + [("kw", k) for k in kwargs]
    for (where, k), bad in itertools.product(slots, HOSTILE):
        a, kw = list(args), dict(kwargs)
        if where == "arg":
            value = a[k]
            a[k] = bad if np.ndim(value) == 0 else np.asarray(value, dtype=complex) + 1j if bad == 1 + 1j else bad
        else:
            kw[k] = bad
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                f(*a, **kw)
            except hf.HdtfusionError:
                pass
            except Exception as exc:
                raise AssertionError(f"{name} with {where} {k} = {bad!r}: {type(exc).__name__}: {exc}") from exc


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("zones: !!float x", "not valid YAML (ValueError"),
        ("when: 2024-02-30\nzones: []", "not valid YAML (ValueError"),
        ("zones: " + "[" * 5000 + "]" * 5000, "not valid YAML (RecursionError"),
        (
            "zones:\n - {name: a, kind: station, polygon: [[0, 0], [1, 0], [1, " + str(10**400) + "]]}",
            "beyond ±1.8e308",
        ),
        ("up: [1.0e+308, 0, 1]\nzones: [{name: a, kind: station, polygon: [[0, 0], [1, 0], [1, 1]]}]", None),
    ],
    ids=["float-tag", "impossible-date", "deep", "huge-int", "huge-up"],
)
def test_workcell_text_gives_a_config_error_for_anything_pyyaml_raises(text, says):
    """The path form gave a ConfigError, the text form let PyYAML's errors out (and took a deep
    document without a newline for a file name: OSError 36); ``up: [1e308, 0, 1]`` became
    [0, 0, 0] with a RuntimeWarning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if says is None:
            cell = hf.workcell.Workcell.from_yaml(text)
            np.testing.assert_allclose(cell.up, [1.0, 0.0, 1e-308], atol=1e-300)
            return
        with pytest.raises(hf.ConfigError, match=re.escape(says)):
            hf.workcell.Workcell.from_yaml(text)


def test_from_yaml_of_none_is_an_input_error():
    from hdtfusion.app.live import LiveConfig

    for f in (hf.AlignerConfig.from_yaml, hf.workcell.Workcell.from_yaml, LiveConfig.from_yaml):
        with pytest.raises(hf.InputError, match="Expected a"):
            f(None)


def test_a_window_step_under_a_tenth_of_a_second_is_refused():
    """``HrvWindow(60, 1e-6)`` hung and ``step_s=1e-308`` was a MemoryError; a live session took
    ``physio_step_s: 1.0e-6`` and gave 209,715 EDA items in 5 s."""
    from hdtfusion.app.live import LiveConfig
    from hdtfusion.physio.windows import MIN_STEP_S

    for window in (hf.physio.HrvWindow, hf.physio.EdaWindow):
        for step in (1e-6, 1e-308, MIN_STEP_S / 2):
            with pytest.raises(hf.InputError, match=r"`step_s` >= 0.1 s"):
                window(60.0, step)
    assert hf.physio.HrvWindow(60.0, MIN_STEP_S).push([], 1.0) == []
    session = {"session": {"wellbeing": {"physio_step_s": 1e-6}}, "sources": [{"kind": "sim"}]}
    with pytest.raises(hf.ConfigError, match="session.wellbeing.physio_step_s"):
        LiveConfig.from_dict(session)
