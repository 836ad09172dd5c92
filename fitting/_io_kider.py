"""Kider et al. (2014) Cornell sky-radiance scans (ASD FieldSpec, 81 directions).

A scan is read from its ``.7z`` archive as published (``<date>___<HH.MM.SS>.7z``,
read with py7zr: ``pip install "atmos-jax[data]"``) or from the extracted folder.
A scan folder ``<date>___<HH.MM.SS>/`` (the archive's one top folder) holds 81 files
``<date>___<time>_-_<i>____<azimuth>___<elevation>.asd.rad.txt`` (one header
line, then ``wavelength_nm<TAB>radiance`` for 350..2500 nm, W m-2 sr-1 nm-1).
Conversions done here: the file-name azimuth is COUNTER-clockwise from north,
so azimuth_cw = (360 - azimuth) mod 360; view zenith = 90 - elevation; times
are local EDT (UTC-4). Sample 0 (north, lowest ring) is known to be wrong and
is dropped unless ``keep_sample0=True``. Known caveat (clear-sky-models): the
measured sun azimuth is offset from the theoretical one and drifts; a scan
lasts ~5 min, the file time is its start.

Example
-------
>>> scan = read_kider_scan(".../2013-05-27___11.45.00")       # doctest: +SKIP
>>> scan.radiance.shape                                        # doctest: +SKIP
(80, 16)
>>> scan = read_kider_scan(".../RADIANCE/2013-05-27___11.45.00.7z")   # doctest: +SKIP
>>> scan.name                                                  # doctest: +SKIP
'2013-05-27___11.45.00'
"""

from __future__ import annotations

import contextlib
import json
import pathlib
import re
import tempfile
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone

import numpy as np

from ._errors import InputError
from ._io_spectra import SkySpectra, write_sky_spectra_csv
from ._solar_position import solar_position

__all__ = ["KiderScan", "read_kider_scan", "kider_to_csv", "KIDER_SITE", "KIDER_ALTITUDE_M", "DEFAULT_WAVELENGTHS_NM"]

KIDER_SITE = {"latitude_deg": 42.443449, "longitude_deg": -76.481962}  # Rhodes Hall roof (README)
#: Observer altitude of the Kider scans (m above sea level): the sources (README, file names, clear-sky-models)
#: give none; Cornell's campus in Ithaca lies at about 250 m (Rhodes Hall's roof a few tens of m above it), so
#: 250 m is an estimate, good to ~30 m (0.4 % of the Rayleigh column)
KIDER_ALTITUDE_M = 250.0
DEFAULT_WAVELENGTHS_NM = tuple(range(400, 701, 20))
_NAME = re.compile(r"^(\d{4}-\d{2}-\d{2})___(\d{2})\.(\d{2})\.(\d{2})_-_(\d+)____([-\d.]+)___([-\d.]+)\.asd\.rad\.txt$")


@dataclass
class KiderScan:
    """One Kider scan, reduced to selected wavelengths.

    sample_index (N,) int; view_zenith_deg, view_azimuth_deg (N,) deg (azimuth
    clockwise from north); wavelength_nm (L,); radiance (N, L) W m-2 sr-1 nm-1
    (mean over +-half_width_nm); time_utc (scan start); utc_offset_hours;
    sun_zenith_deg, sun_azimuth_deg (SPA, true zenith) at time_utc; folder: the
    folder or ``.7z`` archive it was read from; name: ``<date>___<HH.MM.SS>``.
    """

    sample_index: np.ndarray
    view_zenith_deg: np.ndarray
    view_azimuth_deg: np.ndarray
    wavelength_nm: np.ndarray
    radiance: np.ndarray
    time_utc: datetime
    utc_offset_hours: float
    latitude_deg: float
    longitude_deg: float
    sun_zenith_deg: float
    sun_azimuth_deg: float
    folder: pathlib.Path
    name: str = ""

    def to_sky_spectra(self) -> SkySpectra:
        """Long-format samples (one per direction and wavelength)."""
        n, m = self.radiance.shape
        return SkySpectra(wavelength_nm=np.tile(self.wavelength_nm, n),
                          view_zenith_deg=np.repeat(self.view_zenith_deg, m),
                          view_azimuth_deg=np.repeat(self.view_azimuth_deg, m),
                          radiance=self.radiance.reshape(-1))


