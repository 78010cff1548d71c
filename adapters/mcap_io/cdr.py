"""CDR (XCDR1, as ROS 2 uses it) decoding and encoding driven by parsed message definitions.

Decoders are compiled per type into closures; runs of primitive fields are read with one
``struct`` call per alignment phase, sequences of primitives with :func:`numpy.frombuffer`.
Offsets are relative to the end of the 4-byte encapsulation header, as CDR alignment requires.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np

from hdtfusion.errors import ProtocolError

from .ros2msg import PRIMITIVES, STRINGS, Field

_NP = {
    "?": np.bool_,
    "B": np.uint8,
    "b": np.int8,
    "h": np.int16,
    "H": np.uint16,
    "i": np.int32,
    "I": np.uint32,
    "q": np.int64,
    "Q": np.uint64,
    "f": np.float32,
    "d": np.float64,
}


def _align(off: int, a: int) -> int:
    return (off + a - 1) & ~(a - 1)


class Codec:
    """Decode and encode the messages of one schema.

    Parameters
    ----------
    definitions : dict
        ``{"pkg/Type": [Field, ...]}`` as returned by :func:`~.ros2msg.parse_schema`.
    """

    def __init__(self, definitions: dict[str, list[Field]]) -> None:
        self.defs = definitions
        self._dec: dict[tuple[str, str], Callable] = {}
        self._enc: dict[tuple[str, str], Callable] = {}

    # --- decoding -------------------------------------------------------------------------------
    def decode(self, type_name: str, data: bytes | memoryview) -> dict:
        """Decode one serialized message (with its 4-byte encapsulation header) into a dict."""
        buf = memoryview(data)
        if len(buf) < 4:
            raise ProtocolError("CDR message shorter than its 4-byte header", bytes(buf))
        kind = buf[1]
        if buf[0] != 0 or kind not in (0, 1):
            raise ProtocolError(f"unsupported CDR encapsulation {bytes(buf[:2]).hex()}", bytes(buf[:16]))
        endian = "<" if kind == 1 else ">"
        body = buf[4:]
        try:
            value, _ = self._decoder(type_name, endian)(body, 0)
        except (struct.error, ValueError, IndexError, UnicodeDecodeError) as exc:
            raise ProtocolError(f"{type_name}: the bytes do not match the schema ({exc})", bytes(buf[:64])) from exc
        return value

    def _decoder(self, t: str, e: str) -> Callable:
        key = (t, e)
        fn = self._dec.get(key)
        if fn is None:
            if t not in self.defs:
                raise ProtocolError(f"no definition for message type {t!r}")
            self._dec[key] = lambda b, o: fn_real(b, o)  # placeholder for recursive types
            fn_real = self._compile_decoder(self.defs[t], e)
            self._dec[key] = fn = fn_real
        return fn

    def _compile_decoder(self, fields: list[Field], e: str) -> Callable:
        steps: list[Callable] = []
        for f in fields:
            steps.append(self._field_decoder(f, e))
        names = [f.name for f in fields]

        def decode(b, o):
            out = {}
            for name, step in zip(names, steps):
                out[name], o = step(b, o)
            return out, o

        return decode

    def _field_decoder(self, f: Field, e: str) -> Callable:
        t = f.type
        if t in PRIMITIVES:
            return _primitive_decoder(f, e)
        item = _string_decoder(e) if t in STRINGS else self._decoder(t, e)
        return item if f.array is None else self._seq(item, f.array, e)

    @staticmethod
    def _seq(item: Callable, n_fixed: int, e: str) -> Callable:
        def seq(b, o):
            if n_fixed == -1:
                o = _align(o, 4)
                (n,) = struct.unpack_from(e + "I", b, o)
                o += 4
                if n > len(b):
                    raise ValueError(f"sequence length {n} exceeds the message")
            else:
                n = n_fixed
            out = []
            for _ in range(n):
                v, o = item(b, o)
                out.append(v)
            return out, o

        return seq

    def _flat_format(self, t: str):
        """(numpy code, field count, size) if type ``t`` is a struct of one float type only."""
        fields = self.defs.get(t)
        if not fields or any(f.array is not None or f.type not in ("float32", "float64") for f in fields):
            return None
        if len({f.type for f in fields}) != 1:
            return None
        code, size = PRIMITIVES[fields[0].type]
        return code, len(fields), size

    # --- encoding -------------------------------------------------------------------------------
    def encode(self, type_name: str, value: dict) -> bytes:
        """Serialize a dict (missing fields take zero values) as little-endian CDR."""
        out = bytearray(b"\x00\x01\x00\x00")
        self._encoder(type_name)(out, value)
        return bytes(out)

    def _encoder(self, t: str) -> Callable:
        fn = self._enc.get((t, "<"))
        if fn is None:
            if t not in self.defs:
                raise ProtocolError(f"no definition for message type {t!r}")
            fields = self.defs[t]
            steps = [(f.name, self._field_encoder(f)) for f in fields]

            def fn(out, v, steps=steps):
                v = v or {}
                for name, step in steps:
                    step(out, v.get(name))

            self._enc[(t, "<")] = fn
        return fn

    def _field_encoder(self, f: Field) -> Callable:
        t = f.type
        if t in PRIMITIVES:
            return _primitive_encoder(f)
        item = _encode_string if t in STRINGS else self._encoder(t)
        if f.array is None:
            return item
        return _sequence_encoder(f, item, self._flat_format(t) if t not in STRINGS else None)


# --- one field's decoder and encoder ------------------------------------------------------------------
def _primitive_decoder(f: Field, e: str) -> Callable:
    """Return a primitive field's decoder, one value or an array (fixed, or a sequence with its count)."""
    code, size = PRIMITIVES[f.type]
    st = struct.Struct(e + code)
    if f.array is None:

        def prim(b, o):
            o = _align(o, size)
            return st.unpack_from(b, o)[0], o + size

        return prim
    dtype = np.dtype(_NP[code]).newbyteorder(e)  # type: ignore[arg-type]
    n_fixed = f.array

    def prim_array(b, o):
        if n_fixed == -1:
            o = _align(o, 4)
            (n,) = struct.unpack_from(e + "I", b, o)
            o += 4
        else:
            n = n_fixed
        if n:
            o = _align(o, size)
        end = o + n * size
        if end > len(b):
            raise ValueError(f"array of {n} runs past the end")
        return np.frombuffer(b, dtype=dtype, count=n, offset=o).copy(), end

    return prim_array


