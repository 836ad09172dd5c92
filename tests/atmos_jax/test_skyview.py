"""Sky-view table: interpolation error against the direct model, exact phases, gradients."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import build_skyview, render_skyview, skyview_radiance

Z, A = np.meshgrid(np.deg2rad(np.linspace(0, 89.5, 15)), np.deg2rad(np.arange(0, 360, 20)), indexing="ij")
VIEWS = jnp.asarray(np.asarray(aj.direction_from_angles(Z, A)).reshape(-1, 3), jnp.float32)


@functools.partial(jax.jit, static_argnums=3)
def _direct(v, s, p, m):
    return aj.sky_radiance(v, s, p, m)


@pytest.mark.parametrize("sun_zenith", [30.0, 70.0])
def test_table_matches_direct_model(sun_zenith):
    sun = jnp.asarray(aj.sun_direction(sun_zenith, 200.0), jnp.float32)
    p = aj.Params.from_turbidity(3.0)
    m = aj.Model(nodes=16)
    direct = np.asarray(_direct(VIEWS, sun, p, m))
    table = np.asarray(render_skyview(VIEWS, sun, p, aj.Model(nodes=16)))
    assert np.max(np.abs(table / direct - 1)) < 5e-3


def test_sun_direction_and_zenith_are_exact_in_phase():
    # looking at the sun: the aerosol forward peak comes from the exact phase function
    sun = jnp.asarray(aj.sun_direction(40.0, 90.0), jnp.float32)
    p = aj.Params(g=0.9)
    v = jnp.stack([sun, jnp.array([0.0, 0.0, 1.0], jnp.float32), jnp.array([0.0, -1.0, 0.0], jnp.float32)])
    direct = np.asarray(_direct(v, sun, p, aj.Model(nodes=16)))
    table = np.asarray(render_skyview(v, sun, p, aj.Model()))
    np.testing.assert_allclose(table, direct, rtol=5e-3)


def test_below_horizon_dark_and_gradient_finite():
    sun = jnp.asarray(aj.sun_direction(60.0, 0.0), jnp.float32)
    t = build_skyview(sun, aj.Params(), aj.Model(), n_zenith=16, n_azimuth=8)
    assert float(jnp.abs(skyview_radiance(t, jnp.array([[0.0, 0.6, -0.8]])).max())) == 0.0
    g = jax.grad(lambda c: render_skyview(VIEWS[:20], sun, aj.Params(c=c), aj.Model(), 16, 8, 8).sum())(1.3e-16)
    assert np.isfinite(float(g)) and float(g) > 0


def test_multiple_scattering_is_added_as_the_direct_model_adds_it():
    """The table holds single scattering; the SOS field, solved with it, adds what sky_radiance adds."""
    sun = jnp.asarray(aj.sun_direction(50.0, 200.0), jnp.float32)
    p = aj.Params.from_turbidity(3.0)  # as test_table_matches_direct_model: its single-scattering program is reused
    m = aj.Model(nodes=16, multiple_scattering="sos-fast")
    assert jax.eval_shape(lambda: build_skyview(sun, p, m)).ms_field is not None  # traced only: cheap
    assert jax.eval_shape(lambda: build_skyview(sun, p, aj.Model())).ms_field is None
    got = np.asarray(render_skyview(VIEWS, sun, p, m))
    direct = np.asarray(_direct(VIEWS, sun, p, m))
    single = np.asarray(_direct(VIEWS, sun, p, m.replace(multiple_scattering="none")))
    assert (got - single > 0.05 * single).any()  # the multiple-scattered part is there, and large
    assert np.max(np.abs(got / direct - 1)) < 5e-3
