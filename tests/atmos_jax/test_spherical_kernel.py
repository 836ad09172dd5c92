"""The default spherical kernel (inscattering_spherical): the general quadrature's values and gradients.

It must equal ``inscattering_quadrature`` (spherical, Chapman sun path) up to its sun-path fit,
below the horizon give 0, tile without seams, and differentiate like it (finite, same gradient).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax._band_optics import band_coefficients, band_wavelengths_m, phase_values
from atmos_jax._integrate import inscattering_quadrature, inscattering_spherical
from atmos_jax._optical import chapman_function
from atmos_jax._sun_path_fit import FIT_MU_MIN, fitted_sun_lengths

from ._jaxprs import equations

Z, A = np.meshgrid(np.deg2rad(np.r_[np.linspace(0, 88, 9), 89.5, 90.0, 93.0]), np.deg2rad(np.arange(0, 360, 30)),
                   indexing="ij")
VIEWS = np.asarray(aj.direction_from_angles(Z, A)).reshape(-1, 3)  # 144 directions, 12 below the horizon


def _inputs(v, sun, p, model):
    wl = band_wavelengths_m(model, v.dtype)
    sca_r, sca_m, ext_r, ext_m = band_coefficients(p, model, wl)
    cos_t = jnp.clip(v @ sun, -1.0, 1.0)
    pr, pm = phase_values(cos_t, p, model, per_band=True)
    return (v[:, 2], cos_t, sun[2], pr, pm, sca_r, sca_m, ext_r, ext_m, p.rayleigh_scale_height,
            p.aerosol_scale_height)


@functools.partial(jax.jit, static_argnames=("tile", "general"))
def _radiance(v, sun, p, *, tile=4096, general=False):
    args = _inputs(v, sun, p, aj.Model())
    if general:
        return inscattering_quadrature(*args, n_nodes=8, spherical=True, sun_path="chapman", n_sun=16)
    return inscattering_spherical(*args, n_nodes=8, tile_pixels=tile)


def test_sun_path_fit_against_chapman():
    h = jnp.linspace(0.0, 20e3, 21)[:, None] * jnp.ones((1, 41))
    for (lo, hi), tol in (((FIT_MU_MIN, 1.0), 1.5e-4), ((0.35, 0.64), 1e-5)):
        m = jnp.linspace(lo, hi, 41)[None, :] * jnp.ones((21, 1))
        rho_r, rho_m = jnp.exp(-h / 8000.0), jnp.exp(-h / 1200.0)
        fit_r, fit_m = fitted_sun_lengths(h, 1.0 / m, rho_r, rho_m, 8000.0, 1200.0, lo, hi)
        for fit, H, rho in ((fit_r, 8000.0, rho_r), (fit_m, 1200.0, rho_m)):
            exact = H * rho * chapman_function((aj.EARTH_RADIUS_M + h) / H, m)
            assert float(jnp.max(jnp.abs(fit / exact - 1.0))) < tol


@pytest.mark.parametrize("sun_zenith", [30.0, 84.0, 95.0])  # fitted sun path, exact Chapman fallback, sun set
def test_equals_general_quadrature_and_tiles_without_seams(sun_zenith):
    sun = jnp.asarray(aj.sun_direction(sun_zenith, 200.0))
    p = aj.Params.from_turbidity(4.0)
    v = jnp.asarray(VIEWS)
    fast = np.asarray(_radiance(v, sun, p))
    tiled = np.asarray(_radiance(v, sun, p, tile=40))  # 4 tiles, the last padded
    general = np.asarray(_radiance(v, sun, p, general=True))
    scale = np.abs(general).max(axis=0)
    assert np.abs(fast - general).max(axis=0).max() <= 2e-5 * scale.max()
    np.testing.assert_array_equal(fast[VIEWS[:, 2] < -1e-6], 0.0)
    np.testing.assert_allclose(tiled, fast, rtol=1e-5, atol=1e-12 * scale.max())
    assert (fast >= 0).all()


def test_gradient_matches_finite_differences_and_float32_runs():
    sun = jnp.asarray(aj.sun_direction(30.0, 200.0))  # the fitted sun path
    v = jnp.asarray(VIEWS)
    p = aj.Params.from_turbidity(4.0)
    grad = jax.grad(lambda p: _radiance(v, sun, p).sum())(p)
    assert all(np.isfinite(np.asarray(g)).all() for g in jax.tree_util.tree_leaves(grad))
    for name in ("c", "aerosol_scale_height", "rayleigh_scale_height"):
        x = float(getattr(p, name))
        step = 1e-5 * x
        up, down = (float(_radiance(v, sun, eqx_replace(p, name, x + d)).sum()) for d in (step, -step))
        np.testing.assert_allclose(float(getattr(grad, name)), (up - down) / (2 * step), rtol=1e-5)
    v32 = jnp.asarray(VIEWS, jnp.float32)
    out32 = np.asarray(_radiance(v32, sun.astype(jnp.float32), p.astype(jnp.float32), tile=40))
    assert out32.dtype == np.float32 and np.isfinite(out32).all()
    np.testing.assert_allclose(out32, np.asarray(_radiance(v, sun, p)), rtol=2e-4, atol=1e-9)


def eqx_replace(p, name, value):
    return eqx.tree_at(lambda q: getattr(q, name), p, jnp.asarray(value))


# frozen nodes (the fits' Jacobian) on the default kernel; moving nodes (every tangent branch) on the general one;
# the default kernel's reverse mode with moving nodes: test_gradient_matches_finite_differences_and_float32_runs
@pytest.mark.parametrize("geometry, differentiate_nodes", [("spherical", False), ("plane-parallel", True)])
def test_band_sums_jvp_forward_equals_reverse_and_finite_differences(geometry, differentiate_nodes):
    # the node sums' custom JVP (moments once per extinction tangent; symbolic zeros skipped for frozen nodes):
    # forward mode (jacfwd, as fits use) must equal reverse mode (its transpose) and, with the nodes moving,
    # central differences; frozen nodes stay within the quadrature's error of them
    sun = jnp.asarray(aj.sun_direction(50.0, 120.0))
    v = jnp.asarray(VIEWS[::5])
    model = aj.Model(geometry=geometry, differentiate_nodes=differentiate_nodes)
    theta0 = jnp.asarray([1.3, 4.0, 0.035, 1.2])  # c (1e-16), v, p_n, aerosol scale height (km)

    def radiance(theta):
        p = aj.Params(c=theta[0] * 1e-16, v=theta[1], p_n=theta[2], aerosol_scale_height=theta[3] * 1e3)
        return aj.sky_radiance(v, sun, p, model).reshape(-1)

    fwd = np.asarray(jax.jit(jax.jacfwd(radiance))(theta0))
    rev = np.asarray(jax.jit(jax.jacrev(radiance))(theta0))
    scale = np.abs(fwd).max(axis=0)
    assert np.all(scale > 0)
    np.testing.assert_allclose(fwd / scale, rev / scale, atol=1e-12)
    f = jax.jit(radiance)
    fd = np.stack([(np.asarray(f(theta0.at[i].mul(1 + 1e-6))) - np.asarray(f(theta0.at[i].mul(1 - 1e-6))))
                   / (2e-6 * float(theta0[i])) for i in range(4)], -1)
    np.testing.assert_allclose(fwd / scale, fd / scale, atol=1e-6 if differentiate_nodes else 2e-3)


def test_a_tile_below_the_horizon_is_skipped_with_the_same_values_and_gradient():
    """Tiles of 12 views: the last holds only the 12 views below the horizon, and its conditional returns 0
    without computing; values and gradient equal the one-tile evaluation."""
    sun = jnp.asarray(aj.sun_direction(30.0, 200.0))
    p = aj.Params.from_turbidity(4.0)
    v = jnp.asarray(VIEWS)
    assert (VIEWS[-12:, 2] < 0).all() and (VIEWS[:-12, 2] >= 0).all()
    tiled, whole = np.asarray(_radiance(v, sun, p, tile=12)), np.asarray(_radiance(v, sun, p))
    np.testing.assert_allclose(tiled, whole, rtol=1e-12, atol=0)
    assert (tiled[-12:] == 0).all() and (tiled[:-12] > 0).all()
    g_tiled = jax.grad(lambda q: _radiance(v, sun, q, tile=12).sum())(p)
    g_whole = jax.grad(lambda q: _radiance(v, sun, q).sum())(p)
    for name in ("c", "v", "g"):
        np.testing.assert_allclose(float(getattr(g_tiled, name)), float(getattr(g_whole, name)), rtol=1e-10)
    # the skip itself: the tile loop's body has a conditional on whether any of the tile's views is above the
    # horizon (a reduce_or), one branch filling zeros, the other computing the tile
    jaxpr = jax.make_jaxpr(lambda q: _radiance(v, sun, q, tile=12))(p).jaxpr
    bodies = [e.params["jaxpr"].jaxpr for e in equations(jaxpr) if e.primitive.name == "scan"]

    def zeros_only(branch):
        return {x.primitive.name for x in equations(branch.jaxpr)} <= {"broadcast_in_dim", "convert_element_type"}

    def producers(var, body):  # the primitives var is computed from within the body, nearest first
        for x in reversed(body.eqns):
            if var in x.outvars:
                return [x.primitive.name] + (producers(x.invars[0], body) if x.invars else [])
        return []

    skips = [e for body in bodies for e in body.eqns if e.primitive.name == "cond"
             and "reduce_or" in producers(e.invars[0], body)
             and sorted(map(zeros_only, e.params["branches"])) == [False, True]]
    assert skips and len(skips) == len(bodies)  # each tile loop (the fitted and the exact sun path)
