"""Parse ROS 2 message definitions (``.msg`` text and the concatenated ``ros2msg`` schema format).

A schema's data is the top-level definition followed, for each dependency, by a line of 80 ``=``,
a line ``MSG: pkg/Type`` and that type's definition. Type names are normalised to ``pkg/Type``
(``pkg/msg/Type`` is accepted too); a bare name refers to the same package, ``Header`` to
``std_msgs/Header``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hdtfusion.errors import ProtocolError

PRIMITIVES = {
    "bool": ("?", 1),
    "byte": ("B", 1),
    "char": ("B", 1),
    "int8": ("b", 1),
    "uint8": ("B", 1),
    "int16": ("h", 2),
    "uint16": ("H", 2),
    "int32": ("i", 4),
    "uint32": ("I", 4),
    "int64": ("q", 8),
    "uint64": ("Q", 8),
    "float32": ("f", 4),
    "float64": ("d", 8),
}
STRINGS = ("string", "wstring")
BUILTIN_ALIASES = {
    "time": "builtin_interfaces/Time",
    "duration": "builtin_interfaces/Duration",
    "Header": "std_msgs/Header",
}
BUILTIN_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
}
SEPARATOR = "=" * 80


@dataclass(frozen=True)
class Field:
    """One field: its type (a primitive, ``string`` or ``pkg/Type``), name and array kind.

    ``array`` is None for a scalar, -1 for an unbounded or bounded sequence, N for a fixed array.
    """

    type: str
    name: str
    array: int | None = None


def normalize(type_name: str, package: str = "") -> str:
    """``pkg/msg/Type`` -> ``pkg/Type``; a bare ``Type`` -> ``package/Type`` (``Header`` -> std_msgs)."""
    t = type_name.strip()
    if t in PRIMITIVES or t in STRINGS:
        return t
    if t in BUILTIN_ALIASES:
        return BUILTIN_ALIASES[t]
    parts = t.split("/")
    if len(parts) == 3:
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 2:
        return t
    if len(parts) == 1 and package:
        return f"{package}/{t}"
    raise ProtocolError(f"cannot resolve the message type {type_name!r}")


_FIELD = re.compile(r"^\s*([A-Za-z_][\w/]*)(\[(<=)?(\d*)\])?(<=\d+)?\s+([A-Za-z_]\w*)(\s*=\s*.*|\s+.*)?$")


def parse_definition(text: str, package: str) -> list[Field]:
    """Fields of one ``.msg`` text (comments and constants dropped; defaults ignored)."""
    fields = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        m = _FIELD.match(line)
        if not m:
            raise ProtocolError(f"cannot parse the message field line {raw!r}")
        type_name, arr, bounded, size, _strbound, name, rest = m.groups()
        if rest and rest.strip().startswith("="):
            continue  # a constant (NAME=value); a plain " value" after the name is a default
        base = type_name
        if base.startswith("string") or base.startswith("wstring"):
            base = base.split("<")[0]
        t = normalize(base, package)
        array = None
        if arr is not None:
            array = -1 if (bounded or not size) else int(size)
        fields.append(Field(t, name, array))
    return fields


def parse_schema(name: str, data: bytes | str) -> dict[str, list[Field]]:
    """All definitions in a ``ros2msg`` schema: ``{"pkg/Type": [Field, ...]}``; the top type first."""
    text = data.decode("utf-8") if isinstance(data, (bytes, bytearray, memoryview)) else data
    top = normalize(name)
    defs: dict[str, list[Field]] = {}
    blocks = re.split(r"^=+\s*$", text, flags=re.MULTILINE)
    for k, block in enumerate(blocks):
        if k == 0:
            type_name = top
            body = block
        else:
            lines = block.strip("\n").split("\n", 1)
            head = lines[0].strip()
            if not head.startswith("MSG:"):
                raise ProtocolError(f"schema {name!r}: expected 'MSG: pkg/Type' after a separator, got {head!r}")
            type_name = normalize(head[4:].strip())
            body = lines[1] if len(lines) > 1 else ""
        defs[type_name] = parse_definition(body, type_name.split("/")[0])
    for t, text_ in BUILTIN_DEFS.items():
        defs.setdefault(t, parse_definition(text_, t.split("/")[0]))
    missing = {f.type for fs in defs.values() for f in fs if "/" in f.type and f.type not in defs}
    if missing:
        raise ProtocolError(f"schema {name!r} uses types it does not define: {sorted(missing)}")
    return defs


def schema_text(top: str, definitions: dict[str, str]) -> bytes:
    """Build a ``ros2msg`` schema.

    ``definitions`` maps ``pkg/Type`` to its ``.msg`` text; the dependencies of ``top`` are appended
    depth-first, each once, with fully qualified names.
    """
    order: list[str] = []

    def visit(t: str) -> None:
        for f in parse_definition(definitions[t], t.split("/")[0]):
            if "/" in f.type and f.type not in order and f.type != top:
                order.append(f.type)
                visit(f.type)

    visit(top)
    parts = [definitions[top].rstrip("\n")]
    for t in order:
        parts.append(f"{SEPARATOR}\nMSG: {t}\n{definitions[t].rstrip(chr(10))}")
    return ("\n".join(parts) + "\n").encode()
