"""Input errors for the fitting package.

Every reader in :mod:`fitting` raises only :class:`InputError` for bad input
(missing or corrupt files, wrong sizes, contradictory scene fields, ...). Its
message is ONE line: what is wrong, then ``fix: ...`` saying how to repair it.

Example
-------
>>> from fitting._errors import InputError
>>> str(InputError("mask m.png is 320x200 but the image is 320x240",
...                "give a mask of the image's size"))
"mask m.png is 320x200 but the image is 320x240; fix: give a mask of the image's size"
"""

from __future__ import annotations

__all__ = ["InputError"]


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class InputError(Exception):
    """Bad user input. ``str(err)`` is a single line: problem; fix: remedy.

    Parameters
    ----------
    problem : str
        What is wrong (newlines are folded into spaces).
    fix : str, optional
        How to repair it; appended as ``"; fix: <fix>"`` unless the problem
        text already contains ``"fix:"``.
    """

    def __init__(self, problem: str, fix: str | None = None):
        msg = _one_line(problem)
        if fix and "fix:" not in msg:
            msg = f"{msg}; fix: {_one_line(fix)}"
        self.problem = _one_line(problem)
        self.fix = _one_line(fix) if fix else None
        super().__init__(msg)

    def __str__(self) -> str:  # always one line
        return _one_line(self.args[0]) if self.args else ""
