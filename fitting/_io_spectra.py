"""Sky-radiance and direct-beam spectra in CSV (long format, docs/scene-format.md).

Sky spectra: ``wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance[,sigma]``,
one row per direction and wavelength; a header row is required (columns in
any order; extra columns are ignored and listed). Direct beam:
``wavelength_nm,direct_normal[,sigma]``. Lines starting with ``#`` and
blank lines are skipped. Units of ``radiance`` come from the scene file
(``radiance_units``). All problems raise a one-line InputError naming the row
(1-based file line) and column.

Example
-------
>>> s = read_sky_spectra_csv("sky.csv")      # doctest: +SKIP
>>> s.radiance.shape, s.n_dropped_nan        # doctest: +SKIP
((480,), 0)
"""

from __future__ import annotations

import csv
import math
import pathlib
from dataclasses import dataclass, field

import numpy as np

from ._errors import InputError
from ._files import atomic_path, file_sha256

__all__ = ["SkySpectra", "DirectBeam", "read_sky_spectra_csv", "write_sky_spectra_csv",
           "read_direct_beam_csv", "write_direct_beam_csv", "read_toa_spectrum_csv"]

SKY_COLUMNS = ("wavelength_nm", "view_zenith_deg", "view_azimuth_deg", "radiance")
BEAM_COLUMNS = ("wavelength_nm", "direct_normal")


@dataclass
class SkySpectra:
    """Sky radiance samples (1-D arrays of equal length N, float64).

    wavelength_nm : nm; view_zenith_deg : deg from straight up, [0, 180];
    view_azimuth_deg : deg clockwise from north, in [0, 360); radiance : in the
    scene's ``radiance_units``; sigma : 1-sigma uncertainty, same units, or None.
    n_dropped_nan : rows dropped because radiance was NaN/empty.
    """

    wavelength_nm: np.ndarray
    view_zenith_deg: np.ndarray
    view_azimuth_deg: np.ndarray
    radiance: np.ndarray
    sigma: np.ndarray | None = None
    n_dropped_nan: int = 0
    ignored_columns: list = field(default_factory=list)
    path: pathlib.Path | None = None
    sha256: str | None = None

    def __post_init__(self):
        for k in ("wavelength_nm", "view_zenith_deg", "view_azimuth_deg", "radiance"):
            setattr(self, k, np.asarray(getattr(self, k), dtype=np.float64).reshape(-1))
        if self.sigma is not None:
            self.sigma = np.asarray(self.sigma, dtype=np.float64).reshape(-1)
        n = {len(self.wavelength_nm), len(self.view_zenith_deg), len(self.view_azimuth_deg),
             len(self.radiance)} | ({len(self.sigma)} if self.sigma is not None else set())
        if len(n) != 1:
            raise InputError("sky spectra arrays have different lengths", "give one value per sample in each")

    @property
    def wavelengths(self) -> np.ndarray:
        """Sorted distinct wavelengths (nm)."""
        return np.unique(self.wavelength_nm)

    def __len__(self) -> int:
        return len(self.radiance)


@dataclass
class DirectBeam:
    """Direct-normal spectra: wavelength_nm (nm), direct_normal (scene units, or
    transmittance), sigma (same units) or None."""

    wavelength_nm: np.ndarray
    direct_normal: np.ndarray
    sigma: np.ndarray | None = None
    n_dropped_nan: int = 0
    path: pathlib.Path | None = None
    sha256: str | None = None


