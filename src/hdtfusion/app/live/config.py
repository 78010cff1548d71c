"""The session file: :class:`LiveConfig`, checked whole before anything starts."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ... import streams as S
from ...config import AlignerConfig, load_yaml
from ...errors import ConfigError, InputError
from ...physio.windows import MIN_STEP_S
from ...physio.workload import heart_rate_ends
from .plugins import sink_class, source_factory

__all__ = ["LiveConfig", "SourceSpec"]

_SESSION_OPTIONS = {
    "duration": S.optional(S.positive),
    "output": S.optional(S.string),
    "status": S.boolean,
    "max_backoff": S.positive,
    "foxglove": S.anything,
    "lsl": S.anything,
    "ros2": S.anything,
    "wellbeing": S.anything,
}
_WELLBEING_OPTIONS = {
    "step_s": S.positive,
    "alert_after_s": S.positive,
    "physio_window_s": S.positive,
    "physio_step_s": S.number(low=MIN_STEP_S),
    "hr_rest": S.number(low=20.0, high=300.0),
    "hr_max": S.number(low=20.0, high=300.0),
    "age": S.number(low=10.0, high=100.0),
}
_SINKS = ("foxglove", "lsl", "ros2")


@dataclass(frozen=True)
class SourceSpec:
    """One configured source: its ``kind``, its unique ``name`` and its checked ``options``."""

    kind: str
    name: str
    options: dict


@dataclass(frozen=True)
class LiveConfig:
    """A validated session configuration (see :mod:`hdtfusion.app.live` for the layout)."""

    sources: tuple[SourceSpec, ...]
    aligner: AlignerConfig = field(default_factory=AlignerConfig.lab_default)
    duration: float | None = None
    output: str | None = None
    status: bool = True
    max_backoff: float = 30.0
    foxglove: dict | None = None
    lsl: dict | None = None
    #: the live well-being indicators: ergonomics of the inertial skeleton (``step_s``,
    #: ``alert_after_s``) and HRV / EDA windows (``physio_window_s``, ``physio_step_s``); None: off
    wellbeing: dict | None = field(default_factory=dict)
    #: The workcell's zones (the top-level ``workcell:`` section), followed on the aligned skeleton.
    workcell: Any = None
    #: the ROS 2 sink's options (``session.ros2``: domain_id, scope, publish), None: off
    ros2: dict | None = None

    @classmethod
    def from_dict(cls, data: Any, path: str | None = None) -> LiveConfig:
        """Check a whole session configuration before anything starts.

        Each source's and sink's own options are checked too.

        Parameters
        ----------
        data : mapping
            The parsed file: ``session``, ``aligner``, ``sources`` and ``workcell`` sections.
        path : str, optional
            The file, named by an error.

        Raises
        ------
        ConfigError
            For any mistake, with its key path (``sources[0].sped``) and the file.
        """
        try:
            return cls._from_dict(data)
        except ConfigError as exc:
            if path is None or exc.path is not None:
                raise
            raise ConfigError(exc.message, key=exc.key, path=path) from exc

    @classmethod
    def _from_dict(cls, data: Any) -> LiveConfig:
        if not isinstance(data, Mapping):
            raise ConfigError("expected a mapping at the top level")
        unknown = set(data) - {"session", "aligner", "sources", "workcell"}
        if unknown:
            raise ConfigError(
                "unknown key (expected session, aligner, sources, workcell)", key=str(sorted(map(str, unknown))[0])
            )
        workcell = None
        if data.get("workcell") is not None:
            from ...workcell import Workcell

            workcell = Workcell.from_dict(data["workcell"])
        sess = _session_section(data.get("session") or {})
        sinks = _sink_options(sess)
        sources = _source_specs(data.get("sources"), sess)
        if workcell is not None:
            _check_workcell_frame(workcell.frame, sources)
        return cls(
            sources,
            _aligner(data.get("aligner", "lab_default")),
            sess.get("duration"),
            sess.get("output"),
            sess.get("status", True),
            sess.get("max_backoff", 30.0),
            sinks.get("foxglove"),
            sinks.get("lsl"),
            _wellbeing(sess.get("wellbeing", True)),
            workcell,
            sinks.get("ros2"),
        )

    def input_paths(self) -> list[str]:
        """Return the files the sources read (every source option whose key names a path).

        The session's recording is never written over one of them (nor over the session file).

        Returns
        -------
        list of str
            The paths, as configured.
        """
        return [v for spec in self.sources for k, v in spec.options.items() if "path" in k and isinstance(v, str)]

    @classmethod
    def from_yaml(cls, path: Any) -> LiveConfig:
        """Read and check a session file (see :meth:`from_dict`).

        Parameters
        ----------
        path : str or os.PathLike
            The YAML file.
        """
        return cls.from_dict(load_yaml(path, "session configuration"), path=str(path))


def _session_section(sess: Any) -> Mapping:
    sess = S.check_options(sess, _SESSION_OPTIONS, "session") if isinstance(sess, Mapping) else sess
    if not isinstance(sess, Mapping):
        raise ConfigError("expected a mapping", key="session")
    return sess


def _sink_options(sess: Mapping) -> dict[str, dict]:
    """Each configured sink's options, checked by the sink's class (which needs its extra)."""
    sinks = {}
    for name in _SINKS:
        opts = sess.get(name)
        if opts is True:
            opts = {}
        if opts is None or opts is False:
            continue
        if not isinstance(opts, Mapping):
            raise ConfigError("expected true or a mapping of options", key=f"session.{name}")
        sinks[name] = sink_class(name, f"session.{name}").check_options(dict(opts), f"session.{name}")
    if sess.get("output") is not None:
        sink_class("mcap", "session.output")
    return sinks


def _wellbeing(wb: Any) -> dict | None:
    if wb is False or wb is None:
        return None
    wb = S.check_options({} if wb is True else wb, _WELLBEING_OPTIONS, "session.wellbeing")
    if wb.get("physio_step_s", 5.0) > wb.get("physio_window_s", 60.0):
        raise ConfigError("expected physio_step_s <= physio_window_s", key="session.wellbeing.physio_step_s")
    try:
        heart_rate_ends(hr_rest=wb.get("hr_rest"), hr_max=wb.get("hr_max"), age=wb.get("age"))
    except InputError as exc:
        raise ConfigError(str(exc), key="session.wellbeing.hr_max") from None
    return wb


def _aligner(data: Any) -> AlignerConfig:
    if data == "lab_default":
        return AlignerConfig()
    if data == "original":
        return AlignerConfig.original()
    try:
        return AlignerConfig.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(exc.message, key=f"aligner.{exc.key}" if exc.key else "aligner") from exc


def _check_workcell_frame(frame: str, sources: tuple[SourceSpec, ...]) -> None:
    """Refuse a workcell whose frame no reference skeleton of the session will be in.

    A live session places the zones in the reference skeleton's frame: ``camera``, a source's
    ``frame_id`` option, or the frame of the skeletons a replayed recording holds (a source's
    ``frames(options)``). Before, ``frame: world`` started the session and logged an error over the
    status line at the first frame.
    """
    if frame == "camera":
        return
    known = {"camera"}
    for spec in sources:
        if isinstance(spec.options.get("frame_id"), str):
            known.add(spec.options["frame_id"])
        frames = getattr(source_factory(spec.kind, spec.name), "frames", None)
        if frames is not None:
            known |= set(frames(spec.options))
    if frame not in known:
        raise ConfigError(
            f"the zones are in frame {frame!r}, which no reference skeleton of this session is in; a live session "
            f"places them in the reference skeleton's frame: one of {sorted(known)}",
            key="workcell.frame",
        )


def _source_specs(raw: Any, sess: Mapping) -> tuple[SourceSpec, ...]:
    if not isinstance(raw, list) or not raw:
        raise ConfigError("expected a non-empty list of sources", key="sources")
    specs = []
    names: set[str] = set()
    for i, src in enumerate(raw):
        spec = _source_spec(src, f"sources[{i}]", sess)
        if spec.name in names:
            raise ConfigError(f"two sources are named {spec.name!r}; give them distinct 'name's", key=f"sources[{i}]")
        names.add(spec.name)
        specs.append(spec)
    return tuple(specs)


def _source_spec(src: Any, where: str, sess: Mapping) -> SourceSpec:
    if not isinstance(src, Mapping) or "kind" not in src:
        raise ConfigError("expected a mapping with a 'kind'", key=where)
    opts = {k: v for k, v in src.items() if k not in ("kind", "name")}
    factory = source_factory(str(src["kind"]), f"{where}.kind")  # unknown kinds are refused here
    default_name = getattr(factory, "default_name", None)  # e.g. a ros2 source: after its topic
    name = str(src.get("name") or (default_name(opts) if default_name else src["kind"]))
    shared = getattr(factory, "session_options", None)  # e.g. a ros2 source: session.ros2's domain
    if shared is not None and isinstance(sess.get(shared[0]), Mapping):
        opts = {**{k: sess[shared[0]][k] for k in shared[1] if k in sess[shared[0]]}, **opts}
    check = getattr(factory, "check_options", None)
    if check is not None:
        check(opts, where)
    return SourceSpec(str(src["kind"]), name, opts)
