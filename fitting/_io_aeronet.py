"""AERONET Version 2 raw sky scans (.alm, .ppl), grouped into sequences with their inversions attached
(the inversion files: ``fitting._io_aeronet_inversion``).

Formats as described in the Technion_Haifa SOURCE.md (shared data):

* ``.alm`` / ``.ppl``: 4 header lines (line 2 holds ``long=,lat=,elev=``), then
  one row per wavelength per scan: ``dd:mm:yyyy, hh:mm:ss, wavelength (um),
  SZA (deg), <radiance at each angle>``. The angle columns are parsed BY
  POSITION from line 4 (the almucantar repeats +-2..6 and +-6; nothing is
  de-duplicated). Radiance is uW cm-2 sr-1 nm-1 -> x0.01 gives W m-2 sr-1 nm-1;
  -100 marks missing/saturated -> NaN.
* Almucantar geometry: view zenith = SZA, view azimuth relative to the sun =
  the column angle (sign taken as clockwise-positive; irrelevant to a
  horizontally homogeneous model, which depends on |dphi| only).
* Principal plane: view zenith = SZA - angle (negative angles are below the
  sun, toward the horizon). Where SZA - angle < 0 the view is past the zenith
  on the anti-solar side: view zenith = angle - SZA, relative azimuth 180.
  Points whose view zenith exceeds 90 deg (below the horizon; AERONET still
  reports values there, ground-dark) are set to NaN and counted in
  ``n_below_horizon``. We checked the convention on the Haifa files: with the
  opposite sign the "valid" points would reach view zeniths of ~150-220 deg.
* SZA in the files is the *apparent* (refracted) sun zenith: it agrees with
  our NOAA solar position with ``refraction=True`` to ~0.002 deg.

Example
-------
>>> seqs = load_aeronet_sequences("170401_170430_Technion_Haifa_IL.alm")  # doctest: +SKIP
>>> s = find_sequence(seqs, "2017-04-22T04:19:15Z"); s.inversion.alpha440_870  # doctest: +SKIP
0.233677
"""

from __future__ import annotations

import pathlib
import re
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from ._aeronet_text import read_aeronet_lines, row_time
from ._errors import InputError
from ._io_aeronet_inversion import AeronetInversion, merge_inversions, read_aeronet_inversion
from ._solar_position import parse_time_utc, solar_positions

__all__ = ["AeronetSite", "AeronetScan", "AeronetSequence", "read_aeronet_sky", "group_sequences", "find_sequence",
           "load_aeronet_sequences", "UW_CM2_TO_W_M2", "NOMINAL_NM"]

UW_CM2_TO_W_M2 = 0.01  # 1 uW cm-2 = 1e-6 W / 1e-4 m2 = 0.01 W m-2
NOMINAL_NM = (340, 380, 440, 500, 675, 870, 1020, 1640)
MISSING = -100.0


@dataclass(frozen=True)
class AeronetSite:
    """Site from the file header: name, latitude_deg (N+), longitude_deg (E+), elevation_m."""

    name: str
    latitude_deg: float
    longitude_deg: float
    elevation_m: float


