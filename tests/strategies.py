"""Hypothesis strategies shared by the tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hdtfusion as hf

finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit_quaternions(draw) -> np.ndarray:
    v = draw(hnp.arrays(np.float64, 4, elements=st.floats(-1, 1, allow_nan=False)))
    n = np.linalg.norm(v)
    if n < 1e-3:
        v = np.array([0.0, 0.0, 0.0, 1.0])
        n = 1.0
    return v / n


@st.composite
def transforms(draw, max_translation: float = 10.0) -> hf.Transform:
    q = draw(unit_quaternions())
    t = draw(hnp.arrays(np.float64, 3, elements=st.floats(-max_translation, max_translation, allow_nan=False)))
    return hf.Transform.from_quaternion(q, t)


@st.composite
def point_clouds(draw, min_points: int = 4, max_points: int = 30) -> np.ndarray:
    """Well-spread random points (seeded from hypothesis), far from collinear."""
    n = draw(st.integers(min_points, max_points))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.floats(0.1, 3.0))
    return rng.normal(size=(n, 3)) * scale + rng.normal(size=3) * 2


def random_rotation(rng: np.random.Generator, angle: float | None = None) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    if angle is None:
        angle = rng.uniform(0, np.pi)
    q = np.r_[axis * np.sin(angle / 2), np.cos(angle / 2)]
    return hf.Transform.from_quaternion(q).rotation
