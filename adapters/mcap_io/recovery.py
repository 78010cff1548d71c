"""Recovering a recording that was not closed: every message it still holds, in a whole MCAP file."""

from __future__ import annotations

from datetime import datetime, timezone

from hdtfusion.progress import Progress

from .._files import file_path
from .reader import RecordingError, iter_raw, recording_status
from .recorder import Recorder
from .records import McapFormatError

__all__ = ["recover"]


def recover(source, output, *, progress: bool = True) -> int:
    """Rewrite a recording that was not closed (killed, or cut short) as a whole MCAP file.

    Every message ``source`` still holds (up to its last complete record, chunks with a bad CRC
    skipped with a warning) is copied with its schema, channel and times into ``output``, which
    gets a summary, indexes and a footer, so every MCAP tool opens it. Its metadata says it was
    recovered (``ended``: ``"recovered from <name>: <n> messages"``, ``started_at`` and ``ended_at``
    the first and the last message's times; it said when it ended, before, the time of the
    recovery). A source that was whole already keeps how and when it started and ended.
    Returns the number of messages.

    Parameters
    ----------
    source : str or os.PathLike
        The recording that was not closed.
    output : str or os.PathLike
        The whole file to write.
    progress : bool
        Show a progress line.

    Returns
    -------
    int
        The messages copied.
    """
    source, output = file_path(source, "recording"), file_path(output, "output recording")
    if source.resolve() == output.resolve():
        raise RecordingError("the output must be a different file from the recording")
    try:
        whole = recording_status(source)  # None: no summary (killed), or not hdtfusion's
    except (RecordingError, McapFormatError):
        whole = None
    n, first_ns, last_ns = 0, None, None
    with Recorder(output) as rec:
        with Progress(max(source.stat().st_size, 1), f"recovering {source.name}", enabled=progress) as bar:
            for schema, ch, msg in iter_raw(source, warn=False):
                rec.copy(schema, ch, msg)
                first_ns = msg.log_time if first_ns is None else min(first_ns, msg.log_time)
                last_ns = msg.log_time if last_ns is None else max(last_ns, msg.log_time)
                n += 1
                if n % 5000 == 0:
                    bar.update(5000 * max(len(msg.data), 1))
        if whole is not None:
            rec.close(
                ended=whole.get("ended", "complete"), started_at=whole.get("started_at"), ended_at=whole.get("ended_at")
            )
        else:  # it ran from its first message to its last (it said when it stopped no more)
            started = None if first_ns is None else _iso(first_ns)
            stopped = None if last_ns is None else _iso(last_ns)
            rec.close(ended=f"recovered from {source.name}: {n} messages", started_at=started, ended_at=stopped)
    return n


def _iso(ns: int) -> str:
    """Unix nanoseconds as ISO 8601 in UTC, to the millisecond (as the recorder writes times)."""
    return datetime.fromtimestamp(ns / 1e9, timezone.utc).isoformat(timespec="milliseconds")
