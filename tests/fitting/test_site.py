"""The observer's site in fits: a sky rendered at 1.5 km is fitted with its altitude; scene and Kider keys."""

import functools
import json

import numpy as np
import pytest

import atmos_jax as aj
from fitting import InputError, fit_observation, load_scene
from fitting._io_kider import KIDER_ALTITUDE_M
from fitting._observation import spectra_observation
from fitting._parameters import aod_per_unit_c

WL = (440.0, 675.0, 870.0)
ALTITUDE = 1500.0
AOD550, V, G = 0.15, 3.3, 0.7


@functools.lru_cache(maxsize=None)
def _sky():
    """Almucantar (16) + principal plane (8) at sun zenith 55 deg seen from 1.5 km, per TOA irradiance, 1 % noise."""
    model = aj.Model(spectral="spectrum", wavelengths_nm=WL, geometry="plane-parallel", nodes=3)
    truth = aj.Params(c=AOD550 / float(aod_per_unit_c(V, 0.6777)), v=V, g=G, altitude_m=ALTITUDE)
    az = np.concatenate([np.linspace(20.0, 340.0, 16), np.full(8, 180.0)])
    zen = np.concatenate([np.full(16, 55.0), np.arange(0.0, 80.0, 10.0)])
    dirs = np.asarray(aj.direction_from_angles(np.radians(zen), np.radians(az)))
    sun = np.asarray(aj.sun_direction(55.0, 0.0))
    rad = np.asarray(aj.sky_radiance(dirs, sun, truth, model))
    sigma = 0.01 * rad
    noisy = rad + sigma * np.random.default_rng(3).standard_normal(rad.shape)
    k, n = len(WL), dirs.shape[0]
    obs, info = spectra_observation(np.tile(WL, n), np.repeat(dirs, k, 0), np.broadcast_to(sun, (k * n, 3)),
                                    noisy.ravel(), sigma=sigma.ravel(), sun_cone_deg=3.0)
    return obs, info, model


def _fit(altitude):
    obs, info, model = _sky()
    return fit_observation(obs, info, free=("c", "v"), model=model, fixed={"g": G, "altitude_m": altitude})


def test_fit_at_altitude_recovers_the_aod():
    at_site = _fit(ALTITUDE)
    aod, std = at_site.diagnostics.derived["aod_550"]
    assert abs(aod - AOD550) < max(3.0 * std, 0.005)
    assert at_site.diagnostics.values["v"] == pytest.approx(V, abs=0.1)
    # the Rayleigh optical depth reported is the one above the observer (standard pressure at 1.5 km)
    tau_r = at_site.diagnostics.derived["rayleigh_optical_depth_550nm"][0]
    assert tau_r == pytest.approx(0.0969 * float(aj.standard_pressure_hpa(ALTITUDE)) / 1013.25, rel=0.01)
    # the same sky taken at sea level (same compile: the site is data): ~19 % too much Rayleigh, which
    # the aerosol (AOD and slope) cannot absorb: the fit is visibly worse
    at_sea = _fit(0.0)
    chi2 = (at_sea.diagnostics.reduced_chi2, at_site.diagnostics.reduced_chi2)
    assert chi2[0] > 2.0 * chi2[1], (chi2, at_sea.diagnostics.values, at_sea.diagnostics.derived["aod_550"])


def test_site_out_of_range_is_one_line():
    obs, info, model = _sky()
    with pytest.raises(InputError, match="altitude_m = 12000 is outside"):
        fit_observation(obs, info, free=("c", "v"), model=model, fixed={"altitude_m": 12000.0})


def test_scene_observer_block():
    sun = {"zenith_deg": 40.0, "azimuth_deg": 120.0}
    sc = load_scene(overrides={"sun": sun, "observer": {"altitude_m": 1449, "pressure_hpa": 851.0}})
    assert sc.site_fixed() == {"altitude_m": 1449.0, "pressure_hpa": 851.0}
    assert sc.to_dict()["observer"] == {"altitude_m": 1449.0, "pressure_hpa": 851.0}
    assert load_scene(overrides={"sun": sun}).site_fixed() == {}
    timed = {"time": "2013-05-27T15:45:00Z", "latitude_deg": 42.44, "longitude_deg": -76.48, "altitude_m": 250}
    assert load_scene(overrides={"sun": timed}).site_fixed() == {"altitude_m": 250.0}
    for bad, words in (({"altitude_m": 9000}, "outside"), ({"pressure_hpa": 2000}, "outside"),
                       ({"altitude": 3}, "unknown key 'altitude'"), (3, "must be an object")):
        with pytest.raises(InputError, match=words):
            load_scene(overrides={"sun": sun, "observer": bad})
    with pytest.raises(InputError, match="differ"):
        load_scene(overrides={"sun": timed, "observer": {"altitude_m": 100}})


def test_kider_scene_has_the_estimated_altitude(shared_dir, tmp_path):
    from fitting import kider_to_csv

    folder = shared_dir / "data/external/kider-cornell-2013/extracted/2013-05-27___11.45.00"
    _, scene_path = kider_to_csv(folder, tmp_path)
    scene = json.loads(scene_path.read_text())
    assert scene["observer"]["altitude_m"] == KIDER_ALTITUDE_M == 250.0
    assert load_scene(scene_path).site_fixed() == {"altitude_m": 250.0}
