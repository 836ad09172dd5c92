"""The docstring examples of every fitting module (and fitting.cli's) run and print what they say.

Examples that need files or a fit are marked ``+SKIP`` in the source; the rest run here.
"""

import doctest
import importlib
import pkgutil

import pytest

import fitting
import fitting.cli

MODULES = sorted(["fitting"] + [f"fitting.{m.name}" for m in pkgutil.iter_modules(fitting.__path__)]
                 + [f"fitting.cli.{m.name}" for m in pkgutil.iter_modules(fitting.cli.__path__)
                    if m.name != "__main__"])  # importing __main__ would run the CLI


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in finder.find(module, module.__name__, globs=dict(vars(module))):
        runner.run(test)
    assert runner.failures == 0