@dataclass
class AeronetScan:
    """One single-wavelength sky scan (one file row). Arrays have one entry per angle column.

    Attributes
    ----------
    kind : "alm" or "ppl"
    time : datetime (UTC, aware) - scan start
    wavelength_nm : float (e.g. 1020.2); nominal_nm : int (e.g. 1020)
    sun_zenith_deg : float - the file's SZA for this scan (apparent, refracted)
    sun_azimuth_deg : float - computed (NREL SPA, pvlib) from time and site, clockwise from north
    scan_angle_deg : ndarray - the header angle of each column (by position)
    view_zenith_deg : ndarray - view zenith per point
    view_relative_azimuth_deg : ndarray - view azimuth minus sun azimuth, deg, in (-180, 180]
    view_azimuth_deg : ndarray - absolute, clockwise from north, [0, 360)
    radiance : ndarray - W m-2 sr-1 nm-1, NaN where missing/saturated/below horizon
    site : AeronetSite; path : pathlib.Path; line : int (1-based)
    """

    kind: str
    time: datetime
    wavelength_nm: float
    nominal_nm: int
    sun_zenith_deg: float
    sun_azimuth_deg: float
    scan_angle_deg: np.ndarray
    view_zenith_deg: np.ndarray
    view_relative_azimuth_deg: np.ndarray
    view_azimuth_deg: np.ndarray
    radiance: np.ndarray
    site: AeronetSite
    path: pathlib.Path | None = None
    line: int = 0
    n_below_horizon: int = 0

    @property
    def valid(self) -> np.ndarray:
        """Bool mask of points with a measured radiance."""
        return np.isfinite(self.radiance)

    @property
    def scattering_angle_deg(self) -> np.ndarray:
        """Scattering angle between the sun and each view direction, deg."""
        t0, t = np.radians(self.sun_zenith_deg), np.radians(self.view_zenith_deg)
        c = np.cos(t0) * np.cos(t) + np.sin(t0) * np.sin(t) * np.cos(np.radians(self.view_relative_azimuth_deg))
        return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


@dataclass
class AeronetSequence:
    """Scans of one inversion sequence: the 1020 nm scan and the following ones.

    ``points(valid_only=True)`` flattens it for a fit (each point with its own scan's SZA).
    """

    scans: list
    site: AeronetSite
    kind: str
    inversion: AeronetInversion | None = None
    #: (line number, problem) of damaged file rows inside this sequence (see :func:`load_aeronet_sequences`)
    damaged_lines: tuple = ()

    @property
    def start_time(self) -> datetime:
        return self.scans[0].time

    @property
    def wavelengths_nm(self) -> list:
        return [s.wavelength_nm for s in self.scans]

    def points(self, valid_only: bool = True) -> dict:
        """Flat float64 arrays: wavelength_nm, nominal_nm, sun_zenith_deg, sun_azimuth_deg,
        view_zenith_deg, view_azimuth_deg, view_relative_azimuth_deg, scattering_angle_deg,
        radiance (W m-2 sr-1 nm-1), time_offset_s (from the sequence start), scan_index."""
        keys = ("wavelength_nm", "nominal_nm", "sun_zenith_deg", "sun_azimuth_deg", "view_zenith_deg",
                "view_azimuth_deg", "view_relative_azimuth_deg", "scattering_angle_deg", "radiance",
                "time_offset_s", "scan_index")
        out = {k: [] for k in keys}
        for i, s in enumerate(self.scans):
            m = s.valid if valid_only else np.ones(len(s.radiance), bool)
            n = int(m.sum())
            for k in ("wavelength_nm", "nominal_nm", "sun_zenith_deg", "sun_azimuth_deg"):
                out[k].append(np.full(n, float(getattr(s, k))))
            for k in ("view_zenith_deg", "view_azimuth_deg", "view_relative_azimuth_deg", "radiance"):
                out[k].append(getattr(s, k)[m])
            out["scattering_angle_deg"].append(s.scattering_angle_deg[m])
            out["time_offset_s"].append(np.full(n, (s.time - self.start_time).total_seconds()))
            out["scan_index"].append(np.full(n, float(i)))
        return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def _site_from_header(text: str, p: pathlib.Path) -> AeronetSite:
    kv = dict(re.findall(r"(\w+)=([^,]*)", text))
    try:
        return AeronetSite(kv.get("Location", kv.get("Locations", "?")), float(kv["lat"]), float(kv["long"]),
                           float(kv.get("elev", "nan")))
    except (KeyError, ValueError):
        raise InputError(f"AERONET file {p.name}: header line 2 has no site coordinates (lat=, long=)",
                         "give an unmodified AERONET V2 download") from None


