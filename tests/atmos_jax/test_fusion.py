"""atmos_jax._fusion: ``computed_once(fn, ...)`` is ``fn``, in value and derivatives, for every key, under jit
and vmap, and its conditional survives a key that is a constant of the program."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from atmos_jax._fusion import computed_once


def h(x, key):
    a, b = computed_once(lambda u, v: (jnp.exp(-u) * v, jnp.sqrt(u)), (x, 2.0 * x), key)
    return a + b


def h_ref(x):
    return jnp.exp(-x) * 2.0 * x + jnp.sqrt(x)


@pytest.mark.parametrize("key", [0.3, np.nan, -np.inf])
def test_computed_once_is_fn_for_every_key(key):
    x = jnp.linspace(0.5, 2.0, 7)
    np.testing.assert_allclose(jax.jit(h)(x, key), h_ref(x), rtol=1e-12)
    np.testing.assert_allclose(jax.grad(lambda x: jnp.sum(h(x, key)))(x), jax.grad(lambda x: jnp.sum(h_ref(x)))(x),
                               rtol=1e-12)
    _, tangent = jax.jvp(lambda x: h(x, key), (x,), (jnp.ones_like(x),))
    np.testing.assert_allclose(tangent, jax.jvp(h_ref, (x,), (jnp.ones_like(x),))[1], rtol=1e-12)


def test_computed_once_under_vmap_with_batched_keys():
    x = jnp.linspace(0.5, 2.0, 5)
    out = jax.vmap(h, in_axes=(0, 0))(jnp.stack([x, x + 1.0]), jnp.array([jnp.nan, 1.0]))
    np.testing.assert_allclose(out, jnp.stack([h_ref(x), h_ref(x + 1.0)]), rtol=1e-12)


@pytest.mark.parametrize("key", [0.3, np.nan])
def test_the_buffer_survives_a_key_that_is_a_constant_of_the_program(key):
    # a jitted closure over its data (the sun, the views) makes the key a constant: XLA must still keep the
    # conditional (without it, constant folding removed it, and the buffer with it)
    x = jnp.linspace(0.5, 2.0, 64)
    program = jax.jit(lambda x: jnp.sum(h(x, jnp.float32(key)))).lower(x).compile().as_text()
    assert "conditional" in program
    np.testing.assert_allclose(jax.jit(lambda x: h(x, jnp.float32(key)))(x), h_ref(x), rtol=1e-12)
