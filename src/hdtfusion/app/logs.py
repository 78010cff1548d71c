"""Log output of the command line: one line per record, and repeated lines rate-limited."""

from __future__ import annotations

import logging
import time

__all__ = ["RepeatLimit", "setup"]


class RepeatLimit(logging.Filter):
    """Let the first ``burst`` records with the same logger, level and message template through in each ``window_s``.

    Count the others, and say how many were held back on the next one let through.

    A flood of one bad input (the same warning per malformed frame) then costs a few lines, not a
    million, and nothing is hidden without a count.
    """

    def __init__(self, burst: int = 5, window_s: float = 60.0, clock=time.monotonic) -> None:
        super().__init__()
        self.burst, self.window_s, self.clock = int(burst), float(window_s), clock
        self._seen: dict[tuple, list] = {}  # key -> [window start, passed, held back]

    def filter(self, record: logging.LogRecord) -> bool:
        """Keep a record unless the same one was kept within the interval.

        Parameters
        ----------
        record : logging.LogRecord
            The record.

        Returns
        -------
        bool
            Whether to keep it.
        """
        key = (record.name, record.levelno, str(record.msg))
        now = self.clock()
        entry = self._seen.get(key)
        if entry is None or now - entry[0] >= self.window_s:
            held = entry[2] if entry is not None else 0
            self._seen[key] = [now, 1, 0]
            if len(self._seen) > 4096:  # bounded: forget the oldest windows
                for k in sorted(self._seen, key=lambda k: self._seen[k][0])[:1024]:
                    del self._seen[k]
            if held:
                record.msg = f"{record.msg} (and {held:,} more like it in the last {self.window_s:.0f} s)"
            return True
        if entry[1] < self.burst:
            entry[1] += 1
            return True
        entry[2] += 1
        return False


def setup(verbose: bool = False) -> None:
    """Log to stderr, ``LEVEL name: message``, with :class:`RepeatLimit` on the handler.

    Parameters
    ----------
    verbose : bool
        Log debug messages too.
    """
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, RepeatLimit) for f in handler.filters):
            handler.addFilter(RepeatLimit())
