"""Lab Streaming Layer for live sessions (extra ``lsl``: ``pylsl``, which bundles liblsl).

- :class:`LslSink`: one outlet per session stream (ECG, EDA, HR/RR, the aligned skeleton, the
  transform, the alignment diagnostics), for LabRecorder and any LSL consumer on the network.
- :func:`skeleton_source`: skeletons from any body tracker that publishes a ``MoCap`` stream.
- :func:`configure`: liblsl's discovery scope; ``"machine"`` keeps every packet on this host.

Importing this module does not import ``pylsl``; using it without the extra raises
:class:`~hdtfusion.MissingExtraError` naming ``hdtfusion[lsl]``.
"""

from ._common import SCOPES, clock_offset, configure
from .inlet import MocapLayout, channels_of, skeleton_source
from .outlets import LslSink, signal_header, signal_type, skeleton_header, stream_header

__all__ = [
    "SCOPES",
    "LslSink",
    "MocapLayout",
    "channels_of",
    "clock_offset",
    "configure",
    "signal_header",
    "signal_type",
    "skeleton_header",
    "skeleton_source",
    "stream_header",
]
