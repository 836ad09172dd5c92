"""Phase functions (eqs. 1, 2 and variants): normalisation, known values, hard cases."""

import functools
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj


@functools.lru_cache(maxsize=None)
def _nodes(n):
    return np.polynomial.legendre.leggauss(n)


def _sphere_integral(f, n=256):
    # integral over the sphere of f(cos theta): 2 pi int_{-1}^{1} f(mu) dmu, Gauss-Legendre on
    # [-1, 0.9] and [0.9, 1] (the forward peak gets its own panel)
    x, w = _nodes(n)
    total = 0.0
    for a, b in ((-1.0, 0.9), (0.9, 1.0)):
        xs = 0.5 * (b - a) * x + 0.5 * (b + a)
        total += 0.5 * (b - a) * np.sum(w * np.asarray(f(jnp.asarray(xs))))
    return float(2 * np.pi * total)


def test_rayleigh_normalised_and_value():
    assert _sphere_integral(aj.rayleigh_phase) == pytest.approx(1.0, rel=1e-10)
    assert float(aj.rayleigh_phase(0.0)) == pytest.approx(3 / (16 * np.pi))
    assert float(aj.rayleigh_phase(-1.0)) == pytest.approx(6 / (16 * np.pi))


@pytest.mark.parametrize("p_n", [0.0, 0.0279, 0.035, 0.1])
def test_depolarized_rayleigh_normalised(p_n):
    assert _sphere_integral(lambda c: aj.rayleigh_phase_depolarized(c, p_n)) == pytest.approx(1.0, rel=1e-10)


def test_depolarized_rayleigh_shape_035():
    # physics notes: proportional to 1 + 0.9324 cos^2 for p = 0.035
    f = aj.rayleigh_phase_depolarized
    ratio = (float(f(1.0, 0.035)) / float(f(0.0, 0.035))) - 1.0
    assert ratio == pytest.approx(0.9324, abs=2e-4)


@pytest.mark.parametrize("g", [-0.9, 0.0, 0.5, 0.95, 0.999])
def test_henyey_greenstein_normalised(g):
    # for strongly forward g the peak needs a fine grid near mu = 1: integrate in u = 1 - mu, log-spaced
    u = np.concatenate([[0.0], np.logspace(-12, np.log10(2.0), 200001)])
    mu = 1.0 - u
    f = np.asarray(aj.henyey_greenstein_phase(jnp.asarray(mu), g))
    val = 2 * np.pi * np.trapezoid(f, u)
    assert val == pytest.approx(1.0, rel=2e-4)


@pytest.mark.parametrize("g", [0.0, 0.5, 0.9])
def test_cornette_shanks_normalised(g):
    assert _sphere_integral(lambda c: aj.cornette_shanks_phase(c, g)) == pytest.approx(1.0, rel=1e-6)


def test_hg_isotropic_and_forward_value():
    assert float(aj.henyey_greenstein_phase(0.3, 0.0)) == pytest.approx(1 / (4 * np.pi))
    g = 0.7
    expect = (1 - g * g) / (4 * np.pi * (1 - g) ** 3)
    assert float(aj.henyey_greenstein_phase(1.0, g)) == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_hg_g_near_one_at_the_sun_finite_with_gradients(dtype):
    c = jnp.asarray(1.0, dtype)
    g = jnp.asarray(0.999, dtype)
    val = aj.henyey_greenstein_phase(c, g)
    dg, dc = jax.grad(aj.henyey_greenstein_phase, argnums=(1, 0))(c, g)
    assert np.isfinite(float(val)) and float(val) > 1e4
    assert np.isfinite(float(dg)) and np.isfinite(float(dc))
    expect = (1 + 0.999) / (4 * np.pi * (1 - 0.999) ** 2)
    assert float(val) == pytest.approx(expect, rel=1e-3 if dtype == jnp.float32 else 1e-9)
