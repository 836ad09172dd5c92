"""Observer altitude and surface pressure: the Rayleigh column scales with pressure, the site's checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax._band_optics import band_coefficients, ozone_air_mass


def test_standard_pressure():
    assert float(aj.standard_pressure_hpa(0.0)) == pytest.approx(1013.25)
    # U.S. Standard Atmosphere 1976: 898.76 hPa at 1 km, 795.01 hPa at 2 km
    assert float(aj.standard_pressure_hpa(1000.0)) == pytest.approx(898.76, abs=0.05)
    assert float(aj.standard_pressure_hpa(2000.0)) == pytest.approx(795.01, abs=0.1)


@pytest.mark.parametrize("pressure", [600.0, 845.6, 1013.25, 1050.0])
def test_rayleigh_optical_depth_scales_with_pressure(pressure):
    wl = np.array([440e-9, 550e-9, 870e-9])
    sea = np.asarray(aj.rayleigh_optical_depth(aj.Params(), wl))
    here = np.asarray(aj.rayleigh_optical_depth(aj.Params(pressure_hpa=pressure), wl))
    np.testing.assert_allclose(here / sea, pressure / 1013.25, rtol=1e-6)
    # every radiance path takes its columns from band_coefficients: the same factor there
    model = aj.Model(spectral="spectrum", wavelengths_nm=(440.0, 550.0, 870.0))
    s0 = band_coefficients(aj.Params(), model, jnp.asarray(wl))
    s1 = band_coefficients(aj.Params(pressure_hpa=pressure), model, jnp.asarray(wl))
    np.testing.assert_allclose(np.asarray(s1[0]) / np.asarray(s0[0]), pressure / 1013.25, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(s1[1]), np.asarray(s0[1]), rtol=1e-12)  # the aerosol is unchanged


def test_pressure_follows_altitude_unless_given():
    p = aj.Params(altitude_m=1449.0)
    assert float(p.pressure_hpa) == pytest.approx(float(aj.standard_pressure_hpa(1449.0)))
    # the number: at 1449 m the Rayleigh column is about 16 % smaller
    assert float(aj.pressure_factor(p)) == pytest.approx(0.84, abs=0.002)
    assert float(aj.Params(altitude_m=1449.0, pressure_hpa=860.0).pressure_hpa) == 860.0
    assert float(p.replace(altitude_m=0.0).pressure_hpa) == pytest.approx(1013.25)
    assert float(p.replace(altitude_m=0.0, pressure_hpa=900.0).pressure_hpa) == 900.0
    assert float(p.replace(v=3.0).pressure_hpa) == pytest.approx(float(p.pressure_hpa))  # other fields keep it


@pytest.mark.parametrize("kw", [{"altitude_m": 9000.0}, {"altitude_m": -600.0}, {"pressure_hpa": 50.0},
                                {"pressure_hpa": 1200.0}])
def test_site_out_of_range_is_refused(kw):
    with pytest.raises(ValueError, match="outside"):
        aj.Params(**kw)
    with pytest.raises(ValueError, match="outside"):
        aj.Params().replace(**kw)


def test_higher_observer_sees_less_rayleigh_and_more_direct_sun():
    model = aj.Model(spectral="spectrum", wavelengths_nm=(440.0, 870.0), geometry="plane-parallel", nodes=4)
    sun = aj.sun_direction(50.0, 180.0)
    dirs = aj.direction_from_angles(jnp.radians(jnp.array([30.0, 70.0])), jnp.radians(jnp.array([0.0, 90.0])))
    clean = aj.Params(c=0.0)
    low = np.asarray(aj.sky_radiance(dirs, sun, clean, model))
    high = np.asarray(aj.sky_radiance(dirs, sun, clean.replace(altitude_m=1500.0), model))
    ratio = float(aj.pressure_factor(clean.replace(altitude_m=1500.0)))
    # an optically thin Rayleigh sky at 870 nm is nearly proportional to the column
    assert high[:, 1] / low[:, 1] == pytest.approx(np.full(2, ratio), rel=0.02)
    assert np.all(high[:, 0] < low[:, 0])
    t0 = np.asarray(aj.transmittance(sun, clean, model))
    t1 = np.asarray(aj.transmittance(sun, clean.replace(altitude_m=1500.0), model))
    np.testing.assert_allclose(np.log(t1) / np.log(t0), ratio, rtol=2e-3)  # spherical, from R + 1500 m


def test_gradients_in_the_site_are_finite():
    model = aj.Model(spectral="spectrum", wavelengths_nm=(440.0,), geometry="plane-parallel", nodes=3)
    sun = aj.sun_direction(40.0, 180.0)
    d = aj.direction_from_angles(0.6, 0.3)

    def f(alt, pres):
        return aj.sky_radiance(d, sun, aj.Params(altitude_m=alt, pressure_hpa=pres), model).sum()

    ga, gp = jax.grad(f, argnums=(0, 1))(jnp.asarray(1000.0), jnp.asarray(900.0))
    assert np.isfinite(float(ga)) and np.isfinite(float(gp)) and float(gp) > 0.0
    assert np.isfinite(float(jax.grad(lambda a: aj.standard_pressure_hpa(a))(8000.0)))


def test_ozone_layer_above_the_observer():
    m0, m1 = (float(ozone_air_mass(jnp.asarray(0.3), "spherical", a)) for a in (0.0, 2000.0))
    # the layer 2 km nearer: its air mass is closer to the plane-parallel 1/mu, still below it
    assert 1.0 < m0 < m1 < 1.0 / 0.3
