"""The documentation site builds with no warning: the guide pages, the API reference of every
public module (mkdocstrings, numpy docstrings) and the executed notebooks (mkdocs-jupyter)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    import shutil

    pytest.importorskip("mkdocs", reason="mkdocs is a dev dependency")
    # mkdocs-jupyter keeps executed notebooks here, keyed by the notebook's text alone: a cache would
    # show the results of older code, so the notebooks run afresh
    shutil.rmtree(ROOT / ".cache" / "mkdocs-jupyter", ignore_errors=True)
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path)],
        capture_output=True,
        text=True,
        env=dict(os.environ, NO_MKDOCS_2_WARNING="1"),
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-4000:]
    physio = (tmp_path / "api" / "physio" / "index.html").read_text()
    for name in ("r_peaks", "clean_rr", "hrv_time", "hrv_frequency", "scr_peaks", "HrvWindow", "EdaWindow"):
        assert name in physio, name
    assert "read_xdf" in (tmp_path / "api" / "adapters" / "index.html").read_text()
    # the site reads offline: formulas as MathML drawn by the browser, no fonts or MathJax fetched
    assert (tmp_path / "method" / "index.html").read_text().count("<math") > 20
    for page in tmp_path.rglob("*.html"):
        text = page.read_text()
        fetched = [u for u in ("fonts.googleapis", "fonts.gstatic", "unpkg.com/mathjax", "MathJax.js") if u in text]
        assert not fetched, (page, fetched, [text[max(0, text.find(u) - 200) : text.find(u) + 60] for u in fetched])
        assert 'class="arithmatex"' not in text, page
    notebook = (tmp_path / "notebooks" / "drift_analysis" / "index.html").read_text()
    assert "DriftEstimate(" in notebook and "<img" in notebook  # executed: its outputs and figures
