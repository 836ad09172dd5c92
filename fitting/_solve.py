"""Solving the least squares of :mod:`fitting._least_squares` with optimistix.

Solvers: ``lm`` (:class:`fitting.LevenbergMarquardt`: optimistix's, also stopping once the Gauss-Newton
decrement at the last accepted point is under 1e-6 in chi^2; default), ``dogleg``,
``gauss-newton``, ``bfgs`` (``optx.minimise`` on ``0.5 sum r^2``). Every
solve runs with ``throw=False``; the outcome is kept as the ``optx.RESULTS``
member itself (``LSQSolution.result``); :func:`result_message` only turns it into
the words of ``result.json`` (``"converged"``, else ``"failed: "`` + optimistix's own
message, first sentence).

With multiple scattering the solver sees its first-order expansion about the last
estimates (:class:`~fitting._least_squares.MSLinearization`), re-expanded after each
solve until the expansion no longer moves the residuals (:func:`solve`).

Example:
    >>> sol = solve(args, theta0, solver="lm")                  # doctest: +SKIP
    >>> sol.status, sol.n_steps, sol.cost                       # doctest: +SKIP
    ('converged', 7, 2011.3)
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import atmos_jax

from ._dense_jacobian import value_and_jacobian
from ._errors import InputError
from ._levenberg_marquardt import LevenbergMarquardt
from ._least_squares import (FitArgs, MSLinearization, expanded_multiple_scattering, multiple_scattering_rows,
                             params_from_theta, residuals, residuals_from_prediction, single_scattering_rows,
                             solver_residuals, sum_of_squares, zero_ms_linearization)

__all__ = ["solve", "SOLVERS", "result_message", "LSQSolution", "make_solver", "ms_linearization",
           "MS_MAX_ITERATIONS", "MS_GAP_TOLERANCE", "ms_update_arrays", "MAX_STEPS_CODE", "solve_arrays",
           "solution_cost"]

SOLVERS = ("lm", "dogleg", "gauss-newton", "bfgs")


def _half_sum_of_squares(theta, args):
    return 0.5 * sum_of_squares(residuals(theta, args))


def result_message(result) -> str:
    """The words of ``result.json`` for an ``optx.RESULTS`` member.

    ``"converged"`` when ``result == optx.RESULTS.successful``; otherwise ``"failed: "``
    and the first sentence of optimistix's own message (``optx.RESULTS[result]``).
    """
    if result == optx.RESULTS.successful:
        return "converged"
    text = " ".join(optx.RESULTS[result].split())
    first = text.split(". ")[0].rstrip(".")
    return f"failed: {first[:1].lower()}{first[1:]}" if first else "failed: the solver reported an error"


def make_solver(name: str, rtol: float, atol: float):
    """The optimistix solver of a name in ``SOLVERS`` (``InputError`` for another name)."""
    if name == "lm":
        return LevenbergMarquardt(rtol=rtol, atol=atol)
    if name == "dogleg":
        return optx.Dogleg(rtol=rtol, atol=atol)
    if name == "gauss-newton":
        return optx.GaussNewton(rtol=rtol, atol=atol)
    if name == "bfgs":
        return optx.BFGS(rtol=rtol, atol=atol)
    raise InputError(f"unknown solver {name!r}", f"use one of {', '.join(SOLVERS)}")


def solution_cost(sol, args):
    """``0.5 sum r^2`` at ``sol.value``: from the residual the Gauss-Newton solvers keep for their last
    accepted point (which ``sol.value`` is), so the program holds no extra model evaluation; evaluated
    anew for the others (BFGS)."""
    residual = getattr(getattr(sol.state, "f_info", None), "residual", None)
    if residual is None:
        residual = residuals(sol.value, args)
    return 0.5 * sum_of_squares(residual)


def _solve_impl(theta0, args, solver, max_steps):
    if isinstance(solver, optx.BFGS):
        sol = optx.minimise(_half_sum_of_squares, solver, theta0, args=args, max_steps=max_steps, throw=False)
    else:
        sol = optx.least_squares(solver_residuals, solver, theta0, args=args, max_steps=max_steps, throw=False)
    return sol.value, sol.result, sol.stats["num_steps"], solution_cost(sol, args)


def solve_arrays(theta0, args, solver, max_steps):
    """One solve from ``theta0``: (theta, the outcome's integer code, steps, cost); a program of arrays only,
    for ``persistent_call`` (the single fit's compiled unit: one trace per args structure)."""
    value, result, steps, cost = _solve_impl(theta0, args, solver, max_steps)
    return value, jax.tree_util.tree_leaves(result)[0], steps, cost


def ms_update_arrays(theta, args):
    """At theta: the multiple-scattering part (N, C) and its Jacobian (n, N, C) (one forward pass with n
    tangents), the whole model's cost there, and how far ``args.ms_linear`` (required) was off there: the
    2-norm of the change of the residual vector when it is replaced by the new expansion. A program of
    arrays (vmapped by the batch solver)."""
    value, jac = value_and_jacobian(multiple_scattering_rows, theta, args)
    # the single-scattered part once, for both residual vectors (old expansion and new one)
    single = single_scattering_rows(params_from_theta(theta, args), args,
                                     args.model.replace(multiple_scattering="none"))
    scale = args.obs.scale
    r_new = residuals_from_prediction(theta, single + expanded_multiple_scattering(theta, MSLinearization(theta, value, jac)) * scale, args)
    r_old = residuals_from_prediction(theta, single + expanded_multiple_scattering(theta, args.ms_linear) * scale, args)
    return value, jac, 0.5 * sum_of_squares(r_new), jnp.sqrt(sum_of_squares(r_new - r_old))


def ms_linearization(theta, args: FitArgs):
    """:class:`MSLinearization` of ``args``' model at ``theta`` (a compiled program, kept across processes
    when a compilation cache is set); ``(expansion, whole-model cost at theta, gap)``, the gap being the
    residual change that replacing ``args.ms_linear`` by it makes (meaningless when ``args`` has none)."""
    theta = jnp.asarray(theta, args.fixed.dtype)
    if args.ms_linear is None:  # same program structure as every later update: a zero expansion
        args = args.with_ms_linear(zero_ms_linearization(theta, args.obs.observed.shape))
    value, jac, cost, gap = atmos_jax.persistent_call(ms_update_arrays, theta, args)
    return MSLinearization(theta, value, jac), float(cost), float(gap)


#: outer iterations of the multiple-scattering expansion: each solves the problem with the expansion
#: about the last estimates, then expands again there
MS_MAX_ITERATIONS = 8
#: the outer iterations stop once re-expanding changes the whitened residual vector by at most this
#: (2-norm): the estimates then lie within about 1e-2 standard errors of the whole model's optimum
MS_GAP_TOLERANCE = 1e-2

#: the structure of an ``optx.RESULTS`` member: one integer leaf (its code)
_RESULT_TREE = jax.tree_util.tree_structure(optx.RESULTS.successful)
#: the integer code of ``optx.RESULTS.nonlinear_max_steps_reached`` (also what an expansion that still moves
#: the residuals after ``MS_MAX_ITERATIONS`` outer steps reports)
MAX_STEPS_CODE = jax.tree_util.tree_leaves(optx.RESULTS.nonlinear_max_steps_reached)[0]


def _solve_from(theta0: np.ndarray, args: FitArgs, opt, max_steps: int):
    """One start -> (theta, result code, steps, cost, the args solved).

    Without multiple scattering: one solve. With it, the single-scattered part stays exact inside the
    solver and the multiple-scattered part (smooth, 5-40 % of the sky) enters through its first-order
    expansion :class:`MSLinearization`, re-expanded at each solution until the expansion no longer moves
    the residuals (``MS_GAP_TOLERANCE``). At that fixed point the values and the Jacobian are the whole
    model's, so the optimum is the whole model's; the solver's program holds no multiple-scattering
    solve (its compile is that of the single-scattering fit) and the field is solved once per outer step,
    not once per solver step. The returned args carry the expansion at the returned theta.
    """
    if args.model.multiple_scattering == "none":
        value, code, steps, cost = atmos_jax.persistent_call(solve_arrays, jnp.asarray(theta0), args, opt, max_steps)
        return np.asarray(value), code, int(steps), float(cost), args
    lin = args.ms_linear
    if lin is None or not np.array_equal(np.asarray(lin.theta), theta0):
        lin, _, _ = ms_linearization(theta0, args)
    theta, total_steps, code = theta0, 0, MAX_STEPS_CODE
    for _ in range(MS_MAX_ITERATIONS):
        solved = args.with_ms_linear(lin)
        value, code, steps, _ = atmos_jax.persistent_call(solve_arrays, jnp.asarray(theta), solved, opt, max_steps)
        total_steps += int(steps)
        lin, cost, gap = ms_linearization(value, solved)
        theta = np.asarray(value)
        if not np.isfinite(cost) or gap <= MS_GAP_TOLERANCE:
            break
    else:
        code = MAX_STEPS_CODE  # the expansion still moved the residuals after the last outer step
    return theta, code, total_steps, cost, args.with_ms_linear(lin)


@dataclasses.dataclass(frozen=True)
class LSQSolution:
    """theta (n,), result (``optx.RESULTS`` member; None when no start had a finite cost), n_steps,
    cost (0.5 sum r^2), starts tried and their costs."""

    theta: np.ndarray
    result: object
    n_steps: int
    cost: float
    n_starts: int = 1
    start_costs: tuple = ()
    fit_args: object = None  # the FitArgs solved (with a multiple-scattering expansion at theta, if any)

    @property
    def success(self) -> bool:
        return self.result is not None and bool(self.result == optx.RESULTS.successful)

    @property
    def status(self) -> str:
        """Words for ``result.json`` (see :func:`result_message`)."""
        return "failed: the cost is not finite at any start" if self.result is None else result_message(self.result)


def solve(args: FitArgs, theta0, solver: str = "lm", *, max_steps: int = 100, rtol: float = 1e-8,
          atol: float = 1e-8, starts=None) -> LSQSolution:
    """Minimise ``0.5 sum residuals^2`` from ``theta0`` (and from each row of ``starts``, if given).

    Returns the solution of lowest cost; ``n_steps`` sums over starts.
    """
    if not jax.config.jax_enable_x64:
        raise RuntimeError("fitting needs float64: call jax.config.update('jax_enable_x64', True) first")
    opt = make_solver(solver, rtol, atol)
    candidates = [np.asarray(theta0, float)] + ([np.asarray(s, float) for s in starts] if starts is not None else [])
    best, costs, total_steps = None, [], 0
    for t0 in candidates:
        # one compile per args structure; with a compilation cache set (the CLI) the traced program is
        # kept on disk too, so a second process on a same-shaped scene does not trace it again
        value, code, steps, cost, solved = _solve_from(t0, args, opt, int(max_steps))
        result = jax.tree_util.tree_unflatten(_RESULT_TREE, [code])
        costs.append(cost)
        total_steps += steps
        if np.isfinite(cost) and (best is None or cost < best[3]):
            best = (value, result, steps, cost, solved)
    if best is None:
        return LSQSolution(np.asarray(candidates[0]), None, total_steps, float("nan"), len(candidates), tuple(costs),
                           args)
    return LSQSolution(best[0], best[1], total_steps, best[3], len(candidates), tuple(costs), best[4])
