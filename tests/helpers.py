"""Small builders shared by the tests."""

from __future__ import annotations

import numpy as np

import hdtfusion as hf

CFG = hf.AlignerConfig()
KIN_ROT = list(CFG.rotation_ids["kinect"])
XS_ROT = list(CFG.rotation_ids["xsens"])


def body(rng: np.random.Generator) -> np.ndarray:
    """A random but well-spread (23, 3) inertial skeleton, ids 1..23."""
    return rng.normal(scale=0.4, size=(23, 3)) + np.array([0.0, 0.0, 1.0])


def pair(rng, T: hf.Transform, stamp: float, noise: float = 0.0, nan_joints=()):
    """An inertial skeleton and the markerless skeleton that sees it through T (plus noise)."""
    mov = body(rng)
    ref = np.full((32, 3), np.nan)
    ref[KIN_ROT] = T.apply(mov[np.array(XS_ROT) - 1]) + rng.normal(scale=noise, size=(len(KIN_ROT), 3))
    for j in nan_joints:
        ref[j] = np.nan
    return (
        hf.Skeleton(np.arange(32), ref, stamp, frame_id="camera"),
        hf.Skeleton(np.arange(1, 24), mov, stamp, frame_id="xsens"),
    )


def real_data(name: str):
    """The folder of a real recording by others, ``$HDTFUSION_DATA/<name>`` or else
    ``../shared/data/<name>`` beside the repository; the test is skipped, saying why (also on
    stderr, so that a CI log shows it), when it is not there."""
    import os
    import sys
    from pathlib import Path

    import pytest

    root = os.environ.get("HDTFUSION_DATA")
    base = Path(root) if root else Path(__file__).resolve().parents[1].parent / "shared" / "data"
    folder = base / name
    if not folder.is_dir():
        msg = f"the real recording {name!r} is not at {folder} (set HDTFUSION_DATA to the folder that holds it)"
        print(f"skipping: {msg}", file=sys.stderr)
        pytest.skip(msg)
    return folder


def rosbags_typestore():
    """rosbags' Humble typestore with the Hi-ROS and hdtfusion types registered from hdtfusion's .msg
    text: the independent CDR implementation the codecs are checked against."""
    from hdtfusion.adapters.mcap_io import messages as M
    from rosbags import typesys

    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    types = {}
    for name, text in M.DEFINITIONS.items():
        pkg, t = name.split("/")
        if pkg in ("hiros_skeleton_msgs", "hdtfusion_msgs"):
            types.update(typesys.get_types_from_msg(text, f"{pkg}/msg/{t}"))
    store.register(types)
    return store


def sweep_settings(examples: int) -> dict:
    """Hypothesis settings of a seeded sweep: ``examples`` cases in the suite, or as many as
    ``HDTFUSION_SWEEP_EXAMPLES`` says with every case held to ``HDTFUSION_SWEEP_DEADLINE_MS``
    (``benchmarks/fuzz.py --sweeps``: the long run), drawn from pytest's ``--hypothesis-seed`` instead
    of derandomised when ``HDTFUSION_SWEEP_RANDOM`` is set (``--sweeps --seed K``)."""
    import os

    long_run = os.environ.get("HDTFUSION_SWEEP_EXAMPLES")
    deadline = os.environ.get("HDTFUSION_SWEEP_DEADLINE_MS")
    return {
        "max_examples": int(long_run) if long_run else examples,
        "deadline": float(deadline) if deadline else None,
        "derandomize": not os.environ.get("HDTFUSION_SWEEP_RANDOM"),
    }


def figure_troubles(name, fig) -> list[str]:
    """What a figure leaves unsaid: no title (the figure's or a panel's), a panel with data and no
    y label, a panel with no x label on it or on a panel it shares its x axis with, several labelled
    series and no legend."""
    axes = [a for a in fig.axes if a.get_visible() and a.has_data()]
    troubles = []
    if not (fig._suptitle and fig._suptitle.get_text()) and not any(a.get_title() for a in axes):
        troubles.append(f"{name}: no title")
    for a in axes:
        which = f"{name}, panel {a.get_title() or axes.index(a)!r}"
        if not a.get_ylabel():
            troubles.append(f"{which}: no y label")
        if not any(s.get_xlabel() for s in a.get_shared_x_axes().get_siblings(a)):
            troubles.append(f"{which}: no x label")
        labelled = [h for h in a.get_lines() + a.collections if not h.get_label().startswith("_")]
        if len(labelled) > 1 and a.get_legend() is None and not fig.legends:
            troubles.append(f"{which}: {len(labelled)} series and no legend")
    return troubles


def capture_figures(monkeypatch) -> dict:
    """Keep every figure saved while the test runs, by file name (matplotlib's savefig still writes it)."""
    from matplotlib.figure import Figure

    saved: dict = {}
    real = Figure.savefig

    def keep(self, fname, *args, **kwargs):
        saved[str(fname).rsplit("/", 1)[-1]] = self
        return real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return saved
