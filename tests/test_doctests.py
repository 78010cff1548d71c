"""Run the examples in the public docstrings."""

import doctest
import importlib
import pkgutil

import pytest

import hdtfusion

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(hdtfusion.__path__, "hdtfusion.") if not m.name.endswith("__main__")
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
