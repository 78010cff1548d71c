"""``hdtfusion batch``: every recording of a folder aligned (and scored) on Dask.

Each recording is one task (:func:`process_recording`) on a ``dask.distributed`` cluster: a
:class:`~distributed.LocalCluster` of worker processes on 127.0.0.1 by default, or the scheduler
given. A task writes the recording's outputs into ``OUT/<name>/`` and returns one summary row; a
recording that fails gives a row with its error and does not stop the others. The rows go to
``OUT/summary.parquet`` (pyarrow); with a workcell, the indicators per recording and zone go to
``OUT/zones.parquet``. Extras: ``batch`` (dask.distributed, pyarrow) and ``mcap``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import time
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, HdtfusionError, require
from ..fit import SKIP_REASONS
from ..outputs import SafeOutput, is_partial
from ..progress import Progress
from ..workcell import ZONE_COLUMNS

__all__ = [
    "COLUMNS",
    "default_timeout",
    "load_security",
    "process_recording",
    "run_batch",
    "write_summary",
    "write_zones",
]


log = logging.getLogger(__name__)


def _skip_column(reason: str) -> str:
    """``skipped_<reason>``: the column of the steps skipped for ``reason``, in snake case."""
    return "skipped_" + "_".join(re.findall(r"[a-z0-9]+", reason.lower()))


#: The skip reasons that have a column of their own (every reason a step can have).
SKIP_COLUMNS = {r: _skip_column(r) for r in (*SKIP_REASONS, "undecodable message")}

#: The summary's columns, in order (the indicator columns are NaN when a recording has none).
COLUMNS = (
    "path",
    "operator",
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
    "warnings",
)


def _empty_row(path: str) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS, math.nan)
    row.update(path=path, operator="", ok=False, error="", steps=0, aligned_steps=0, skipped=0, flips=0, warnings="")
    row.update(dict.fromkeys(SKIP_COLUMNS.values(), 0))
    return row


def process_recording(
    path: str, out_dir: str, config: dict | None = None, wellbeing: bool = True, workcell: dict | None = None
) -> dict:
    """Align one recording (and report its well-being) into ``out_dir``.

    Align one recording into ``out_dir/aligned.mcap`` (and, with ``wellbeing``, write its
    well-being report into ``out_dir/wellbeing/``, with the zones of ``workcell``, the plain data of
    a :class:`~hdtfusion.workcell.Workcell`); returns its summary row (see :data:`COLUMNS`), and
    with a workcell its per-zone rows under ``"zones"``. Never raises: a failure is the row's
    ``error``, and the warnings its job gave (a truncated file, a chunk skipped) its ``warnings``,
    each once (they were printed raw by the worker, ``reader.py:101: RuntimeWarning: ...``).

    Parameters
    ----------
    path : str
        The recording.
    out_dir : str
        Its output folder.
    config : dict, optional
        The aligner's configuration as plain data.
    wellbeing : bool
        Also write the well-being report.
    workcell : dict, optional
        The workcell as plain data.

    Returns
    -------
    dict
        The recording's row of the summary.
    """
    t0 = time.perf_counter()
    row = _empty_row(str(path))
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        _process(path, Path(out_dir), config, wellbeing, workcell, row)
    row["warnings"] = " | ".join(dict.fromkeys(str(w.message) for w in said))
    row["seconds"] = time.perf_counter() - t0
    return row


def _process(path: str, out: Path, config: dict | None, wellbeing: bool, workcell: dict | None, row: dict) -> None:
    """Fill ``row`` for one recording (see :func:`process_recording`)."""
    import hdtfusion as hf
    from hdtfusion.adapters import mcap_io
    from hdtfusion.fit import SKIP_MIRRORED

    from .align_job import align_recording

    try:
        out.mkdir(parents=True, exist_ok=True)
        cfg = hf.AlignerConfig.from_dict(config) if config else hf.AlignerConfig()
        span = mcap_io.time_span(path)
        row["duration_s"] = span[1] - span[0] if span is not None else math.nan
        with SafeOutput(out / "aligned.mcap", force=True) as target:  # discarded if the alignment fails
            summary = align_recording(path, target.partial, cfg, progress=False, replace=True)
        if summary.suits:  # a cell: one row per operator, each from their own suit and streams
            operators = {op.inertial: op for op in mcap_io.read_operators(path)}
            rows = []
            for topic, suit in summary.suits.items():
                op = operators.get(topic) or hf.Operator(suit.operator or topic, topic)
                r = dict(row, operator=op.name)
                _alignment_columns(r, suit, SKIP_MIRRORED)
                if wellbeing:
                    _wellbeing(path, out / "wellbeing" / op.slug, r, workcell, out / "aligned.mcap", op)
                r["ok"] = True
                rows.append(r)
            row.update(rows[0])
            row["operators"] = rows
            return
        _alignment_columns(row, summary, SKIP_MIRRORED)
        if wellbeing:
            _wellbeing(path, out / "wellbeing", row, workcell, out / "aligned.mcap")
        row["ok"] = True
    except Exception as exc:  # a bad recording is a row, not the end of the batch
        row["error"] = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, HdtfusionError):
            row["error"] += " | " + traceback.format_exc(limit=3).strip().splitlines()[-1]


def _alignment_columns(row: dict, summary: Any, mirrored: str) -> None:
    """Fill the alignment's columns of ``row`` from one suit's :class:`~hdtfusion.app.align_job.AlignSummary`."""
    skipped = sum(summary.skipped.values())
    row.update(
        steps=summary.steps,
        aligned_steps=summary.steps - skipped,
        skipped=skipped,
        **{SKIP_COLUMNS[k]: int(v) for k, v in summary.skipped.items() if k in SKIP_COLUMNS},
        flips=int(summary.skipped.get(mirrored, 0)),
        residual_median_m=summary.residual_median_m,
        drift_translation_mm_s=summary.drift_translation_mm_s,
        drift_rotation_mrad_s=summary.drift_rotation_mrad_s,
    )


def _wellbeing(path: str, out: Path, row: dict, workcell: dict | None, aligned: Path, operator: Any = None) -> None:
    from .wellbeing import high_share, score_recording, write_wellbeing

    try:
        if operator is None:
            result, physiology, _ = score_recording(path, progress=False)
        else:
            result, physiology, _ = score_recording(
                path, moving_topic=operator.inertial, progress=False, kinds=operator.sensor_topics()
            )
    except HdtfusionError:  # nothing to score: the row keeps its indicator columns NaN
        return
    zones = None
    if workcell is not None:
        from ..workcell import Workcell
        from .workcell_report import workcell_of_recording

        cell = Workcell.from_dict(workcell)
        zones = workcell_of_recording(
            aligned, cell, work_dir=out, ergonomics=result, physiology=physiology, progress=False, operator=operator
        )
        table = zones.table
        row["zones"] = [
            {"path": str(path), "operator": row.get("operator", ""), **{c: _plain(table[c][i]) for c in ZONE_COLUMNS}}
            for i in range(len(table["zone"]))
        ]
    write_wellbeing(result, out, source=str(path), plots=False, physiology=physiology, workcell=zones)
    if result is not None:
        row["rula_high_share"] = high_share(result.rula.action_level, result.stamps)
        row["reba_high_share"] = high_share(result.reba.risk_level, result.stamps)
    t = physiology.hrv_whole.get("time")
    if t is not None:
        row["heart_rate_bpm"], row["rmssd_ms"] = t.mean_hr_bpm, t.rmssd_ms
    if physiology.eda is not None:
        row["scr_rate_per_min"] = physiology.eda_whole["scr_rate_per_min"]


def _recordings(folder: Path) -> list[Path]:
    """Return the recordings of ``folder``.

    The recordings of ``folder`` (not the partial files of an interrupted run), or an error that
    says what ``folder`` is instead.
    """
    if not folder.exists():
        raise HdtfusionError(f"{folder} does not exist")
    if not folder.is_dir():
        raise HdtfusionError(f"{folder} is a file, not a folder of recordings (for one recording: hdtfusion align)")
    return sorted(p for p in folder.glob("*.mcap") if not is_partial(p.name, ".mcap"))


#: The keys a ``--security`` file may hold (Dask's client-side TLS settings), and those it must.
SECURITY_KEYS = ("tls_ca_file", "tls_client_cert", "tls_client_key", "tls_min_version", "tls_ciphers")
SECURITY_REQUIRED = ("tls_ca_file", "tls_client_cert")


def load_security(path: Any) -> Any:
    """Return a ``distributed.security.Security`` from a YAML file of Dask's client TLS settings.

    The file::

        tls_ca_file: /etc/dask/ca.pem          # the CA that signed the scheduler's certificate
        tls_client_cert: /etc/dask/client.pem  # this client's certificate (and key, if in one file)
        tls_client_key: /etc/dask/client.key   # optional

    Each value is a path or the PEM text itself. A missing or unknown key, or a path that does
    not exist, is a :class:`~hdtfusion.ConfigError` naming the key and the file; encryption is
    required.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.

    Returns
    -------
    distributed.security.Security
        The TLS settings.
    """
    from ..config import load_yaml

    require("distributed", "batch", "hdtfusion batch")
    from distributed.security import Security

    data = load_yaml(path, "Dask security settings")
    where = str(path)
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping of Dask TLS settings", path=where)
    for key in data:
        if key not in SECURITY_KEYS:
            raise ConfigError(f"unknown key (expected some of {list(SECURITY_KEYS)})", key=str(key), path=where)
    for key in SECURITY_REQUIRED:
        if key not in data:
            raise ConfigError(
                "missing: a --security file needs the CA and the client's certificate", key=key, path=where
            )
    for key, value in data.items():
        if not isinstance(value, str) or not value:
            raise ConfigError(f"expected a path or PEM text, got {value!r}", key=key, path=where)
        if key.endswith(("_file", "_cert", "_key")) and "\n" not in value and not Path(value).is_file():
            raise ConfigError(f"no such file: {value}", key=key, path=where)
    try:
        return Security(require_encryption=True, **data)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(str(exc), path=where) from exc


def default_timeout(path: Any) -> float:
    """Return a recording's time limit when ``--timeout`` is not given.

    A minute plus half its duration (the span of its messages' log times, from its summary; a minute for
    a file without messages), at most a day; ten minutes when the file cannot be read as a recording.
    Jobs take about a tenth of a recording's duration here.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.

    Returns
    -------
    float
        Seconds.
    """
    from hdtfusion.adapters import mcap_io

    try:
        with warnings.catch_warnings():  # a damaged file: its own job says so, in its row
            warnings.simplefilter("ignore")
            span = mcap_io.time_span(path)
        duration = span[1] - span[0] if span is not None else 0.0
    except (HdtfusionError, OSError):
        return 600.0
    return float(min(60.0 + 0.5 * max(duration, 0.0), 86400.0))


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
    timeout_s: float | None = None,
    security: Any = None,
    task: Callable[..., dict] = process_recording,
) -> list[dict]:
    """Process every ``*.mcap`` of ``folder`` on Dask.

    Write ``out/summary.parquet`` (and, with a :class:`~hdtfusion.workcell.Workcell`,
    ``out/zones.parquet``); return the rows in the order of the file names.

    Parameters
    ----------
    scheduler : str, optional
        An existing scheduler's address (``tls://host:8786``); default a local cluster of
        ``workers`` processes that only this process can use (see :func:`local_cluster`).
    security : distributed.security.Security, optional
        The TLS settings for ``scheduler`` (:func:`load_security`); without them, a warning says
        that anyone who can reach the scheduler can run code on its workers.
    timeout_s : float, optional
        Each recording's time limit, counted from when a worker starts it (default
        :func:`default_timeout`). A recording over it is cancelled, its worker restarted (which
        stops the runaway job), and its row says so; the others go on.
    task : callable
        What runs per recording: ``task(path, out_dir, config, wellbeing, workcell) -> row``
        (default :func:`process_recording`).
    folder : str or os.PathLike
        The folder of recordings.
    out : str or os.PathLike
        The output folder.
    workers : int
        The local cluster's processes.
    config : dict, optional
        The aligner's configuration as plain data.
    wellbeing : bool
        Also write each recording's well-being report.
    progress : bool
        Show progress lines.
    workcell : Workcell, optional
        Follow the operator through its zones.

    Returns
    -------
    list of dict
        The summary's rows, in the order of the file names.
    """
    distributed = require("distributed", "batch", "hdtfusion batch")
    folder, out = Path(folder), Path(out)
    paths = _recordings(folder)
    if not paths:
        raise HdtfusionError(f"{folder} holds no .mcap recording")
    if timeout_s is not None and not (timeout_s > 0 and math.isfinite(timeout_s)):
        raise HdtfusionError(f"Expected a positive time limit, got {timeout_s!r}.")
    out.mkdir(parents=True, exist_ok=True)
    cell = workcell.to_dict() if workcell is not None else None  # plain data travels to the workers
    logging.getLogger("distributed").setLevel(logging.WARNING)  # its start-up chatter is not ours
    cluster, client = _connect(distributed, scheduler, security, workers)
    limits = {str(p): timeout_s if timeout_s is not None else default_timeout(p) for p in paths}
    try:
        futures = {
            f"rec-{k}": (
                client.submit(task, str(p), str(out / p.stem), config, wellbeing, cell, pure=False, key=f"rec-{k}"),
                str(p),
            )
            for k, p in enumerate(paths)
        }
        rows: dict[str, dict] = {}
        try:
            with Progress(
                len(futures),
                f"{len(paths)} recordings on {len(client.scheduler_info()['workers'])} workers",
                enabled=progress,
            ) as bar:
                _collect(distributed, client, futures, limits, rows, bar)
        except KeyboardInterrupt:
            _quiet_dask()  # cancelling tasks and stopping workers is what the user asked for: not news
            if cluster is not None:  # our own workers too: their shutdown's races (a heartbeat to a closing
                with contextlib.suppress(Exception):  # scheduler) are not news either
                    client.run(_quiet_dask)
                    client.run(_quiet_dask, nanny=True)
            client.cancel([f for f, _ in futures.values()])
            interrupted = [rows.get(str(p)) or dict(_empty_row(str(p)), error="interrupted") for p in paths]
            interrupted = [r for row in interrupted for r in row.get("operators", [row])]
            write_summary(interrupted, out / "summary.parquet")  # what was done, kept
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    ordered = [rows.get(str(p)) or dict(_empty_row(str(p)), error="lost") for p in paths]
    ordered = [r for row in ordered for r in row.get("operators", [row])]  # a cell: a row per operator
    write_summary(ordered, out / "summary.parquet")
    if cell is not None:
        write_zones(ordered, out / "zones.parquet")
    return ordered


def _connect(distributed: Any, scheduler: str | None, security: Any, workers: int) -> tuple[Any, Any]:
    """``(cluster, client)``: a local cluster, or a client of ``scheduler`` (cluster None)."""
    if not scheduler:
        return local_cluster(workers)
    if security is None and str(scheduler).startswith("tls://"):  # Dask: "TLS expects a 'ssl_context' argument"
        raise ConfigError(f"a tls:// scheduler ({scheduler}) needs --security FILE with Dask's TLS settings")
    if security is None or not str(scheduler).startswith("tls://"):
        log.warning(
            "connecting to %s without TLS: anyone who can reach that address can run code on its workers "
            "(give a tls:// address and --security FILE with Dask's TLS settings)",
            scheduler,
        )
    try:
        return None, distributed.Client(scheduler, security=security, timeout=20)
    except (OSError, TypeError, ValueError) as exc:
        raise HdtfusionError(f"cannot connect to the Dask scheduler {scheduler}: {type(exc).__name__}: {exc}") from exc


def _collect(distributed: Any, client: Any, futures: dict, limits: dict, rows: dict, bar: Any) -> None:
    """Take each recording's row as it completes.

    Cancel a recording that has run past its limit since a worker started it (the limit counts from when
    a worker first reports it executing, not queued), restart that worker to stop it, and give it a row
    that says so.
    """
    pending = dict(futures)
    started: dict[str, tuple[float, str]] = {}
    while pending:
        try:
            done = distributed.wait([f for f, _ in pending.values()], timeout=0.5, return_when="FIRST_COMPLETED").done
        except (TimeoutError, distributed.TimeoutError):
            done = set()
        for key in [k for k, (f, _) in pending.items() if f in done]:
            fut, path = pending.pop(key)
            try:
                row = fut.result()
            except Exception as exc:  # the worker itself died
                row = dict(_empty_row(path), error=f"{type(exc).__name__}: {exc}")
            rows[row["path"]] = row
            bar.update(1)
        now = time.monotonic()
        try:
            executing = client.run(_executing)  # the scheduler's "processing" includes queued tasks
        except Exception as exc:  # a worker restarting: ask again at the next turn
            log.debug("could not ask the workers what they execute: %s", exc)
            executing = {}
        for worker, keys in executing.items():
            for key in keys:
                started.setdefault(str(key), (now, worker))
        for key, (t0, worker) in list(started.items()):
            if key in pending and now - t0 > limits[pending[key][1]]:
                fut, path = pending.pop(key)
                client.cancel(fut)
                limit = limits[path]
                rows[path] = dict(_empty_row(path), error=f"timed out after {limit:g} s (--timeout)", seconds=limit)
                log.warning("%s: timed out after %g s; its worker is restarted", Path(path).name, limit)
                try:
                    client.restart_workers([worker], timeout=60)
                except Exception as exc:  # the worker may be gone already
                    log.warning("could not restart the worker %s: %s", worker, exc)
                bar.update(1)


def _executing(dask_worker: Any) -> list[str]:
    """Return the keys of the tasks a worker is running now (run on each worker by ``Client.run``)."""
    return [str(ts.key) for ts in dask_worker.state.executing]


def _quiet_dask() -> None:
    """Silence dask.distributed's log lines about the tasks and workers a Ctrl-C stops ("Async instruction ...

    CancelledError", "Worker process still alive after 4.0 seconds, killing").
    """
    names = [n for n in logging.root.manager.loggerDict if n.startswith(("distributed", "tornado"))]
    for name in ["distributed", "tornado", *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def local_cluster(workers: int) -> tuple[Any, Any]:
    """Return a Dask cluster of ``workers`` processes on 127.0.0.1 that only this process can use.

    TLS with credentials made for it alone (``Security.temporary()``: a throw-away CA and certificate,
    never written to disk), so no other process, another user's included, can join it or submit work;
    and no dashboard: the HTTP server Dask's scheduler always starts listens on a free port of 127.0.0.1
    and serves no route (before, ``/json/identity.json`` on 127.0.0.1:8787 told anyone the addresses,
    memory and workers). Returns ``(cluster, client)``.
    """
    distributed = require("distributed", "batch", "hdtfusion batch")
    require("cryptography", "batch", "the batch cluster's TLS credentials")
    import dask
    from distributed.security import Security

    security = Security.temporary()
    settings: dict[str, Any] = {
        "distributed.scheduler.http.routes": [],
        "distributed.worker.http.routes": [],
        # glibc's own malloc thresholds, not Dask's MALLOC_TRIM_THRESHOLD_=65536: set explicitly, it
        # stops glibc from raising its mmap threshold, so every large array and chunk buffer of an
        # alignment is mapped and unmapped anew (a recording took about 30 % longer on a worker)
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    }
    with dask.config.set(settings):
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
    """``zones.parquet``: one row per recording (and operator, in a cell) and zone.

    The columns: ``path``, ``operator`` (empty for a recording of one suit) and :data:`ZONE_COLUMNS`.

    Parameters
    ----------
    rows : list of dict
        One per recording and zone.
    path : Path
        The Parquet file.
    """
    pa = require("pyarrow", "batch", "the Parquet zone table")
    import pyarrow.parquet as pq

    zone_rows = [z for r in rows for z in r.get("zones", [])]
    names = ("path", "operator", *ZONE_COLUMNS)
    table = pa.table({c: [z[c] for z in zone_rows] for c in names})
    with SafeOutput(path, force=True) as target:
        pq.write_table(table, target.partial)


def write_summary(rows: list[dict], path: Path) -> None:
    """Write the rows as a Parquet table, one column per :data:`COLUMNS` entry.

    Parameters
    ----------
    rows : list of dict
        One per recording.
    path : Path
        The Parquet file.
    """
    pa = require("pyarrow", "batch", "the Parquet summary")
    import pyarrow.parquet as pq

    table = pa.table({c: [r[c] for r in rows] for c in COLUMNS})
    with SafeOutput(path, force=True) as target:
        pq.write_table(table, target.partial)
