"""Fusion control for XLA on CPU: materialise intermediate arrays that its fusion would recompute.

XLA fuses an elementwise producer into every consumer and, into a gather, recomputes the
producer for every gathered element. On CPU ``jax.lax.optimization_barrier`` does not stop this
(the barrier is removed before fusion). The output of a ``lax.cond`` is a buffer: a conditional
whose predicate XLA cannot fold, with the computation in the branch that is taken, makes XLA
compute it once and store it.

Measured ad hoc (the module patched, alternating in one process; 512 x 512 RGB float32, 2-core CPU): the
sky-view table's build + lookup with its per-pixel values and table in buffers 4.29 ms, fused 8.42 ms.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["computed_once"]


def computed_once(fn, operands, key):
    """``fn(*operands)``, computed inside a conditional so that its result is a buffer of its own.

    ``fn``'s own loops write the conditional's result, so nothing is copied (a conditional returning values
    computed outside it, its branch the identity, costs a copy of each); and XLA cannot fuse ``fn``'s work
    into the consumers (it would otherwise, for example, put an ``exp`` inside a reduction loop that does not
    vectorise).
    ``key``: a traced scalar (any value, NaN included) XLA cannot know at compile time; the predicate
    ``key == key or key != key`` is true for every value but is not folded. Under ``vmap`` with a batched
    ``key`` the conditional becomes a select of both branches: the value is still right.

    Example:
        >>> x = jnp.arange(3.0)
        >>> computed_once(lambda a: jnp.exp(-a), (x,), x[0]).round(3).tolist()
        [1.0, 0.368, 0.135]
    """
    out = jax.eval_shape(fn, *operands)
    return jax.lax.cond(_true_unknown_to_xla(key), lambda ops: fn(*ops),
                        lambda ops: jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), out), tuple(operands))


def _true_unknown_to_xla(key):
    """``key == key or key != key``: true for every value of ``key`` (NaN included), not folded by XLA, even
    where ``key`` is a constant of the program (a jitted function closing over its sun or views): the
    optimization barrier keeps XLA's constant folding from evaluating the predicate, which removed the
    conditional and with it the buffer (ad hoc: ``bench_gradients``' frozen-node value + Jacobian, which
    closes over its data, took 6.5 ms so and 2.0 ms with the data passed as arguments)."""
    key = jax.lax.optimization_barrier(jnp.asarray(key))
    return (key == key) | (key != key)