def read_aeronet_sky(path, damaged: list | None = None) -> list[AeronetScan]:
    """Read an AERONET V2 raw almucantar (.alm) or principal-plane (.ppl) file.

    Returns one :class:`AeronetScan` per data row, in file order. The kind
    comes from header line 3 ("Almucantars" / "Principle Planes"), else the
    extension. A damaged row (wrong number of cells, a bad date or a non-number:
    a truncated or edited file) raises InputError; with a ``damaged`` list it is
    skipped and ``(line number, problem)`` is appended to the list instead.
    """
    p, lines = read_aeronet_lines(path, "AERONET sky")
    title = lines[2].lower()
    kind = "alm" if "almucantar" in title else "ppl" if "principle plane" in title or "principal plane" in title \
        else p.suffix.lower().lstrip(".")
    if kind not in ("alm", "ppl"):
        raise InputError(f"AERONET file {p.name} is neither an almucantar nor a principal-plane file",
                         "give a .alm or .ppl raw sky-radiance file")
    site = _site_from_header(lines[1], p)
    head = [h.strip() for h in lines[3].split(",")]
    if len(head) < 6 or not head[0].lower().startswith("date"):
        raise InputError(f"AERONET file {p.name} line 4 is not the column header", "give an unmodified download")
    try:
        angles = np.array([float(h) for h in head[4:]])
    except ValueError:
        raise InputError(f"AERONET file {p.name} line 4: angle columns are not numbers", "give an unmodified download") from None
    ncol = len(head)
    rows = []  # the scans' fields but the sun azimuth (one SPA call for all, below)
    for lineno, line in enumerate(lines[4:], start=5):
        if not line.strip():
            continue
        cells = line.split(",")
        try:
            if len(cells) != ncol:
                raise InputError(f"AERONET file {p.name} line {lineno} has {len(cells)} cells, the header {ncol}",
                                 "the file is truncated or edited; download it again")
            t = row_time(cells[0], cells[1], p, lineno)
            try:
                vals = np.array([float(c) for c in cells[2:]])
            except ValueError:
                raise InputError(f"AERONET file {p.name} line {lineno} has a non-numeric value",
                                 "download the file again") from None
        except InputError as e:
            if damaged is None:
                raise
            damaged.append((lineno, e.problem))
            continue
        wl = vals[0] * 1000.0
        sza = float(vals[1])
        rad = vals[2:]
        rad = np.where(np.isclose(rad, MISSING) | (rad < 0), np.nan, rad * UW_CM2_TO_W_M2)
        if kind == "alm":
            vz = np.full(angles.shape, sza)
            rel = angles.copy()
        else:
            d = sza - angles
            vz = np.abs(d)
            rel = np.where(d < 0, 180.0, 0.0)
        below = vz > 90.0
        n_below = int((below & np.isfinite(rad)).sum())
        rad = np.where(below, np.nan, rad)
        rel = (rel + 180.0) % 360.0 - 180.0
        rel = np.where(rel == -180.0, 180.0, rel)
        nominal = int(min(NOMINAL_NM, key=lambda n: abs(n - wl)))
        rows.append(dict(kind=kind, time=t, wavelength_nm=float(wl), nominal_nm=nominal, sun_zenith_deg=sza,
                         scan_angle_deg=angles.copy(), view_zenith_deg=vz, view_relative_azimuth_deg=rel,
                         radiance=rad, site=site, path=p, line=lineno, n_below_horizon=n_below))
    if not rows:
        raise InputError(f"AERONET file {p.name} has no data rows", "give a file with scans")
    # the sun's azimuth of every scan in one SPA call (the file gives the zenith)
    _, azimuths = solar_positions([r["time"] for r in rows], site.latitude_deg, site.longitude_deg)
    return [AeronetScan(**r, sun_azimuth_deg=float(saz),
                        view_azimuth_deg=(float(saz) + r["view_relative_azimuth_deg"]) % 360.0)
            for r, saz in zip(rows, azimuths)]