def _read_asd(f: pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        lines = f.read_text(encoding="latin-1").splitlines()
        a = np.array([[float(x) for x in ln.split()] for ln in lines[1:] if ln.strip()])
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read ASD file {f.name}: {e}", "give an unmodified .asd.rad.txt file") from None
    if a.ndim != 2 or a.shape[1] != 2:
        raise InputError(f"ASD file {f.name} does not hold two columns (wavelength, radiance)",
                         "give an unmodified .asd.rad.txt file")
    return a[:, 0], a[:, 1]


def _open_7z(archive: pathlib.Path):
    try:
        import py7zr
    except ImportError:
        raise InputError(f"reading the .7z archive {archive.name} needs py7zr, which is not installed",
                         'pip install "atmos-jax[data]" (or py7zr), or extract the archive and give its folder') from None
    try:
        return py7zr.SevenZipFile(archive, mode="r")
    except (py7zr.exceptions.ArchiveError, OSError, EOFError, ValueError) as e:
        raise InputError(f"cannot open {archive.name} as a 7z archive: {e}",
                         "give an unmodified Kider <date>___<HH.MM.SS>.7z archive") from None


@contextlib.contextmanager
def _extracted_scan(archive: pathlib.Path):
    """Extract the ``*.asd.rad.txt`` files of a one-scan archive to a temporary folder; yield that scan folder."""
    with _open_7z(archive) as z:
        names = [n for n in z.getnames() if _NAME.match(pathlib.PurePosixPath(n).name)]
        if not names:
            raise InputError(f"archive {archive.name} holds no *.asd.rad.txt Kider files",
                             "give a Kider RADIANCE/<date>___<HH.MM.SS>.7z archive")
        parents = sorted({pathlib.PurePosixPath(n).parent for n in names})
        unsafe = [n for n in names if n.startswith(("/", "\\")) or ".." in pathlib.PurePosixPath(n).parts]
        if unsafe:
            raise InputError(f"archive {archive.name} has unsafe member paths such as {unsafe[0]!r}",
                             "give an unmodified Kider archive")
        if len(parents) != 1:
            raise InputError(f"archive {archive.name} holds files in {len(parents)} folders "
                             f"({', '.join(map(str, parents[:3]))}); one scan per archive is expected",
                             "give one scan's archive, or extract it and give one scan folder")
        with tempfile.TemporaryDirectory(prefix="kider_") as tmp:
            try:
                z.extract(path=tmp, targets=names)
            except Exception as e:  # py7zr raises many kinds on corrupt data
                raise InputError(f"cannot extract {archive.name}: {e}",
                                 "give an unmodified Kider archive (7z t ARCHIVE tests it)") from None
            yield pathlib.Path(tmp, *parents[0].parts)


def read_kider_scan(folder, wavelengths_nm=DEFAULT_WAVELENGTHS_NM, half_width_nm: float = 2.0,
                    keep_sample0: bool = False, utc_offset_hours: float = -4.0,
                    latitude_deg: float = KIDER_SITE["latitude_deg"],
                    longitude_deg: float = KIDER_SITE["longitude_deg"]) -> KiderScan:
    """Read a scan (folder or ``.7z`` archive) and average each spectrum over ``wavelength +- half_width_nm``.

    Parameters
    ----------
    folder : path to the ``<date>___<HH.MM.SS>`` folder holding the ``*.asd.rad.txt`` files,
        or to a ``<date>___<HH.MM.SS>.7z`` archive holding that folder (read with py7zr;
        the archive's other files, e.g. raw ``.asd.txt``, are not extracted)
    wavelengths_nm : sequence of nm (default 400..700 step 20)
    half_width_nm : averaging half width, nm
    keep_sample0 : keep the known-bad sample 0
    utc_offset_hours : local time - UTC of the file names (EDT: -4)
    """
    src = pathlib.Path(folder)
    kw = dict(wavelengths_nm=wavelengths_nm, half_width_nm=half_width_nm, keep_sample0=keep_sample0,
              utc_offset_hours=utc_offset_hours, latitude_deg=latitude_deg, longitude_deg=longitude_deg)
    if src.is_file():
        with _extracted_scan(src) as d:
            return _read_scan_folder(d, source=src, **kw)
    if not src.is_dir():
        raise InputError(f"Kider scan {src} does not exist",
                         "give the <date>___<HH.MM.SS>.7z archive or its extracted folder")
    return _read_scan_folder(src, source=src, **kw)


def _read_scan_folder(d: pathlib.Path, *, source: pathlib.Path, wavelengths_nm, half_width_nm, keep_sample0,
                      utc_offset_hours, latitude_deg, longitude_deg) -> KiderScan:
    files = []
    for f in sorted(d.iterdir()):
        m = _NAME.match(f.name)
        if m:
            files.append((int(m.group(5)), float(m.group(6)), float(m.group(7)), m, f))
    if not files:
        raise InputError(f"folder {d.name} holds no *.asd.rad.txt Kider files",
                         "give the scan's .7z archive or its extracted <date>___<HH.MM.SS> folder")
    stamps = sorted({m.group(1, 2, 3, 4) for *_, m, _ in files})
    if len(stamps) != 1:
        raise InputError(f"folder {d.name} mixes {len(stamps)} scans ({stamps[0][0]} {'.'.join(stamps[0][1:])}, "
                         f"{stamps[1][0]} {'.'.join(stamps[1][1:])}, ...)", "give one scan's folder")
    files.sort(key=lambda t: t[0])
    m0 = files[0][3]
    local = datetime.strptime(f"{m0.group(1)} {m0.group(2)}:{m0.group(3)}:{m0.group(4)}", "%Y-%m-%d %H:%M:%S")
    t_utc = (local - timedelta(hours=utc_offset_hours)).replace(tzinfo=timezone.utc)
    wls = np.asarray(wavelengths_nm, dtype=np.float64)
    idx, vz, vaz, rad = [], [], [], []
    for i, az_ccw, elev, _, f in files:
        if i == 0 and not keep_sample0:
            continue
        lam, val = _read_asd(f)
        row = []
        for w in wls:
            sel = np.abs(lam - w) <= half_width_nm + 1e-9
            if not sel.any():
                raise InputError(f"ASD file {f.name} has no samples within {half_width_nm} nm of {w:g} nm",
                                 "choose wavelengths in 350..2500 nm")
            row.append(float(np.mean(val[sel])))
        idx.append(i)
        vz.append(90.0 - elev)
        vaz.append((360.0 - az_ccw) % 360.0)
        rad.append(row)
    z, a = solar_position(t_utc, latitude_deg, longitude_deg)
    return KiderScan(sample_index=np.array(idx), view_zenith_deg=np.array(vz), view_azimuth_deg=np.array(vaz),
                     wavelength_nm=wls, radiance=np.array(rad), time_utc=t_utc, utc_offset_hours=utc_offset_hours,
                     latitude_deg=latitude_deg, longitude_deg=longitude_deg, sun_zenith_deg=z, sun_azimuth_deg=a,
                     folder=source, name=f"{m0.group(1)}___{m0.group(2)}.{m0.group(3)}.{m0.group(4)}")


def kider_to_csv(folder, out_dir, name: str | None = None, **kw) -> tuple[pathlib.Path, pathlib.Path]:
    """Write ``<name>.csv`` (long format) and ``<name>.json`` (scene) for a Kider scan (folder or ``.7z``).

    The scene gives the sun as time + place (computed by ``load_scene``) and
    ``"radiance_units": "W m-2 sr-1 nm-1"``. Returns (csv_path, scene_path).
    """
    scan = read_kider_scan(folder, **kw)
    out = pathlib.Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create {out}: {e.strerror or e}", "give a writable folder") from None
    name = name or scan.name
    csv_path = write_sky_spectra_csv(out / f"{name}.csv", scan.to_sky_spectra())
    scene = {
        "sun": {"time": scan.time_utc.strftime("%Y-%m-%dT%H:%M:%SZ"), "latitude_deg": scan.latitude_deg,
                "longitude_deg": scan.longitude_deg},
        "observer": {"altitude_m": KIDER_ALTITUDE_M,
                     "_note": "estimated: the source gives no altitude (Cornell campus, Ithaca NY, ~250 m)"},
        "radiance_units": "W m-2 sr-1 nm-1",
        "_data": csv_path.name,
        "_note": (f"Kider et al. 2014 scan {scan.name} (local EDT, UTC{scan.utc_offset_hours:+g} h); "
                  f"sun at the scan start: zenith {scan.sun_zenith_deg:.2f}, azimuth {scan.sun_azimuth_deg:.2f} "
                  "deg (geometric); the scan lasts ~5 min and the measured sun azimuth is known to be offset; "
                  f"site altitude not given by the source ({KIDER_ALTITUDE_M:g} m assumed). Azimuths converted to clockwise from north; "
                  f"{'sample 0 kept' if kw.get('keep_sample0') else 'sample 0 (known bad) dropped'}."),
    }
    scene_path = out / f"{name}.json"
    scene_path.write_text(json.dumps(scene, indent=2) + "\n", encoding="utf-8")
    return csv_path, scene_path
