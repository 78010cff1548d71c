"""``hdtfusion batch``: every recording of a folder aligned (and scored) on Dask.

Each recording is one task (:func:`process_recording`) on a ``dask.distributed`` cluster: a
:class:`~distributed.LocalCluster` of worker processes on 127.0.0.1 by default, or the scheduler
given. A task writes the recording's outputs into ``OUT/<name>/`` and returns one summary row; a
recording that fails gives a row with its error and does not stop the others. The rows go to
``OUT/summary.parquet`` (pyarrow); with a workcell, the indicators per recording and zone go to
``OUT/zones.parquet``. Extras: ``batch`` (dask.distributed, pyarrow) and ``mcap``.
"""

from __future__ import annotations

import logging
import math
import re
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HdtfusionError, require
from ..fit import SKIP_REASONS
from ..outputs import SafeOutput, is_partial
from ..progress import Progress
from ..workcell import ZONE_COLUMNS

__all__ = ["COLUMNS", "process_recording", "run_batch", "write_summary", "write_zones"]


log = logging.getLogger(__name__)


def _skip_column(reason: str) -> str:
    """``skipped_<reason>``: the column of the steps skipped for ``reason``, in snake case."""
    return "skipped_" + "_".join(re.findall(r"[a-z0-9]+", reason.lower()))


#: The skip reasons that have a column of their own (every reason a step can have).
SKIP_COLUMNS = {r: _skip_column(r) for r in (*SKIP_REASONS, "undecodable message")}

#: The summary's columns, in order (the indicator columns are NaN when a recording has none).
COLUMNS = (
    "path",
    "ok",
    "error",
    "duration_s",
    "steps",
    "aligned_steps",
    "skipped",
    *SKIP_COLUMNS.values(),
    "flips",
    "residual_median_m",
    "drift_translation_mm_s",
    "drift_rotation_mrad_s",
    "rula_high_share",
    "reba_high_share",
    "heart_rate_bpm",
    "rmssd_ms",
    "scr_rate_per_min",
    "seconds",
)


def _empty_row(path: str) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS, math.nan)
    row.update(path=path, ok=False, error="", steps=0, aligned_steps=0, skipped=0, flips=0)
    row.update(dict.fromkeys(SKIP_COLUMNS.values(), 0))
    return row


def process_recording(
    path: str, out_dir: str, config: dict | None = None, wellbeing: bool = True, workcell: dict | None = None
) -> dict:
    """Align one recording into ``out_dir/aligned.mcap`` (and, with ``wellbeing``, write its
    well-being report into ``out_dir/wellbeing/``, with the zones of ``workcell``, the plain data of
    a :class:`~hdtfusion.workcell.Workcell`); returns its summary row (see :data:`COLUMNS`), and
    with a workcell its per-zone rows under ``"zones"``. Never raises: a failure is the row's
    ``error``."""
    import hdtfusion as hf
    from hdtfusion.adapters import mcap_io
    from hdtfusion.fit import SKIP_MIRRORED

    from .align_job import align_recording

    t0 = time.perf_counter()
    row = _empty_row(str(path))
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        cfg = hf.AlignerConfig.from_dict(config) if config else hf.AlignerConfig()
        infos = mcap_io.topics(path)
        starts = [t.start for t in infos if t.count and math.isfinite(t.start)]
        ends = [t.end for t in infos if t.count and math.isfinite(t.end)]
        row["duration_s"] = max(ends) - min(starts) if starts else math.nan
        with SafeOutput(out / "aligned.mcap", force=True) as target:  # discarded if the alignment fails
            summary = align_recording(path, target.partial, cfg, progress=False, replace=True)
        skipped = sum(summary.skipped.values())
        row.update(
            steps=summary.steps,
            aligned_steps=summary.steps - skipped,
            skipped=skipped,
            **{SKIP_COLUMNS[k]: int(v) for k, v in summary.skipped.items() if k in SKIP_COLUMNS},
            flips=int(summary.skipped.get(SKIP_MIRRORED, 0)),
            residual_median_m=summary.residual_median_m,
            drift_translation_mm_s=summary.drift_translation_mm_s,
            drift_rotation_mrad_s=summary.drift_rotation_mrad_s,
        )
        if wellbeing:
            _wellbeing(path, out / "wellbeing", row, workcell, out / "aligned.mcap")
        row["ok"] = True
    except Exception as exc:  # a bad recording is a row, not the end of the batch
        row["error"] = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, HdtfusionError):
            row["error"] += " | " + traceback.format_exc(limit=3).strip().splitlines()[-1]
    row["seconds"] = time.perf_counter() - t0
    return row