def _rows(path, what: str):
    p = pathlib.Path(path)
    if not p.is_file():
        raise InputError(f"{what} file {p} does not exist" if not p.exists() else f"{what} {p} is not a file",
                         "check the path")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read {what} file {p.name}: {e}", "give a UTF-8 CSV text file") from None
    rows = []
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
            continue
        rows.append((lineno, cells))
    if not rows:
        raise InputError(f"{what} file {p.name} is empty", "write a header row and data rows")
    return p, rows


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _table(path, what: str, required: tuple, optional: tuple, nan_ok: str):
    p, rows = _rows(path, what)
    lineno, header = rows[0]
    example = ",".join(required) + "".join(f"[,{o}]" for o in optional)
    if all(_is_number(c) for c in header if c):
        raise InputError(f"{what} file {p.name} has no header row (line {lineno} is numbers)",
                         f"add the header line {example}")
    names = [h.lower() for h in header]
    dup = sorted({n for n in names if names.count(n) > 1 and n})
    if dup:
        raise InputError(f"{what} file {p.name}: column {dup[0]!r} appears twice in the header",
                         "keep one column of each name")
    missing = [c for c in required if c not in names]
    if missing:
        raise InputError(f"{what} file {p.name} lacks the column {missing[0]!r} (header: {','.join(header)})",
                         f"use the header {example}")
    cols = [c for c in required + optional if c in names]
    idx = {c: names.index(c) for c in cols}
    ignored = [h for h in header if h.lower() not in cols]
    data = {c: [] for c in cols}
    lines = []
    for lineno, cells in rows[1:]:
        if len(cells) < len(header):
            raise InputError(f"{what} file {p.name} line {lineno} has {len(cells)} cells but the header has "
                             f"{len(header)}", "give one value per column on every row")
        for c in cols:
            s = cells[idx[c]]
            if s == "" and c == nan_ok:
                v = math.nan
            else:
                try:
                    v = float(s)
                except ValueError:
                    raise InputError(f"{what} file {p.name} line {lineno}, column {c}: {s!r} is not a number",
                                     "write a plain decimal number (use NaN for a missing radiance)") from None
            if c != nan_ok and math.isnan(v):
                raise InputError(f"{what} file {p.name} line {lineno}, column {c} is NaN",
                                 f"only {nan_ok} may be missing (NaN rows are dropped); remove the row")
            if math.isinf(v):
                raise InputError(f"{what} file {p.name} line {lineno}, column {c} is infinite",
                                 "give a finite value or remove the row")
            data[c].append(v)
        lines.append(lineno)
    if not lines:
        raise InputError(f"{what} file {p.name} has a header but no data rows", "add data rows")
    arrs = {c: np.asarray(v, dtype=np.float64) for c, v in data.items()}
    lines = np.asarray(lines)
    wl = arrs["wavelength_nm"]
    bad = np.flatnonzero(wl <= 0)
    if bad.size:
        raise InputError(f"{what} file {p.name} line {lines[bad[0]]}: wavelength {wl[bad[0]]:g} nm is not positive",
                         "give wavelengths in nm")
    if wl.max() < 20.0:
        raise InputError(f"{what} file {p.name}: wavelengths run {wl.min():g}..{wl.max():g}, which look like "
                         "micrometres", "give wavelength_nm in nanometres (multiply by 1000)")
    if "sigma" in arrs:
        s = arrs["sigma"]
        bad = np.flatnonzero(~(s > 0))
        if bad.size:
            raise InputError(f"{what} file {p.name} line {lines[bad[0]]}: sigma {s[bad[0]]:g} is not positive",
                             "give a positive 1-sigma uncertainty (or drop the sigma column)")
    keep = ~np.isnan(arrs[nan_ok])
    n_drop = int((~keep).sum())
    if not keep.any():
        raise InputError(f"{what} file {p.name}: every {nan_ok} value is NaN", f"give measured {nan_ok} values")
    arrs = {c: v[keep] for c, v in arrs.items()}
    return p, arrs, n_drop, ignored, lines[keep]


def read_sky_spectra_csv(path) -> SkySpectra:
    """Read sky radiance spectra (long CSV).

    Rows with NaN (or empty) radiance are dropped and counted in
    ``n_dropped_nan``; a non-numeric cell, a non-positive sigma, a view
    zenith outside [0, 180] or a non-positive wavelength raise InputError.
    Azimuths are wrapped into [0, 360).
    """
    p, a, n_drop, ignored, lines = _table(path, "sky spectra", SKY_COLUMNS, ("sigma",), "radiance")
    vz = a["view_zenith_deg"]
    bad = np.flatnonzero((vz < 0) | (vz > 180))
    if bad.size:
        raise InputError(f"sky spectra file {p.name} line {lines[bad[0]]}: view_zenith_deg {vz[bad[0]]:g} is "
                         "outside [0, 180]", "give degrees from straight up (elevation e -> zenith 90 - e)")
    return SkySpectra(wavelength_nm=a["wavelength_nm"], view_zenith_deg=vz,
                      view_azimuth_deg=np.mod(a["view_azimuth_deg"], 360.0), radiance=a["radiance"],
                      sigma=a.get("sigma"), n_dropped_nan=n_drop, ignored_columns=ignored, path=p,
                      sha256=file_sha256(p))


