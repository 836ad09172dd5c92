"""A vectorized Levenberg-Marquardt over a batch of fits: one compile per shape.

The batch is a stack of :class:`~fitting._least_squares.FitArgs` (every array leaf gets a leading
axis of length B; the static ``Model``, free set and observation settings are identical within a
batch) and a (B, n) stack of starts. :func:`solve_batch` runs ``optimistix.least_squares`` on the
module-level ``fitting._least_squares.solver_residuals`` (the residuals with a dense-Jacobian JVP)
over the batch axis in one compiled program, :func:`items_per_step` items at a time (``jax.lax.map``
with ``batch_size``): on accelerators the whole batch in one ``jax.vmap`` (optimistix's solve is a
``while_loop`` whose carry holds each item's own damping and step state; a vmapped ``while_loop``
freezes an item's state once its own termination test is true, so every item takes exactly the steps
of its own single fit, the loop running until the slowest item is done); on CPU one item at a time
inside the program (faster there: see :func:`items_per_step`). Either way each item's arithmetic is
that of its single fit.

Rows are padded to a few fixed counts (:func:`padded_rows`: 256 x 2^k) with weight 0,
which change neither the residuals nor the Jacobian's normal equations, so frames of
slightly different pixel counts share a compile; padded rows take the item's own sun
(no extra distinct sun, hence no extra multiple-scattering field).

With several devices (``jax.devices()``: GPUs, or CPU devices forced with
``XLA_FLAGS=--xla_force_host_platform_device_count=N``) the batch axis is sharded over
them with ``jax.sharding.NamedSharding`` (the batch padded to a multiple of the device
count by repeating its last item); XLA partitions the vmapped solve along that axis.

Example:
    >>> stacked = stack_args([make_args(obs, fp, model, fixed) for obs in observations])   # doctest: +SKIP
    >>> sols = solve_batch(stacked, np.stack(starts))                                      # doctest: +SKIP
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._errors import InputError
from ._least_squares import FitArgs, MSLinearization, solver_residuals, zero_ms_linearization
from ._observation import Observation
from ._solve import (MAX_STEPS_CODE, MS_GAP_TOLERANCE, MS_MAX_ITERATIONS, LSQSolution, make_solver, ms_update_arrays,
                     solution_cost)

__all__ = ["BATCH_SOLVERS", "ROW_BUCKET_MIN", "padded_rows", "pad_observation", "stack_args", "solve_batch",
           "batch_solve_function", "n_batch_devices", "items_per_step"]

BATCH_SOLVERS = ("lm", "dogleg", "gauss-newton")
#: the smallest padded row count; larger ones double (256, 512, 1024, ...)
ROW_BUCKET_MIN = 256


def padded_rows(n_rows: int) -> int:
    """The row count an observation of ``n_rows`` rows is padded to: ``ROW_BUCKET_MIN * 2^k >= n_rows``.

    A few fixed sizes: a stream of frames whose pixel counts differ a little shares one compile
    (at most 2x the rows are evaluated; padded rows have weight 0 and change nothing).
    """
    size = ROW_BUCKET_MIN
    while size < int(n_rows):
        size *= 2
    return size


def pad_observation(obs: Observation, n_rows: int) -> Observation:
    """``obs`` with ``n_rows`` rows: unused rows (weight 0 in every channel) take the first used row's
    sun and the zenith view; observed 0, sigma 1, scale 1. Used rows keep their order."""
    w = np.asarray(obs.weight)
    used_rows = w.any(axis=1)
    n = w.shape[0]
    if n > n_rows:
        raise ValueError(f"cannot pad {n} rows to {n_rows}")
    sun = np.asarray(obs.sun_dirs)[int(np.argmax(used_rows))] if used_rows.any() else np.array([0.0, 0.0, 1.0])
    extra = n_rows - n

    def grow(a, fill):
        a = np.asarray(a, float)
        return np.concatenate([a, np.broadcast_to(np.asarray(fill, float), (extra,) + a.shape[1:])], axis=0)

    sun_dirs = np.where(used_rows[:, None], np.asarray(obs.sun_dirs, float), sun[None, :])
    view_dirs = np.where(used_rows[:, None], np.asarray(obs.view_dirs, float), np.array([0.0, 0.0, 1.0]))
    arrays = {"view_dirs": grow(view_dirs, [0.0, 0.0, 1.0]), "sun_dirs": grow(sun_dirs, sun),
              "observed": grow(obs.observed, 0.0), "sigma": grow(obs.sigma, 1.0),
              "weight": grow(obs.weight, 0.0), "scale": grow(obs.scale, 1.0)}
    dtype = jnp.asarray(obs.observed).dtype
    names = ("view_dirs", "sun_dirs", "observed", "sigma", "weight", "scale")
    # every other field (static settings, any further data block) is kept as it is
    return eqx.tree_at(lambda o: tuple(getattr(o, k) for k in names), obs,
                       tuple(jnp.asarray(arrays[k], dtype) for k in names))


def stack_args(items: list[FitArgs]) -> FitArgs:
    """One :class:`FitArgs` whose array leaves are the items' stacked on a new leading axis.

    Raises ValueError when the items differ in structure (model, free set, observation settings,
    shapes): such items belong to different batches.
    """
    structures = {jax.tree_util.tree_structure(a) for a in items}
    shapes = {tuple(np.shape(x) for x in jax.tree_util.tree_leaves(a)) for a in items}
    if len(structures) != 1 or len(shapes) != 1:
        raise ValueError("the batch mixes fits of different models, free sets or shapes")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *items)


def _batch_solver(name: str, rtol: float, atol: float):
    if name not in BATCH_SOLVERS:
        raise InputError(f"solver {name!r} is not available for batch fits", f"use one of {', '.join(BATCH_SOLVERS)}")
    return make_solver(name, rtol, atol)


def _solve_one(theta0, args, solver, max_steps):
    sol = optx.least_squares(solver_residuals, solver, theta0, args=args, max_steps=max_steps, throw=False)
    return sol.value, sol.result, sol.stats["num_steps"], solution_cost(sol, args)


def _solve_many(theta0, args, solver, max_steps, width):
    """The batch's solves, ``width`` items at a time: ``lax.map(..., batch_size=width)`` (one program;
    items in a group share the loop, groups run one after the other); ``width >= B``: one vmap."""
    one = lambda ta: _solve_one(ta[0], ta[1], solver, max_steps)  # noqa: E731
    if width >= theta0.shape[0]:
        return jax.vmap(one)((theta0, args))
    if width == 1:  # a scan over the items, each solve unbatched (its conds stay conds, not selects)
        return jax.lax.map(one, (theta0, args))
    return jax.lax.map(one, (theta0, args), batch_size=width)


def items_per_step(n_items: int, sharded: bool = False) -> int:
    """How many items of a batch share one vectorized solver loop (the ``width`` of the batch program).

    On CPU 1: the items' solves run one after the other inside the one compiled program. Measured on the
    2-core VM (16 128x128 photos, 4096 pixels, ``fast`` model): a vmap of all items cost 2.6 s per item
    and solve against 1.9 s per whole single fit, because the vmapped row chunks of every item no longer
    fit the cache (the single fit's reason to chunk rows) and every item runs until the slowest is done.
    On accelerators, and when the batch axis is sharded over devices, the whole batch (one vmap).
    """
    if sharded or jax.default_backend() != "cpu":
        return max(1, int(n_items))
    return 1


#: the jitted, vmapped solve (module level: one trace and compile per batch structure; the trace count
#: is kept by equinox's ``assert_max_traces`` wrapper, read with ``eqx.debug.get_num_traces``)
batch_solve_function = eqx.filter_jit(eqx.debug.assert_max_traces(_solve_many, max_traces=None))
#: the vmapped multiple-scattering expansion update (``fitting._solve.ms_update_arrays``)
_batch_ms_update = eqx.filter_jit(jax.vmap(ms_update_arrays))


def _solve_expanded(theta0, args, opt, max_steps, width):
    """The batch with multiple scattering: the single fit's outer iterations (``fitting._solve``,
    ``_solve_from``), vmapped. Every item is re-expanded at its own solution until its expansion no longer
    moves its residuals; items done early are solved again from their own solution (an LM that stops at
    once). Returns (value, result, steps, cost, stacked args with the expansion at value)."""
    first = args if args.ms_linear is not None else args.with_ms_linear(
        zero_ms_linearization(theta0, args.obs.observed.shape))  # any expansion of the right shapes: its gap is unused
    value_ms, jac, _, _ = _batch_ms_update(theta0, first)
    lin, theta, total = MSLinearization(theta0, value_ms, jac), theta0, 0
    for _ in range(MS_MAX_ITERATIONS):
        solved = args.with_ms_linear(lin)
        value, result, steps, _ = batch_solve_function(theta, solved, opt, max_steps, width)
        total = total + steps
        value_ms, jac, cost, gap = _batch_ms_update(value, solved)
        lin, theta = MSLinearization(value, value_ms, jac), value
        done = np.asarray(gap) <= MS_GAP_TOLERANCE
        if np.all(done | ~np.isfinite(np.asarray(cost))):
            break
    else:
        leaf = jnp.where(jnp.asarray(done), jax.tree_util.tree_leaves(result)[0], MAX_STEPS_CODE)
        result = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(result), [leaf])
    return value, result, total, cost, args.with_ms_linear(lin)


def n_batch_devices() -> int:
    """Devices the batch axis is sharded over (``jax.devices()`` of the default backend)."""
    return len(jax.devices())


def _shard(tree, n_dev: int):
    """Place the leading axis of every array leaf across the devices (NamedSharding over a 1-D mesh)."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(jax.devices()[:n_dev]), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    return jax.tree_util.tree_map(lambda x: jax.device_put(x, sharding), tree)


