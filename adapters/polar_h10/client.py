"""The Polar H10 device client over Bluetooth LE (bleak), as an async context manager.

bleak is imported when a client is created without an injected ``client_factory`` (tests inject a
fake that speaks the real protocol bytes).
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import logging
import re
import sys
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hdtfusion.errors import HdtfusionError, ProtocolError, require

from . import heart_rate as hrs
from . import protocol as pmd

log = logging.getLogger(__name__)

__all__ = ["Chunk", "PolarError", "PolarH10", "scan"]


class PolarError(HdtfusionError):
    """A problem with the strap or the Bluetooth stack that a user can act on; the message says how."""


@dataclass
class Chunk:
    """Decoded samples of one notification.

    Attributes
    ----------
    kind : {"ecg", "acc", "hr", "gap"}
    host_stamps : ndarray (n,), host Unix seconds of each sample (for "hr": of the notification)
    sensor_stamps_ns : ndarray (n,) int64, the strap's own clock (empty for "hr")
    values : ndarray: (n,) µV for ECG, (n, 3) mG for ACC, (1,) bpm for HR
    unit : str
    rr_s : tuple of RR intervals in seconds ("hr" only)
    gap_s : float, for "gap": how long the link was down
    """

    kind: str
    host_stamps: np.ndarray
    sensor_stamps_ns: np.ndarray
    values: np.ndarray
    unit: str
    rr_s: tuple = ()
    gap_s: float = 0.0
    sensor_clock_reset: bool = False


@dataclass
class _Stream:
    kind: str
    mtype: int
    rate: float
    settings: dict
    factor: float = 1.0
    previous_ns: int | None = None
    offset_ns: int | None = None  # host_ns - sensor_ns, the smallest seen (least delayed frame)
    frames: int = 0
    samples: int = 0
    extra: dict = field(default_factory=dict)


#: D-Bus errors of BlueZ that mean the adapter or the Bluetooth service is not there.
_NO_ADAPTER_DBUS = (
    "org.bluez.Error.NotReady",
    "org.bluez.Error.NotAvailable",
    "org.freedesktop.DBus.Error.ServiceUnknown",
    "org.freedesktop.DBus.Error.NoServer",
)
#: ... and that the strap wants to be paired first.
_NOT_PAIRED_DBUS = (
    "org.bluez.Error.NotPermitted",
    "org.bluez.Error.NotAuthorized",
    "org.bluez.Error.AuthenticationFailed",
)
#: GATT error codes (Bluetooth Core, Vol 3, Part F, 3.4.1.1) that mean the link is not paired.
_NOT_PAIRED_ATT = (0x05, 0x08, 0x0C, 0x0F)  # insufficient authentication, authorization, key size, encryption


def _bluetooth_error(exc: BaseException) -> PolarError | None:
    """Return the error a user can act on for a Bluetooth failure, or None.

    The :class:`PolarError` a user can act on for an error of bleak or the OS, by its type (and,
    for D-Bus and GATT errors, their error name or code), or None.
    """
    bleak_exc = sys.modules.get("bleak.exc")
    no_adapter = isinstance(exc, FileNotFoundError)  # no D-Bus socket
    not_paired = False
    if bleak_exc is not None:
        if isinstance(exc, bleak_exc.BleakBluetoothNotAvailableError):
            no_adapter = True
        elif isinstance(exc, bleak_exc.BleakDBusError):
            no_adapter = exc.dbus_error in _NO_ADAPTER_DBUS
            att = re.search(r"ATT error: 0x([0-9a-fA-F]+)", exc.dbus_error_details or "")
            not_paired = exc.dbus_error in _NOT_PAIRED_DBUS or (att is not None and int(att[1], 16) in _NOT_PAIRED_ATT)
        elif isinstance(exc, bleak_exc.BleakGATTProtocolError):
            not_paired = int(exc.args[0]) in _NOT_PAIRED_ATT
    if no_adapter:
        return PolarError(
            f"no usable Bluetooth adapter ({type(exc).__name__}: {exc}); check that the adapter is present and "
            "powered and, on Linux, that bluetoothd and D-Bus are running (systemctl status bluetooth)"
        )
    if not_paired:
        return PolarError(
            f"the strap refused the command ({exc}): pair and trust it through the operating system "
            "first (Linux: bluetoothctl pair <address>; bluetoothctl trust <address>)"
        )
    return None


class PolarH10:
    """Stream ECG (130 Hz, µV), accelerometer (mG) and heart rate/RR from a Polar H10.

    Parameters
    ----------
    address_or_name : str
        Bluetooth address (``A0:9E:1A:xx:xx:xx``) or advertised name (``Polar H10 1A2B3C4D``).
    ecg : bool
        Stream ECG.
    acc : int or None
        Stream the accelerometer at this rate (25, 50, 100 or 200 Hz), or not at all.
    acc_range : int
        Accelerometer range in g (2, 4 or 8), checked against what the strap offers.
    hr : bool
        Subscribe to the standard Heart Rate Measurement (HR and RR intervals).
    timeout : float
        Seconds for connecting and for each control-point reply.
    reconnect : bool
        After a dropped link, reconnect with exponential backoff and resume the streams (a ``"gap"``
        chunk reports how long the link was down).
    on_chunk : callable, optional
        Called with every :class:`Chunk` (a plain function or a coroutine function).
    client_factory : callable, optional
        ``factory(device) -> client`` with bleak's ``BleakClient`` interface (for tests).

    Notes
    -----
    Host time: each stream maps the strap's clock to the host's with the offset
    ``min(host_receive_ns - frame_timestamp_ns)`` over the frames received so far. A frame cannot
    arrive before its last sample was taken, so the least-delayed frame gives the best bound; the
    offset is refined while streaming. The strap's clock restarts at 2019-01-01 after a shutdown,
    so the absolute sensor time is not trusted (``Chunk.sensor_clock_reset`` tells when it was).

    Examples
    --------
    >>> async def main():                                            # doctest: +SKIP
    ...     async with PolarH10("A0:9E:1A:12:34:56", ecg=True, acc=100) as strap:
    ...         async for chunk in strap.chunks():
    ...             print(chunk.kind, chunk.values.shape)
    """

    def __init__(
        self,
        address_or_name: str,
        *,
        ecg: bool = True,
        acc: int | None = None,
        acc_range: int = 8,
        hr: bool = True,
        timeout: float = 15.0,
        reconnect: bool = True,
        max_backoff: float = 30.0,
        on_chunk: Callable | None = None,
        client_factory: Callable | None = None,
        device_finder: Callable | None = None,
    ) -> None:
        if not address_or_name:
            raise PolarError("give the strap's Bluetooth address or advertised name")
        if acc is not None and acc not in (25, 50, 100, 200):
            raise PolarError(f"the H10 accelerometer runs at 25, 50, 100 or 200 Hz, not {acc}")
        if acc_range not in (2, 4, 8):
            raise PolarError(f"the H10 accelerometer range is 2, 4 or 8 g, not {acc_range}")
        self.target = address_or_name
        self.want_ecg, self.want_acc, self.acc_range, self.want_hr = ecg, acc, acc_range, hr
        self.timeout = timeout
        self.reconnect = reconnect
        self.max_backoff = max_backoff
        self.on_chunk = on_chunk
        self._factory = client_factory
        self._finder = device_finder
        self._client: Any = None
        self._queue: asyncio.Queue = asyncio.Queue()
        self._responses: asyncio.Queue = asyncio.Queue()
        self._streams: dict[int, _Stream] = {}
        self._started: list[int] = []
        self._closing = False
        self._disconnected = asyncio.Event()
        self._watch: asyncio.Task | None = None
        self._callbacks: set = set()
        self.features: frozenset = frozenset()
        self.mtu: int | None = None
        self.counts: dict[str, int] = {"ecg": 0, "acc": 0, "hr": 0, "bad_frames": 0, "reconnects": 0}

    # --- lifecycle ------------------------------------------------------------------------------
    async def __aenter__(self) -> PolarH10:
        """Connect and start the streams asked for."""
        try:
            await self._connect_and_start()
        except BaseException:
            await self._shutdown()
            raise
        if self.reconnect:
            self._watch = asyncio.ensure_future(self._watchdog())
        return self

    async def __aexit__(self, *exc) -> None:
        """Stop the streams and disconnect."""
        await self._shutdown()

    async def _shutdown(self) -> None:
        """Stop every started measurement, stop notifications, disconnect.

        Always, even when cancelled (an H10 that is not stopped keeps streaming and draining its battery).
        """
        self._closing = True
        if self._watch is not None:
            self._watch.cancel()
            with contextlib.suppress(BaseException):
                await self._watch
        client = self._client
        if client is None:
            return
        task = asyncio.ensure_future(self._stop_all(client))
        try:
            await asyncio.shield(task)
        except asyncio.CancelledError:
            with contextlib.suppress(BaseException):
                await task
            raise
        finally:
            self._client = None
            self._queue.put_nowait(None)

    async def _stop_all(self, client) -> None:
        connected = getattr(client, "is_connected", True)
        if connected:
            for mtype in list(self._started):
                with contextlib.suppress(Exception):
                    await client.write_gatt_char(pmd.PMD_CONTROL_POINT, pmd.stop_command(mtype), response=True)
            for uuid in (pmd.PMD_DATA, pmd.PMD_CONTROL_POINT, hrs.HEART_RATE_MEASUREMENT):
                with contextlib.suppress(Exception):
                    await client.stop_notify(uuid)
        self._started.clear()
        with contextlib.suppress(Exception):
            await client.disconnect()

    async def _find_device(self):
        if self._finder is not None:
            dev = await self._finder(self.target)
        else:
            bleak = require("bleak", "ble", "the Polar H10")
            try:
                if ":" in self.target or "-" in self.target:
                    dev = await bleak.BleakScanner.find_device_by_address(self.target, timeout=self.timeout)
                else:
                    dev = await bleak.BleakScanner.find_device_by_filter(
                        lambda d, ad: (d.name or "").startswith(self.target), timeout=self.timeout
                    )
            except Exception as exc:
                err = _bluetooth_error(exc)
                if err:
                    raise err from exc
                raise
        if dev is None:
            raise PolarError(
                f"no Polar H10 matching {self.target!r} found within {self.timeout:.0f} s: wear the strap "
                "(it sleeps off the body), move closer, and try 'hdtfusion polar scan'"
            )
        return dev

    async def _connect_and_start(self) -> None:
        await self._connect(await self._find_device())
        try:
            await self._subscribe()
        except PolarError:
            raise
        except ProtocolError as exc:
            raise PolarError(f"the strap answered something unexpected: {exc}") from exc
        except Exception as exc:
            err = _bluetooth_error(exc)
            if err:
                raise err from exc
            raise

    async def _connect(self, device: Any) -> None:
        """Connect to the device (within the timeout), with the disconnect callback in place."""
        if self._factory is not None:
            client = self._factory(device)
        else:
            bleak = require("bleak", "ble", "the Polar H10")
            client = bleak.BleakClient(device, disconnected_callback=lambda c: self._on_disconnect())
        self._client = client
        self._disconnected.clear()
        if self._factory is not None and hasattr(client, "set_disconnected_callback"):
            client.set_disconnected_callback(lambda c: self._on_disconnect())
        try:
            await asyncio.wait_for(client.connect(), self.timeout)
        except asyncio.TimeoutError as exc:
            raise PolarError(f"connecting to {self.target} timed out after {self.timeout:.0f} s") from exc
        except Exception as exc:
            err = _bluetooth_error(exc)
            if err:
                raise err from exc
            raise PolarError(f"cannot connect to {self.target}: {type(exc).__name__}: {exc}") from exc
        self.mtu = getattr(client, "mtu_size", None)
        if self.mtu is not None and self.mtu < 232:
            log.warning("negotiated ATT MTU %s < 232: ECG frames (229 bytes) may not fit", self.mtu)

    async def _subscribe(self) -> None:
        """Read the features, turn on the indications and notifications, and start the streams asked for."""
        client = self._client
        self.features = pmd.parse_features(await client.read_gatt_char(pmd.PMD_CONTROL_POINT))
        for want, name in ((self.want_ecg, "ecg"), (self.want_acc is not None, "acc")):
            if want and name not in self.features:
                raise PolarError(f"this device offers {sorted(self.features)}, not {name}")
        # Indications on the control point and notifications on data come before any command.
        await client.start_notify(pmd.PMD_CONTROL_POINT, self._on_cp)
        await client.start_notify(pmd.PMD_DATA, self._on_data)
        if self.want_hr:
            await client.start_notify(hrs.HEART_RATE_MEASUREMENT, self._on_hr)
        if self.want_ecg:
            offered = (await self._command(pmd.get_settings_command("ecg"))).settings
            rate = 130 if 130 in offered.get("sample_rate", (130,)) else offered["sample_rate"][0]
            await self._start(0, "ecg", {"sample_rate": rate, "resolution": 14}, rate)
        if self.want_acc is not None:
            offered = (await self._command(pmd.get_settings_command("acc"))).settings
            for key, value in (("sample_rate", self.want_acc), ("range", self.acc_range)):
                if key in offered and value not in offered[key]:
                    raise PolarError(f"the strap offers accelerometer {key} {offered[key]}, not {value}")
            res = offered.get("resolution", (16,))[0]
            settings = {"range": self.acc_range, "sample_rate": self.want_acc, "resolution": res}
            await self._start(2, "acc", settings, float(self.want_acc))

    async def _start(self, mtype: int, kind: str, settings: dict, rate: float) -> None:
        reply = await self._command(pmd.start_command(mtype, settings))
        factor = reply.settings.get("factor", (1.0,))[0] if reply.settings else 1.0
        old = self._streams.get(mtype)
        stream = _Stream(kind, mtype, rate, settings, factor)
        if old is not None:
            stream.offset_ns = None  # a new connection: a new clock mapping
        self._streams[mtype] = stream
        self._started.append(mtype)

    async def _command(self, command: bytes) -> pmd.ControlPointResponse:
        while not self._responses.empty():
            self._responses.get_nowait()
        await self._client.write_gatt_char(pmd.PMD_CONTROL_POINT, command, response=True)
        try:
            reply = await asyncio.wait_for(self._responses.get(), self.timeout)
        except asyncio.TimeoutError as exc:
            raise PolarError(
                f"no control-point reply to {command.hex(' ')} within {self.timeout:.0f} s: check that "
                "the strap is paired and the MTU is at least 232"
            ) from exc
        params = bytearray(reply.params)
        while reply.more:  # multi-frame replies: bytes 5.. of each following indication are appended
            nxt = await asyncio.wait_for(self._responses.get(), self.timeout)
            params += nxt.params
            reply = pmd.ControlPointResponse(
                reply.op_code,
                reply.measurement_type,
                reply.status,
                reply.status_name,
                nxt.more,
                pmd.parse_settings(bytes(params)) if reply.ok else {},
                bytes(params),
            )
        if not reply.ok:
            raise PolarError(f"the strap refused {command.hex(' ')}: status {reply.status} {reply.status_name}")
        return reply

    # --- callbacks ------------------------------------------------------------------------------
    def _on_disconnect(self) -> None:
        if not self._closing:
            log.warning("Polar H10 %s disconnected", self.target)
        self._disconnected.set()

    def _on_cp(self, _char, data: bytearray) -> None:
        try:
            self._responses.put_nowait(pmd.parse_control_point_response(bytes(data)))
        except ProtocolError as exc:
            if data and data[0] == 0x01:
                log.warning("the strap stopped measurements on its own: %s", bytes(data).hex(" "))
            else:
                log.warning("ignored a control-point indication: %s", exc)

    def _emit(self, chunk: Chunk) -> None:
        self._queue.put_nowait(chunk)
        if self.on_chunk is not None:
            res = self.on_chunk(chunk)
            if inspect.isawaitable(res):
                task = asyncio.ensure_future(res)
                self._callbacks.add(task)  # keep a reference until it is done
                task.add_done_callback(self._callbacks.discard)

    def _on_data(self, _char, data: bytearray) -> None:
        host_ns = time.time_ns()
        raw = bytes(data)
        mtype = raw[0] & 0x3F if raw else -1
        stream = self._streams.get(mtype)
        if stream is None:
            self.counts["bad_frames"] += 1
            log.warning("data frame for a stream that was not started: %s", raw[:16].hex(" "))
            return
        try:
            frame = pmd.parse_data_frame(
                raw,
                previous_timestamp_ns=stream.previous_ns,
                sample_rate_hz=stream.rate,
                factor=stream.factor,
                resolution_bits=stream.settings.get("resolution"),
            )
        except ProtocolError as exc:
            self.counts["bad_frames"] += 1
            log.warning("skipped a malformed %s frame: %s", stream.kind, exc)
            stream.previous_ns = None
            return
        stream.previous_ns = frame.timestamp_ns
        offset = host_ns - frame.timestamp_ns
        stream.offset_ns = offset if stream.offset_ns is None else min(stream.offset_ns, offset)
        stream.frames += 1
        stream.samples += frame.samples.shape[0]
        self.counts[stream.kind] += frame.samples.shape[0]
        host = (frame.sample_timestamps_ns + stream.offset_ns) / 1e9
        unit = "uV" if stream.kind == "ecg" else "mG"
        # A clock that restarted at 2019-01-01 reads about 2019 while the host is years later.
        reset = frame.timestamp_ns + pmd.POLAR_EPOCH_UNIX_NS < host_ns - 365 * 86400 * 10**9
        self._emit(Chunk(stream.kind, host, frame.sample_timestamps_ns, frame.samples, unit, sensor_clock_reset=reset))

    def _on_hr(self, _char, data: bytearray) -> None:
        try:
            m = hrs.parse_measurement(bytes(data))
        except ProtocolError as exc:
            self.counts["bad_frames"] += 1
            log.warning("skipped a malformed heart rate notification: %s", exc)
            return
        self.counts["hr"] += 1
        self._emit(
            Chunk(
                "hr",
                np.array([time.time()]),
                np.empty(0, dtype=np.int64),
                np.array([float(m.heart_rate_bpm)]),
                "bpm",
                rr_s=m.rr_intervals_s,
            )
        )

    # --- reconnection ---------------------------------------------------------------------------
    async def _watchdog(self) -> None:
        while not self._closing:
            await self._disconnected.wait()
            if self._closing:
                return
            lost = time.time()
            delay = 1.0
            while not self._closing:
                self.counts["reconnects"] += 1
                with contextlib.suppress(Exception):
                    await self._client.disconnect()
                self._started.clear()
                for s in self._streams.values():
                    s.previous_ns = None
                try:
                    await self._connect_and_start()
                    break
                except (PolarError, ProtocolError, OSError, asyncio.TimeoutError) as exc:
                    log.warning("reconnecting to %s failed (%s); next try in %.0f s", self.target, exc, delay)
                    await asyncio.sleep(delay)
                    delay = min(delay * 2, self.max_backoff)
            gap = time.time() - lost
            self._emit(Chunk("gap", np.array([lost]), np.empty(0, dtype=np.int64), np.empty(0), "s", gap_s=gap))

    async def chunks(self) -> AsyncIterator[Chunk]:
        """Yield decoded chunks as they arrive, until the client is closed."""
        while True:
            item = await self._queue.get()
            if item is None:
                return
            yield item


async def scan(timeout: float = 8.0) -> list[tuple[str, str, int | None]]:
    """Polar H10 straps in range: ``(address, name, rssi)``.

    Parameters
    ----------
    timeout : float
        Seconds to scan.

    Returns
    -------
    list of (str, str, int or None)
        Each strap's address, name and signal strength (dBm).
    """
    bleak = require("bleak", "ble", "scanning for Polar H10 straps")
    try:
        found = await bleak.BleakScanner.discover(timeout=timeout, return_adv=True)
    except Exception as exc:
        err = _bluetooth_error(exc)
        if err:
            raise err from exc
        raise
    out = []
    for dev, adv in found.values():
        name = dev.name or adv.local_name or ""
        if name.startswith("Polar H10"):
            out.append((dev.address, name, getattr(adv, "rssi", None)))
    return sorted(out, key=lambda x: -(x[2] or -999))
