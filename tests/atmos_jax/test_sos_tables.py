"""The SOS solve's normalised associated Legendre functions (atmos_jax._sos_tables.norm_legendre_jnp)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import gammaln, lpmv

from atmos_jax._sos_tables import norm_legendre_jnp


def _scipy_lambda(mu, n_modes, n_terms):
    """sqrt((l-m)!/(l+m)!) P_l^m(mu) without the Condon-Shortley phase, from scipy: (M, L)."""
    out = np.zeros((n_modes, n_terms))
    for m in range(n_modes):
        for ell in range(m, n_terms):
            out[m, ell] = (-1) ** m * np.exp(0.5 * (gammaln(ell - m + 1) - gammaln(ell + m + 1))) * lpmv(m, ell, mu)
    return out


@pytest.mark.parametrize("n_modes, n_terms", [(4, 8), (8, 16), (16, 24), (12, 48)])
@pytest.mark.parametrize("mu", [-0.6, 0.0, 0.3, 0.7071, 0.999999, 1.0])
def test_matches_scipy_in_float64(n_modes, n_terms, mu):
    got = np.asarray(norm_legendre_jnp(jnp.float64(mu), n_modes, n_terms))
    want = _scipy_lambda(mu, n_modes, n_terms)
    assert got.shape == (n_modes, n_terms)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    assert np.all(got[np.tril_indices(n_modes, -1, n_terms)] == 0.0)  # Lambda_l^m = 0 for l < m


def test_float32_and_batched():
    mu = jnp.asarray([0.1, 0.5, 0.9], jnp.float32)
    got = norm_legendre_jnp(mu, 8, 16)
    assert got.dtype == jnp.float32 and got.shape == (3, 8, 16)
    for i, x in enumerate([0.1, 0.5, 0.9]):
        np.testing.assert_allclose(np.asarray(got[i]), _scipy_lambda(x, 8, 16), atol=2e-6)
    np.testing.assert_allclose(np.asarray(jax.vmap(lambda x: norm_legendre_jnp(x, 8, 16))(mu)), np.asarray(got))


@pytest.mark.parametrize("mu", [0.0, 0.4, 1.0])  # 1.0: the sun at the zenith, sqrt(1 - mu^2) at its edge
def test_derivative_is_finite_and_matches_finite_differences(mu):
    f = jax.jit(lambda x: norm_legendre_jnp(x, 8, 16))
    d = np.asarray(jax.jacfwd(f)(jnp.float64(mu)))
    assert np.all(np.isfinite(d))
    h = 1e-6
    at = lambda x: np.asarray(f(jnp.float64(x)))  # noqa: E731
    if mu == 1.0:  # one-sided, second order; only the m = 0 terms are smooth there (s = sqrt(1 - mu^2))
        fd = (3 * at(mu) - 4 * at(mu - h) + at(mu - 2 * h)) / (2 * h)
        d, fd = d[:1], fd[:1]
    else:
        fd = (at(mu + h) - at(mu - h)) / (2 * h)
    np.testing.assert_allclose(d, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
