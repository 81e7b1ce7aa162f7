"""Runs the docstring examples of the library's modules."""

import doctest
import importlib
import pkgutil

import pytest

import aom_torch

MODULES = sorted(m.name for m in pkgutil.walk_packages(aom_torch.__path__, "aom_torch."))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
