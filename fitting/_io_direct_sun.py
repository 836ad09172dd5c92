"""AERONET direct-sun aerosol optical depths (``.lev10``, ``.lev15``, ``.lev20``, ``.aot``), Version 2 and 3.

The sun photometer measures the extinction optical depth of the aerosol column above it, every
~15 min and right before each almucantar. Joined to the sky radiances of a sequence
(:func:`fitting._observation.with_direct_aod`) it fixes the extinction, so that the sky's
brightness (scattering = ssa x extinction) separates the single-scattering albedo: AERONET's
own inversion does the same (Dubovik & King 2000).

Formats (columns are read BY NAME, daily or monthly files alike):

* Version 2: a few header lines (one holds ``Location=..,long=..,lat=..,elev=..``), then the
  column header ``Date(dd-mm-yy),Time(hh:mm:ss),Julian_Day,AOT_1640,...,AOT_440,...``; dates in the
  rows read ``dd:mm:yyyy``; ``N/A`` marks a missing value.
* Version 3: ``AERONET Version 3;`` and the site name in the first lines, then
  ``Date(dd:mm:yyyy),Time(hh:mm:ss),Day_of_Year,...,AOD_1640nm,...,AOD_440nm,...,
  Site_Latitude(Degrees),Site_Longitude(Degrees),Site_Elevation(m),...``; ``-999`` marks a missing value.

Example:
    >>> ds = read_direct_sun("170901_170930_Technion_Haifa_IL.lev15")       # doctest: +SKIP
    >>> m = ds.nearest("2017-09-05T05:46:19Z", tolerance_s=600)            # doctest: +SKIP
    >>> round(m.aod[440], 3), m.offset_s                                   # doctest: +SKIP
    (0.288, -77.0)
"""

from __future__ import annotations

import pathlib
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np

from ._errors import InputError
from ._files import read_text_lines
from ._solar_position import parse_time_utc

__all__ = ["DirectSunAOD", "DirectSunMatch", "read_direct_sun", "find_direct_sun", "DIRECT_SUN_SUFFIXES",
           "DIRECT_SUN_MATCH_S"]

#: file suffixes of AERONET direct-sun AOD downloads
DIRECT_SUN_SUFFIXES = (".lev10", ".lev15", ".lev20", ".aot")
#: default largest time between a sky sequence's start and its direct-sun measurement (s): AERONET
#: measures the sun right before each almucantar and every ~15 min otherwise
DIRECT_SUN_MATCH_S = 600.0
_COLUMN = re.compile(r"(?:AOT_(\d+)|AOD_(\d+)nm)$")
_MISSING = ("n/a", "-999", "-999.0", "-999.", "-999.000000", "")


@dataclass(frozen=True)
class DirectSunMatch:
    """One direct-sun measurement matched to a time: ``time`` (UTC), ``offset_s`` (measurement minus
    the asked time, s), ``aod`` {nominal nm: AOD} (finite values only), ``source`` (file name, level)."""

    time: datetime
    offset_s: float
    aod: dict
    source: str


@dataclass
class DirectSunAOD:
    """Direct-sun AODs of one site: ``times`` (T,) UTC datetimes, ``wavelengths_nm`` (K,) nominal
    channels, ``aod`` (T, K) (NaN where missing), ``site_name``, ``latitude_deg``, ``longitude_deg``,
    ``elevation_m`` (NaN when the file gives none), ``level`` (e.g. ``"Level 1.5"``), ``version``
    (2 or 3), ``paths`` (files read)."""

    times: list
    wavelengths_nm: tuple
    aod: np.ndarray
    site_name: str = "?"
    latitude_deg: float = float("nan")
    longitude_deg: float = float("nan")
    elevation_m: float = float("nan")
    level: str = "?"
    version: int = 2
    paths: list = field(default_factory=list)

    def nearest(self, time, tolerance_s: float = DIRECT_SUN_MATCH_S) -> DirectSunMatch | None:
        """The measurement nearest ``time`` (datetime or ISO-8601) with a finite AOD, within
        ``tolerance_s`` seconds, or None."""
        t = parse_time_utc(time)
        if not self.times:
            return None
        dt = np.array([(x - t).total_seconds() for x in self.times])
        usable = np.isfinite(self.aod).any(axis=1) & (np.abs(dt) <= tolerance_s)
        if not usable.any():
            return None
        i = int(np.flatnonzero(usable)[np.argmin(np.abs(dt[usable]))])
        row = self.aod[i]
        aod = {int(w): float(a) for w, a in zip(self.wavelengths_nm, row) if np.isfinite(a)}
        names = ", ".join(pathlib.Path(p).name for p in self.paths) or "?"
        return DirectSunMatch(self.times[i], float(dt[i]), aod, f"{names} ({self.level}, V{self.version})")


def _float(cell: str) -> float:
    c = cell.strip()
    if c.lower() in _MISSING:
        return float("nan")
    try:
        v = float(c)
    except ValueError:
        return float("nan")
    return float("nan") if v <= -998.0 else v


