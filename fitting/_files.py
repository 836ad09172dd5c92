"""Files written by fitting: ONE atomic writer, JSON without NaN, file digests.

:func:`atomic_path` yields a temporary name in the target's folder and moves it
over the target with ``os.replace`` only when the block succeeds, so a reader
never sees a half-written ``result.json`` or figure. Images (EXR/PNG) are
written by ``atmos_jax.write_exr`` / ``atmos_jax.write_png_srgb``, which are
atomic themselves. JSON has no NaN: :func:`to_jsonable` writes non-finite
numbers as ``null``.

Example:
    >>> write_json(out / "result.json", result.to_dict())     # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import pathlib
import tempfile

import atmos_jax
import numpy as np

from ._errors import InputError

__all__ = ["atomic_path", "write_json", "to_jsonable", "file_sha256", "read_text_lines", "existing_file"]


@contextlib.contextmanager
def atomic_path(path, suffix: str = ".tmp"):
    """Yield a temporary path next to ``path``; on success it replaces ``path`` (``os.replace``) with the
    permissions of a new file (``0666 & ~umask``)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield pathlib.Path(tmp)
        os.chmod(tmp, atmos_jax.new_file_mode())  # mkstemp makes 0600: results are readable like any new file
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def to_jsonable(x):
    """Plain JSON types: arrays -> lists, numpy scalars -> floats/ints, NaN/inf -> None."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, pathlib.Path):
        return str(x)
    if hasattr(x, "shape") and hasattr(x, "dtype"):  # jax arrays
        return to_jsonable(np.asarray(x))
    return x


def write_json(path, data: dict) -> pathlib.Path:
    """Write ``data`` as indented JSON atomically (:func:`atomic_path`)."""
    path = pathlib.Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(to_jsonable(data), f, indent=2, allow_nan=False)
            f.write("\n")
    return path


def file_sha256(path) -> str:
    """Hex SHA-256 of a file's bytes (InputError if unreadable)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    except OSError as e:
        raise InputError(f"cannot read {path}: {e.strerror or e}", "check the path and permissions") from None
    return h.hexdigest()


def read_text_lines(path, what: str, fix: str = "check the path") -> tuple[pathlib.Path, list]:
    """(path, lines) of a text file read as latin-1 (AERONET downloads); one-line ``InputError`` when it
    is missing (``fix``: the remedy named) or unreadable."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise InputError(f"{what} file {p} does not exist", fix)
    try:
        return p, p.read_text(encoding="latin-1").splitlines()
    except OSError as e:
        raise InputError(f"cannot read {what} file {p.name}: {e.strerror or e}", "check the path") from None


def existing_file(path, what: str, kind: str = "file") -> pathlib.Path:
    """``path`` as a ``pathlib.Path``, or the one-line ``InputError`` for a missing path or a folder.

    ``what`` names the input in the message ("image", "mask", "RAW file"); ``kind`` what it should be
    ("image file"), for the folder case.
    """
    p = pathlib.Path(path)
    if not p.exists():
        raise InputError(f"{what} {p} does not exist", "check the path (relative paths in a scene file are "
                         "relative to the scene file's folder)")
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder{'' if kind == 'file' else f', not an {kind}'}",
                         f"give the {'file' if kind == 'file' else kind} itself")
    return p
