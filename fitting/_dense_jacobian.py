"""Residual functions whose derivative is a stored dense Jacobian (``dense_jacobian``), for the Gauss-Newton solvers.

``optimistix``'s Gauss-Newton family (``LevenbergMarquardt``, ``Dogleg``,
``GaussNewton``) linearizes the residual with ``jax.linearize`` and hands the
linear map to ``lineax``: the damped solve materialises it (a ``vmap`` of the
linear map over the parameters; :class:`fitting.LevenbergMarquardt`'s descent
once per accepted point) and the trust region applies it once more. Each of
those applications is a copy of the model's tangent program in the solver's
XLA program (compiled once each) and a pass over every pixel at run time (run
each time).

``dense_jacobian(fn)`` returns ``fn`` with a custom JVP that computes the value
and the whole (n, M) Jacobian in one forward-mode pass (``n`` tangents,
vmapped) and applies it as a matrix: the linear map the solver sees is then
``t -> t @ J``, a small product, however often and wherever it is applied.
Values and Jacobian are ``fn``'s own (forward mode either way); the solve is the
same up to rounding.

Example:
    >>> solver_residuals = dense_jacobian(residuals)               # doctest: +SKIP
    >>> optx.least_squares(solver_residuals, solver, theta0, args)  # doctest: +SKIP
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["dense_jacobian", "value_and_jacobian"]


def value_and_jacobian(fn, theta, args):
    """``fn(theta, args)`` and its Jacobian in ONE forward-mode pass: ``n`` tangents vmapped, the value computed
    once (``out_axes=None``). ``fn`` may return any pytree of arrays; each Jacobian leaf has a leading axis of
    length ``n`` (an (M,) output gives an (n, M) Jacobian)."""
    eye = jnp.eye(theta.shape[-1], dtype=theta.dtype)
    return jax.vmap(lambda d: jax.jvp(lambda t: fn(t, args), (theta,), (d,)), out_axes=(None, 0))(eye)


def dense_jacobian(fn):
    """``fn(theta, args) -> (M,)`` with the same values and a JVP ``t -> t @ J`` from a stored dense Jacobian.

    Args:
        fn: a residual function of a 1-d parameter vector ``theta`` (n,) and a pytree ``args`` (arrays are
            data; every other leaf is static, as in ``equinox.filter_jit``), returning a 1-d array.

    Returns:
        A function of ``(theta, args)``: differentiable in ``theta`` (forward and reverse mode; ``args``
        is never differentiated). Make it once, at module level, so that jitted solvers keyed on it are
        traced once.
    """

    @eqx.filter_custom_jvp
    def with_dense_jacobian(theta, args):
        return fn(theta, args)

    @with_dense_jacobian.def_jvp
    def _jvp(primals, tangents):
        theta, args = primals
        t_theta = tangents[0]
        if t_theta is None:  # theta not differentiated: the value alone
            return fn(theta, args), None
        value, jac = value_and_jacobian(fn, theta, args)
        return value, jnp.tensordot(t_theta, jac, axes=1)

    functools.update_wrapper(with_dense_jacobian, fn, updated=())
    return with_dense_jacobian
