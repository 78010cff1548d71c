"""OpenSignals text recordings (``.txt``).

OpenSignals text recordings (``.txt``: ``#`` header lines with a JSON device description, then
tab-separated ``nSeq DI CH1 CH2 ...`` rows).
"""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from hdtfusion.errors import ProtocolError

from .._files import read_text, refuse_foreign
from .hub import Chunk
from .transfer import to_physical

__all__ = ["read_opensignals"]

_SENSOR_TYPES = {"EDA": "eda", "ECG": "ecg", "EDABITREV": "eda"}


@refuse_foreign("OpenSignals")
def read_opensignals(path, *, vcc: float = 3.0) -> list[Chunk]:
    """Read an OpenSignals text recording: one :class:`Chunk` per device in the file.

    Values are in physical units (EDA µS, ECG mV; other sensors raw). Timestamps: the header's
    ``date`` and ``time`` (taken as UTC) + sample index / sampling rate.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.txt`` file.
    vcc : float
        The supply voltage of the transfer functions, V.

    Returns
    -------
    list of Chunk
        One per device.

    Raises
    ------
    ProtocolError
        For a missing or invalid JSON header, a device without a required key, or rows that do not
        match the header.
    """
    p = Path(path)
    header, data = _header_and_rows(p, read_text(p, "OpenSignals").splitlines())
    chunks = []
    col0 = 0
    for dev_name, dev in header.items():
        try:
            columns = dev["column"]
            rate = float(dev["sampling rate"])
            dev["resolution"]  # required
        except KeyError as exc:
            raise ProtocolError(f"{p}: device {dev_name!r}: missing header key {exc.args[0]!r}") from exc
        ncol = len(columns)
        block = data[:, col0 : col0 + ncol] if data.size else np.empty((0, ncol))
        col0 += ncol
        if block.shape[1] != ncol:
            raise ProtocolError(f"{p}: rows have fewer columns than the header's {ncol} for {dev_name!r}")
        chunks.append(_device_chunk(p, dev_name, dev, block, rate, vcc))
    return chunks


def _header_and_rows(p: Path, lines: list[str]) -> tuple[dict, np.ndarray]:
    """Return the JSON device description of the ``#`` lines, and the data rows as an array."""
    header = None
    start = len(lines)
    for k, line in enumerate(lines):
        if not line.startswith("#"):
            start = k
            break
        body = line[1:].strip()
        if body.startswith("{"):
            try:
                header = json.loads(body)
            except json.JSONDecodeError as exc:
                raise ProtocolError(f"{p}: the header's JSON line is not valid ({exc})") from exc
    if header is None:
        raise ProtocolError(f"{p}: no OpenSignals JSON header line ('# {{...}}')")
    rows = [r.split() for r in lines[start:] if r.strip()]
    try:
        return header, (np.array(rows, dtype=float) if rows else np.empty((0, 0)))
    except ValueError as exc:
        raise ProtocolError(f"{p}: a data row is not numeric ({exc})") from exc


def _start_time(dev: dict) -> float:
    """Return the header's date and time as Unix seconds (taken as UTC); 0 when they do not parse."""
    try:
        when = datetime.strptime(
            f"{dev.get('date', '1970-01-01')} {dev.get('time', '0:0:0.0')}", "%Y-%m-%d %H:%M:%S.%f"
        )
    except ValueError:
        return 0.0
    return when.replace(tzinfo=timezone.utc).timestamp()


def _device_chunk(p: Path, dev_name: str, dev: dict, block: np.ndarray, rate: float, vcc: float) -> Chunk:
    """One device's columns as a :class:`Chunk`, each analog channel through its transfer function."""
    columns, resolution = dev["column"], dev["resolution"]
    sensors = dev.get("sensor", [])
    chans = dev.get("channels", list(range(1, len(sensors) + 1)))
    seq = block[:, columns.index("nSeq")].astype(np.int64) if "nSeq" in columns else np.arange(block.shape[0])
    stamps = _start_time(dev) + np.arange(block.shape[0]) / rate
    # analog channels: a biosignalsplux names them A1.. or PORTn_CHNm after nSeq and DI; a
    # BITalino also has the digital I1, I2, O1, O2 columns
    analog = [c for c in columns if c not in ("nSeq", "DI", "I1", "I2", "O1", "O2")]
    res_list = resolution if isinstance(resolution, list) else None
    if res_list is not None and len(res_list) not in (len(columns), len(analog)):
        raise ProtocolError(
            f"{p}: device {dev_name!r}: {len(res_list)} resolutions for {len(columns)} columns ({len(analog)} analog)"
        )
    per_column = res_list is not None and len(res_list) == len(columns)  # a BITalino; else one per analog channel
    device = str(dev.get("device", ""))
    raw, values, units, kinds = {}, {}, {}, {}
    for k, label in enumerate(analog):
        ch = int(chans[k]) if k < len(chans) else k + 1
        if res_list is None:
            res = int(resolution)
        else:
            res = int(res_list[columns.index(label)] if per_column else res_list[k])
        kind = _SENSOR_TYPES.get(str(sensors[k]).upper(), "adc") if k < len(sensors) else "adc"
        raw[ch] = block[:, columns.index(label)].astype(np.int64)
        values[ch], units[ch] = to_physical(kind, raw[ch], res, vcc, device=device)
        kinds[ch] = kind
    steps = np.diff(seq)
    if per_column and "nSeq" in columns:
        steps = np.mod(steps, 2 ** int(resolution[columns.index("nSeq")]))  # a BITalino's nSeq wraps
    gaps = int(np.sum(np.where(steps > 1, steps - 1, 0)))
    return Chunk(seq, stamps, raw, values, units, gaps, rate, kinds)
