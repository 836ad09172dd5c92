"""Extinction, optical mass/length (eqs. 3, 5, 6), Chapman function, eq. (15)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj

R = aj.EARTH_RADIUS_M


def test_extinction_optical_mass_length():
    assert float(aj.extinction(2e-5, 5e4)) == pytest.approx(np.exp(-1.0))
    x, w = np.polynomial.legendre.leggauss(32)
    s = 3000.0
    xs = 0.5 * (x + 1) * s
    rho = 1.2 * np.exp(-xs / 8000.0)
    m = aj.optical_mass(jnp.asarray(rho), jnp.asarray(0.5 * w * s))
    assert float(m) == pytest.approx(1.2 * 8000.0 * (1 - np.exp(-s / 8000.0)), rel=1e-12)
    assert float(aj.optical_length(m, 1.2)) == pytest.approx(8000.0 * (1 - np.exp(-s / 8000.0)), rel=1e-12)


@pytest.mark.parametrize("H", [8000.0, 1200.0])
@pytest.mark.parametrize("mu", [1.0, 0.7, 0.3, 0.1, 0.02, 0.0, -0.01])
def test_chapman_optical_length_matches_quadrature(H, mu):
    h = 2000.0
    a = aj.optical_length_to_top_spherical(R + h, mu, H, R)
    b = aj.optical_length_to_top_quadrature(R + h, mu, H, R, R + aj.ATMOSPHERE_HEIGHT_M, 512)
    assert float(a) == pytest.approx(float(b), rel=6e-4)


def test_chapman_zenith_is_exact_and_horizon_known():
    assert float(aj.chapman_function(800.0, 1.0)) == pytest.approx(1.0, rel=1e-12)
    assert float(aj.chapman_function(800.0, 0.0)) == pytest.approx(np.sqrt(np.pi * 800 / 2), rel=1e-12)


def test_ray_hitting_ground_is_opaque():
    l = aj.optical_length_to_top_spherical(R + 100.0, -0.2, 8000.0, R)
    assert float(l) > 1e20
    g = jax.grad(lambda m: aj.optical_length_to_top_spherical(R + 100.0, m, 8000.0, R))(-0.2)
    assert np.isfinite(float(g))


def test_eq15_closed_form_against_quadrature_of_constant_column():
    # constant density, no sun attenuation: L = E beta(w) int_0^s exp(-beta x) dx
    beta, beta_ang, s = 2.3e-5, 1.1e-6, 40_000.0
    x, w = np.polynomial.legendre.leggauss(40)
    xs = 0.5 * (x + 1) * s
    quad = beta_ang * np.sum(0.5 * s * w * np.exp(-beta * xs))
    assert float(aj.inscattering_constant_density(1.0, beta_ang, beta, s)) == pytest.approx(quad, rel=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_eq15_limit_beta_to_zero(dtype):
    f = lambda b: aj.inscattering_constant_density(1.0, jnp.asarray(1e-6, dtype), b, jnp.asarray(1e4, dtype))
    lim = 1e-6 * 1e4
    eps = float(jnp.finfo(dtype).eps)
    for b in [0.0, 1e-12, 1e-9]:
        assert float(f(jnp.asarray(b, dtype))) == pytest.approx(lim * (1 - b * 1e4 / 2), rel=4 * eps)
    d = jax.grad(f)(jnp.asarray(0.0, dtype))
    assert float(d) == pytest.approx(-1e-6 * 1e4 * 1e4 / 2, rel=1e-5)


def test_path_length_zero_gives_no_inscattering():
    assert float(aj.inscattering_constant_density(1.0, 1e-6, 1e-5, 0.0)) == 0.0


def test_eq13_14():
    assert float(aj.radiance_along_ray(0.5, 2.0, 0.25)) == 1.25
    assert float(aj.sky_radiance_from_inscattering(0.3)) == pytest.approx(0.3)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_chapman_erfcx_polynomial_within_its_stated_error(dtype):
    """The erfcx polynomial behind chapman_from_p: within 1.3e-7 of scipy's erfcx on [0, 1e8] (float32's
    rounding on top in float32); test_chapman_zenith_is_exact_and_horizon_known checks its two exact ends."""
    import scipy.special

    from atmos_jax._optical import chapman_from_p

    y = np.concatenate([np.linspace(0.0, 10.0, 4001), np.geomspace(10.0, 1e8, 400)])
    # Ch = sqrt(pi) L(Y) / (p + 2 mu) with L(Y) ~ (1 + 2 y) erfcx(y), y = mu / p: at p = 1, Ch = sqrt(pi) erfcx(mu)
    p = jnp.ones(y.shape, dtype)
    ch = np.asarray(chapman_from_p(p, jnp.asarray(y, dtype)), np.float64)
    expected = np.sqrt(np.pi) * scipy.special.erfcx(y)  # Ch at p = 1: sqrt(pi) erfcx(mu / p) / p
    tol = 1.3e-7 if dtype == jnp.float64 else 1.3e-7 + 8 * float(jnp.finfo(dtype).eps)
    assert np.max(np.abs(ch / expected - 1.0)) < tol
