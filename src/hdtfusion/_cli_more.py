"""Commands of the ``hdtfusion`` CLI that use adapters (added by later modules)."""

from __future__ import annotations


def add_commands(sub) -> None:
    """Register the adapter commands on the CLI's sub-parser."""
