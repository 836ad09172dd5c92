"""Hard cases: finite values AND finite gradients w.r.t. every parameter, float32 and float64.

Horizon views (exactly, and 2 deg below), sun at and 3 deg below the horizon,
view straight at the sun with g = 0.999, zero aerosol, v at 2 and 5, p_n at 0
and at its bound, 360 and 830 nm; plus property tests over the parameter box.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import atmos_jax as aj

SUN_ZENITHS = {"high": 30.0, "at_horizon": 90.0, "below_horizon": 93.0}


def _views(sun_zen):
    sun = np.asarray(aj.sun_direction(sun_zen, 180.0), np.float64)
    dirs = [
        [0.0, 1.0, 0.0],  # exactly on the horizon (north)
        [0.0, -1.0, 0.0],  # exactly on the horizon (toward the sun's azimuth)
        list(np.asarray(aj.direction_from_angles(np.deg2rad(92.0), 0.0))),  # 2 deg below
        [0.0, 0.0, 1.0],  # zenith
        list(sun / np.linalg.norm(sun)),  # straight at the sun
    ]
    return jnp.asarray(dirs), jnp.asarray(sun)


MODELS = {
    "spherical": aj.Model(),
    "plane-parallel": aj.Model(geometry="plane-parallel"),
    "closed-form": aj.Model(density="constant", integration="closed-form", geometry="plane-parallel"),
    "spectral-edges": aj.Model(spectral="spectrum", wavelengths_nm=(360.0, 830.0)),
}

PARAMS = {
    "standard": dict(c=13e-17, v=4.0, K=0.6777, p_n=0.0279, g=0.76),
    "g_near_one": dict(c=13e-17, v=4.0, K=0.6777, p_n=0.0279, g=0.999),
    "zero_aerosol": dict(c=0.0, v=4.0, K=0.6777, p_n=0.0279, g=0.76),
    "v2_pn0": dict(c=6e-17, v=2.0, K=0.656, p_n=0.0, g=0.5),
    "v5_pn_bound": dict(c=25e-17, v=5.0, K=0.69, p_n=0.1, g=0.0),
}


@functools.partial(jax.jit, static_argnums=(3,))
def _value_and_jac(x, views, sun, model):
    def f(x):
        p = aj.Params(c=x[0] * 1e-17, v=x[1], K=x[2], p_n=x[3], g=x[4])
        return aj.sky_radiance(views, sun, p, model)

    return f(x), jax.jacfwd(f)(x)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64], ids=["f32", "f64"])
@pytest.mark.parametrize("model_name", list(MODELS))
def test_hard_cases_finite_values_and_gradients(dtype, model_name):
    model = MODELS[model_name]
    for sun_name, sun_zen in SUN_ZENITHS.items():
        views, sun = _views(sun_zen)
        for pname, pd in PARAMS.items():
            x = jnp.asarray([pd["c"] * 1e17, pd["v"], pd["K"], pd["p_n"], pd["g"]], dtype)
            val, jac = _value_and_jac(x, views.astype(dtype), sun.astype(dtype), model)
            where = f"{model_name}/{sun_name}/{pname}"
            assert val.dtype == dtype, where
            assert np.all(np.isfinite(np.asarray(val))), where
            assert np.all(np.asarray(val) >= 0), where
            assert np.all(np.isfinite(np.asarray(jac))), where
            assert np.all(np.asarray(val)[2] == 0), where  # below the horizon: ground, no sky


def test_view_at_the_sun_with_strong_forward_peak_is_bright_but_finite():
    views, sun = _views(30.0)
    val, _ = _value_and_jac(jnp.asarray([13.0, 4.0, 0.6777, 0.0279, 0.999]), views, sun, MODELS["spherical"])
    at_sun, zenith = np.asarray(val)[4], np.asarray(val)[3]
    assert np.all(at_sun > 100 * zenith)


def test_transmittance_hard_cases_finite():
    for zen in (0.0, 89.9, 90.0, 93.0):
        for model in (aj.Model(), aj.Model(geometry="plane-parallel")):
            f = lambda c: aj.transmittance(aj.sun_direction(zen, 0.0), aj.Params(c=c * 1e-17), model)
            t = f(13.0)
            g = jax.jacfwd(f)(13.0)
            assert np.all(np.isfinite(np.asarray(t))) and np.all(np.asarray(t) >= 0) and np.all(np.asarray(t) <= 1)
            assert np.all(np.isfinite(np.asarray(g)))


@functools.partial(jax.jit, static_argnums=(3,))
def _radiance(x, views, sun, model):
    p = aj.Params(c=x[0] * 1e-17, v=x[1], K=x[2], p_n=x[3], g=x[4])
    return aj.sky_radiance(views, sun, p, model)


_PROP_VIEWS = jnp.asarray(
    aj.direction_from_angles(np.deg2rad(np.linspace(0, 90, 16)), np.deg2rad(np.linspace(0, 359, 16)))
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    c=st.floats(0.0, 30.0),
    v=st.floats(2.0, 5.0),
    K=st.floats(0.6, 0.75),
    p_n=st.floats(0.0, 0.1),
    g=st.floats(-0.9, 0.999),
    sun_zen=st.floats(0.0, 93.0),
    sun_az=st.floats(0.0, 360.0),
)
def test_property_outputs_finite_and_non_negative(c, v, K, p_n, g, sun_zen, sun_az):
    x = jnp.asarray([c, v, K, p_n, g])
    L = np.asarray(_radiance(x, _PROP_VIEWS, aj.sun_direction(sun_zen, sun_az), aj.Model()))
    assert np.all(np.isfinite(L)) and np.all(L >= 0)
