"""The float64 logarithm from vectorisable arithmetic (``atmos_jax._vector_log``)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from atmos_jax._vector_log import vector_log

LOG = jax.jit(vector_log)  # under jit, as the kernels call it


def _normal_inputs():
    rng = np.random.default_rng(3)
    return np.concatenate([
        10.0 ** rng.uniform(-307.0, 308.0, 100_000),  # every binade
        rng.uniform(0.5, 2.0, 100_000),  # the reduction's boundaries at sqrt(1/2) and sqrt(2)
        1.0 + rng.uniform(-1e-6, 1e-6, 50_000),  # log x -> 0: relative accuracy
        np.nextafter(1.0, [0.0, 2.0]),
        [np.sqrt(0.5), np.sqrt(2.0), 1.0, 2.0, np.e, np.finfo(np.float64).tiny, np.finfo(np.float64).max],
    ])


def test_float64_log_is_within_one_ulp_of_numpys_for_normal_inputs():
    x = _normal_inputs()
    got = np.asarray(LOG(jnp.asarray(x)))
    assert got.dtype == np.float64
    ref = np.log(x)
    ulp = np.abs(got - ref) / np.spacing(np.abs(ref))
    ulp[ref == 0.0] = np.abs(got[ref == 0.0])  # log 1 = 0 exactly
    assert ulp.max() <= 1.0, (ulp.max(), x[ulp.argmax()])
    assert np.mean(ulp > 0) < 0.1  # mostly the same rounding as the C library's


@pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63, reason="needs an extended-precision long double")
def test_float64_log_is_within_1_2_ulp_of_the_exact_value():
    x = _normal_inputs()[::7]
    got = np.asarray(LOG(jnp.asarray(x)))
    exact = np.log(x.astype(np.longdouble))
    err = np.abs((got.astype(np.longdouble) - exact).astype(np.float64)) / np.spacing(np.abs(exact).astype(np.float64))
    err[exact == 0] = np.abs(got[exact == 0])
    assert err.max() < 1.2, err.max()


def test_edges_are_those_of_jnp_log_under_jit():
    x = jnp.asarray([0.0, -0.0, -1.0, -np.inf, np.inf, np.nan, 5e-324, 1e-310])  # subnormals as XLA treats them
    got = np.asarray(LOG(x))
    ref = np.asarray(jax.jit(jnp.log)(x))
    np.testing.assert_array_equal(got, ref)
    assert got[0] == -np.inf and np.isnan(got[2]) and got[4] == np.inf


def test_derivative_is_one_over_x_and_other_dtypes_use_jnp_log():
    x = jnp.asarray([1e-300, 1e-3, 0.7, 1.0, 3.0, 1e300])
    grad = np.asarray(jax.jit(jax.vmap(jax.grad(vector_log)))(x))
    np.testing.assert_allclose(grad, 1.0 / np.asarray(x), rtol=1e-15)
    jvp_out, jvp_t = jax.jvp(vector_log, (x,), (jnp.ones_like(x),))  # forward mode, as the fits' Jacobians
    np.testing.assert_allclose(np.asarray(jvp_t), 1.0 / np.asarray(x), rtol=1e-15)
    second = np.asarray(jax.vmap(jax.grad(jax.grad(vector_log)))(x[1:5]))  # the Hessians of log-likelihoods
    np.testing.assert_allclose(second, -1.0 / np.asarray(x[1:5]) ** 2, rtol=1e-14)
    x32 = jnp.asarray([1e-3, 0.7, 3.0], jnp.float32)
    assert vector_log(x32).dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(jax.jit(vector_log)(x32)), np.asarray(jax.jit(jnp.log)(x32)))
