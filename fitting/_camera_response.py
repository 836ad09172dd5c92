"""Read a camera's measured spectral response (QE curves) from CSV files into an ``atmos_jax.CameraResponse``.

Two layouts (``docs/scene-format.md``, ``color.response``):

* one file with a header ``wavelength_nm,red,green,blue`` (columns in any order, names
  case-insensitive), one row per wavelength;
* one file per channel, ``{"red": "r.csv", "green": "g.csv", "blue": "b.csv"}``, each two
  columns ``wavelength_nm,<response>`` with or without a header line (the Technion camera's
  digitised datasheet curves are ``wavelength_nm, QE_percent`` without one).

Wavelengths in nm, strictly increasing; responses finite and non-negative, any scale (QE in
percent or as a fraction: the model normalises by the green channel). Lines starting with
``#`` and blank lines are skipped. Every problem is one :class:`InputError` line.

>>> resp, files = read_camera_response({"red": "r.csv", "green": "g.csv", "blue": "b.csv"})  # doctest: +SKIP
"""

from __future__ import annotations

import pathlib

from ._errors import InputError
from ._files import file_sha256

__all__ = ["read_camera_response", "RESPONSE_COLUMNS"]

#: the columns of a one-file response CSV (besides ``wavelength_nm``)
RESPONSE_COLUMNS = ("red", "green", "blue")
_FIX_ONE = "give a CSV with the header wavelength_nm,red,green,blue and one row per wavelength (nm)"
_FIX_CHANNEL = "give two columns, wavelength_nm,response (a header line is optional)"


def _rows(path: pathlib.Path, what: str) -> list[list[str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist", "check the path (relative to the scene file's folder)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read {what} {path}: {e}", "give a readable text CSV file") from None
    rows = [[c.strip() for c in ln.split(",")] for ln in text.splitlines()
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{what} {path.name} is empty", _FIX_ONE)
    return rows


def _numbers(rows, path: pathlib.Path, what: str, first_line: int, fix: str) -> list[list[float]]:
    out = []
    for i, row in enumerate(rows):
        try:
            out.append([float(c) for c in row])
        except ValueError:
            raise InputError(f"{what} {path.name}: data row {first_line + i} holds a non-number "
                             f"({','.join(row)[:60]!r})", fix) from None
    return out


def _response(name, wavelengths, values, sources):
    import atmos_jax

    try:
        return atmos_jax.CameraResponse(name, wavelengths, values, sources=sources)
    except ValueError as e:
        raise InputError(f"camera response {name}: {e}",
                         "give each channel's wavelengths (nm) strictly increasing and its response finite "
                         "and >= 0 (not all zero)") from None


def _one_file(path: pathlib.Path):
    rows = _rows(path, "camera response CSV")
    header = [c.lower() for c in rows[0]]
    need = ("wavelength_nm",) + RESPONSE_COLUMNS
    missing = [c for c in need if c not in header]
    if missing or len(set(header)) != len(header):
        got = ",".join(rows[0])[:80]
        raise InputError(f"camera response CSV {path.name} has the columns {got!r}, "
                         f"{'lacking ' + ', '.join(missing) if missing else 'with a repeated name'}", _FIX_ONE)
    bad = [i + 2 for i, r in enumerate(rows[1:]) if len(r) != len(header)]
    if bad:
        raise InputError(f"camera response CSV {path.name}: row {bad[0]} has a different number of cells "
                         f"than the header ({len(header)})", _FIX_ONE)
    data = _numbers(rows[1:], path, "camera response CSV", 2, _FIX_ONE)
    if len(data) < 2:
        raise InputError(f"camera response CSV {path.name} has {len(data)} data row(s)", "give at least 2 wavelengths")
    wl = tuple(r[header.index("wavelength_nm")] for r in data)
    values = [tuple(r[header.index(c)] for r in data) for c in RESPONSE_COLUMNS]
    return _response(path.stem, (wl,) * 3, values, (str(path),))


def _channel_file(path: pathlib.Path, channel: str):
    what = f"{channel} response CSV"
    rows = _rows(path, what)
    first = 1
    try:
        [float(c) for c in rows[0]]
    except ValueError:  # a header line
        rows, first = rows[1:], 2
    bad = [i + first for i, r in enumerate(rows) if len(r) != 2]
    if bad:
        raise InputError(f"{what} {path.name}: row {bad[0]} has {len(rows[bad[0] - first])} cells, not 2", _FIX_CHANNEL)
    data = _numbers(rows, path, what, first, _FIX_CHANNEL)
    if len(data) < 2:
        raise InputError(f"{what} {path.name} has {len(data)} data row(s)", "give at least 2 wavelengths")
    return tuple(r[0] for r in data), tuple(r[1] for r in data)


def read_camera_response(source):
    """A ``CameraResponse`` and ``{file: sha256}`` from a one-file CSV path or a per-channel dict of paths.

    Args:
        source: a path (``wavelength_nm,red,green,blue``) or ``{"red": path, "green": path, "blue": path}``
            (two columns each, ``wavelength_nm,response``). Wavelengths in nm.

    Returns:
        ``(atmos_jax.CameraResponse, {path: sha256})``; the response's name is the file's stem (one file)
        or the three stems joined by ``+``.

    Raises:
        InputError: a missing or unreadable file, wrong columns, a non-number, non-increasing wavelengths,
            a negative or all-zero response.
    """
    if isinstance(source, dict):
        missing = [c for c in RESPONSE_COLUMNS if c not in source]
        extra = sorted(set(source) - set(RESPONSE_COLUMNS))
        if missing or extra:
            raise InputError(f"the per-channel camera response names {', '.join(sorted(source)) or 'nothing'}"
                             f"{', lacking ' + ', '.join(missing) if missing else ''}"
                             f"{', with the unknown ' + ', '.join(extra) if extra else ''}",
                             'give {"red": "r.csv", "green": "g.csv", "blue": "b.csv"}')
        paths = [pathlib.Path(source[c]) for c in RESPONSE_COLUMNS]
        curves = [_channel_file(p, c) for p, c in zip(paths, RESPONSE_COLUMNS)]
        resp = _response("+".join(p.stem for p in paths), [c[0] for c in curves], [c[1] for c in curves],
                         tuple(str(p) for p in paths))
    else:
        paths = [pathlib.Path(source)]
        resp = _one_file(paths[0])
    return resp, {str(p): file_sha256(p) for p in paths}