def group_sequences(scans, max_gap_s: float = 600.0, inversions=None,
                    match_s: float = 60.0) -> list[AeronetSequence]:
    """Group scans into inversion sequences.

    A sequence starts at each 1020 nm scan (AERONET times an inversion by the
    start of its first, 1020 nm, scan) and takes the following scans of the
    same kind while each starts within ``max_gap_s`` of the previous one and
    is not itself a 1020 nm scan. Scans before any 1020 nm scan are dropped.
    With ``inversions`` (list of AeronetInversion), each sequence gets the one
    whose time is within ``match_s`` seconds of its start (else None).
    """
    out = []
    for kind in ("alm", "ppl"):
        cur = None
        for s in sorted((s for s in scans if s.kind == kind), key=lambda s: s.time):
            if s.nominal_nm == 1020:
                cur = AeronetSequence(scans=[s], site=s.site, kind=kind)
                out.append(cur)
            elif cur is not None and (s.time - cur.scans[-1].time).total_seconds() <= max_gap_s:
                cur.scans.append(s)
            else:
                cur = None
    out.sort(key=lambda q: (q.start_time, q.kind))
    if inversions:
        for q in out:
            best = min(inversions, key=lambda v: abs((v.time - q.start_time).total_seconds()))
            if abs((best.time - q.start_time).total_seconds()) <= match_s:
                q.inversion = best
    return out


def find_sequence(sequences, time, tolerance_s: float = 90.0) -> AeronetSequence:
    """The sequence starting closest to ``time`` (datetime or ISO-8601 'Z'), within ``tolerance_s``.

    Raises InputError listing the nearest start times when none is that close.
    """
    t = parse_time_utc(time)
    if not sequences:
        raise InputError("the AERONET file holds no scan sequence (no 1020 nm scan)", "give another file")
    best = min(sequences, key=lambda q: abs((q.start_time - t).total_seconds()))
    if abs((best.start_time - t).total_seconds()) > tolerance_s:
        near = sorted(sequences, key=lambda q: abs((q.start_time - t).total_seconds()))[:3]
        names = ", ".join(q.start_time.strftime("%Y-%m-%dT%H:%M:%SZ") for q in near)
        raise InputError(f"no AERONET scan sequence starts within {tolerance_s:g} s of "
                         f"{t.strftime('%Y-%m-%dT%H:%M:%SZ')}; the nearest start at {names}",
                         "give --time as the start of a sequence's 1020 nm scan (or omit it to fit all)")
    return best


def load_aeronet_sequences(path, max_gap_s: float = 600.0, match_s: float = 60.0) -> list[AeronetSequence]:
    """Read a .alm/.ppl file, group its sequences and attach the inversions found in
    the same folder (``*.ssa`` and total-mode ``*.pfn``; ``_fine``/``_coarse``/``_bck``
    files are skipped), matched by time within ``match_s`` seconds.

    Damaged rows (a truncated or edited file) do not stop the others: each is recorded in
    the ``damaged_lines`` of the sequence it falls in (the last one starting above it), and
    fitting that sequence is refused while the intact ones fit."""
    p = pathlib.Path(path)
    damaged: list = []
    scans = read_aeronet_sky(p, damaged)
    invs = []
    for f in sorted(p.parent.glob("*")):
        if f.suffix.lower() in (".ssa", ".pfn") and not re.search(r"_(fine|coarse|bck)$", f.stem):
            invs += read_aeronet_inversion(f)
    seqs = group_sequences(scans, max_gap_s=max_gap_s, inversions=merge_inversions(invs), match_s=match_s)
    for lineno, problem in damaged:  # a damaged row belongs to the last sequence starting above it in the file
        before = [q for q in seqs if min(s.line for s in q.scans) < lineno]
        if before:
            q = max(before, key=lambda q: min(s.line for s in q.scans))
            q.damaged_lines = q.damaged_lines + ((lineno, problem),)
    return seqs