def solve_batch(args: FitArgs, theta0, solver: str = "lm", *, max_steps: int = 100, rtol: float = 1e-8,
                atol: float = 1e-8, shard: bool | None = None) -> list[LSQSolution]:
    """Solve every item of a stacked :class:`FitArgs` (see :func:`stack_args`) from its row of ``theta0``.

    Args:
        args: stacked FitArgs (leading axis B on every array leaf).
        theta0: (B, n) starts in the solver's coordinates.
        solver: ``lm`` (Levenberg-Marquardt, per-item damping), ``dogleg`` or ``gauss-newton``;
            rtol, atol, max_steps: as for the single solve (:func:`fitting._solve.solve`).
        shard: split the batch axis over the devices (None: when there are several).

    Returns:
        One :class:`~fitting._solve.LSQSolution` per item (the same fields a single solve gives).
    """
    if not jax.config.jax_enable_x64:
        raise RuntimeError("fitting needs float64: call jax.config.update('jax_enable_x64', True) first")
    opt = _batch_solver(solver, rtol, atol)
    theta0 = jnp.asarray(np.asarray(theta0, float))
    n_items = theta0.shape[0]
    n_dev = n_batch_devices()
    if shard is None:
        shard = n_dev > 1
    if shard and n_dev > 1:
        extra = (-n_items) % n_dev
        if extra:  # repeat the last item so every device holds the same number of items
            theta0, args = jax.tree_util.tree_map(
                lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], extra, axis=0)]), (theta0, args))
        theta0, args = _shard((theta0, args), n_dev)
    width = items_per_step(theta0.shape[0], sharded=shard and n_dev > 1)
    if args.model.multiple_scattering == "none":
        value, result, steps, cost = batch_solve_function(theta0, args, opt, int(max_steps), width)
        solved = args
    else:
        value, result, steps, cost, solved = _solve_expanded(theta0, args, opt, int(max_steps), width)
    value, steps, cost = np.asarray(value), np.asarray(steps), np.asarray(cost)
    out = []
    for i in range(n_items):
        item_result = jax.tree_util.tree_map(lambda x, i=i: x[i], result)
        item_args = jax.tree_util.tree_map(lambda x, i=i: x[i], solved)  # the item's FitArgs (and expansion)
        c = float(cost[i])
        if not np.isfinite(c):
            out.append(LSQSolution(np.asarray(theta0[i]), None, int(steps[i]), float("nan"), 1, (c,), item_args))
        else:
            out.append(LSQSolution(value[i], item_result, int(steps[i]), c, 1, (c,), item_args))
    return out
