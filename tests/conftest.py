"""Test options: ``--hardware`` runs the tests that need real devices (never in CI); ``--slow``
keeps the long sweeps and builds (marked ``slow``), which a plain ``python -m pytest`` leaves out
(deselected, and counted as such in its last line). ``.ci/run`` runs both: the plain suite, then
``python -m pytest --slow -m slow``."""

import pytest
from hypothesis import settings

# No deadline: a property test checks values, never how long an example took (a busy machine, or the
# first example's imports, would fail it).
settings.register_profile("hdtfusion", deadline=None)
settings.load_profile("hdtfusion")


def pytest_addoption(parser):
    parser.addoption(
        "--hardware",
        action="store_true",
        default=False,
        help="run tests against real devices (set HDTFUSION_POLAR_ADDRESS, HDTFUSION_PLUX_ADDRESS)",
    )
    parser.addoption(
        "--slow",
        action="store_true",
        default=False,
        help="also run the long sweeps and builds marked slow (the docs site, the crash sweep, ...)",
    )


def pytest_collection_modifyitems(config, items):
    for item in items:
        if str(item.fspath).endswith(".ipynb"):  # the notebooks: the docs site executes them as well
            item.add_marker(pytest.mark.slow)
    if not config.getoption("--slow"):
        slow = [item for item in items if "slow" in item.keywords]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if "slow" not in item.keywords]
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs a real device: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def lsl():
    """pylsl, confined to this machine: discovery goes to 127.0.0.1 only, and a session id of this
    test run keeps other runs' streams apart. ``lsl.options`` holds the sink/source options."""
    import os

    pylsl = pytest.importorskip("pylsl", reason="the [lsl] extra is not installed")
    from hdtfusion.adapters.lsl import configure

    options = {"scope": "machine", "session_id": f"hdtfusion-tests-{os.getpid()}"}
    configure(**options)
    pylsl.options = options
    return pylsl
