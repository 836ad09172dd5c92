"""``benchmarks.issue_reference``: the rebuilt reference kernel of issue 13 integrates and agrees with the model."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import atmos_jax as aj
from benchmarks.issue_reference import cumulative_matrix, reference_radiance_fn


def test_cumulative_matrix_integrates_polynomials_exactly():
    n = 6
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    g = 1.0 + 3.0 * x**2 - 2.0 * x**5  # degree n - 1: interpolated exactly
    np.testing.assert_allclose(cumulative_matrix(n) @ (g * w), x + x**3 - x**6 / 3.0, rtol=1e-12, atol=1e-14)


def test_reference_kernel_agrees_with_the_model():
    z, a = np.meshgrid(np.deg2rad([5.0, 40.0, 70.0, 86.0, 89.5]), np.deg2rad([0.0, 120.0, 200.0, 300.0]),
                       indexing="ij")
    dirs = jnp.asarray(aj.direction_from_angles(jnp.asarray(z), jnp.asarray(a)).reshape(-1, 3))
    sun = aj.sun_direction(50.0, 200.0)
    params = aj.Params.from_turbidity(3.0)
    model = aj.Model(nodes=16)
    ref = np.asarray(aj.render_directions(dirs, sun, params, model))
    val = np.asarray(aj.render_directions(dirs, sun, params, model, radiance_fn=reference_radiance_fn(12)))
    assert val.shape == ref.shape and np.all(ref > 0)
    np.testing.assert_allclose(val, ref, rtol=5e-3)
