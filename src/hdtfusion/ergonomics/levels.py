"""Time spent in each level of a per-frame series, and the score records as plain dicts."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields

import numpy as np

from ..errors import InputError
from ._common import time_in_levels, unscored_seconds
from .reba import RebaScores
from .rula import RulaScores

__all__ = ["scores_to_dict", "time_in_levels", "unscored_seconds"]


def scores_to_dict(scores: RulaScores | RebaScores) -> Mapping[str, np.ndarray]:
    """Return the fields of a score result by name.

    Parameters
    ----------
    scores : RulaScores or RebaScores
        A score result.

    Returns
    -------
    mapping of str to ndarray
        Each field's series by name.
    """
    if not isinstance(scores, (RulaScores, RebaScores)):
        raise InputError(f"Expected RulaScores or RebaScores, got {type(scores).__name__}.")
    return {f.name: getattr(scores, f.name) for f in fields(scores)}
