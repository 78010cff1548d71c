"""What the LSL outlets and inlets share: importing pylsl, liblsl's discovery scope, the clock map."""

from __future__ import annotations

import os
import time
from pathlib import Path

from hdtfusion.errors import ConfigError, MissingExtraError, require

__all__ = ["SCOPES", "clock_offset", "configure", "pylsl"]

#: Discovery scopes: ``"machine"`` keeps discovery on this host (queries go to the loopback
#: broadcast address 127.255.255.255, which reaches every outlet of the machine and never leaves it;
#: IPv6 off), but liblsl offers no setting that binds its sockets to loopback: an outlet's TCP data
#: port and its UDP ports listen on every interface (:data:`MACHINE_SCOPE_NOTICE`). (Its
#: ``ListenAddress`` only moves the multicast socket, and bound to 127.0.0.1 that socket no longer
#: hears the loopback broadcast the discovery relies on.) ``"link"``/``"site"`` are liblsl's multicast scopes; ``None``
#: leaves liblsl's own configuration (an ``lsl_api.cfg`` file, or its defaults: site scope) untouched.
SCOPES = (None, "machine", "link", "site")

#: What the session says when it starts with ``scope: machine``.
MACHINE_SCOPE_NOTICE = (
    "LSL scope machine: discovery stays on this host, but liblsl's ports (UDP 16571, TCP and UDP from 16572) "
    "listen on every interface, which liblsl cannot bind to loopback; firewall them on an untrusted network "
    "(docs/live.md)"
)

_MACHINE_CFG = """\
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
AddressesOverride = {{127.255.255.255}}
Interfaces = {{127.0.0.1}}
TTLOverride = 0
[lab]
KnownPeers = {{127.0.0.1}}
SessionID = {session_id}
{log}"""

# liblsl logs INFO lines on stderr by default, which break a live status line: errors only, unless
# the user's own lsl_api.cfg says otherwise.
_LOG = "[log]\nlevel = -2\n"


def _user_config_exists() -> bool:
    """Whether liblsl would read an lsl_api.cfg of the user's (the places it looks, in its order)."""
    candidates = [os.environ.get("LSLAPICFG", ""), "lsl_api.cfg", "~/lsl_api/lsl_api.cfg", "/etc/lsl_api/lsl_api.cfg"]
    return any(c and Path(c).expanduser().is_file() for c in candidates)


_configured: tuple | None = None


def pylsl():
    """Return the ``pylsl`` module (which bundles liblsl), or :class:`~hdtfusion.MissingExtraError`.

    pylsl raises ``RuntimeError`` at import when it finds no liblsl (a platform without a binary
    wheel); that becomes the same error, saying where pylsl looks for the library.
    """
    try:
        return require("pylsl", "lsl", "Lab Streaming Layer outlets and inlets")
    except (RuntimeError, OSError) as exc:
        raise MissingExtraError(
            "liblsl",
            "lsl",
            f"Lab Streaming Layer (pylsl is installed but could not load liblsl: {exc}; install liblsl, "
            "or point the PYLSL_LIB environment variable at it)",
        ) from exc


def configure(scope: str | None = None, session_id: str = "default"):
    """Set liblsl's discovery scope for this process, before its first outlet or inlet.

    liblsl reads its configuration once per process, so a second call with other values raises
    :class:`~hdtfusion.ConfigError` instead of being silently ignored.

    Parameters
    ----------
    scope : {None, "machine", "link", "site"}
        See :data:`SCOPES`.
    session_id : str
        liblsl's ``[lab] SessionID``: only outlets and inlets with the same id see each other.

    Returns
    -------
    module
        ``pylsl``.
    """
    global _configured
    lsl = pylsl()
    if scope not in SCOPES:
        raise ConfigError(f"expected one of {SCOPES[1:]} or null, got {scope!r}", key="session.lsl.scope")
    if not isinstance(session_id, str) or not session_id:
        raise ConfigError(f"expected a non-empty string, got {session_id!r}", key="session.lsl.session_id")
    wanted = (scope, session_id)
    if _configured is not None:
        if _configured != wanted:
            raise ConfigError(
                f"liblsl is already configured for scope {_configured[0]!r}, session {_configured[1]!r} in "
                "this process; it reads its configuration once",
                key="session.lsl",
            )
        return lsl
    if scope == "machine":
        lsl.set_config_content(_MACHINE_CFG.format(session_id=session_id, log=_LOG))
    elif scope is not None or session_id != "default":
        lsl.set_config_content(
            f"[multicast]\nResolveScope = {scope or 'site'}\n[lab]\nSessionID = {session_id}\n{_LOG}"
        )
    elif not _user_config_exists():
        lsl.set_config_content(_LOG)
    _configured = wanted
    return lsl


def clock_offset(lsl) -> float:
    """``time.time() - local_clock()``: add it to an LSL timestamp to get Unix seconds.

    The smallest difference over a few back-to-back readings (the pair least disturbed by a
    context switch between the two clock reads).
    """
    best, offset = float("inf"), 0.0
    for _ in range(5):
        a = lsl.local_clock()
        u = time.time()
        b = lsl.local_clock()
        if b - a < best:
            best, offset = b - a, u - (a + b) / 2
    return offset
