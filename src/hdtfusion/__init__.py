"""hdtfusion: fuse markerless and inertial motion capture into one drift-free skeleton.

The core estimates, frame by frame, the rigid transform that re-aligns a drifting inertial
skeleton to the global frame of a markerless tracker (Kabsch–Umeyama per frame, an
outlier-rejecting cluster buffer of iterative weighted least-squares means), and keeps it through
occlusions. It depends on numpy, scipy and pyyaml only; adapters to devices and file formats live
in :mod:`hdtfusion.adapters` and are imported only when asked for.
"""

from . import live  # hf.live.Session (the live session imports no adapter)
from .aligner import SKIP_REASONS, AlignmentStep, SkeletonAligner
from .batch import SequenceAlignment, align_sequence
from .cluster import Cluster, ClusterBuffer
from .config import AlignerConfig
from .distances import normalized_distance, rotation_distance, translation_distance
from .errors import (
    ConfigError,
    DegenerateAlignmentError,
    HdtfusionError,
    InputError,
    MissingExtraError,
    ProtocolError,
)
from .frames import FrameTree, root_transform
from .kabsch import RigidAlignment, kabsch
from .mean import TransformMean
from .skeleton import Skeleton
from .timesync import estimate_time_offset
from .transform import Transform

__version__ = "0.1.0"

__all__ = [
    "SKIP_REASONS",
    "AlignerConfig",
    "AlignmentStep",
    "Cluster",
    "ClusterBuffer",
    "ConfigError",
    "DegenerateAlignmentError",
    "FrameTree",
    "HdtfusionError",
    "InputError",
    "MissingExtraError",
    "ProtocolError",
    "RigidAlignment",
    "SequenceAlignment",
    "Skeleton",
    "SkeletonAligner",
    "Transform",
    "TransformMean",
    "__version__",
    "align_sequence",
    "estimate_time_offset",
    "kabsch",
    "live",
    "normalized_distance",
    "root_transform",
    "rotation_distance",
    "translation_distance",
]
