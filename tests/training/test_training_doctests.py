"""Docstring examples of training/ and export/ (not installed, so not in tests/test_doctests.py)."""

import doctest
import importlib

import pytest

MODULES = ["training.prox", "training.metrics", "training.attribute_data", "training.attribute_model",
           "training.attributes", "training.sim_attributes", "export.attributes_onnx"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
