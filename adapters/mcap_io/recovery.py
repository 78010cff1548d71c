"""Recovering a recording that was not closed: every message it still holds, in a whole MCAP file."""

from __future__ import annotations

from pathlib import Path

from hdtfusion.progress import Progress

from .reader import RecordingError, iter_raw
from .recorder import Recorder

__all__ = ["recover"]


def recover(source, output, *, progress: bool = True) -> int:
    """Rewrite a recording that was not closed (killed, or cut short) as a whole MCAP file.

    Every message ``source`` still holds (up to its last complete record, chunks with a bad CRC
    skipped with a warning) is copied with its schema, channel and times into ``output``, which
    gets a summary, indexes and a footer, so every MCAP tool opens it. Its metadata says it was
    recovered (``ended``: ``"recovered from <name>: <n> messages"``). Returns the number of
    messages.
    """
    source, output = Path(source), Path(output)
    if source.resolve() == output.resolve():
        raise RecordingError("the output must be a different file from the recording")
    n = 0
    with Recorder(output) as rec:
        with Progress(max(source.stat().st_size, 1), f"recovering {source.name}", enabled=progress) as bar:
            for schema, ch, msg in iter_raw(source, warn=False):
                rec.copy(schema, ch, msg)
                n += 1
                if n % 5000 == 0:
                    bar.update(5000 * max(len(msg.data), 1))
        rec.close(ended=f"recovered from {source.name}: {n} messages")
    return n
