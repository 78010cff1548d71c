"""Progress output on stderr: a bar on a terminal, plain lines elsewhere (CI logs, pipes)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO


class Progress:
    """A minimal progress bar. ``with Progress(total, "aligning") as p: p.update(k)``."""

    def __init__(self, total: int, desc: str, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total = max(int(total), 1)
        self.desc = desc
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.n = 0
        self._t0 = time.perf_counter()
        self._last = 0.0

    def __enter__(self) -> Progress:
        """Start: a line saying what runs, or the bar on a terminal."""
        if self.enabled and not self.tty:
            print(f"{self.desc} ...", file=self.stream, flush=True)
        return self

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` items."""
        self.n += n
        if not self.tty:
            return
        now = time.perf_counter()
        if now - self._last < 0.1 and self.n < self.total:
            return
        self._last = now
        frac = min(self.n / self.total, 1.0)
        bar = "#" * int(30 * frac)
        rate = self.n / max(now - self._t0, 1e-9)
        print(f"\r{self.desc:<28} [{bar:<30}] {100 * frac:5.1f}% {rate:,.0f}/s", end="", file=self.stream, flush=True)

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        """End: how long it took, or that it failed."""
        if not self.enabled:
            return
        dt = time.perf_counter() - self._t0
        # "done" only for work that was done: an interruption or an error says so instead
        if exc_type is None:
            end = f"done in {dt:.1f} s"
        elif issubclass(exc_type, KeyboardInterrupt):
            end = f"interrupted after {dt:.1f} s"
        else:
            end = f"stopped by an error after {dt:.1f} s"
        if self.tty:
            frac = min(self.n / self.total, 1.0) if exc_type is not None else 1.0
            print(f"\r{self.desc:<28} [{'#' * int(30 * frac):<30}] {end}" + " " * 12, file=self.stream, flush=True)
        else:
            print(f"{self.desc} {end}", file=self.stream, flush=True)


@contextmanager
def stage(desc: str, enabled: bool = True, stream: TextIO | None = None) -> Iterator[Progress]:
    """Print ``desc ...`` and, at the end, how long it took."""
    with Progress(1, desc, stream=stream, enabled=enabled) as p:
        yield p
        p.update(1)
