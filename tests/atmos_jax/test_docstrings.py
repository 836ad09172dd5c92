"""The docstring examples of the forward model's core modules run and print what they say."""

import doctest
import importlib

import pytest

MODULES = ["_phase", "_coefficients", "_optical", "_geometry", "_params", "_integrate", "_constants", "_numerics"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"atmos_jax.{name}")
    failed, attempted = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert attempted > 0 or name == "_constants"
    assert failed == 0
