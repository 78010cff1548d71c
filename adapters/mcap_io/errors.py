"""The errors of the MCAP reader and writer, in one place."""

from __future__ import annotations

from hdtfusion.errors import HdtfusionError

__all__ = ["McapFormatError", "RecordingError"]


class McapFormatError(HdtfusionError, ValueError):
    """Bytes that are not a valid MCAP record where one must be (the message has the offset)."""


class RecordingError(HdtfusionError, ValueError):
    """A recording cannot be read as asked (missing topic, unknown type, broken file)."""
