"""Kider scans from a folder or straight from the .7z archive: a tiny synthetic archive made here with py7zr,
and the real 2013-05-27 11:45 archive against its extracted folder (skipped without ../shared)."""

import sys

import numpy as np
import py7zr  # the "data" extra for users, and in the "test" extra: a test install without it fails here
import pytest

from fitting._errors import InputError
from fitting._io_kider import kider_to_csv, read_kider_scan

STAMP = "2013-05-27___11.45.00"
# (index, file-name azimuth (counter-clockwise), elevation)
SAMPLES = [(0, 0.0, 12.1151), (1, 11.25, 12.1151), (2, 22.5, 33.749), (80, 0.0, 90.0)]


def _write_scan(folder, stamp=STAMP, samples=SAMPLES, raw_copies=False):
    folder.mkdir(parents=True, exist_ok=True)
    lam = np.arange(440, 511)
    for i, az, el in samples:
        name = f"{stamp}_-_{i}____{az}___{el}.asd.rad"
        rad = 0.01 * (i + 1) + 1e-4 * (lam - 440)
        body = "\n".join(f"{w}\t {r:.10E}" for w, r in zip(lam, rad))
        (folder / f"{name}.txt").write_text(f"Wavelength\t{name}\n{body}\n", encoding="latin-1")
        if raw_copies:   # the 10:30 and 12:15 archives also hold raw .asd.txt files
            (folder / f"{stamp}_-_{i}____{az}___{el}.asd.txt").write_text("raw\n")
    return folder


def _archive(tmp_path, folders, name=f"{STAMP}.7z"):
    path = tmp_path / name
    with py7zr.SevenZipFile(path, "w") as z:
        for f in folders:
            z.writeall(f, arcname=f.name)
    return path


def test_synthetic_archive_reads_like_its_folder(tmp_path):
    folder = _write_scan(tmp_path / "src" / STAMP, raw_copies=True)
    archive = _archive(tmp_path, [folder])
    kw = dict(wavelengths_nm=[450, 500], half_width_nm=2.0)
    a = read_kider_scan(archive, **kw)
    f = read_kider_scan(folder, **kw)
    assert a.name == f.name == STAMP and a.folder == archive and f.folder == folder
    assert a.sample_index.tolist() == [1, 2, 80]                         # sample 0 (known bad) dropped
    for field in ("view_zenith_deg", "view_azimuth_deg", "wavelength_nm", "radiance"):
        np.testing.assert_array_equal(getattr(a, field), getattr(f, field))
    assert a.time_utc == f.time_utc and a.time_utc.isoformat() == "2013-05-27T15:45:00+00:00"
    # azimuth 11.25 ccw -> 348.75 cw; elevation 33.749 -> zenith 56.251; 1e-4/nm slope averages to the centre
    assert a.view_azimuth_deg[0] == pytest.approx(348.75) and a.view_zenith_deg[1] == pytest.approx(56.251)
    assert a.radiance[0].tolist() == pytest.approx([0.02 + 1e-3, 0.02 + 6e-3])
    assert read_kider_scan(archive, keep_sample0=True, **kw).sample_index.tolist() == [0, 1, 2, 80]
    csv_path, scene_path = kider_to_csv(archive, tmp_path / "out", **kw)
    assert csv_path.name == f"{STAMP}.csv" and scene_path.name == f"{STAMP}.json"
    assert not list((tmp_path / "out").glob("*.asd*"))                  # nothing extracted beside the outputs


def test_bad_archives_are_one_line_input_errors(tmp_path):
    not7z = tmp_path / "x.7z"
    not7z.write_bytes(b"this is not a 7z archive")
    two = _archive(tmp_path, [_write_scan(tmp_path / "a" / STAMP),
                              _write_scan(tmp_path / "b" / "2013-05-27___12.00.00", stamp="2013-05-27___12.00.00")],
                   name="two.7z")
    empty_dir = tmp_path / "e" / "nothing"
    empty_dir.mkdir(parents=True)
    (empty_dir / "readme.txt").write_text("no scan here")
    empty = _archive(tmp_path, [empty_dir], name="empty.7z")
    mixed_dir = _write_scan(tmp_path / "m" / STAMP)
    _write_scan(mixed_dir, stamp="2013-05-27___12.00.00", samples=SAMPLES[:1])
    cases = [(not7z, "cannot open x.7z as a 7z archive"), (two, "2 folders"), (empty, "no \\*.asd.rad.txt"),
             (tmp_path / "missing.7z", "does not exist"), (mixed_dir, "mixes 2 scans")]
    for path, match in cases:
        with pytest.raises(InputError, match=match) as info:
            read_kider_scan(path)
        assert "\n" not in str(info.value) and "fix:" in str(info.value)


def test_archive_without_py7zr_says_how_to_install(tmp_path, monkeypatch):
    archive = _archive(tmp_path, [_write_scan(tmp_path / "src" / STAMP)])
    monkeypatch.setitem(sys.modules, "py7zr", None)                    # import py7zr -> ImportError
    with pytest.raises(InputError, match=r"needs py7zr.*atmos-jax\[data\]"):
        read_kider_scan(archive)
    assert read_kider_scan(tmp_path / "src" / STAMP, wavelengths_nm=[450]).radiance.shape == (3, 1)


def test_real_archive_matches_extracted_folder(shared_dir):
    base = shared_dir / "data/external/kider-cornell-2013"
    archive = base / "2013-05-27/RADIANCE" / f"{STAMP}.7z"
    folder = base / "extracted" / STAMP
    if not (archive.is_file() and folder.is_dir()):
        pytest.skip("Kider 2013-05-27 11:45 archive or its extracted folder absent")
    a = read_kider_scan(archive, wavelengths_nm=[450, 675])
    f = read_kider_scan(folder, wavelengths_nm=[450, 675])
    assert a.radiance.shape == (80, 2) and a.name == STAMP
    np.testing.assert_array_equal(a.radiance, f.radiance)
    np.testing.assert_array_equal(a.view_azimuth_deg, f.view_azimuth_deg)
    assert a.sun_zenith_deg == f.sun_zenith_deg == pytest.approx(26.65, abs=0.01)


def test_real_archive_with_raw_copies(shared_dir):
    archive = shared_dir / "data/external/kider-cornell-2013/2013-05-27/RADIANCE/2013-05-27___10.30.00.7z"
    if not archive.is_file():
        pytest.skip("Kider 2013-05-27 10:30 archive absent")
    scan = read_kider_scan(archive, wavelengths_nm=[500], keep_sample0=True)
    assert scan.radiance.shape == (81, 1) and np.all(scan.radiance > 0)  # the raw .asd.txt copies are ignored
    assert scan.time_utc.isoformat() == "2013-05-27T14:30:00+00:00"
