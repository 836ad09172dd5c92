"""atmos_jax._sos_orders: the successive orders of scattering through the layers, to the ground."""

import jax
import jax.numpy as jnp
import numpy as np

from atmos_jax._sos_orders import exp_divided_difference, ground_diffuse_modes, transport_matrices
from atmos_jax._sos_tables import MS_CONFIGS


def test_exp_divided_difference_is_smooth_through_a_equal_b():
    b = 0.7
    d = np.array([-0.5, -2e-2, -1.01e-2, -0.99e-2, -1e-5, 0.0, 1e-5, 0.99e-2, 1.01e-2, 0.3])
    value = np.asarray(exp_divided_difference(jnp.asarray(b + d), jnp.asarray(b)))
    exact = np.where(d == 0, np.exp(-b), (np.exp(-b) - np.exp(-(b + d))) / np.where(d == 0, 1, d))
    np.testing.assert_allclose(value, exact, rtol=1e-9)
    grad = jax.vmap(jax.grad(exp_divided_difference, argnums=(0, 1)), in_axes=(0, None))(jnp.asarray(b + d),
                                                                                            jnp.asarray(b))
    assert all(np.all(np.isfinite(np.asarray(g))) for g in grad)
    np.testing.assert_allclose(float(grad[0][5]), -0.5 * np.exp(-b), rtol=1e-6)  # d/da at a = b: -e^-b / 2


def test_transport_matrices_are_the_layer_to_level_transmissions():
    T = jnp.asarray([[0.0, 0.1, 0.3, 0.6]])
    mu = jnp.asarray([0.25, 1.0])
    D, U, G = (np.asarray(x) for x in transport_matrices(T, mu))
    t = np.asarray(T[0])
    for s, m in enumerate(np.asarray(mu)):
        for k in range(4):
            for j in range(1, 4):  # layer j spans levels j-1 .. j
                down = np.exp(-(t[k] - t[j]) / m) if k >= j else 0.0
                up = np.exp(-(t[j - 1] - t[k]) / m) if k <= j - 1 else 0.0
                np.testing.assert_allclose(D[0, s, k, j - 1], down, rtol=1e-12)
                np.testing.assert_allclose(U[0, s, k, j - 1], up, rtol=1e-12)
            np.testing.assert_allclose(G[0, s, k], np.exp(-(t[-1] - t[k]) / m), rtol=1e-12)


def _isotropic_layers(tau, n=4, mu0=0.6):
    dtau = jnp.full((1, n), tau / n)
    cfg = MS_CONFIGS["sos-fast"]
    Y = jnp.zeros((1, n, 2 * cfg.n_streams)).at[..., 0].set(1.0)  # conservative isotropic scattering
    slant = jnp.concatenate([jnp.zeros((1, 1)), jnp.cumsum(dtau, axis=1)], axis=1) / mu0
    return dtau, Y, slant, mu0, cfg


def test_orders_two_and_up_grow_as_tau_squared_when_thin_and_with_the_ground():
    """Double scattering dominates orders >= 2 of a thin layer: ~ tau^2 where the view path is thin too (the
    output elevations above 15 deg; near the horizon tau / mu is not small); a bright ground adds to it; > 0."""
    with jax.enable_x64(True):
        out = {}
        for tau in (0.01, 0.02):
            dtau, Y, slant, mu0, cfg = _isotropic_layers(tau)
            out[tau] = np.asarray(ground_diffuse_modes(dtau, Y, slant, mu0, 0.0, cfg))[0, 0]
        dtau, Y, slant, mu0, cfg = _isotropic_layers(0.02)
        bright = np.asarray(ground_diffuse_modes(dtau, Y, slant, mu0, 0.5, cfg))[0, 0]
    assert np.all(out[0.01] > 0)
    n_out = out[0.01].size  # output elevations uniform from the horizon to the zenith
    high = np.linspace(0.0, 90.0, n_out) >= 15.0
    np.testing.assert_allclose((out[0.02] / out[0.01])[high], 4.0, rtol=0.05)
    assert np.all(bright > out[0.02])
