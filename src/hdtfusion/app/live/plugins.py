"""Sources and sinks found by name: registered in-process, or entry points an adapter declares.

The groups are ``hdtfusion.live_sources`` (an async generator factory ``factory(options) ->
AsyncIterator[Item]``, optionally with ``check_options(options, key)``, ``default_name(options)``
and ``session_options = (section, keys)`` attributes) and ``hdtfusion.live_sinks`` (a class with
``check_options(options, key)``); the core never imports an adapter.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from ...errors import ConfigError
from ...streams import Item

__all__ = ["SourceFactory", "register_source", "sink_class", "source_factory"]

SourceFactory = Callable[[dict], AsyncIterator[Item]]
_SOURCES: dict[str, SourceFactory] = {}


def register_source(kind: str, factory: SourceFactory) -> None:
    """Make a source kind available to sessions (adapters do it through entry points).

    Parameters
    ----------
    kind : str
        The name a session file gives in ``sources[i].kind``.
    factory : callable
        ``factory(options) -> AsyncIterator[Item]``; the options are the source's mapping without
        ``kind``, with its ``name``.
    """
    _SOURCES[kind] = factory


def _entry_points(group: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=group)}


def source_factory(kind: str, where: str) -> SourceFactory:
    """Return the factory of a source kind: registered, or loaded from its entry point (then cached).

    Parameters
    ----------
    kind : str
        The source kind.
    where : str
        The configuration key the kind came from, named by the error.

    Returns
    -------
    callable
        ``factory(options) -> AsyncIterator[Item]``.

    Raises
    ------
    ConfigError
        For an unknown kind (naming the known ones), or one whose optional dependency is missing.
    """
    if kind in _SOURCES:
        return _SOURCES[kind]
    eps = _entry_points("hdtfusion.live_sources")
    if kind not in eps:
        raise ConfigError(f"unknown source kind {kind!r}; known: {sorted(set(_SOURCES) | set(eps))}", key=where)
    try:
        factory = eps[kind].load()
    except ImportError as exc:
        raise ConfigError(f"source kind {kind!r} needs an optional dependency: {exc}", key=where) from exc
    _SOURCES[kind] = factory
    return factory


def sink_class(name: str, key: str) -> Any:
    """Return the sink class an adapter registers under ``name`` (entry point group ``hdtfusion.live_sinks``).

    Parameters
    ----------
    name : str
        The sink's name, also the extra that installs it (``mcap``, ``foxglove``, ``lsl``, ``ros2``).
    key : str
        The configuration key that asked for it, named by the error.

    Returns
    -------
    type
        The sink class.

    Raises
    ------
    ConfigError
        When the extra is not installed, naming the command that installs it.
    """
    eps = _entry_points("hdtfusion.live_sinks")
    if name not in eps:
        raise ConfigError(f"this needs the {name} extra (python -m pip install 'hdtfusion[{name}]')", key=key)
    try:
        return eps[name].load()
    except ImportError as exc:
        raise ConfigError(f"this needs the {name} extra: {exc}", key=key) from exc
