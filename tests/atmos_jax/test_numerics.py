"""Guarded elementary functions of ``atmos_jax._numerics``: values against NumPy, gradients finite at the edges."""

import jax
import jax.numpy as jnp
import numpy as np

from atmos_jax._numerics import arcsin_unit, log_one_minus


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


def test_log_one_minus_is_as_accurate_as_log1p_under_jit_and_differentiates():
    y = np.concatenate([np.logspace(-12, np.log10(0.98), 4001), np.linspace(0.0, 0.98, 4001)])
    fn = jax.jit(log_one_minus)  # under jit, as the node map uses it: a simplified-away correction fails here
    for dtype, tol in ((np.float32, 2e-7), (np.float64, 3e-16)):
        yd = y.astype(dtype)
        # the exact value from extended precision where the platform has it (numpy's float64 log1p is
        # itself up to 1.1e-16 off here), else numpy's with that much more tolerance
        extended = np.finfo(np.longdouble).nmant >= 63
        exact = (np.log1p(-yd.astype(np.longdouble)) if extended else np.log1p(-yd.astype(np.float64)))
        tol = tol if extended or dtype == np.float32 else tol + 1.2e-16
        got = np.asarray(fn(jnp.asarray(yd)), np.float64)
        assert got.dtype == np.float64 and fn(jnp.asarray(yd)).dtype == dtype
        rel = (np.abs(got - exact) / np.maximum(np.abs(exact), 1e-300)).astype(np.float64)
        assert rel.max() < tol, (dtype, rel.max())
    grad = np.asarray(jax.jit(jax.vmap(jax.grad(log_one_minus)))(jnp.asarray([0.0, 1e-9, 0.5, 0.98])))
    np.testing.assert_allclose(grad, -1.0 / (1.0 - np.array([0.0, 1e-9, 0.5, 0.98])), rtol=1e-12)
    assert float(log_one_minus(1.0)) == -np.inf
