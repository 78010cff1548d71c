"""The optional dependencies a command needs, checked before it starts any work."""

from __future__ import annotations

__all__ = ["check_extras"]


def check_extras(*, plots: bool = False, mcap: bool = False) -> None:
    """Refuse at once, naming the extra, when a command will need an optional dependency that is missing.

    Before any work: the demo simulated and aligned for a minute before it failed on matplotlib,
    and ``demo --no-plots --mcap`` wrote its report folder before it failed on zstandard.

    Parameters
    ----------
    plots : bool
        The command draws figures (matplotlib, the ``plots`` extra).
    mcap : bool
        The command writes an MCAP recording (zstandard, the ``mcap`` extra).
    """
    from ..errors import require

    if plots:
        require("matplotlib", "plots", "the figures (or pass --no-plots)")
    if mcap:
        require("zstandard", "mcap", "writing MCAP recordings")
