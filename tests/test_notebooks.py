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