def _wellbeing(path: str, out: Path, row: dict, workcell: dict | None, aligned: Path) -> None:
    from .wellbeing import high_share, score_recording, write_wellbeing

    try:
        result, physiology, _ = score_recording(path, progress=False)
    except HdtfusionError:  # nothing to score: the row keeps its indicator columns NaN
        return
    zones = None
    if workcell is not None:
        from ..workcell import Workcell
        from .workcell_report import workcell_of_recording

        cell = Workcell.from_dict(workcell)
        zones = workcell_of_recording(
            aligned, cell, work_dir=out, ergonomics=result, physiology=physiology, progress=False
        )
        table = zones.table
        row["zones"] = [
            {"path": str(path), **{c: _plain(table[c][i]) for c in ZONE_COLUMNS}} for i in range(len(table["zone"]))
        ]
    write_wellbeing(result, out, source=str(path), plots=False, physiology=physiology, workcell=zones)
    if result is not None:
        row["rula_high_share"] = high_share(result.rula.action_level, result.stamps)
        row["reba_high_share"] = high_share(result.reba.risk_level, result.stamps, result.reba.final > 0)
    t = physiology.hrv_whole.get("time")
    if t is not None:
        row["heart_rate_bpm"], row["rmssd_ms"] = t.mean_hr_bpm, t.rmssd_ms
    if physiology.eda is not None:
        row["scr_rate_per_min"] = physiology.eda_whole["scr_rate_per_min"]


def _recordings(folder: Path) -> list[Path]:
    """The recordings of ``folder`` (not the partial files of an interrupted run), or an error that
    says what ``folder`` is instead."""
    if not folder.exists():
        raise HdtfusionError(f"{folder} does not exist")
    if not folder.is_dir():
        raise HdtfusionError(f"{folder} is a file, not a folder of recordings (for one recording: hdtfusion align)")
    return sorted(p for p in folder.glob("*.mcap") if not is_partial(p.name, ".mcap"))


def run_batch(
    folder: Any,
    out: Any,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    config: dict | None = None,
    wellbeing: bool = True,
    progress: bool = True,
    workcell: Any = None,
) -> list[dict]:
    """Process every ``*.mcap`` of ``folder`` on Dask; write ``out/summary.parquet`` (and, with a
    :class:`~hdtfusion.workcell.Workcell`, ``out/zones.parquet``); return the rows in the order of
    the file names."""
    distributed = require("distributed", "batch", "hdtfusion batch")
    folder, out = Path(folder), Path(out)
    paths = _recordings(folder)
    if not paths:
        raise HdtfusionError(f"{folder} holds no .mcap recording")
    out.mkdir(parents=True, exist_ok=True)
    cell = workcell.to_dict() if workcell is not None else None  # plain data travels to the workers
    logging.getLogger("distributed").setLevel(logging.WARNING)  # its start-up chatter is not ours
    if scheduler:
        if not str(scheduler).startswith("tls://"):
            log.warning(
                "connecting to %s without TLS: anyone who can reach that address can run code on its workers "
                "(give a tls:// address, with Dask's own TLS configuration)",
                scheduler,
            )
        client = distributed.Client(scheduler)
        cluster = None
    else:
        cluster, client = local_cluster(workers)
    try:
        futures = [
            client.submit(
                process_recording,
                str(p),
                str(out / p.stem),
                config,
                wellbeing,
                cell,
                pure=False,
                key=f"rec-{k}",
            )
            for k, p in enumerate(paths)
        ]
        rows: dict[str, dict] = {}
        try:
            with Progress(
                len(futures),
                f"{len(paths)} recordings on {len(client.scheduler_info()['workers'])} workers",
                enabled=progress,
            ) as bar:
                for fut in distributed.as_completed(futures):
                    try:
                        row = fut.result()
                    except Exception as exc:  # the worker itself died
                        row = _empty_row("?")
                        row["error"] = f"{type(exc).__name__}: {exc}"
                    rows[row["path"]] = row
                    bar.update(1)
        except KeyboardInterrupt:
            _quiet_dask()  # cancelling tasks and stopping workers is what the user asked for: not news
            client.cancel(futures)
            interrupted = [rows.get(str(p)) or dict(_empty_row(str(p)), error="interrupted") for p in paths]
            write_summary(interrupted, out / "summary.parquet")  # what was done, kept
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    ordered = [rows.get(str(p)) or dict(_empty_row(str(p)), error="lost") for p in paths]
    write_summary(ordered, out / "summary.parquet")
    if cell is not None:
        write_zones(ordered, out / "zones.parquet")
    return ordered