def read_direct_sun(path) -> DirectSunAOD:
    """Read an AERONET direct-sun AOD file (V2 ``AOT_440`` or V3 ``AOD_440nm`` columns, by name).

    Rows with a bad date or time, or too few cells (a truncated file), are skipped; at least one
    good row is required.

    Raises:
        InputError: missing file, no ``Date(`` column header, no AOD column, no data row.
    """
    p, lines = read_text_lines(path, "direct-sun", "check the path (--direct FILE)")
    head_i = next((i for i, ln in enumerate(lines[:20]) if ln.strip().lower().startswith("date(")), None)
    if head_i is None:
        raise InputError(f"direct-sun file {p.name} has no column header (a line starting 'Date(')",
                         "give an unmodified AERONET direct-sun download (.lev15, .lev20, .aot)")
    head = [h.strip() for h in lines[head_i].split(",")]
    cols = [(i, int(m.group(1) or m.group(2))) for i, h in enumerate(head) for m in [_COLUMN.match(h)] if m]
    if not cols:
        raise InputError(f"direct-sun file {p.name} has no AOD column (AOT_440 or AOD_440nm)",
                         "give an AERONET direct-sun AOD file, not an inversion or sky file")
    preamble = lines[:head_i]
    version = 3 if any("version 3" in ln.lower() for ln in preamble) else 2
    kv = dict(re.findall(r"(\w+)=([^,]*)", " ,".join(preamble)))
    level = next((m.group(0) for ln in preamble for m in [re.search(r"Level \d(?:\.\d)?", ln)] if m), "?")
    site = kv.get("Location", "?")
    lat, lon, elev = (_float(kv.get(k, "nan")) for k in ("lat", "long", "elev"))
    by_name = {h.lower(): i for i, h in enumerate(head)}
    site_col = by_name.get("aeronet_site_name")
    lat_col, lon_col = by_name.get("site_latitude(degrees)"), by_name.get("site_longitude(degrees)")
    elev_col = by_name.get("site_elevation(m)")
    if version == 3 and site == "?" and len(preamble) > 1:
        site = preamble[1].strip().strip(",") or "?"
    times, rows = [], []
    for ln in lines[head_i + 1:]:
        cells = ln.split(",")
        if len(cells) <= max(i for i, _ in cols):
            continue
        try:
            t = datetime.strptime(f"{cells[0].strip()} {cells[1].strip()}", "%d:%m:%Y %H:%M:%S")
        except ValueError:
            continue
        times.append(t.replace(tzinfo=timezone.utc))
        rows.append([_float(cells[i]) for i, _ in cols])
        if elev_col is not None and elev_col < len(cells) and not np.isfinite(elev):
            elev = _float(cells[elev_col])
            lat = _float(cells[lat_col]) if lat_col is not None and lat_col < len(cells) else lat
            lon = _float(cells[lon_col]) if lon_col is not None and lon_col < len(cells) else lon
            if site_col is not None and site_col < len(cells) and site == "?":
                site = cells[site_col].strip()
    if not rows:
        raise InputError(f"direct-sun file {p.name} has no data row", "give a file with measurements")
    return DirectSunAOD(times=times, wavelengths_nm=tuple(w for _, w in cols), aod=np.asarray(rows, float),
                        site_name=site, latitude_deg=lat, longitude_deg=lon, elevation_m=elev, level=level,
                        version=version, paths=[p])


def _merge(parts: list) -> DirectSunAOD:
    """One :class:`DirectSunAOD` from several files of a site (their union of channels; a time given by
    several files keeps the highest level's row)."""
    wls = tuple(sorted({w for d in parts for w in d.wavelengths_nm}, reverse=True))
    best: dict = {}
    for d in sorted(parts, key=lambda d: d.level):  # a higher level overwrites a lower one
        idx = [wls.index(w) for w in d.wavelengths_nm]
        for t, row in zip(d.times, d.aod):
            full = np.full(len(wls), np.nan)
            full[idx] = row
            best[t] = full
    times = sorted(best)
    first = parts[0]
    return DirectSunAOD(times=times, wavelengths_nm=wls, aod=np.asarray([best[t] for t in times]),
                        site_name=first.site_name, latitude_deg=first.latitude_deg, longitude_deg=first.longitude_deg,
                        elevation_m=first.elevation_m, level="/".join(sorted({d.level for d in parts})),
                        version=first.version, paths=[p for d in parts for p in d.paths])


def find_direct_sun(paths_or_folder, site_name: str | None = None) -> DirectSunAOD | None:
    """Direct-sun AODs from files (a path or a list) or from every direct-sun file in a folder.

    A folder (e.g. the one holding the ``.alm`` file) is searched for ``DIRECT_SUN_SUFFIXES``; only
    files of ``site_name`` (case-insensitive; None: any) are kept there. Several files (daily and
    monthly, several levels) are merged. Returns None when a folder holds none.
    """
    if isinstance(paths_or_folder, (str, pathlib.Path)) and pathlib.Path(paths_or_folder).is_dir():
        folder = pathlib.Path(paths_or_folder)
        files = sorted(f for f in folder.iterdir() if f.suffix.lower() in DIRECT_SUN_SUFFIXES and f.is_file())
        parts = []
        for f in files:
            try:
                d = read_direct_sun(f)
            except InputError:
                continue  # a damaged neighbour does not stop the fit; named files are strict (below)
            if site_name is None or d.site_name.lower() == str(site_name).lower():
                parts.append(d)
        return _merge(parts) if parts else None
    paths = [paths_or_folder] if isinstance(paths_or_folder, (str, pathlib.Path)) else list(paths_or_folder)
    parts = [read_direct_sun(f) for f in paths]
    return _merge(parts) if parts else None
