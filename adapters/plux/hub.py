"""A biosignalsplux hub: the vendor's blocking ``loop()`` in a worker thread, chunks for the caller."""

from __future__ import annotations

import math
import queue
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .transfer import to_physical
from .vendor import PluxError, find_plux_module

__all__ = ["MAX_RATE", "SENSORS", "Chunk", "PluxHub"]

#: Highest sampling rate (Hz) by number of active channels (biosignalsplux 4-channel hub).
MAX_RATE = {1: 8000, 2: 5000, 3: 4000, 4: 3000}
SENSORS = ("eda", "ecg", "adc")
_ADDRESS = re.compile(r"^(BTH)?([0-9A-Fa-f]{2}:){5}[0-9A-Fa-f]{2}$")


@dataclass
class Chunk:
    """Samples from the hub.

    Attributes
    ----------
    sequence : int ndarray (n,), the device's sequence numbers
    timestamps : float ndarray (n,), host Unix seconds (see :class:`PluxHub`)
    raw : dict channel -> int ndarray (n,)
    values : dict channel -> float ndarray (n,) in the sensor's unit
    units : dict channel -> "uS" | "mV" | "adc"
    gaps : int, samples lost before and inside this chunk (from the sequence numbers)
    sampling_rate : float
    """

    sequence: np.ndarray
    timestamps: np.ndarray
    raw: dict
    values: dict
    units: dict
    gaps: int = 0
    sampling_rate: float = 0.0
    sensors: dict = field(default_factory=dict)

    def __len__(self) -> int:
        """Return the number of samples."""
        return int(self.sequence.shape[0])


