"""fitting._dense_jacobian: a residual's derivative as a stored dense Jacobian, for the Gauss-Newton solvers."""

import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from fitting import LevenbergMarquardt, dense_jacobian


def _curve(theta, args):
    """A small nonlinear residual with array data and a static leaf in args."""
    x, y, power = args
    return theta[0] * jnp.exp(-theta[1] * x) + theta[2] * x**power - y


class _Data(eqx.Module):
    x: jax.Array
    y: jax.Array
    power: int = eqx.field(static=True)


def _curve_module(theta, data):
    return _curve(theta, (data.x, data.y, data.power))


DENSE = dense_jacobian(_curve)
DENSE_MODULE = dense_jacobian(_curve_module)


def _problem():
    x = jnp.linspace(0.0, 3.0, 40)
    y = 2.0 * jnp.exp(-1.3 * x) + 0.4 * x**2 + 0.01 * jnp.sin(17.0 * x)
    return (x, y, 2), jnp.asarray([1.0, 0.5, 0.1])


def test_values_and_derivatives_are_the_function_s_own():
    args, theta = _problem()
    np.testing.assert_array_equal(np.asarray(DENSE(theta, args)), np.asarray(_curve(theta, args)))
    np.testing.assert_allclose(np.asarray(jax.jacfwd(DENSE)(theta, args)), np.asarray(jax.jacfwd(_curve)(theta, args)),
                               rtol=1e-12, atol=1e-14)
    # reverse mode transposes the stored matrix
    g = jax.grad(lambda t: jnp.sum(DENSE(t, args) ** 2))(theta)
    g_ref = jax.grad(lambda t: jnp.sum(_curve(t, args) ** 2))(theta)
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=1e-12)
    # a finite-difference check of the derivative itself
    h, d = 1e-6, jnp.asarray([0.3, -0.2, 0.5])
    fd = (DENSE(theta + h * d, args) - DENSE(theta - h * d, args)) / (2 * h)
    _, jvp = jax.jvp(lambda t: DENSE(t, args), (theta,), (d,))
    np.testing.assert_allclose(np.asarray(jvp), np.asarray(fd), rtol=1e-7, atol=1e-9)


def test_static_leaves_and_vmap():
    args, theta = _problem()
    data = _Data(args[0], args[1], 2)
    np.testing.assert_allclose(np.asarray(jax.jacfwd(DENSE_MODULE)(theta, data)),
                               np.asarray(jax.jacfwd(_curve)(theta, args)), rtol=1e-12, atol=1e-14)
    thetas = jnp.stack([theta, 2.0 * theta])
    batched = jax.vmap(jax.jacfwd(DENSE_MODULE), in_axes=(0, None))(thetas, data)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(jax.jacfwd(_curve)(thetas[i], args)), rtol=1e-12,
                                   atol=1e-14)


def test_same_solve_as_the_plain_residual():
    args, theta0 = _problem()
    solver = LevenbergMarquardt(rtol=1e-10, atol=1e-10)
    ref = optx.least_squares(_curve, solver, theta0, args=args, throw=False)
    ours = optx.least_squares(DENSE, solver, theta0, args=args, throw=False)
    assert ours.result == optx.RESULTS.successful
    assert int(ours.stats["num_steps"]) == int(ref.stats["num_steps"])
    np.testing.assert_allclose(np.asarray(ours.value), np.asarray(ref.value), rtol=1e-10)


def _heavy_curve(theta, args):
    """``_curve`` with a much longer tangent program (more multiplications per application of its derivative)."""
    x = args[0]
    out = _curve(theta, args)
    for k in range(1, 9):
        out = out + 0.01 * jnp.sin(k * theta[1] * x) * theta[0] * jnp.cos(theta[2] * x / k)
    return out


DENSE_HEAVY = dense_jacobian(_heavy_curve)


def test_the_solver_program_holds_one_copy_of_the_tangent_model():
    """The linear map the solver applies in several places (damped solve, trust region) is a product with the
    stored matrix: the residual's arithmetic enters the solver's program once, in its value-and-Jacobian pass.
    Counted as the multiplications a longer residual adds to the program, against what it adds to one JVP."""
    args, theta0 = _problem()
    solver = LevenbergMarquardt(rtol=1e-10, atol=1e-10)

    def multiplies(fn):
        lowered = jax.jit(lambda t: optx.least_squares(fn, solver, t, args=args, throw=False).value).lower(theta0)
        return len(re.findall(r"stablehlo\.multiply ", lowered.as_text()))

    def jvp_multiplies(fn):
        lowered = jax.jit(lambda t: jax.jvp(lambda s: fn(s, args), (t,), (t,))).lower(theta0)
        return len(re.findall(r"stablehlo\.multiply ", lowered.as_text()))

    one_pass = jvp_multiplies(_heavy_curve) - jvp_multiplies(_curve)
    assert one_pass > 100
    assert multiplies(DENSE_HEAVY) - multiplies(DENSE) <= one_pass
    # the control: without the stored matrix the solver's program copies the tangent arithmetic
    assert multiplies(_heavy_curve) - multiplies(_curve) > 1.3 * one_pass
