"""The ``hdtfusion live`` job: a session from a file, its recording finished however it ends."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import signal
import sys
import threading

from ... import streams as S
from ...outputs import SafeOutput, ended_normally
from .config import LiveConfig
from .session import Session

__all__ = ["STARTED", "run"]

#: The line :func:`run` prints (with ``announce``) once the session runs and its signal handlers are in place.
STARTED = "session started: Ctrl-C, SIGTERM or SIGHUP ends it"


def run(
    config_path: str,
    *,
    duration: float | None = None,
    output: str | None = None,
    force: bool = False,
    announce: bool = True,
) -> Session:
    """Run a session from a YAML file until it ends, ``duration`` passes, Ctrl-C, SIGTERM or SIGHUP.

    The whole file is checked first (:meth:`LiveConfig.from_yaml`). The recording (``output``, or
    the file's ``session.output``) must not exist unless ``force``; it is written under its partial
    name (:class:`~hdtfusion.outputs.SafeOutput`) and renamed when the session ends normally: every
    source ended, the duration passed, or, with no duration, Ctrl-C or a signal stopped it (the way
    such a session ends). Interrupted before its duration, or failed, it keeps the partial name. Its
    metadata says how it ended either way. With ``announce``, where it records and the Foxglove
    address are printed when the session starts.

    Returns the :class:`Session`; ``session.ended`` says how it ended and ``session.recording`` is
    the :class:`~hdtfusion.outputs.SafeOutput` (None without a recording).

    Parameters
    ----------
    config_path : str
        The session file.
    duration : float, optional
        Seconds to run (the file's ``session.duration``).
    output : str, optional
        The recording (the file's ``session.output``).
    force : bool
        Replace an existing recording.
    announce : bool
        Print where it records and that it runs.

    Returns
    -------
    Session
        As above.
    """
    early = _EarlySignals()  # a SIGTERM or SIGHUP from now on stops the session, even before it starts
    try:
        return _run(config_path, duration, output, force, announce, early)
    finally:
        early.restore()


class _EarlySignals:
    """SIGTERM and SIGHUP handlers for the moments before the event loop runs.

    A signal that arrives while the session file is read and the session is built is kept, and stops the
    session as soon as it has started (so the recording is closed, never left half-written).
    """

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

    def __init__(self) -> None:
        self.received: signal.Signals | None = None
        self._previous: dict = {}
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._keep)

    def _keep(self, signum: int, frame: object) -> None:
        self.received = self.received or signal.Signals(signum)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _run(config_path, duration, output, force: bool, announce: bool, early: _EarlySignals) -> Session:
    cfg = LiveConfig.from_yaml(config_path)
    if output is not None:
        cfg = dataclasses.replace(cfg, output=str(S.string(output, "--output")))
    dur = duration if duration is not None else cfg.duration
    if dur is not None:
        dur = S.positive(dur, "--duration")
    if cfg.output:  # the recording's compression, before any source or sink starts
        from ..extras import check_extras

        check_extras(mcap=True)
    inputs = [config_path, *cfg.input_paths()]  # the recording is never written over what the session reads
    target = SafeOutput(cfg.output, force=force, inputs=inputs) if cfg.output else None
    session = Session(dataclasses.replace(cfg, output=str(target.partial)) if target else cfg)
    session.recording = target

    async def main() -> None:
        loop = asyncio.get_running_loop()
        task = asyncio.current_task()
        for sig in (signal.SIGTERM, signal.SIGHUP):  # finalise the recording and stop the sources
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError, AttributeError):
                loop.add_signal_handler(sig, session.stop_on_signal, sig, task)
        async with session as s:
            if early.received is not None:
                session.stop_on_signal(early.received, task)
            if announce:
                _announce(s, target)
            try:
                await s.wait(dur, status=cfg.status)
            finally:
                if cfg.status:  # the end of the line rewritten in place; to a file, the last line
                    print("" if sys.stderr.isatty() else s.status_line(), file=sys.stderr)

    try:
        asyncio.run(main())
    except (KeyboardInterrupt, asyncio.CancelledError):
        if session.ended is None or session.ended == "complete":
            session.ended = "stopped by the user" if dur is None else "interrupted"
    finally:
        if target is not None:
            target.finish(ended_normally(session.ended or "failed"))
    return session


def _announce(session: Session, target: SafeOutput | None) -> None:
    """Say where the session records, what its sinks need said (Foxglove's address), and that it runs."""
    if target is not None:
        print(f"recording to {target.partial} (renamed {target.path} when the session ends)", file=sys.stderr)
    for sink in session.sinks:
        if getattr(sink, "url", None):
            print(f"Foxglove: open {sink.url}", file=sys.stderr)
        if getattr(sink, "notice", None):
            print(sink.notice, file=sys.stderr)
    print(STARTED, file=sys.stderr, flush=True)
