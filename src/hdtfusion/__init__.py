"""hdtfusion: fuse markerless and inertial motion capture into one drift-free skeleton.

The core estimates, frame by frame, the rigid transform that re-aligns a drifting inertial
skeleton to the global frame of a markerless tracker (Kabsch–Umeyama per frame, an
outlier-rejecting cluster buffer of iterative weighted least-squares means), and keeps it through
occlusions. It depends on numpy, scipy and pyyaml only; adapters to devices and file formats live
in :mod:`hdtfusion.adapters` and are imported only when asked for. The application built on the
library (the ``hdtfusion`` command, the demo, the simulator, reports, the live runtime) is
:mod:`hdtfusion.app`, which ``import hdtfusion`` does not load (the live runtime is
:mod:`hdtfusion.app.live`).
"""

from . import (
    ergonomics,  # hf.ergonomics: joint angles, RULA, REBA, ISO 11226 zones
    physio,  # hf.physio: R peaks, HRV, RR artefacts, EDA and SCRs
    workcell,  # hf.workcell: zones, occupancy, intrusions, indicators per zone
)
from .aligner import SKIP_REASONS, AlignmentStep, SkeletonAligner
from .batch import SequenceAlignment, SequenceState, align_sequence
from .cluster import Cluster, ClusterBuffer
from .config import AlignerConfig
from .distances import normalized_distance, rotation_distance, translation_distance
from .drift import DriftEstimate, estimate_drift
from .errors import (
    ConfigError,
    DegenerateAlignmentError,
    HdtfusionError,
    InputError,
    MissingExtraError,
    OutputExistsError,
    ProtocolError,
)
from .frames import FrameTree, root_transform
from .kabsch import RigidAlignment, kabsch
from .mean import TransformMean
from .operators import CellAligner, Operator, read_operators
from .series import SkeletonSeries
from .skeleton import Skeleton
from .timesync import estimate_time_offset
from .transform import Transform

__version__ = "0.1.0"


__all__ = [
    "SKIP_REASONS",
    "AlignerConfig",
    "AlignmentStep",
    "CellAligner",
    "Cluster",
    "ClusterBuffer",
    "ConfigError",
    "DegenerateAlignmentError",
    "DriftEstimate",
    "FrameTree",
    "HdtfusionError",
    "InputError",
    "MissingExtraError",
    "Operator",
    "OutputExistsError",
    "ProtocolError",
    "RigidAlignment",
    "SequenceAlignment",
    "SequenceState",
    "Skeleton",
    "SkeletonAligner",
    "SkeletonSeries",
    "Transform",
    "TransformMean",
    "__version__",
    "align_sequence",
    "ergonomics",
    "estimate_drift",
    "estimate_time_offset",
    "kabsch",
    "normalized_distance",
    "physio",
    "read_operators",
    "root_transform",
    "rotation_distance",
    "translation_distance",
    "workcell",
]
