"""The exception tree of hdtfusion.

Every error the package raises on purpose derives from :class:`HdtfusionError`, so a caller can
catch all of them at once. Errors about bad values also derive from :class:`ValueError`, and a
missing optional dependency from :class:`ImportError`, so code that already catches the builtin
types keeps working.
"""

from __future__ import annotations

from types import ModuleType

__all__ = [
    "ConfigError",
    "DegenerateAlignmentError",
    "HdtfusionError",
    "InputError",
    "JointSystemWarning",
    "MissingExtraError",
    "OutputExistsError",
    "ProtocolError",
]


class HdtfusionError(Exception):
    """Base class of every exception raised by hdtfusion."""


class InputError(HdtfusionError, ValueError):
    """An argument has the wrong shape, type, or value (for example NaN where finite is required)."""


class ConfigError(HdtfusionError, ValueError):
    """A configuration is invalid; the message names the key path and, for files, the file.

    Attributes
    ----------
    key : str or None
        Dotted path of the offending key (``"rotation_ids.kinect"``), when known.
    path : str or None
        The file the configuration came from, when known.
    message : str
        What was wrong, without the location.
    """

    def __init__(self, message: str, *, key: str | None = None, path: str | None = None) -> None:
        where = []
        if path is not None:
            where.append(f"in {path}")
        if key is not None:
            where.append(f"at key '{key}'")
        super().__init__(f"{message} ({', '.join(where)})" if where else message)
        self.message = message
        self.key = key
        self.path = path


class OutputExistsError(HdtfusionError, FileExistsError):
    """An output exists and may not be replaced, or would replace what the command reads.

    Raised before any work: the output exists and the command was not told to replace it, the
    folder given was not written by hdtfusion, or the output is, holds or lies above an input or the
    working folder.
    """


class DegenerateAlignmentError(HdtfusionError, ValueError):
    """The points do not determine a rigid transform (too few, coincident or collinear)."""


class ProtocolError(HdtfusionError, ValueError):
    """Bytes from a device or a file do not follow the protocol; the message holds them in hex.

    Attributes
    ----------
    data : bytes
        The offending bytes.
    """

    def __init__(self, message: str, data: bytes | bytearray | memoryview = b"") -> None:
        self.data = bytes(data)
        shown = self.data[:64].hex(" ")
        more = f" … ({len(self.data)} bytes)" if len(self.data) > 64 else f" ({len(self.data)} bytes)"
        super().__init__(f"{message}: {shown}{more}" if self.data else message)


class MissingExtraError(HdtfusionError, ImportError):
    """An optional dependency is not installed; the message names the extra that brings it.

    Attributes
    ----------
    extra : str
        The name of the pyproject extra, e.g. ``"mcap"``.
    """

    def __init__(self, module: str, extra: str, purpose: str = "") -> None:
        self.extra = extra
        what = f" for {purpose}" if purpose else ""
        super().__init__(
            f"the optional dependency '{module}' is needed{what} but is not installed; "
            f'install it with: python -m pip install "hdtfusion[{extra}]"',
            name=module,
        )


def require(module: str, extra: str, purpose: str = "") -> ModuleType:
    """Import an optional dependency or raise :class:`MissingExtraError` naming its extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(module, extra, purpose) from exc


class JointSystemWarning(UserWarning):
    """A skeleton did not say which tracker made it, and its joint ids fit more than one.

    The system was guessed from the ids (:func:`hdtfusion.joints.joint_system`); set
    :attr:`hdtfusion.Skeleton.system` where the skeletons are built, or name the system to the
    reader, to silence it.
    """
