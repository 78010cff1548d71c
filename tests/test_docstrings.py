"""numpydoc's own validation of the public API: every public function and method of the library,
the application and the adapters documents each parameter and what it returns. Classes document
their fields under ``Attributes`` (dataclasses), which this check leaves to ruff's pydocstyle."""

import importlib
import inspect
import pkgutil

import hdtfusion.adapters
import pytest

import hdtfusion

validate = pytest.importorskip("numpydoc.validate", reason="numpydoc (a dev dependency) is not installed").validate

#: numpydoc's checks held here: a docstring at all, every parameter documented and no unknown one,
#: a Returns section for what returns a value.
CHECKS = {"GL08", "PR01", "PR02", "RT01"}


def _public_callables():
    seen = set()
    packages = [
        *pkgutil.walk_packages(hdtfusion.__path__, "hdtfusion."),
        *pkgutil.walk_packages(hdtfusion.adapters.__path__, "hdtfusion.adapters."),
    ]
    for info in packages:
        if any(p.startswith("_") for p in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name, None)
            if getattr(obj, "__module__", None) != module.__name__:
                continue  # re-exported: checked where it is defined
            if inspect.isfunction(obj):
                seen.add(f"{module.__name__}.{name}")
            elif inspect.isclass(obj):
                for attr, value in vars(obj).items():
                    fn = value.__func__ if isinstance(value, (classmethod, staticmethod)) else value
                    if not attr.startswith("_") and inspect.isfunction(fn):
                        seen.add(f"{module.__name__}.{name}.{attr}")
    return sorted(seen)


def test_every_public_function_is_numpydoc_complete():
    names = _public_callables()
    assert len(names) > 320  # (the walk found the API: the core's, the application's and the adapters')
    assert any(n.startswith("hdtfusion.adapters.") for n in names)
    problems = [
        f"{name}: {code} {message}" for name in names for code, message in validate(name)["errors"] if code in CHECKS
    ]
    assert not problems, "\n".join(problems)
