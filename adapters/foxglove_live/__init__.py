"""A live Foxglove WebSocket server for sessions (extra ``foxglove``: the ``foxglove-sdk`` package).

The server binds to 127.0.0.1 unless ``allow_remote=True`` is given explicitly. Skeletons are
published as ``SceneUpdate`` (a sphere per joint and a line list for the bones) in their own frame
(markerless green, inertial red, the aligned inertial skeleton blue in the markerless frame),
each alignment estimate as a ``FrameTransforms`` (markerless frame <- ``inertial``), and signals and
step diagnostics as JSON, and the workcell's zones (items of kind ``"scene"``) as a ``SceneUpdate``
of prism outlines coloured from green to red by each zone's share of time in RULA action level 3-4,
so a researcher opens Foxglove (``ws://127.0.0.1:8765``) and watches.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import math
import socket
from pathlib import Path

import numpy as np

from hdtfusion import streams as S
from hdtfusion.errors import ConfigError, require
from hdtfusion.joints import JOINT_BONES, KINECT_BONES, system_of

from ..mcap_io.messages import stamp_to_ros
from ..mcap_io.recorder import log_ns


def _timestamp(m, stamp: float):
    """Return a Foxglove Timestamp of Unix seconds, rounded to the nanosecond (:func:`stamp_to_ros`).

    The sink truncated (``int``) where the MCAP messages round: a stamp differed by a nanosecond
    between a recording and a Foxglove session.
    """
    sec, nsec = stamp_to_ros(stamp)
    return m.Timestamp(sec=sec, nsec=nsec)


__all__ = ["LAYOUT", "RECORDING_LAYOUT", "SCHEMAS", "FoxgloveSink", "OrdinaryDisconnects"]

#: The layout that opens a session's panels in Foxglove (Layouts > Import from file).
LAYOUT = Path(__file__).with_name("hdtfusion_layout.json")
#: The layout for recordings of ``hdtfusion align`` and ``hdtfusion live`` (docs/live.md).
RECORDING_LAYOUT = Path(__file__).with_name("hdtfusion_recording_layout.json")

#: The JSON channels' schema names (Foxglove shows them, and its panels pick topics by them).
SCHEMAS = {
    "signal": "hdtfusion.Signal",
    "indicators": "hdtfusion.Indicators",
    "marker": "hdtfusion.Alert",
    "diagnostics": "hdtfusion.AlignmentDiagnostics",
}


class OrdinaryDisconnects(logging.Filter):
    """A log filter that hides the SDK's reports of ordinary disconnects.

    The SDK logs a client that goes away without a closing handshake (a closed browser tab) as
    an error ("Dropping client ..."): an ordinary event of a live session, so it is logged at INFO.
    """

    WORDS = ("Dropping client", "Connection reset", "connection closed", "Broken pipe")

    def filter(self, record: logging.LogRecord) -> bool:
        """Keep a record unless it reports an ordinary disconnect.

        Parameters
        ----------
        record : logging.LogRecord
            The record.

        Returns
        -------
        bool
            Whether to keep it.
        """
        if record.levelno > logging.INFO and any(w in record.getMessage() for w in self.WORDS):
            record.levelno, record.levelname = logging.INFO, "INFO"
            return logging.getLogger(record.name).isEnabledFor(logging.INFO)
        return True


_COLORS = {"reference": (0.2, 0.8, 0.2, 1.0), "moving": (0.9, 0.3, 0.2, 1.0), "aligned": (0.2, 0.4, 1.0, 1.0)}


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class FoxgloveSink:
    """Publish a session's items on a Foxglove WebSocket server.

    Parameters
    ----------
    host, port : where to listen (default 127.0.0.1:8765; port 0 picks a free port)
    allow_remote : bool
        Needed to bind to anything but a loopback address.
    """

    @staticmethod
    def check_options(options: dict, key: str = "session.foxglove") -> dict:
        """Check the options before anything starts.

        Known keys, ``allow_remote`` a real boolean, a loopback ``host`` unless it is true, a port number
        that is free to listen on.

        Parameters
        ----------
        options : dict
            The ``session.foxglove`` options.
        key : str
            Their key path, named by an error.

        Returns
        -------
        dict
            The options checked.
        """
        spec = {"host": S.string, "port": S.port, "allow_remote": S.boolean}
        opts = S.check_options(options, spec, key)
        host, port = opts.get("host", "127.0.0.1"), opts.get("port", 8765)
        if not _loopback(host) and opts.get("allow_remote") is not True:
            raise ConfigError(
                f"the Foxglove server binds to loopback unless allowed explicitly; got {host!r} "
                "(set allow_remote: true to serve other machines)",
                key=f"{key}.host",
            )
        if port:
            with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as sock:
                try:
                    sock.bind((host if host != "localhost" else "127.0.0.1", port))
                except OSError as exc:
                    raise ConfigError(
                        f"cannot listen on {host}:{port}: {exc.strerror or exc}", key=f"{key}.port"
                    ) from None
        return opts

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, *, allow_remote: bool = False) -> None:
        self.check_options({"host": host, "port": port, "allow_remote": allow_remote})
        self.fox = require("foxglove", "foxglove", "the live Foxglove server")
        self.m = __import__("foxglove.messages", fromlist=["SceneUpdate"])
        self.ctx = self.fox.Context()
        try:
            self.server = self.fox.start_server(name="hdtfusion", host=host, port=port, context=self.ctx)
        except Exception as exc:  # the SDK's own error type: say what failed, in ours
            raise ConfigError(
                f"cannot start the Foxglove server on {host}:{port}: {exc}", key="session.foxglove"
            ) from exc
        self.host, self.port = host, self.server.port
        self._channels: dict = {}
        for name in ("foxglove", "foxglove.websocket", "foxglove.websocket.server"):
            lg = logging.getLogger(name)
            if not any(isinstance(f, OrdinaryDisconnects) for f in lg.filters):
                lg.addFilter(OrdinaryDisconnects())

    def _channel(self, topic: str, kind: str):
        ch = self._channels.get(topic)
        if ch is None:
            from foxglove import channels as C

            if kind == "scene":
                ch = C.SceneUpdateChannel(topic, context=self.ctx)
            elif kind == "tf":
                ch = C.FrameTransformsChannel(topic, context=self.ctx)
            else:
                schema = self.fox.Schema(
                    name=SCHEMAS[kind], encoding="jsonschema", data=json.dumps({"type": "object"}).encode()
                )
                ch = self.fox.Channel(topic, schema=schema, message_encoding="json", context=self.ctx)
            self._channels[topic] = ch
        return ch

    def _scene(self, skel, role: str):
        m = self.m
        color = m.Color(**dict(zip("rgba", _COLORS.get(role, (1, 1, 1, 1)))))
        pos = skel.positions
        known = np.isfinite(pos).all(axis=1)
        ident = m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        spheres = [
            m.SpherePrimitive(
                pose=m.Pose(position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=ident),
                size=m.Vector3(x=0.05, y=0.05, z=0.05),
                color=color,
            )
            for p in pos[known]
        ]
        row = {int(j): k for k, j in enumerate(skel.ids.tolist())}
        bones = JOINT_BONES.get(system_of(skel) or "kinect", KINECT_BONES)
        pts = []
        for a, b in bones:
            if a in row and b in row and known[row[a]] and known[row[b]]:
                for k in (row[a], row[b]):
                    pts.append(m.Point3(x=float(pos[k, 0]), y=float(pos[k, 1]), z=float(pos[k, 2])))
        lines = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, points=pts, thickness=0.015, color=color)]
        ts = _timestamp(m, skel.stamp)
        entity = m.SceneEntity(
            timestamp=ts, frame_id=skel.frame_id, id=f"{role}-{skel.skeleton_id}", spheres=spheres, lines=lines
        )
        return m.SceneUpdate(entities=[entity])

    def write_item(self, source: str, item) -> None:
        """Publish one item on ``/<source>/<stream>`` (skeletons as scenes, signals and indicators as JSON).

        Parameters
        ----------
        source : str
            The source's name.
        item : Item
            The item.
        """
        topic = f"/{source}/{item.stream}"
        log_time = log_ns(item.stamp)
        if item.kind == "skeleton":
            self._channel(topic, "scene").log(self._scene(item.payload, item.role or ""), log_time=log_time)
        elif item.kind == "signal":
            p = item.payload
            values = np.asarray(p["values"], dtype=float)
            msg = {
                "sensor": p["sensor"],
                "unit": p["unit"],
                "stamp": float(item.stamp),
                "value": float(values.reshape(values.shape[0], -1)[-1, 0]) if values.size else math.nan,
                "values": values.tolist(),
            }
            self._channel(topic, "signal").log(msg, log_time=log_time)
        elif item.kind == "indicators":
            p = item.payload
            self._channel(topic, "indicators").log(dict(zip(p["names"], p["values"])), log_time=log_time)
        elif item.kind == "marker":
            self._channel(topic, "marker").log(dict(item.payload), log_time=log_time)
        elif item.kind == "scene":
            self._channel(topic, "scene").log(self._zones(item), log_time=log_time)

    def _zones(self, item):
        """Return the zones' prisms: each a line list of its bottom and top outlines and its vertical edges."""
        m = self.m
        ts = _timestamp(m, item.stamp)
        entities = []
        for z in item.payload["zones"]:
            share = z["rula_high_share"]
            r = 0.5 if not math.isfinite(share) else min(1.0, 2.0 * share)  # 0 %: green; 50 % and more: red
            color = m.Color(r=r, g=1.0 - r if math.isfinite(share) else 0.5, b=0.3, a=1.0)
            bottom, top = np.asarray(z["bottom"], dtype=float), np.asarray(z["top"], dtype=float)
            segments = []
            for ring in (bottom, top):
                for a, b in zip(ring, np.roll(ring, -1, axis=0)):
                    segments += [a, b]
            for a, b in zip(bottom, top):
                segments += [a, b]
            pts = [m.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in segments]
            line = m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, points=pts, thickness=0.02, color=color)
            entities.append(
                m.SceneEntity(timestamp=ts, frame_id=item.payload["frame_id"], id=f"zone-{z['name']}", lines=[line])
            )
        return m.SceneUpdate(entities=entities)

    def write_aligned(self, source: str, skel) -> None:
        """Publish the inertial skeleton mapped into the markerless frame (blue), on ``/<source>/aligned``.

        Parameters
        ----------
        source : str
            The source's name.
        skel : Skeleton
            The aligned skeleton.
        """
        self._channel(f"/{source}/aligned", "scene").log(self._scene(skel, "aligned"), log_time=log_ns(skel.stamp))

    def write_step(self, step, frame_id: str) -> None:
        """Publish an alignment step: its diagnostics and, once there is an estimate, the frame transform.

        Parameters
        ----------
        step : AlignmentStep
            The step.
        frame_id : str
            The markerless skeleton's frame.
        """
        m = self.m
        log_time = log_ns(step.stamp)
        diag = {
            "stamp": step.stamp,
            "aligned": step.skipped is None,
            "skipped": step.skipped or "",
            "rms_m": None if math.isnan(step.rms) else step.rms,
            "n_rotation_pairs": step.n_rotation_pairs,
            "n_clusters": step.n_clusters,
            "flipped": step.flipped,
        }
        self._channel("/hdtfusion/alignment", "diagnostics").log(diag, log_time=log_time)
        if step.transform is not None and step.skipped is None:
            T = step.transform
            t, q = T.translation.tolist(), T.quat_xyzw.tolist()
            tf = m.FrameTransform(
                timestamp=_timestamp(m, step.stamp),
                parent_frame_id=frame_id or "markerless",
                child_frame_id="inertial",
                translation=m.Vector3(x=t[0], y=t[1], z=t[2]),
                rotation=m.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
            )
            self._channel("/tf", "tf").log(m.FrameTransforms(transforms=[tf]), log_time=log_time)

    @property
    def url(self) -> str:
        """Where Foxglove connects: ``ws://host:port``."""
        return f"ws://{self.host}:{self.port}"

    def close(self, ended: str = "complete") -> None:
        """Stop the server.

        Parameters
        ----------
        ended : str
            How the session ended (unused: a viewer has nothing to keep).
        """
        self.server.stop()