def _fmt(x: float) -> str:
    return repr(float(x))


def _write_columns(path, names: list, arrays: list, sigma=None) -> pathlib.Path:
    """Write equal-length columns (plus an optional ``sigma`` column) as CSV with exact floats."""
    p = pathlib.Path(path)
    if sigma is not None:
        names, arrays = names + ["sigma"], arrays + [sigma]
    try:
        with atomic_path(p, ".csv") as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
            f.write(",".join(names) + "\n")
            for row in zip(*(np.asarray(a) for a in arrays)):
                f.write(",".join(_fmt(v) for v in row) + "\n")
    except OSError as e:
        raise InputError(f"cannot write {p}: {e.strerror or e}", "check the folder exists and is writable") from None
    return p


def write_sky_spectra_csv(path, spectra: SkySpectra) -> pathlib.Path:
    """Write ``spectra`` in the long CSV format (exact float round trip).

    >>> write_sky_spectra_csv("out.csv", SkySpectra([440.0], [30.0], [0.0], [0.0731]))  # doctest: +SKIP
    """
    arrays = [spectra.wavelength_nm, spectra.view_zenith_deg, spectra.view_azimuth_deg, spectra.radiance]
    return _write_columns(path, list(SKY_COLUMNS), arrays, spectra.sigma)


def read_direct_beam_csv(path) -> DirectBeam:
    """Read ``wavelength_nm,direct_normal[,sigma]`` (NaN direct_normal rows dropped)."""
    p, a, n_drop, _, _ = _table(path, "direct-beam", BEAM_COLUMNS, ("sigma",), "direct_normal")
    return DirectBeam(wavelength_nm=a["wavelength_nm"], direct_normal=a["direct_normal"], sigma=a.get("sigma"),
                      n_dropped_nan=n_drop, path=p, sha256=file_sha256(p))


def write_direct_beam_csv(path, beam: DirectBeam) -> pathlib.Path:
    """Write a :class:`DirectBeam` as CSV."""
    return _write_columns(path, list(BEAM_COLUMNS), [beam.wavelength_nm, beam.direct_normal], beam.sigma)


def read_toa_spectrum_csv(path, wavelength_nm=None) -> tuple[np.ndarray, np.ndarray]:
    """Read an extraterrestrial-spectrum CSV: header ``wavelength_nm,<name>``
    (the second column, any name, e.g. ``irradiance``). With ``wavelength_nm``
    given, check that the file covers exactly those wavelengths (to 0.01 nm)
    and return values in that order. Returns (wavelength_nm, irradiance)."""
    p, rows = _rows(path, "TOA spectrum")
    hdr = [h.lower() for h in rows[0][1]]
    if "wavelength_nm" not in hdr or len(hdr) < 2:
        raise InputError(f"TOA spectrum file {p.name} needs a header wavelength_nm,<irradiance column>",
                         "add the header line wavelength_nm,irradiance")
    other = [h for h in hdr if h != "wavelength_nm"][0]
    p, a, _, _, _ = _table(p, "TOA spectrum", ("wavelength_nm", other), (), other)
    wl, val = a["wavelength_nm"], a[other]
    if wavelength_nm is None:
        return wl, val
    want = np.asarray(wavelength_nm, dtype=np.float64)
    out = np.empty_like(want)
    for i, w in enumerate(want):
        j = np.flatnonzero(np.abs(wl - w) < 0.01)
        if not j.size:
            raise InputError(f"TOA spectrum file {p.name} has no value at {w:g} nm",
                             "give the extraterrestrial spectrum on the same wavelengths as the data")
        out[i] = val[j[0]]
    return want, out