def _string_decoder(e: str) -> Callable:
    def one_string(b, o):
        o = _align(o, 4)
        (n,) = struct.unpack_from(e + "I", b, o)
        o += 4
        if o + n > len(b):
            raise ValueError("string runs past the end")
        return bytes(b[o : o + n]).rstrip(b"\0").decode("utf-8"), o + n

    return one_string


def _pad(out: bytearray, a: int) -> None:
    """Zero bytes up to the next multiple of ``a`` from the end of the 4-byte encapsulation header."""
    n = (-(len(out) - 4)) % a
    if n:
        out.extend(b"\0" * n)


def _count(out: bytearray, f: Field, n: int, what: str) -> None:
    """Write a sequence's count (``uint32``), or check that a fixed array has its length."""
    if f.array == -1:
        _pad(out, 4)
        out.extend(struct.pack("<I", n))
    elif n != f.array:
        raise ProtocolError(f"field {f.name}: expected {f.array} {what}, got {n}")


def _primitive_encoder(f: Field) -> Callable:
    code, size = PRIMITIVES[f.type]
    if f.array is None:
        st = struct.Struct("<" + code)
        zero = False if code == "?" else 0

        def prim(out, v):
            _pad(out, size)
            out.extend(st.pack(zero if v is None else v))

        return prim
    dtype = np.dtype(_NP[code]).newbyteorder("<")

    def prim_array(out, v):
        arr = np.asarray([] if v is None else v, dtype=dtype)
        _count(out, f, arr.size, "values")
        if arr.size:
            _pad(out, size)
            out.extend(arr.tobytes())

    return prim_array


def _encode_string(out: bytearray, v: object) -> None:
    raw = ("" if v is None else str(v)).encode("utf-8") + b"\0"
    _pad(out, 4)
    out.extend(struct.pack("<I", len(raw)))
    out.extend(raw)


def _sequence_encoder(f: Field, item: Callable, flat: tuple | None) -> Callable:
    """Return a sequence or array of strings or structs.

    All-float structs (Point, ColorRGBA, ...) may come as an ``(n, k)`` array (``flat``: their numpy
    code, field count and size).
    """

    def seq(out, v):
        if flat is not None and isinstance(v, np.ndarray):
            code, k, size = flat
            arr = np.ascontiguousarray(v, dtype=np.dtype(code).newbyteorder("<")).reshape(-1, k)
            _count(out, f, arr.shape[0], "items")
            if arr.size:
                _pad(out, size)
                out.extend(arr.tobytes())
            return
        v = [] if v is None else list(v)
        _count(out, f, len(v), "items")
        for x in v:
            item(out, x)

    return seq
