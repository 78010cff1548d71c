"""Physiological indicators: R peaks, RR artefact correction, HRV, EDA tonic/phasic and SCRs.

numpy and scipy only (matplotlib, from the ``plots`` extra, for ``result.plot()``). Offline
functions work on whole recordings; :class:`HrvWindow` and :class:`EdaWindow` give the last
window's indicators live. Definitions and defaults are in each
module's docstring and in docs/physiology.md. These are research measures of short-term
autonomic activity, not a diagnosis.
"""

from .ecg import r_peaks
from .eda import EdaComponents, ScrPeaks, eda_components, scr_peaks
from .hrv import HrvFrequency, HrvTime, hrv_frequency, hrv_time
from .nonlinear import HrvNonlinear, hrv_nonlinear
from .pipelines import EcgResult, EdaResult, ecg_process, eda_process
from .quality import EcgQuality, ecg_quality
from .rr import KINDS, RrCleaning, clean_rr
from .windows import EdaIndicators, EdaWindow, HrvIndicators, HrvWindow
from .workload import (
    CVL_LIMIT_PCT,
    RestingHeartRate,
    cardiovascular_load,
    max_heart_rate,
    relative_heart_rate,
    resting_heart_rate,
)

__all__ = [
    "CVL_LIMIT_PCT",
    "KINDS",
    "EcgQuality",
    "EcgResult",
    "EdaComponents",
    "EdaIndicators",
    "EdaResult",
    "EdaWindow",
    "HrvFrequency",
    "HrvIndicators",
    "HrvNonlinear",
    "HrvTime",
    "HrvWindow",
    "RestingHeartRate",
    "RrCleaning",
    "ScrPeaks",
    "cardiovascular_load",
    "clean_rr",
    "ecg_process",
    "ecg_quality",
    "eda_components",
    "eda_process",
    "hrv_frequency",
    "hrv_nonlinear",
    "hrv_time",
    "max_heart_rate",
    "r_peaks",
    "relative_heart_rate",
    "resting_heart_rate",
    "scr_peaks",
]