class PluxHub:
    """Stream a biosignalsplux hub through PLUX's own API.

    Parameters
    ----------
    address : str
        ``BTH00:07:80:4D:2E:76`` (Bluetooth) or ``00:07:80:4D:2E:76``.
    channels : dict
        Port (1-4) -> sensor type: ``"eda"`` (µS), ``"ecg"`` (mV) or ``"adc"`` (raw).
    sampling_rate : int
        Hz, at most 8000 / 5000 / 4000 / 3000 for 1 / 2 / 3 / 4 channels.
    resolution : {8, 16}
        Bits per sample.
    api_path : str, optional
        Folder with the vendor's ``plux`` module (else ``$HDTFUSION_PLUX_API`` or an importable one).
    vcc : float
        Supply voltage of the transfer functions (3.0 V).

    Notes
    -----
    Host time: the vendor calls ``onRawFrame`` for each sample from its loop, in bursts. Sample
    ``k`` is dated ``t0 + (seq_k - seq_0) / rate`` with ``t0`` the earliest bound
    ``min(callback time - (seq - seq_0) / rate)`` seen so far (a sample cannot be delivered before
    it was taken), refined while streaming.

    Examples
    --------
    >>> with PluxHub("BTH00:07:80:4D:2E:76", channels={1: "eda"}) as hub:   # doctest: +SKIP
    ...     for chunk in hub.chunks(max_samples=1000):
    ...         print(chunk.values[1].mean(), chunk.units[1])
    """

    def __init__(
        self,
        address: str,
        channels: dict | None = None,
        sampling_rate: int = 1000,
        resolution: int = 16,
        api_path: str | None = None,
        vcc: float = 3.0,
        poll_interval: float = 0.05,
    ) -> None:
        channels = {1: "eda"} if channels is None else dict(channels)
        if not isinstance(address, str) or not _ADDRESS.match(address.strip()):
            raise PluxError(f"expected a device address like BTH00:07:80:4D:2E:76, got {address!r}")
        if not channels:
            raise PluxError("give at least one channel, e.g. channels={1: 'eda'}")
        for port, sensor in channels.items():
            if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 4:
                raise PluxError(f"channel ports are 1 to 4 on the hub, got {port!r}")
            if sensor not in SENSORS:
                raise PluxError(f"channel {port}: sensor type must be one of {SENSORS}, got {sensor!r}")
        n = len(channels)
        if isinstance(sampling_rate, bool) or int(sampling_rate) != sampling_rate or sampling_rate <= 0:
            raise PluxError(f"the sampling rate must be a positive integer number of Hz, got {sampling_rate!r}")
        if sampling_rate > MAX_RATE[n]:
            raise PluxError(f"with {n} channel(s) the hub samples at most at {MAX_RATE[n]} Hz, not {sampling_rate}")
        if resolution not in (8, 16):
            raise PluxError(f"the resolution is 8 or 16 bits, not {resolution!r}")
        self.address = address.strip()
        self.channels = dict(sorted(channels.items()))
        self.ports = list(self.channels)
        self.mask = sum(1 << (p - 1) for p in self.ports)
        self.sampling_rate = int(sampling_rate)
        self.resolution = int(resolution)
        self.api_path = api_path
        self.vcc = vcc
        self.poll_interval = poll_interval
        self._frames: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._done = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._dev: Any = None
        self._t0: float | None = None
        self._last_stamp = -math.inf
        self._seq0: int | None = None
        self._last_seq: int | None = None
        self.total_samples = 0
        self.total_gaps = 0

    # --- lifecycle ------------------------------------------------------------------------------
    def __enter__(self) -> PluxHub:
        """Load the vendor API and connect to the hub."""
        plux = self.api = find_plux_module(self.api_path)
        hub = self

        class _Device(plux.SignalsDev):  # type: ignore[name-defined]  # the vendor's callback interface
            def onRawFrame(self, nSeq, data):
                hub._frames.put((time.time(), int(nSeq), tuple(data)))
                return hub._stop.is_set()

        try:
            self._dev = _Device(self.address)
        except Exception as exc:
            raise PluxError(
                f"cannot connect to the PLUX device {self.address}: {exc} (is it on, paired and in range?)"
            ) from exc
        try:
            self._dev.start(self.sampling_rate, self.mask, self.resolution)
        except Exception as exc:
            self._close_device()
            raise PluxError(
                f"the PLUX device refused to start ({self.sampling_rate} Hz, mask {self.mask:#04x}, "
                f"{self.resolution} bits): {exc}"
            ) from exc
        self._thread = threading.Thread(target=self._run, name=f"plux-{self.address}", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self._dev.loop()
        except BaseException as exc:
            self._error = exc
        finally:
            self._done.set()

    def __exit__(self, *exc) -> None:
        """Stop the acquisition and disconnect."""
        self.close()

    def close(self) -> None:
        """Stop the acquisition and close the device (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._close_device()

    def _close_device(self) -> None:
        dev, self._dev = self._dev, None
        if dev is None:
            return
        for name in ("stop", "close"):
            try:
                getattr(dev, name)()
            except Exception:
                pass

    # --- reading --------------------------------------------------------------------------------
    def chunks(self, max_samples: int = 1000, timeout: float | None = None) -> Iterator[Chunk]:
        """Chunks of up to ``max_samples`` samples as they arrive; ends when the device stops.

        Raises :class:`PluxError` if the device loop failed (after the samples it delivered).

        Parameters
        ----------
        max_samples : int
            The largest chunk.
        timeout : float, optional
            Seconds to wait for samples before giving up.
        """
        if self._thread is None:
            raise PluxError("use the hub in a 'with' block before reading chunks")
        started = time.monotonic()
        while True:
            batch: list = []
            deadline = time.monotonic() + self.poll_interval
            while len(batch) < max_samples:
                try:
                    batch.append(self._frames.get(timeout=max(0.0, deadline - time.monotonic())))
                except queue.Empty:
                    break
            if batch:
                yield self._make_chunk(batch)
            elif self._done.is_set() and self._frames.empty():
                if self._error is not None:
                    err, self._error = self._error, None
                    raise PluxError(f"the PLUX device loop stopped with an error: {err}") from err
                return
            if timeout is not None and time.monotonic() - started > timeout:
                return

    def _make_chunk(self, batch: list) -> Chunk:
        host = np.array([b[0] for b in batch])
        seq = np.array([b[1] for b in batch], dtype=np.int64)
        data = np.array([b[2] for b in batch], dtype=np.int64).reshape(len(batch), -1)
        if data.shape[1] != len(self.ports):
            raise PluxError(f"the device sent {data.shape[1]} values per sample for {len(self.ports)} channels")
        # lost samples: sequence numbers that do not follow one another
        prev = self._last_seq
        steps = np.diff(np.r_[seq[0] - 1 if prev is None else prev, seq])
        gaps = int(np.sum(np.where(steps > 1, steps - 1, 0)))
        self._last_seq = int(seq[-1])
        self.total_gaps += gaps
        self.total_samples += len(batch)
        # host time model: t = t0 + (seq - seq0) / rate, t0 the earliest bound so far
        if self._seq0 is None:
            self._seq0 = int(seq[0])
        rel = (seq - self._seq0) / self.sampling_rate
        bound = float(np.min(host - rel))
        if self._t0 is None:
            self._t0 = bound
        elif bound < self._t0:
            # refine towards the earliest bound, but never date a sample before the last one sent
            floor = self._last_stamp - rel[0] + 0.5 / self.sampling_rate
            self._t0 = max(bound, min(self._t0, floor))
        stamps = self._t0 + rel
        self._last_stamp = float(stamps[-1])
        raw, values, units = {}, {}, {}
        for k, port in enumerate(self.ports):
            raw[port] = data[:, k]
            values[port], units[port] = to_physical(self.channels[port], data[:, k], self.resolution, self.vcc)
        return Chunk(seq, stamps, raw, values, units, gaps, float(self.sampling_rate), dict(self.channels))

    async def achunks(self, max_samples: int = 1000):
        """:meth:`chunks` as an async iterator (the blocking waits run in a worker thread).

        Parameters
        ----------
        max_samples : int
            The largest chunk.
        """
        import asyncio

        it = self.chunks(max_samples)
        loop = asyncio.get_running_loop()
        sentinel = object()
        while True:
            item = await loop.run_in_executor(None, next, it, sentinel)
            if item is sentinel:
                return
            yield item
