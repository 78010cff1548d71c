"""Configuration of the skeleton aligner, from Python or from YAML.

Configuration of the skeleton aligner, from Python or from YAML (hdtfusion's own layout or the
reference node's ``marker_ids.yaml``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import check_path
from .errors import ConfigError, InputError
from .joints import JOINT_SETS, LAB_ROTATION_IDS, LAB_TRANSLATION_IDS, joint_id

__all__ = ["PAIRING_MODES", "AlignerConfig"]

PAIRING_MODES = ("nearest", "latest")


#: The number fields and their ranges: (key, low, high, whether low itself is refused); time_threshold
#: and clustering_threshold take any number (the original's defect needs a negative one to be kept).
_RANGES = (
    ("weight", 0.0, 1.0, True),
    ("max_translation", 0.0, math.inf, True),
    ("max_rotation", 0.0, math.inf, True),
    ("max_skew", 0.0, math.inf, False),
    ("time_threshold", -math.inf, math.inf, False),
    ("clustering_threshold", -math.inf, math.inf, False),
    ("body_gate", 0.0, math.inf, True),
    ("body_gate_rate", 0.0, math.inf, False),
    ("body_margin", 0.0, math.inf, False),
    ("body_residual", 0.0, math.inf, True),
    ("suit_margin", 0.0, math.inf, False),
)

#: The fields a reference node's ``marker_ids.yaml`` may set beside its marker entries.
_REFERENCE_LAYOUT_KEYS = frozenset(
    {
        "weight",
        "time_threshold",
        "clustering_threshold",
        "max_translation",
        "max_rotation",
        "pairing",
        "max_skew",
        "min_confidence",
        "detect_flips",
        "body_gate",
        "body_gate_rate",
        "body_margin",
        "body_residual",
        "suit_margin",
        "reference",
        "moving",
    }
)


def _number_in(v: Any, key: str, lo: float, hi: float, lo_open: bool, path: str | None) -> float:
    """``v`` as a float within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``); never a bool or NaN."""
    try:
        x = float(v)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"expected a number, got {v!r}", key=key, path=path) from None
    if isinstance(v, bool) or math.isnan(x):
        raise ConfigError(f"expected a number, got {v!r}", key=key, path=path)
    if x > hi or x < lo or (lo_open and x == lo):
        rng = f"({lo}, {hi}]" if key == "weight" else (f"> {lo}" if lo_open else f">= {lo}")
        raise ConfigError(f"expected a number {rng}, got {v!r}", key=key, path=path)
    return x


def _marker_entries(data: Mapping, group: str, prefix: str, path: str | None, systems: list[str]) -> dict:
    """Return the ids of a reference-layout marker group, per system.

    The ids of a reference-layout group (``rotation_markers``: a list of entry names, each entry a
    mapping of ``<system>_id`` keys) per system; new systems are appended to ``systems``.
    """
    if group not in data:
        raise ConfigError("missing key", key=prefix + group, path=path)
    names = data[group]
    if not isinstance(names, Sequence) or isinstance(names, str):
        raise ConfigError(f"expected a list of marker entry names, got {names!r}", key=prefix + group, path=path)
    per: dict[str, list[int]] = {}
    for name in names:
        if name not in data:
            raise ConfigError(f"entry '{name}' is listed in {group} but not defined", key=prefix + str(name), path=path)
        entry = data[name]
        if not isinstance(entry, Mapping):
            raise ConfigError("expected a mapping of <system>_id keys", key=prefix + str(name), path=path)
        for k, v in entry.items():
            if not str(k).endswith("_id"):
                raise ConfigError("expected keys named <system>_id", key=f"{prefix}{name}.{k}", path=path)
            system = str(k)[:-3]
            if system not in systems:
                systems.append(system)
            per.setdefault(system, []).append(v)
    return per


def _normalise_ids(value: Any, key: str, systems: tuple[str, str], path: str | None) -> dict[str, tuple[int, ...]]:
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"expected a mapping from system name to a list of joint ids, got {type(value).__name__}",
            key=key,
            path=path,
        )
    out: dict[str, tuple[int, ...]] = {}
    for system in systems:
        if system not in value:
            raise ConfigError(
                f"missing the joint ids of '{system}' (has {sorted(value)})", key=f"{key}.{system}", path=path
            )
        ids = value[system]
        if isinstance(ids, (str, bytes)) or not isinstance(ids, Sequence | np.ndarray):
            raise ConfigError(f"expected a list of joint ids or names, got {ids!r}", key=f"{key}.{system}", path=path)
        try:
            out[system] = tuple(joint_id(system, j) if system in JOINT_SETS else int(j) for j in ids)
        except (InputError, TypeError, ValueError, OverflowError) as exc:
            raise ConfigError(f"expected joint ids or names: {exc}", key=f"{key}.{system}", path=path) from exc
    a, b = (out[s] for s in systems)
    if len(a) != len(b):
        raise ConfigError(
            f"'{systems[0]}' lists {len(a)} joints but '{systems[1]}' lists {len(b)}; they are used pairwise",
            key=key,
            path=path,
        )
    for system in systems:
        if len(set(out[system])) != len(out[system]):
            raise ConfigError(f"joint ids repeat: {list(out[system])}", key=f"{key}.{system}", path=path)
    return out


def load_yaml(path: str | Path, what: str) -> Any:
    """Return the parsed contents of the YAML file at ``path``.

    Raises :class:`ConfigError` carrying the path when the file cannot be read ("cannot read the
    <what>") or is not valid YAML.
    """
    p = str(check_path(path, what))
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read the {what}: {exc}", path=p) from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not UTF-8 text: the bytes at offset {exc.start} ({raw[exc.start : exc.start + 8].hex(' ')})", path=p
        ) from None
    return parse_yaml(text, path=p)


def parse_yaml(text: str, *, path: str | None = None) -> Any:
    """Return the parsed YAML ``text``; a :class:`ConfigError` (naming ``path``) for anything PyYAML raises.

    Parameters
    ----------
    text : str
        YAML text.
    path : str, optional
        The file it came from, named by an error.

    Returns
    -------
    object
        The parsed document.
    """
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", path=path) from exc
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:  # what PyYAML's constructors can raise
        raise ConfigError(f"not valid YAML ({type(exc).__name__}: {exc})", path=path) from exc


@dataclasses.dataclass(frozen=True)
class AlignerConfig:
    r"""Everything the :class:`~hdtfusion.SkeletonAligner` needs to know.

    ``AlignerConfig()`` is the lab default, the configuration hdtfusion recommends and its commands
    use: the lab's joint mapping, max_rotation = π (a ~180° flip opens its own cluster),
    nearest-in-time pairing with interpolation, and flip detection. :meth:`original` reproduces
    the reference C++/ROS 2 node exactly, defects included. A YAML file in hdtfusion's layout
    overrides only the keys it names.

    Parameters
    ----------
    reference, moving : str
        Names of the reference (absolute, markerless) and moving (drifting, inertial) systems. With
        the known names ``"kinect"`` and ``"xsens"`` joint names are accepted in the id lists and
        ids are checked against the tracker's joint set.
    rotation_ids : mapping
        ``{reference: [...], moving: [...]}``, joints used pairwise for the rotation (>= 3 pairs).
    translation_ids : mapping
        ``{reference: [...], moving: [...]}``, joints whose centroids give the translation.
    weight : float
        Forgetting factor of the cluster means, in (0, 1].
    time_threshold, clustering_threshold, max_translation, max_rotation : float
        Cluster buffer parameters (docs/method.md, section 4).
    pairing : {"nearest", "latest"}
        How streaming pairs the two streams (docs/method.md, section 5): ``"latest"`` is the reference node's
        behaviour; ``"nearest"`` interpolates the moving stream at each reference stamp.
    max_skew : float
        Seconds: with ``"nearest"``, the largest distance in time from the reference stamp to the
        moving samples used.
    min_confidence : float or None
        Reference joints with a confidence below this are dropped (when confidences are given).
    detect_flips : bool
        (Default True.) Also fit the left/right mirrored labelling of the reference skeleton and reject a frame
        whose mirrored fit is as good as its direct one but closer to the current estimate (a
        tracker that flipped its front/back interpretation of the person).
    body_gate, body_gate_rate, body_margin, body_residual : float
        Which body seen at a stamp is the suit's operator (:mod:`hdtfusion.association`, and
        docs/operators.md): a body is taken only when its pelvis lies within ``body_gate`` metres
        (default 0.5) of where the estimate puts the suit's, a gate that widens by
        ``body_gate_rate`` m/s (default 0.02) while bodies are seen and none is there, and when its cost (fit
        residual plus that distance) is at least ``body_margin`` metres (default 0.05) below
        every other body's; a body whose fit residual exceeds ``body_residual`` metres (default
        0.2; the operator's own body fits its suit within 0.165 m in every frame of the real
        Kinect/Xsens take, flipped frames included) does not have the suit's pose and is never
        taken. ``body_gate=inf`` and ``body_residual=inf`` take any body (the reference node's
        behaviour).
    suit_margin : float
        With several suits (:class:`~hdtfusion.CellAligner`): a suit whose estimate cannot yet say
        where it is takes a body only when every other suit's fit of that body has a residual at
        least ``suit_margin`` metres larger (default 0.02): the body's pose is this suit's and no
        other's. The two fits share the body's noise, so a smaller margin than ``body_margin``
        (which compares two bodies, each with its own noise) tells them apart.
    """

    reference: str = "kinect"
    moving: str = "xsens"
    rotation_ids: Mapping[str, Sequence[int]] = dataclasses.field(default_factory=lambda: dict(LAB_ROTATION_IDS))
    translation_ids: Mapping[str, Sequence[int]] = dataclasses.field(default_factory=lambda: dict(LAB_TRANSLATION_IDS))
    weight: float = 0.95
    time_threshold: float = 10.0
    clustering_threshold: float = 0.5
    max_translation: float = 2.0
    max_rotation: float = math.pi
    pairing: str = "nearest"
    max_skew: float = 0.05
    min_confidence: float | None = None
    detect_flips: bool = True
    body_gate: float = 0.5
    body_gate_rate: float = 0.02
    body_margin: float = 0.05
    body_residual: float = 0.2
    suit_margin: float = 0.02

    def __post_init__(self) -> None:
        """Check every field (see :class:`AlignerConfig`)."""
        self._validate(None)

    def _validate(self, path: str | None) -> None:
        set_ = object.__setattr__
        for key in ("reference", "moving"):
            v = getattr(self, key)
            if not isinstance(v, str) or not v:
                raise ConfigError(f"expected a non-empty system name, got {v!r}", key=key, path=path)
        if self.reference == self.moving:
            raise ConfigError("reference and moving must be different systems", key="moving", path=path)
        systems = (self.reference, self.moving)
        set_(self, "rotation_ids", _normalise_ids(self.rotation_ids, "rotation_ids", systems, path))
        set_(self, "translation_ids", _normalise_ids(self.translation_ids, "translation_ids", systems, path))
        if len(self.rotation_ids[self.reference]) < 3:
            raise ConfigError("at least 3 rotation pairs are needed", key="rotation_ids", path=path)
        if len(self.translation_ids[self.reference]) < 1:
            raise ConfigError("at least 1 translation pair is needed", key="translation_ids", path=path)
        for key, lo, hi, lo_open in _RANGES:
            set_(self, key, _number_in(getattr(self, key), key, lo, hi, lo_open, path))
        if self.pairing not in PAIRING_MODES:
            raise ConfigError(f"expected one of {PAIRING_MODES}, got {self.pairing!r}", key="pairing", path=path)
        if self.min_confidence is not None:
            try:
                set_(self, "min_confidence", float(self.min_confidence))
            except (TypeError, ValueError, OverflowError):
                raise ConfigError(
                    f"expected a number or null, got {self.min_confidence!r}", key="min_confidence", path=path
                ) from None
        if not isinstance(self.detect_flips, bool):
            raise ConfigError(f"expected true or false, got {self.detect_flips!r}", key="detect_flips", path=path)

    # --- presets --------------------------------------------------------------------------------
    @classmethod
    def original(cls) -> AlignerConfig:
        """Exactly the reference node.

        Its joint mapping, w = 0.95, 10 s / 0.5, 2 m / 2π (its cluster threshold defect included, see
        docs/method.md), pairing ``"latest"``, no flip detection, every body taken (no gate).
        """
        return cls(
            max_rotation=2 * math.pi, pairing="latest", detect_flips=False, body_gate=math.inf, body_residual=math.inf
        )

    @classmethod
    def lab_default(cls) -> AlignerConfig:
        """Return the lab default, the same as ``AlignerConfig()``.

        Max_rotation = π (so a ~180° flip opens its own cluster), nearest-in-time pairing with
        interpolation, flip detection.
        """
        return cls()

    def describe(self) -> str:
        """Name the configuration in one line.

        One line naming the configuration: the preset it equals, or the fields that differ from the lab default.



        Returns
        -------
        str
            ``"original (...)"``, ``"lab default (...)"`` or ``"lab default with weight=0.9, ..."``.

        Examples
        --------
        >>> AlignerConfig().describe()
        'lab default (flip detection on, max_rotation π, pairing nearest)'
        >>> AlignerConfig(weight=0.9).describe()
        'lab default with weight=0.9'
        """
        if self == AlignerConfig.original():
            return "original (the reference node's settings, defects included)"
        base = AlignerConfig()
        changed = [
            f"{f.name}={getattr(self, f.name)!r}"
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(base, f.name)
        ]
        if not changed:
            return "lab default (flip detection on, max_rotation π, pairing nearest)"
        return "lab default with " + ", ".join(changed)

    def replace(self, **changes: Any) -> AlignerConfig:
        """Return a copy with some fields changed (validated again).

        Parameters
        ----------
        **changes : Any
            Fields and their new values.

        Returns
        -------
        AlignerConfig
            The copy, validated as a new configuration is.
        """
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, as written by :meth:`to_yaml`.

        Returns
        -------
        dict
            The fields by name, the id mappings as lists.
        """
        d = dataclasses.asdict(self)
        d["rotation_ids"] = {k: list(v) for k, v in self.rotation_ids.items()}
        d["translation_ids"] = {k: list(v) for k, v in self.translation_ids.items()}
        return d

    def to_yaml(self, path: str | Path) -> None:
        """Write this configuration in hdtfusion's YAML layout.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write.
        """
        import yaml

        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    # --- files ----------------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path) -> AlignerConfig:
        """Read a YAML configuration.

        Two layouts are accepted: hdtfusion's own (the field names of this class, see
        :meth:`to_yaml`), and the reference node's ``marker_ids.yaml`` (``translation_markers`` and
        ``rotation_markers`` name entries holding ``<system>_id`` keys), with or without its
        ``/**: ros__parameters:`` wrapper. Unknown keys are refused, naming the key.

        Parameters
        ----------
        path : str or os.PathLike
            The YAML file.
        """
        return cls.from_dict(load_yaml(path, "configuration"), path=str(path))

    @classmethod
    def from_dict(cls, data: Any, *, path: str | None = None) -> AlignerConfig:
        """Build from plain data in either YAML layout (see :meth:`from_yaml`).

        Parameters
        ----------
        data : mapping
            The parsed YAML, in either layout.
        path : str, optional
            The file it came from, named by an error.
        """
        if not isinstance(data, Mapping):
            got = "an empty file" if data is None else type(data).__name__
            raise ConfigError(f"expected a mapping at the top level, got {got}", path=path)
        prefix = ""
        if len(data) == 1:
            ((node, inner),) = data.items()
            if isinstance(inner, Mapping) and "ros__parameters" in inner:
                data, prefix = inner["ros__parameters"], f"{node}.ros__parameters."
                if not isinstance(data, Mapping):
                    raise ConfigError("expected a mapping", key=prefix[:-1], path=path)
        if "rotation_markers" in data or "translation_markers" in data:
            return cls._from_reference_layout(data, prefix, path)
        fields = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key not in fields:
                raise ConfigError(f"unknown key (expected some of {sorted(fields)})", key=prefix + str(key), path=path)
        obj = cls.__new__(cls)
        defaults = cls()
        for f in dataclasses.fields(cls):
            object.__setattr__(obj, f.name, data.get(f.name, getattr(defaults, f.name)))
        obj._validate(path)
        return obj

    @classmethod
    def _from_reference_layout(cls, data: Mapping, prefix: str, path: str | None) -> AlignerConfig:
        systems: list[str] = []
        ids = {
            out_key: _marker_entries(data, group, prefix, path, systems)
            for group, out_key in (("rotation_markers", "rotation_ids"), ("translation_markers", "translation_ids"))
        }
        skip = {
            "rotation_markers",
            "translation_markers",
            *data.get("rotation_markers", []),
            *data.get("translation_markers", []),
        }
        extra = {}
        for key, value in data.items():
            if key in skip:
                continue
            if key not in _REFERENCE_LAYOUT_KEYS:
                raise ConfigError("unknown key", key=prefix + str(key), path=path)
            extra[key] = value
        if len(systems) != 2:
            raise ConfigError(f"expected exactly two systems in the marker entries, found {systems}", path=path)
        reference = extra.pop("reference", "kinect" if "kinect" in systems else systems[0])
        moving = extra.pop("moving", next(s for s in systems if s != reference))
        defaults = cls.original()
        obj = cls.__new__(cls)
        values = {f.name: getattr(defaults, f.name) for f in dataclasses.fields(cls)}
        values.update(extra, reference=reference, moving=moving, **ids)
        for k, v in values.items():
            object.__setattr__(obj, k, v)
        obj._validate(path)
        return obj
