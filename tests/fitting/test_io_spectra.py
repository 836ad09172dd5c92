"""Sky-spectra and direct-beam CSV readers/writers; Kider scan conversion (shared data)."""

import numpy as np
import pytest

from fitting._errors import InputError
from fitting._io_spectra import (DirectBeam, SkySpectra, read_direct_beam_csv, read_sky_spectra_csv,
                                 read_toa_spectrum_csv, write_direct_beam_csv, write_sky_spectra_csv)


def _csv(tmp_path, text, name="sky.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_doc_example_and_nan_rows(tmp_path):
    p = _csv(tmp_path, "wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n440,30,0,0.0731\n"
                       "# comment\n\n500,30,-90,NaN\n550,45,370,0.05\n")
    s = read_sky_spectra_csv(p)
    assert len(s) == 2 and s.n_dropped_nan == 1 and s.sigma is None
    assert s.view_azimuth_deg.tolist() == [0.0, 10.0] and s.radiance[0] == 0.0731


def test_round_trip_with_sigma(tmp_path):
    rng = np.random.default_rng(1)
    s = SkySpectra(rng.uniform(400, 700, 20), rng.uniform(0, 90, 20), rng.uniform(0, 360, 20),
                   rng.uniform(0, 0.1, 20), sigma=rng.uniform(1e-4, 1e-3, 20))
    r = read_sky_spectra_csv(write_sky_spectra_csv(tmp_path / "rt.csv", s))
    for k in ("wavelength_nm", "view_zenith_deg", "view_azimuth_deg", "radiance", "sigma"):
        np.testing.assert_array_equal(getattr(r, k), getattr(s, k))


def test_columns_any_order_extra_ignored(tmp_path):
    p = _csv(tmp_path, "radiance,wavelength_nm,note,view_azimuth_deg,view_zenith_deg\n0.1,440,x,5,20\n")
    s = read_sky_spectra_csv(p)
    assert s.wavelength_nm[0] == 440 and s.view_zenith_deg[0] == 20 and s.ignored_columns == ["note"]


@pytest.mark.parametrize("text, match", [
    ("440,30,0,0.07\n", "no header"),
    ("wavelength_nm,view_zenith_deg,radiance\n440,30,0.07\n", "lacks the column 'view_azimuth_deg'"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n440,30,0,0.07\n440,3O,0,0.07\n",
     "line 3, column view_zenith_deg: '3O' is not a number"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance,sigma\n440,30,0,0.07,-0.01\n", "sigma -0.01 is not positive"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n0.44,30,0,0.07\n", "micrometres"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n440,190,0,0.07\n", r"outside \[0, 180\]"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n440,30,0,nan\n", "every radiance value is NaN"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n", "no data rows"),
    ("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n440,30\n", "has 2 cells"),
    ("", "is empty"),
])
def test_errors(tmp_path, text, match):
    with pytest.raises(InputError, match=match) as e:
        read_sky_spectra_csv(_csv(tmp_path, text))
    assert "\n" not in str(e.value) and "fix:" in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_sky_spectra_csv(tmp_path / "none.csv")


def test_direct_beam_and_toa(tmp_path):
    b = DirectBeam(np.array([440.0, 500.0, 870.0]), np.array([1.2, 1.4, 0.9]), np.array([0.01, 0.01, 0.02]))
    r = read_direct_beam_csv(write_direct_beam_csv(tmp_path / "db.csv", b))
    np.testing.assert_array_equal(r.direct_normal, b.direct_normal)
    np.testing.assert_array_equal(r.sigma, b.sigma)
    with pytest.raises(InputError, match="lacks the column 'direct_normal'"):
        read_direct_beam_csv(_csv(tmp_path, "wavelength_nm,dni\n440,1\n"))
    toa = _csv(tmp_path, "wavelength_nm,irradiance\n870,0.95\n440,1.8\n500,1.9\n", "toa.csv")
    wl, e0 = read_toa_spectrum_csv(toa, [440, 500, 870])
    assert e0.tolist() == [1.8, 1.9, 0.95]
    with pytest.raises(InputError, match="no value at 675 nm"):
        read_toa_spectrum_csv(toa, [440, 675])


def test_kider_scan(shared_dir, tmp_path):
    from fitting._io_kider import kider_to_csv, read_kider_scan
    from fitting._scene import load_scene

    folder = shared_dir / "data/external/kider-cornell-2013/extracted/2013-05-27___11.45.00"
    if not folder.is_dir():
        pytest.skip("extracted Kider scan absent")
    scan = read_kider_scan(folder)
    assert scan.radiance.shape == (80, 16) and 0 not in scan.sample_index
    assert scan.time_utc.isoformat() == "2013-05-27T15:45:00+00:00"
    assert abs(scan.sun_zenith_deg - 26.6) < 0.06 and abs(scan.sun_azimuth_deg - 136.1) < 0.05
    # sample 10: file azimuth 112.5 deg counter-clockwise -> 247.5 clockwise; elevation 12.1151 -> zenith 77.8849
    i = list(scan.sample_index).index(10)
    assert scan.view_azimuth_deg[i] == pytest.approx(247.5) and scan.view_zenith_deg[i] == pytest.approx(77.8849)
    assert np.all(scan.radiance > 0) and np.all(scan.radiance < 1)
    # the brightest direction at 440 nm is on the sun's side (clockwise azimuths)
    j = np.argmax(scan.radiance[:, list(scan.wavelength_nm).index(440)])
    assert abs((scan.view_azimuth_deg[j] - scan.sun_azimuth_deg + 180) % 360 - 180) < 40
    full = read_kider_scan(folder, wavelengths_nm=[450], half_width_nm=0, keep_sample0=True)
    assert full.radiance.shape == (81, 1) and full.radiance[0, 0] == pytest.approx(0.063666857779026)
    csv_path, scene_path = kider_to_csv(folder, tmp_path)
    s = read_sky_spectra_csv(csv_path)
    assert len(s) == 80 * 16
    sc = load_scene(scene_path)
    assert sc.radiance_units == "W m-2 sr-1 nm-1" and abs(sc.sun_zenith_deg - 26.65) < 0.01
