"""Test options: ``--hardware`` runs the tests that need real devices (never in CI)."""

import pytest


def pytest_addoption(parser):
    parser.addoption(
        "--hardware",
        action="store_true",
        default=False,
        help="run tests against real devices (set HDTFUSION_POLAR_ADDRESS, HDTFUSION_PLUX_ADDRESS)",
    )


def pytest_collection_modifyitems(config, items):
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs a real device: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
