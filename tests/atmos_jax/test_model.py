"""sky_radiance / transmittance: limits, convergence, geometry, dtypes and gradients."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import atmos_jax as aj

# A fixed set of 24 view directions (zenith 0..90 deg, three azimuths): one shape -> one compile per model.
_ZEN = np.deg2rad(np.array([0.0, 20.0, 45.0, 70.0, 85.0, 89.0, 89.9, 90.0]))
_AZ = np.deg2rad(np.array([135.0, 225.0, 315.0]))
DIRS = np.stack(np.meshgrid(_ZEN, _AZ, indexing="ij"), -1).reshape(-1, 2)
VIEWS = np.array(aj.direction_from_angles(DIRS[:, 0], DIRS[:, 1]))
_H = np.isclose(DIRS[:, 0], np.pi / 2)
VIEWS[_H] = np.stack([np.sin(DIRS[_H, 1]), np.cos(DIRS[_H, 1]), np.zeros(_H.sum())], -1)  # exactly on the horizon

REFERENCE = aj.Model(sun_path="quadrature", nodes=192, sun_nodes=96)


@functools.partial(jax.jit, static_argnums=3)
def radiance(views, sun, params, model):
    return aj.sky_radiance(views, sun, params, model)


def test_pure_rayleigh_plane_parallel_matches_analytic():
    # c = 0, plane-parallel exponential: L = P(theta) tau/mu e^{-tau/mu0} (1 - e^{-k}) / k, k = tau (1/mu - 1/mu0)
    p = aj.Params(c=0.0)
    m = aj.Model(geometry="plane-parallel", nodes=16, rayleigh_phase="seed")
    sun = aj.sun_direction(40.0, 180.0)
    v = VIEWS[DIRS[:, 0] < np.deg2rad(80)]
    L = np.asarray(radiance(jnp.asarray(v), sun, p, m))
    wl = np.array(aj.rgb_wavelengths())
    tau = np.asarray(aj.rayleigh_optical_depth(p, jnp.asarray(wl)))
    mu, mu0 = v[:, 2:3], np.cos(np.deg2rad(40.0))
    cos_t = v @ np.asarray(sun)
    k = tau * (1 / mu - 1 / mu0)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(np.abs(k) < 1e-9, 1.0, -np.expm1(-k) / k)
    expect = np.asarray(aj.rayleigh_phase(cos_t))[:, None] * tau / mu * np.exp(-tau / mu0) * frac
    np.testing.assert_allclose(L, expect, rtol=2e-5)


def test_zero_aerosol_is_rayleigh_only():
    sun = aj.sun_direction(50.0, 135.0)
    m = aj.Model()
    with_c0 = radiance(jnp.asarray(VIEWS), sun, aj.Params(c=0.0, g=0.9), m)
    with_other_g = radiance(jnp.asarray(VIEWS), sun, aj.Params(c=0.0, g=0.1, v=2.5), m)
    np.testing.assert_allclose(np.asarray(with_c0), np.asarray(with_other_g), rtol=1e-12)
    high = DIRS[:, 0] < np.deg2rad(80)
    assert np.all(np.asarray(with_c0)[high, 2] > np.asarray(with_c0)[high, 0])  # blue sky away from the horizon


def test_below_horizon_is_dark():
    sun = aj.sun_direction(50.0, 135.0)
    below = aj.direction_from_angles(np.deg2rad([92.0, 120.0, 180.0]), 0.0)
    views = jnp.asarray(VIEWS).at[:3].set(below)
    assert np.all(np.asarray(radiance(views, sun, aj.Params(), aj.Model()))[:3] == 0.0)


def test_quadrature_converges_with_nodes():
    sun = aj.sun_direction(75.0, 135.0)
    p = aj.Params.from_turbidity(3.0)
    ref = np.asarray(radiance(jnp.asarray(VIEWS), sun, p, REFERENCE))
    errs = []
    for n in (4, 8, 32):
        L = np.asarray(radiance(jnp.asarray(VIEWS), sun, p, aj.Model(nodes=n)))
        errs.append(np.max(np.abs(L / ref - 1)))
    assert errs[0] > errs[2]
    assert errs[1] < 0.01  # default configuration: < 1 % max over the dome, horizon included
    assert errs[2] < 2e-3


def test_spherical_approaches_plane_parallel_for_high_sun():
    sun = aj.sun_direction(10.0, 0.0)
    p = aj.Params.from_turbidity(2.5)
    v = jnp.asarray(VIEWS[DIRS[:, 0] <= np.deg2rad(45)])
    sph = np.asarray(radiance(v, sun, p, aj.Model(nodes=16)))
    pp = np.asarray(radiance(v, sun, p, aj.Model(nodes=16, geometry="plane-parallel")))
    np.testing.assert_allclose(sph, pp, rtol=3e-3)
    # and they differ for a low sun, where the Earth's curvature matters on the sun path
    low = aj.sun_direction(85.0, 0.0)
    a = np.asarray(radiance(v, low, p, aj.Model(nodes=16)))
    b = np.asarray(radiance(v, low, p, aj.Model(nodes=16, geometry="plane-parallel")))
    assert np.max(np.abs(a / b - 1)) > 0.05


def test_closed_form_constant_density_is_finite_and_close_to_exponential_at_zenith():
    sun = aj.sun_direction(30.0, 0.0)
    p = aj.Params.from_turbidity(2.0)
    cf = aj.Model(density="constant", integration="closed-form", geometry="plane-parallel")
    zen = jnp.asarray([[0.0, 0.0, 1.0]])
    a = float(radiance(zen, sun, p, cf)[0, 1])
    b = float(radiance(zen, sun, p, aj.Model(geometry="plane-parallel", nodes=16))[0, 1])
    assert a == pytest.approx(b, rel=0.02)  # same columns, profile shape matters little at zenith


def test_transmittance_beer_lambert_zenith():
    p = aj.Params.from_turbidity(3.0)
    wl = np.array(aj.rgb_wavelengths())
    tau = np.asarray(aj.rayleigh_optical_depth(p, jnp.asarray(wl))) + np.asarray(aj.aerosol_optical_depth(p, jnp.asarray(wl)))
    t = np.asarray(aj.transmittance(aj.sun_direction(0.0, 0.0), p, aj.Model()))
    np.testing.assert_allclose(t, np.exp(-tau), rtol=1e-6)
    t60 = np.asarray(aj.transmittance(aj.sun_direction(60.0, 0.0), p, aj.Model(geometry="plane-parallel")))
    np.testing.assert_allclose(t60, np.exp(-2 * tau), rtol=1e-9)


def test_model_validation_messages():
    with pytest.raises(ValueError, match="geometry"):
        aj.Model(geometry="flat")
    with pytest.raises(ValueError, match="closed-form"):
        aj.Model(density="constant")
    with pytest.raises(ValueError, match="wavelengths_nm"):
        aj.Model(spectral="spectrum")
    assert hash(aj.Model()) == hash(aj.Model())


def test_spectrum_mode_and_absolute_units():
    wl = (360.0, 440.0, 550.0, 830.0)
    m = aj.Model(spectral="spectrum", wavelengths_nm=wl)
    ma = m.replace(solar="astm-g173")
    sun = aj.sun_direction(40.0, 90.0)
    v = jnp.asarray(VIEWS[:4])
    L = np.asarray(aj.sky_radiance(v, sun, aj.Params(), m))
    La = np.asarray(aj.sky_radiance(v, sun, aj.Params(), ma))
    np.testing.assert_allclose(La / L, np.broadcast_to(aj.solar_spectrum(wl), L.shape), rtol=1e-6)
    assert L.shape == (4, 4) and np.all(np.isfinite(L)) and np.all(L > 0)


def test_colour_output_is_weighted_spectrum():
    m = aj.Model(spectral="linear-srgb", n_bands=16)
    v = jnp.asarray(VIEWS[:3])
    sun = aj.sun_direction(40.0, 90.0)
    rgb = np.asarray(aj.sky_radiance(v, sun, aj.Params(), m))
    spec = np.asarray(aj.sky_spectral_radiance(v, sun, aj.Params(), m))
    np.testing.assert_allclose(rgb, spec @ m.channel_weights().T, rtol=1e-10)
    assert np.all(rgb[:, 2] > rgb[:, 0])  # the clear sky is blue


def test_float32_agrees_with_float64_on_standard_sky():
    sun = aj.sun_direction(45.0, 180.0)
    p = aj.Params.from_turbidity(3.0)
    v64 = jnp.asarray(VIEWS, jnp.float64)
    L64 = np.asarray(radiance(v64, jnp.asarray(sun, jnp.float64), p, aj.Model()))
    L32 = np.asarray(radiance(v64.astype(jnp.float32), jnp.asarray(sun, jnp.float32), p.astype(jnp.float32), aj.Model()))
    assert L32.dtype == np.float32
    np.testing.assert_allclose(L32, L64, rtol=2e-4, atol=1e-7)


def test_gradients_match_finite_differences_float64():
    sun = aj.sun_direction(50.0, 135.0)
    v = jnp.asarray(VIEWS[::3])
    base = aj.Params.from_turbidity(3.0, v=3.5, g=0.7)

    @jax.jit
    def f(x):
        p = base.replace(c=x[0] * 1e-17, v=x[1], K=x[2], p_n=x[3], g=x[4])
        return aj.sky_radiance(v, sun, p, aj.Model())

    x0 = jnp.asarray([13.0, 3.5, 0.6777, 0.0279, 0.7])
    check_grads(f, (x0,), order=1, modes=["fwd", "rev"], eps=1e-5, atol=1e-8, rtol=1e-4)

    @jax.jit
    def t(x):
        p = base.replace(c=x[0] * 1e-17, v=x[1])
        return aj.transmittance(aj.sun_direction(70.0, 0.0), p, aj.Model())

    check_grads(t, (x0[:2],), order=1, modes=["fwd", "rev"], eps=1e-5, atol=1e-8, rtol=1e-4)


@pytest.mark.parametrize(
    "model",
    [aj.Model(), aj.Model(geometry="plane-parallel"), aj.Model(density="constant", integration="closed-form", geometry="plane-parallel"), aj.Model(ozone=True)],
    ids=["spherical", "plane-parallel", "closed-form", "ozone"],
)
def test_one_sun_per_direction_equals_separate_calls(model):
    v = jnp.asarray(VIEWS[:6])
    suns = jnp.stack([aj.sun_direction(z, a) for z, a in [(20, 0), (40, 90), (60, 180), (75, 270), (85, 45), (50, 135)]])
    p = aj.Params.from_turbidity(2.5)
    joint = np.asarray(aj.sky_radiance(v, suns, p, model))
    each = np.stack([np.asarray(aj.sky_radiance(v[i], suns[i], p, model)) for i in range(6)])
    # one sun per call takes the default's tiled kernel (inscattering_spherical: sun-path columns from a
    # Chebyshev fit, within 2e-5 of exact); one sun per direction the general quadrature
    np.testing.assert_allclose(joint, each, rtol=2e-5, atol=1e-14)


def test_scans_share_the_multiple_scattering_solve_per_sun():
    v = jnp.asarray(VIEWS[:5])
    suns = jnp.stack([aj.sun_direction(50.0, 135.0), aj.sun_direction(52.0, 137.0)])
    idx = jnp.asarray([0, 1, 0, 1, 1])
    m = aj.Model(multiple_scattering="sos-fast", spectral="spectrum", wavelengths_nm=(440.0, 870.0))
    p = aj.Params.from_turbidity(2.5)
    joint = np.asarray(jax.jit(aj.sky_radiance_scans, static_argnums=4)(v, suns, idx, p, m))
    each = np.asarray(jax.jit(aj.sky_radiance, static_argnums=3)(v, suns[idx], p, m))
    np.testing.assert_allclose(joint, each, rtol=2e-5)  # single scattering: one-sun kernel vs the general one
