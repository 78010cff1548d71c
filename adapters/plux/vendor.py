"""Finding PLUX's own Python API (a compiled module named ``plux``, per OS and Python version).

It is distributed in PLUX's samples repository (github.com/pluxbiosignals/python-samples, folder
``PLUX-API-Python3``), not on PyPI: the PyPI package called ``plux`` is an unrelated plugin
framework. hdtfusion looks, in order, in the folder given (``api_path`` / ``--plux-api DIR``), in
``$HDTFUSION_PLUX_API``, then for an importable ``plux`` that has ``SignalsDev``.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from hdtfusion.errors import HdtfusionError

__all__ = ["WHERE_TO_GET", "PluxError", "find_plux_module"]

WHERE_TO_GET = (
    "get PLUX's API from https://github.com/pluxbiosignals/python-samples (folder PLUX-API-Python3, the build for "
    "your OS and Python version), put the 'plux' module in a folder, and pass it with --plux-api DIR (or "
    "api_path=DIR, or the environment variable HDTFUSION_PLUX_API=DIR)"
)


class PluxError(HdtfusionError):
    """A problem with the PLUX API or the device, with what to do about it."""


def _load_from(folder: Path) -> ModuleType:
    if not folder.is_dir():
        raise PluxError(f"the PLUX API folder {folder} does not exist; {WHERE_TO_GET}")
    candidates = sorted(folder.glob("plux*.so")) + sorted(folder.glob("plux*.pyd")) + sorted(folder.glob("plux.py"))
    if not candidates:
        raise PluxError(f"no 'plux' module (plux*.so, plux*.pyd or plux.py) in {folder}; {WHERE_TO_GET}")
    spec = importlib.util.spec_from_file_location("plux", candidates[0])
    if spec is None or spec.loader is None:
        raise PluxError(f"cannot load {candidates[0]}")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:
        raise PluxError(
            f"{candidates[0]} does not load on this Python ({sys.version.split()[0]}, "
            f"{sys.platform}): {exc}; use the build for this OS and Python version"
        ) from exc
    return module


def find_plux_module(api_path: str | os.PathLike | None = None) -> ModuleType:
    """Return the vendor ``plux`` module, or :class:`PluxError` saying where to get it and where to put it.

    Parameters
    ----------
    api_path : str or os.PathLike, optional
        Where the vendor's module is (else the environment and the usual places).

    Returns
    -------
    module
        The ``plux`` module.
    """
    folder = api_path or os.environ.get("HDTFUSION_PLUX_API")
    if folder:
        module = _load_from(Path(folder))
    else:
        try:
            module = importlib.import_module("plux")
        except ImportError as exc:
            raise PluxError(f"PLUX's Python API is not installed: {WHERE_TO_GET}") from exc
    if not hasattr(module, "SignalsDev"):
        where = getattr(module, "__file__", "?")
        raise PluxError(
            f"the 'plux' module found at {where} is not PLUX's biosignals API (it has no SignalsDev; the PyPI "
            f"package 'plux' is an unrelated plugin framework): {WHERE_TO_GET}"
        )
    return module
