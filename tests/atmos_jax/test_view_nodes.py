"""The view nodes' second map stays inside the ray where the sun and view columns cancel."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from atmos_jax._numerics import log_one_minus
from atmos_jax._optical import gauss_legendre_unit
from atmos_jax._view_nodes import view_ray_terms


@pytest.mark.parametrize("spherical", [False, True], ids=["plane-parallel", "spherical"])
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64], ids=["f32", "f64"])
def test_view_at_the_sun_under_an_opaque_aerosol(spherical, dtype):
    # the view's and the sun's columns are equal: k = k_view - k_sun is ~0 (its 1e-6 floor) however large
    # each is. XLA had computed k twice, in the fusions of b and of q_scale, with different contractions
    # (2e-3 in one, the floor in the other, LLVM's optimizations off): q passed 1 and the map's log gave NaN
    mu = jnp.asarray([0.5, 0.866, 1.0], dtype)

    @jax.jit
    def second_map(mu, aerosol_extinction):
        terms = view_ray_terms(mu, mu[1], 8000.0, spherical, 1e-5, aerosol_extinction, 1200.0)
        x = jnp.asarray(gauss_legendre_unit(8)[0], dtype)[:, None]
        q = -log_one_minus(x * terms.b) * terms.q_scale
        return terms.b, terms.q_scale, q

    b, q_scale, q = (np.asarray(a) for a in second_map(mu, jnp.asarray(40.0, dtype)))
    assert np.all(np.isfinite(q)) and np.all(q >= 0) and np.all(q < 1)
    # b = 1 - exp(-k) and q_scale = a / k from one k: b q_scale = a (1 - exp(-k)) / k <= a <= 1
    assert np.all(q_scale * b <= 1.0 + 1e-6)
