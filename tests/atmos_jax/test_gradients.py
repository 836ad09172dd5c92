"""Gradients against finite differences in float64 (jax.test_util.check_grads) beyond sky_radiance.

Phase functions, the Mie coefficient, the Chapman optical length, the multiple-scattering
term, the camera-to-radiance render path.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jax.test_util import check_grads

import atmos_jax as aj

TOL = dict(order=1, modes=["fwd", "rev"], eps=1e-6, atol=1e-9, rtol=1e-5)


def test_phase_functions():
    c = jnp.asarray([-0.9, -0.2, 0.4, 0.95])
    check_grads(lambda c, g: aj.henyey_greenstein_phase(c, g), (c, jnp.asarray(0.7)), **TOL)
    check_grads(lambda c, g: aj.cornette_shanks_phase(c, g), (c, jnp.asarray(0.6)), **TOL)
    check_grads(lambda c, p: aj.rayleigh_phase_depolarized(c, p), (c, jnp.asarray(0.03)), **TOL)


def test_mie_and_rayleigh_coefficients():
    wl = jnp.asarray([440e-9, 550e-9, 870e-9])
    check_grads(lambda x: aj.mie_coefficient(wl, x[0] * 1e-16, x[1], x[2]), (jnp.asarray([1.3, 3.4, 0.67]),), **TOL)
    check_grads(lambda p: aj.rayleigh_coefficient(wl, 2.9e-4, 2.5e25, p), (jnp.asarray(0.03),), **TOL)


def test_chapman_optical_length():
    R = aj.EARTH_RADIUS_M
    f = lambda x: aj.optical_length_to_top_spherical(R + x[0], x[1], x[2], R)  # noqa: E731
    for mu in (0.9, 0.3, 0.02, -0.01):
        check_grads(f, (jnp.asarray([1500.0, mu, 8000.0]),), order=1, modes=["fwd", "rev"], eps=1e-4, rtol=1e-4)


def test_multiple_scattering_term():
    views = jnp.asarray(aj.direction_from_angles(np.deg2rad([0.0, 40.0, 75.0, 88.0]), np.deg2rad([0.0, 90.0, 180.0, 300.0])))
    sun = aj.sun_direction(55.0, 120.0)
    model = aj.Model(multiple_scattering="sos-fast", spectral="spectrum", wavelengths_nm=(440.0, 675.0))

    @jax.jit
    def f(x):
        p = aj.Params(c=x[0] * 1e-16, v=x[1], g=x[2], aerosol_ssa=x[3], ground_albedo=x[4])
        return aj.sky_radiance(views, sun, p, model)

    check_grads(f, (jnp.asarray([1.3, 3.6, 0.7, 0.95, 0.1]),), order=1, modes=["fwd", "rev"], eps=1e-6, atol=1e-9,
                rtol=2e-4)


def test_frozen_view_nodes_keep_values_and_approximate_the_exact_jacobian():
    """differentiate_nodes=False: identical values; Jacobian within the quadrature error of the exact one."""
    views = jnp.asarray([[0.0, 0.0, 1.0], [0.3, 0.5, 0.81], [0.0, 0.995, 0.0999], [-0.7, 0.1, 0.7]])
    views = views / jnp.linalg.norm(views, axis=-1, keepdims=True)
    sun = aj.sun_direction(60.0, 150.0)
    exact_model = aj.Model(nodes=8)
    frozen_model = exact_model.replace(differentiate_nodes=False)

    def radiance(x, model):
        p = aj.Params.from_turbidity(3.0).replace(c=x[0] * 1e-16, v=x[1], g=x[2])
        return aj.sky_radiance(views, sun, p, model)

    x = jnp.asarray([float(aj.Params.from_turbidity(3.0).c) * 1e16, 4.0, 0.76])
    value = jax.jit(radiance, static_argnums=1)
    jacobian = jax.jit(jax.jacfwd(radiance), static_argnums=1)
    np.testing.assert_array_equal(value(x, exact_model), value(x, frozen_model))
    j_exact = jacobian(x, exact_model)
    j_frozen = jacobian(x, frozen_model)
    assert not np.allclose(j_exact, j_frozen, rtol=1e-9, atol=0)  # the node motion is really dropped
    # against a converged derivative (24 nodes): both within the 8-node quadrature error
    j_ref = jacobian(x, aj.Model(nodes=24))
    scale = np.abs(np.asarray(j_ref)).max(axis=0)
    assert np.max(np.abs(j_frozen - j_ref) / scale) < 5e-3
    assert np.max(np.abs(j_frozen - j_exact) / scale) < 5e-3
