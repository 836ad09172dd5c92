"""Command-line input errors: the one-line usage error and the inline-or-file JSON argument loader.

Shared by the command lines (``atmos-render`` here; the fitting CLIs may use
them too). Standard library only, so a CLI's ``--help`` stays fast.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["UsageError", "load_json_argument"]


class UsageError(Exception):
    """Bad input: the message is one line, ``problem; fix: remedy``.

    Example:
        >>> str(UsageError("--width is negative", "give a positive width"))
        '--width is negative; fix: give a positive width'
    """

    def __init__(self, problem: str, fix: str | None = None):
        text = " ".join(str(problem).split())
        if fix and "fix:" not in text:
            text = f"{text}; fix: {' '.join(fix.split())}"
        super().__init__(text)


def load_json_argument(text_or_path: str, what: str):
    """The JSON value of a command-line argument: inline JSON text, or the path of a ``.json`` file.

    ``what`` names the argument in the one-line :class:`UsageError` raised for
    a missing file or invalid JSON.

    Example:
        >>> load_json_argument('{"nodes": 16}', "--model-json")
        {'nodes': 16}
    """
    path = Path(text_or_path)
    try:
        if not text_or_path.lstrip().startswith("{") and path.suffix.lower() == ".json":
            if not path.is_file():
                raise UsageError(f"{what} file {path} not found", "give an existing JSON file or inline JSON")
            return json.loads(path.read_text())
        return json.loads(text_or_path)
    except json.JSONDecodeError as err:
        raise UsageError(f"{what} is not valid JSON ({err.msg} at line {err.lineno} column {err.colno})",
                         "check the quoting, e.g. '{\"nodes\": 16}'") from None
