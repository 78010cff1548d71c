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
import warnings

import numpy as np
import pytest

import hdtfusion as hf

ODD = [None, "x", -1, 0, 1.5, np.nan, np.inf, [1, 2], np.zeros((2, 2)), np.zeros(0), {}, (1,), b"\x00", 1e300]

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
def test_arguments_of_the_wrong_kind_give_our_errors(f):
    _call_every_way(f)


@pytest.mark.parametrize("f", _public_callables(ADAPTERS))
def test_the_adapters_given_arguments_of_the_wrong_kind_give_our_errors(f, tmp_path, monkeypatch):
    """In an empty folder: a path such as 'x' names no file there (or one a writer makes and keeps)."""
    monkeypatch.chdir(tmp_path)
    _call_every_way(f)
