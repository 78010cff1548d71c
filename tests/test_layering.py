"""The core must not import adapters or optional dependencies; the package must install both ways."""

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OPTIONAL = [
    "matplotlib",
    "mcap",
    "zstandard",
    "bleak",
    "pylsl",
    "rosbags",
    "plux",
    "pandas",
    "pyxdf",
    "distributed",
    "dask",
    "pyarrow",
    "neurokit2",
    "sklearn",
    "scipy.signal",  # 0.6 s to load: the physio functions import it when called
    "hdtfusion.adapters",
]


def test_import_loads_no_optional_dependency():
    code = (
        "import sys, hdtfusion, hdtfusion.app.cli\n"
        f"bad = [m for m in {OPTIONAL!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_import_loads_the_library_only():
    """No asyncio, no simulator, no report, no CLI, no matplotlib until asked for; no ``hf.live``: the
    live runtime is ``hdtfusion.app.live`` (a name the core loaded by string, which the import tests
    could not see)."""
    code = (
        "import sys, hdtfusion\n"
        "bad = [m for m in sys.modules if m == 'asyncio' or m.startswith(('hdtfusion.app', 'matplotlib'))]\n"
        "print(','.join(bad))\n"
        "print(hasattr(hdtfusion, 'live'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["", "False"]


def test_the_library_never_imports_the_application():
    for path in (ROOT / "src" / "hdtfusion").glob("*.py"):
        if path.name == "__main__.py":  # `python -m hdtfusion` is the command line
            continue
        imports = re.findall(r"^\s*(?:from|import)\s+(\S+)", path.read_text(), flags=re.M)
        assert not [m for m in imports if m.startswith((".app", "hdtfusion.app"))], path


def test_core_sources_never_import_adapters():
    """Only the application (the top layer) may reach the adapters, and only inside the functions
    that need them (so importing it loads none)."""
    import ast

    for path in (ROOT / "src" / "hdtfusion").rglob("*.py"):
        text = path.read_text()
        if "app" not in path.relative_to(ROOT / "src" / "hdtfusion").parts:
            assert "from hdtfusion.adapters" not in text and "import hdtfusion.adapters" not in text, path
            assert "from ..adapters" not in text, path
            continue
        for node in ast.parse(text).body:  # module level: no adapter import
            if isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith("hdtfusion.adapters"), path


def test_adapters_import_from_the_installed_package():
    import hdtfusion.adapters as adapters

    assert Path(adapters.__file__).resolve().parent == ROOT / "adapters"


@pytest.mark.slow_build
def test_wheel_contains_the_adapters_under_hdtfusion(tmp_path):
    """Build a wheel (no network: the build backend is already installed) and import from it."""
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    wheel = next(tmp_path.glob("hdtfusion-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "hdtfusion/adapters/__init__.py" in names
    assert "hdtfusion/py.typed" in names
    # every package of the tree is in the wheel (the list in pyproject.toml is explicit)
    packages = [p.parent.relative_to(ROOT / "src").as_posix() for p in (ROOT / "src").rglob("__init__.py")]
    packages += [
        "hdtfusion/adapters/" + p.parent.relative_to(ROOT / "adapters").as_posix()
        for p in (ROOT / "adapters").rglob("__init__.py")
    ]
    missing = [p for p in packages if f"{p.rstrip('/.')}/__init__.py".replace("/./", "/") not in names]
    assert not missing, f"packages missing from the wheel: {missing}"
    assert not any(n.startswith("adapters/") for n in names)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = "import hdtfusion.adapters, hdtfusion; print(hdtfusion.adapters.__file__); print(hdtfusion.__file__)"
    res = subprocess.run(
        [sys.executable, "-I", "-c", f"import sys; sys.path.insert(0, {str(site)!r}); {code}"],
        capture_output=True,
        text=True,
        check=True,
    )
    adapters_file, core_file = res.stdout.split()
    assert adapters_file.startswith(str(site)) and core_file.startswith(str(site))


def test_no_module_imports_another_modules_private_names():
    """Each piece is used through its public names (a module's own privates stay inside it)."""
    import ast

    offenders = []
    for path in [*(ROOT / "src" / "hdtfusion").rglob("*.py"), *(ROOT / "adapters").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                offenders += [
                    f"{path.name}: {a.name}"
                    for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")
                ]
    assert offenders == []


def test_adapters_use_no_private_name_of_the_core():
    import ast

    for path in (ROOT / "adapters").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                base = node.value
                # hf.Transform._x, hdtfusion.x._y, Skeleton._z: a private name of the core
                if isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name) and base.value.id == "hf":
                    raise AssertionError(f"{path.name}:{node.lineno}: hf.{base.attr}.{node.attr}")
                if isinstance(base, ast.Name) and base.id in ("hf", "hdtfusion"):
                    raise AssertionError(f"{path.name}:{node.lineno}: {base.id}.{node.attr}")


def test_the_adapters_use_only_public_names_of_the_core():
    """adapters/_files.py and mcap_io/series.py imported hdtfusion._validation; what they need is now
    hdtfusion.checks. No adapter imports a private module of the core."""
    private = re.compile(r"^\s*(?:from|import)\s+hdtfusion(?:\.[a-z0-9]+)*\._", flags=re.M)
    found = [str(p.relative_to(ROOT)) for p in (ROOT / "adapters").rglob("*.py") if private.search(p.read_text())]
    assert found == []


def test_no_joint_id_range_is_written_outside_the_joint_systems():
    """``np.arange(1, 24)`` stood in eight places; a system's ids come from ``joints.joint_ids``."""
    written = re.compile(r"\b(?:np\.arange|range)\((?:1, 24|0, 32|32)\)")
    found = [
        f"{p.relative_to(ROOT)}:{k}"
        for top in ("src", "adapters")
        for p in (ROOT / top).rglob("*.py")
        if p.name != "joints.py"
        for k, line in enumerate(p.read_text().splitlines(), 1)
        if written.search(line) and ">>>" not in line
    ]
    assert found == []
