"""The docstring examples of every atmos_jax module run and print what they say."""

import doctest
import importlib
import pkgutil

import pytest

import atmos_jax

MODULES = sorted(m.name for m in pkgutil.iter_modules(atmos_jax.__path__))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"atmos_jax.{name}")
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in finder.find(module, module.__name__, globs=dict(vars(module))):
        runner.run(test)
    assert runner.failures == 0
