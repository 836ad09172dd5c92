"""Guarded elementary functions of ``atmos_jax._numerics``: values against NumPy, gradients finite at the edges."""

import jax
import jax.numpy as jnp
import numpy as np

from atmos_jax._numerics import arcsin_unit


def test_arcsin_unit_matches_arcsin_and_its_gradient_is_finite_at_the_edges():
    x = np.linspace(0.0, 1.0, 100001)
    assert np.max(np.abs(np.asarray(arcsin_unit(jnp.asarray(x))) - np.arcsin(x))) < 3e-8
    x32 = jnp.asarray(x, jnp.float32)
    assert arcsin_unit(x32).dtype == jnp.float32
    assert np.max(np.abs(np.asarray(arcsin_unit(x32), np.float64) - np.arcsin(np.asarray(x32, np.float64)))) < 6e-7
    np.testing.assert_allclose(float(arcsin_unit(1.5)), np.pi / 2, rtol=1e-8)  # clipped to [0, 1]
    grad = jax.vmap(jax.grad(arcsin_unit))(jnp.asarray([0.0, 0.3, 0.9, 1.0]))
    assert np.isfinite(np.asarray(grad)).all()
    np.testing.assert_allclose(np.asarray(grad[1:3]), 1.0 / np.sqrt(1.0 - np.array([0.3, 0.9]) ** 2), rtol=2e-6)
