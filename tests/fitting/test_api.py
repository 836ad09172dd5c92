"""API level: spectra round trip, AERONET Haifa end to end, float64 guard, model choice."""

import datetime as dt

import jax
import numpy as np
import pytest

import atmos_jax as aj
from fitting import InputError, fit_aeronet, fit_spectra, model_from_name
from fitting._io_spectra import SkySpectra
from fitting._parameters import aod_per_unit_c
from fitting._scene import load_scene

WL = (440.0, 500.0, 675.0, 870.0)


def test_spectra_round_trip_absolute_units():
    truth = {"v": 3.1, "g": 0.72}
    truth["c"] = 0.25 / float(aod_per_unit_c(truth["v"], 0.6777))
    sc = load_scene(overrides={"sun": {"zenith_deg": 45.0, "azimuth_deg": 180.0},
                               "radiance_units": "W m-2 sr-1 nm-1"})
    zen, az = np.meshgrid([10.0, 30.0, 45.0, 60.0, 75.0], [150.0, 170.0, 200.0, 240.0, 300.0, 0.0, 90.0])
    zen, az = zen.ravel(), az.ravel()
    model = model_from_name("fast").replace(spectral="spectrum", wavelengths_nm=WL)
    dirs = aj.direction_from_angles(np.radians(zen), np.radians(az))
    rad = np.asarray(aj.sky_radiance(dirs, aj.sun_direction(45.0, 180.0), aj.Params(**truth), model))
    rad = rad * aj.solar_irradiance_at(WL, 10.0)[None, :]  # no date: Earth-Sun factor 1
    rng = np.random.default_rng(5)
    sigma = 0.03 * rad
    noisy = rad + sigma * rng.standard_normal(rad.shape)
    sp = SkySpectra(np.tile(WL, zen.size), np.repeat(zen, 4), np.repeat(az, 4), noisy.ravel(), sigma.ravel())
    res = fit_spectra(sp, sc, model=model_from_name("fast"))
    assert res.status == "converged" and res.free == ("c", "v", "g")
    assert not res.diagnostics.covariance_scaled  # sigma given: calibrated
    for name in ("c", "v", "g"):
        v, s = res.diagnostics.values[name], res.diagnostics.std[name]
        assert abs(v - truth[name]) < 3.5 * s, (name, v, s, truth[name])


def test_float64_is_required():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(RuntimeError, match="float64"):
            fit_spectra("x.csv", None)
    finally:
        jax.config.update("jax_enable_x64", True)


def test_model_from_name_names_and_json():
    # "auto" depends on the scene: no fixed configuration stands for it (no silent fallback)
    with pytest.raises(InputError, match="auto"):
        model_from_name("auto")
    assert model_from_name('{"nodes": 5}').nodes == 5
    with pytest.raises(InputError):
        model_from_name('{"nodes": "many"')
    with pytest.raises(InputError):
        model_from_name('{"geometry": "flat-earth"}')


def test_aeronet_haifa_sequence_end_to_end(shared_dir):
    path = (shared_dir / "data/external/aeronet-technion-haifa/data/aeronet/2017_09/"
            "170901_170930_Technion_Haifa_IL.alm")
    # sky radiances only: with the direct-sun AOD and ssa free (the default) this sequence's "fast" fit
    # stops at the step limit even after its restart (a known, reported problem of the joint fit)
    (res,) = fit_aeronet(path, "2017-09-05T05:46:19Z", model=model_from_name("fast"), direct=None)
    assert res.status.startswith("converged")  # real data: a poor-fit warning may qualify it
    ref = res.reference
    assert ref["available"] and ref["alpha440_870"] == pytest.approx(1.027814)
    d = res.to_dict()
    assert d["reference"]["ours"]["aod440"]["value"] > 0
    assert d["observation"]["sequence_start"].startswith("2017-09-05T05:46:19")
    assert len(d["observation"]["wavelengths_nm"]) == 5  # default channels 440-1020 nm (1640 dropped)
    assert dt.datetime.fromisoformat(ref["time"]).hour == 5


def test_auto_model_for_measured_directions_judges_the_lowest_sun_at_the_measured_band_edges():
    from fitting._model_choice import auto_model_directions

    views = np.asarray(aj.direction_from_angles(np.radians([0.0, 10.0, 20.0, 20.0]), np.radians([0.0, 90.0, 180.0,
                                                                                                  180.0])))
    suns = np.asarray([aj.sun_direction(20.0, 180.0), aj.sun_direction(25.0, 182.0)])
    notes = []
    # the quadrature alone (multiple_scattering="off"): what is judged here is which sun and bands; that
    # multiple scattering is switched on against the all-physics reference is tests/atmos_jax/test_auto.py's
    # and the AERONET default-path test's (tests/fitting/test_real_data.py)
    mdl, facts = auto_model_directions(aj.Model(), views, suns, (440.0, 675.0, 870.0, 1020.0), notes,
                                       multiple_scattering="off")
    assert facts["judged_sun_zenith_deg"] == pytest.approx(25.0, abs=1e-6)
    assert facts["judged_wavelengths_nm"] == [440.0, 870.0, 1020.0]
    assert facts["met"] and facts["error_rms"] <= facts["tolerance"]
    assert mdl.geometry == "plane-parallel"  # high sun, upward views
    assert notes and notes[0].startswith("model auto: plane-parallel")


def test_default_free_set_of_a_photo_follows_the_aureole():
    """g is fitted by default only when the aureole is in view (>= 20 fitted samples within 30 deg of the sun)."""
    from fitting._fit_image import AUREOLE_DEG, AUREOLE_MIN_SAMPLES, default_free_image

    sun = np.asarray(aj.sun_direction(40.0, 180.0))
    near = np.asarray(aj.direction_from_angles(np.radians(np.linspace(25.0, 55.0, 40)), np.radians(180.0)))
    far = np.asarray(aj.direction_from_angles(np.radians(np.linspace(0.0, 80.0, 40)), 0.0))  # >= 40 deg away
    names, note = default_free_image(np.concatenate([near, far]), sun)
    assert names == ("c", "v", "g") and "aureole is in view" in note
    names, note = default_free_image(far, sun)
    assert names == ("c", "v") and "not in view" in note and f"{AUREOLE_DEG:g} deg" in note
    few = near[np.abs(near @ sun) >= np.cos(np.radians(AUREOLE_DEG))][: AUREOLE_MIN_SAMPLES - 1]
    assert default_free_image(np.concatenate([few, far]), sun)[0] == ("c", "v")
