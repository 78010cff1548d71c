"""The notebooks in examples/ are kept without outputs (nbmake runs them as tests: see pyproject)."""

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.ipynb"))


def test_there_are_notebooks():
    assert {p.name for p in NOTEBOOKS} >= {"drift_analysis.ipynb", "wellbeing_overview.ipynb"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_outputs_are_stripped(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code, "a notebook with no code"
    assert all(c.get("outputs") == [] and c.get("execution_count") is None for c in code), (
        f"{path.name} holds outputs: strip them (jupyter nbconvert --clear-output --inplace {path.name})"
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebooks_use_the_public_api_only(path):
    """What a notebook needs is public: the library, ``hdtfusion.app``'s whole-recording functions,
    the simulator and the adapters; never an application module's internals."""
    import re

    nb = json.loads(path.read_text())
    code = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    modules = re.findall(r"^\s*from (hdtfusion[\w.]*) import", code, flags=re.M)
    modules += re.findall(r"^\s*import (hdtfusion[\w.]*)", code, flags=re.M)
    allowed = ("hdtfusion", "hdtfusion.app", "hdtfusion.app.sim", "hdtfusion.app.sim.record")
    bad = [m for m in modules if m not in allowed and not m.startswith(("hdtfusion.adapters", "hdtfusion.physio"))]
    assert not bad, f"{path.name} imports application internals: {bad}"


def test_the_whole_recording_functions_are_public():
    import hdtfusion.app as app

    for name in app.__all__:
        assert callable(getattr(app, name)) and getattr(app, name).__doc__
    with pytest.raises(AttributeError):
        app.no_such_function  # noqa: B018
