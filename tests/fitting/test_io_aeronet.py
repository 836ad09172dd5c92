"""AERONET V2 readers: synthetic fixture (always runs) and the Haifa files (skipped without shared data)."""

import pathlib
from datetime import datetime, timezone

import numpy as np
import pytest

from fitting._errors import InputError
from fitting._io_aeronet import find_sequence, group_sequences, load_aeronet_sequences, read_aeronet_sky

FIX = pathlib.Path(__file__).parent / "fixtures"
HAIFA = "data/external/aeronet-technion-haifa/data"


def test_synthetic_alm_layout():
    scans = read_aeronet_sky(FIX / "synthetic_site.alm")
    assert len(scans) == 13 and all(s.kind == "alm" for s in scans)
    s = scans[1]
    assert s.time == datetime(2017, 4, 22, 4, 19, 15, tzinfo=timezone.utc) and s.nominal_nm == 1020
    assert s.wavelength_nm == pytest.approx(1020.2) and s.sun_zenith_deg == pytest.approx(74.848008)
    assert len(s.radiance) == 77 and np.isnan(s.radiance[0]) and np.isnan(s.radiance[5])
    assert s.radiance[1] == pytest.approx(0.01 * (100.0 / 7 + 1.0))  # uW cm-2 -> W m-2
    assert s.scan_angle_deg[15] == 6.0 and s.scan_angle_deg[38] == 180.0 and s.scan_angle_deg[39] == -180.0
    assert np.all(s.view_zenith_deg == s.sun_zenith_deg)
    assert s.view_relative_azimuth_deg[38] == 180.0 and s.view_relative_azimuth_deg[39] == 180.0
    np.testing.assert_allclose(s.scattering_angle_deg[0], 0.0, atol=1e-6)
    sza = np.radians(s.sun_zenith_deg)  # cos T = cos^2 SZA + sin^2 SZA cos dphi
    np.testing.assert_allclose(np.cos(np.radians(s.scattering_angle_deg)),
                               np.cos(sza) ** 2 + np.sin(sza) ** 2 * np.cos(np.radians(s.scan_angle_deg)), atol=1e-12)
    assert s.site.name == "Synthetic_Site" and s.site.latitude_deg == 32.776 and s.site.elevation_m == 230


def test_synthetic_sequences_and_inversion_match():
    seqs = load_aeronet_sequences(FIX / "synthetic_site.alm")
    assert len(seqs) == 2  # the orphan 440 nm scan before any 1020 nm scan is dropped
    assert [len(q.scans) for q in seqs] == [6, 6] and seqs[0].wavelengths_nm[0] == pytest.approx(1020.2)
    assert seqs[0].inversion is not None and seqs[0].inversion.alpha440_870 == pytest.approx(0.233677)
    assert seqs[0].inversion.ssa[441] == pytest.approx(0.8797) and seqs[1].inversion is None
    assert seqs[0].inversion.ssa440 == pytest.approx(0.8797)
    pts = seqs[0].points()
    assert pts["radiance"].size == 6 * 75 and np.all(np.isfinite(pts["radiance"]))
    assert pts["time_offset_s"].max() == 400.0
    q = find_sequence(seqs, "2017-04-22T04:43:50Z")
    assert q is seqs[1]
    with pytest.raises(InputError, match="nearest start at 2017-04-22T04:43:21Z"):
        find_sequence(seqs, "2017-04-22T05:00:00Z")
    # a gap larger than max_gap_s ends a sequence
    assert [len(q.scans) for q in group_sequences(read_aeronet_sky(FIX / "synthetic_site.alm"), max_gap_s=60)] == [1, 1]


def test_bad_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_aeronet_sky(tmp_path / "x.alm")
    lines = (FIX / "synthetic_site.alm").read_text().splitlines()
    p = tmp_path / "cut.alm"
    p.write_text("\n".join(lines[:5] + [lines[5][:200]]))
    with pytest.raises(InputError, match="line 6 has"):
        read_aeronet_sky(p)
    p.write_text("\n".join(lines[:2]))
    with pytest.raises(InputError, match="fewer than its 4 header lines"):
        read_aeronet_sky(p)


def test_haifa_alm_first_row_and_counts(shared_dir):
    alm = shared_dir / HAIFA / "aeronet/2017_04/170401_170430_Technion_Haifa_IL.alm"
    scans = read_aeronet_sky(alm)
    first = next(s for s in scans if s.time.date().isoformat() == "2017-04-22")
    assert first.time.strftime("%H:%M:%S") == "04:19:15" and first.wavelength_nm == pytest.approx(1020.2)
    assert first.sun_zenith_deg == pytest.approx(74.848008)
    assert np.isnan(first.radiance[0]) and first.radiance[1] == pytest.approx(0.75358995)
    assert first.site.longitude_deg == 35.025 and first.site.latitude_deg == 32.776
    seqs = load_aeronet_sequences(alm)
    day = [q for q in seqs if q.start_time.date().isoformat() == "2017-04-22"]
    assert len(day) == 8 and all(len(q.scans) == 6 and q.inversion is not None for q in day)
    q = find_sequence(seqs, "2017-04-22T04:19:15Z")
    assert q.inversion.tau440_measured == pytest.approx(0.238476)
    assert q.inversion.sza_deg == pytest.approx(q.scans[0].sun_zenith_deg)
    assert sorted(round(w) for w in q.wavelengths_nm) == [440, 500, 674, 871, 1020, 1642]


def test_haifa_ppl_sign_convention(shared_dir):
    """view zenith = SZA - angle: the points that convention puts below the horizon are ground-dark."""
    scans = read_aeronet_sky(shared_dir / HAIFA / "aeronet/2017_05/170501_170531_Technion_Haifa_IL.ppl")
    assert all(s.kind == "ppl" for s in scans) and len(scans[0].radiance) == 40
    assert all(np.all(s.view_zenith_deg[s.valid] <= 90) for s in scans)
    s = next(s for s in scans if s.time.strftime("%d %H:%M:%S") == "01 07:41:15" and s.nominal_nm == 440)
    assert s.sun_zenith_deg == pytest.approx(31.579398) and s.n_below_horizon == 3  # angles 130, 140, 150
    # in the file those three read 4.57, 4.51, 5.55 (ground-dark) against 8.63 at 120 deg (view zenith 88.4)
    i120 = int(np.flatnonzero(s.scan_angle_deg == 120)[0])
    assert s.view_zenith_deg[i120] == pytest.approx(88.42, abs=0.01) and s.radiance[i120] == pytest.approx(0.0863, abs=1e-4)
    assert np.all(np.isnan(s.radiance[s.scan_angle_deg >= 130]))
    a = s.scan_angle_deg
    anti = (s.view_relative_azimuth_deg == 180) & s.valid
    assert np.nanmax(s.view_zenith_deg[anti]) > 80  # reaches the anti-solar horizon
    # solar side: angle +30 is above the sun (smaller view zenith), angle -6 below it
    assert s.view_zenith_deg[a == -6][0] == pytest.approx(s.sun_zenith_deg + 6)


def test_haifa_camera_day_sequence(shared_dir):
    seqs = load_aeronet_sequences(shared_dir / HAIFA / "aeronet/2016_10/161001_161031_Technion_Haifa_IL.alm")
    q = find_sequence(seqs, "2016-10-19T11:26:51Z")
    assert [s.nominal_nm for s in q.scans] == [1020, 1640, 870, 675, 440, 500] and q.inversion is None
    assert q.scans[-1].time.strftime("%H:%M:%S") == "11:32:34"