def _quiet_dask() -> None:
    """Silence dask.distributed's log lines about the tasks and workers a Ctrl-C stops ("Async
    instruction ... CancelledError", "Worker process still alive after 4.0 seconds, killing")."""
    names = [n for n in logging.root.manager.loggerDict if n.startswith(("distributed", "tornado"))]
    for name in ["distributed", "tornado", *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def local_cluster(workers: int) -> tuple[Any, Any]:
    """A Dask cluster of ``workers`` processes on 127.0.0.1 that only this process can use: TLS with
    credentials made for it alone (``Security.temporary()``: a throw-away CA and certificate, never
    written to disk), so no other process, another user's included, can join it or submit work; and
    no dashboard: the HTTP server Dask's scheduler always starts listens on a free port of
    127.0.0.1 and serves no route (before, ``/json/identity.json`` on 127.0.0.1:8787 told anyone
    the addresses, memory and workers). Returns ``(cluster, client)``."""
    distributed = require("distributed", "batch", "hdtfusion batch")
    require("cryptography", "batch", "the batch cluster's TLS credentials")
    import dask
    from distributed.security import Security

    security = Security.temporary()
    no_routes: dict[str, list[str]] = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
    with dask.config.set(no_routes):
        cluster = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            protocol="tls://",
            security=security,
            dashboard_address="127.0.0.1:0",
            scheduler_kwargs={"dashboard": False},
            # Dask's own errors only: its warnings are about its machinery (a Ctrl-C's cancelled
            # tasks and killed workers among them); a recording's problems are in its row
            silence_logs=logging.ERROR,
        )
    return cluster, distributed.Client(cluster, security=security)


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def write_zones(rows: list[dict], path: Path) -> None:
    """``zones.parquet``: one row per recording and zone (``path`` and :data:`ZONE_COLUMNS`)."""
    pa = require("pyarrow", "batch", "the Parquet zone table")
    import pyarrow.parquet as pq

    zone_rows = [z for r in rows for z in r.get("zones", [])]
    names = ("path", *ZONE_COLUMNS)
    table = pa.table({c: [z[c] for z in zone_rows] for c in names})
    with SafeOutput(path, force=True) as target:
        pq.write_table(table, target.partial)


def write_summary(rows: list[dict], path: Path) -> None:
    """The rows as a Parquet table, one column per :data:`COLUMNS` entry."""
    pa = require("pyarrow", "batch", "the Parquet summary")
    import pyarrow.parquet as pq

    table = pa.table({c: [r[c] for r in rows] for c in COLUMNS})
    with SafeOutput(path, force=True) as target:
        pq.write_table(table, target.partial)
