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
