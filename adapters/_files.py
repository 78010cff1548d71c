"""What the file and protocol readers share.

Reading text, and turning a parser's stray exception into one of hdtfusion's, naming the file or the
bytes.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from hdtfusion.checks import check_path
from hdtfusion.errors import HdtfusionError, InputError, ProtocolError

__all__ = ["FOREIGN", "file_path", "read_text", "refuse_foreign"]

#: What a parser meeting bytes it does not expect can raise from Python itself.
FOREIGN = (
    ValueError,
    IndexError,
    KeyError,
    TypeError,
    AttributeError,
    RecursionError,
    LookupError,
    OverflowError,
    ZeroDivisionError,
    MemoryError,
    UnicodeError,
    struct.error,
    csv.Error,
    json.JSONDecodeError,
)

F = TypeVar("F", bound=Callable[..., Any])


def file_path(value: Any, what: str) -> Path:
    """Return ``value`` as a Path; an InputError naming ``what`` for anything that is not a path."""
    return check_path(value, what)


def read_text(path: str | Path, what: str) -> str:
    """Read a file's text as UTF-8.

    The UTF-8 text of a file; undecodable bytes raise :class:`~hdtfusion.ProtocolError` with their
    offset, a missing file :class:`~hdtfusion.InputError`.
    """
    p = file_path(path, f"{what} file")
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"No such {what} file: {p}") from None
    except OSError as exc:
        raise InputError(f"cannot read the {what} file {p}: {exc}") from exc
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ProtocolError(
            f"{p}: not a {what} file: the bytes at offset {exc.start} are not UTF-8 text",
            data[exc.start : exc.start + 16],
        ) from None


def refuse_foreign(what: str) -> Callable[[F], F]:
    """Decorate a reader (first argument a path) or a parser (first argument the bytes).

    Any stray exception of Python's own becomes a :class:`~hdtfusion.ProtocolError` that names the file,
    or holds the bytes, and says what went wrong; hdtfusion's own errors pass as they are.
    """

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def inner(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except HdtfusionError:
                raise
            except FOREIGN as exc:
                first = args[0] if args else None
                detail = f"{type(exc).__name__}: {exc}"[:300]
                if isinstance(first, (bytes, bytearray, memoryview)):
                    raise ProtocolError(f"malformed {what} ({detail})", first) from exc
                if not isinstance(first, (str, os.PathLike)):
                    raise InputError(f"Expected {what} bytes or a path to a {what} file, got {first!r}.") from None
                raise ProtocolError(f"{first}: not a valid {what} file ({detail})") from exc

        return inner  # type: ignore[return-value]

    return wrap
