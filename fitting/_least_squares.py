"""Weighted, bounded, robust nonlinear least squares with optimistix.

``residuals(theta, args)`` is a MODULE-LEVEL function of the unbounded
parameters ``theta`` (see :mod:`fitting._parameters`) and of ``args``, a
:class:`FitArgs` pytree holding all the data. Its compiled solver is cached by
the structure of ``args`` only (shapes, the static ``Model``, the free names),
so a second image of the same size and pixel budget does not recompile.

Exposure (``Observation.exposure``) is profiled out in closed form inside
``residuals`` (variable projection). Robust losses are applied by transforming
each whitened residual r into ``r * sqrt(2 rho(r) / r^2)`` so that
``0.5 * sum(r_t^2) = sum(rho(r))``: Huber (``rho = r^2/2`` inside k, linear
beyond) and Cauchy (``rho = k^2/2 log(1 + r^2/k^2)``), k = ``robust_scale``.

Solvers: ``lm`` (``optx.LevenbergMarquardt``, default), ``dogleg``,
``gauss-newton``, ``bfgs`` (``optx.minimise`` on ``0.5 sum r^2``). Every
solve runs with ``throw=False``; the outcome is kept as the ``optx.RESULTS``
member itself (``LSQSolution.result``); :func:`result_message` only turns it into
the words of ``result.json`` (``"converged"``, else ``"failed: "`` + optimistix's own
message, first sentence).

Example:
    >>> sol = solve(args, theta0, solver="lm")                  # doctest: +SKIP
    >>> sol.status, sol.n_steps, sol.cost                       # doctest: +SKIP
    ('converged', 7, 2011.3)
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float, Int

import atmos_jax

from ._errors import InputError
from ._observation import Observation
from ._parameters import DEFAULT_FIXED, PARAMETER_ORDER, FreeParameters, canonical_values

__all__ = ["FitArgs", "residuals", "predicted_radiance", "profiled_exposure", "solve", "SOLVERS",
           "result_message", "LSQSolution", "make_args", "make_solver", "params_from_theta", "whitened_residuals",
           "robust_transform", "aod_residuals", "SITE_NAMES", "MSLinearization", "ms_linearization",
           "multiple_scattering_rows", "MS_MAX_ITERATIONS", "MS_GAP_TOLERANCE", "ms_update_arrays",
           "zero_ms_linearization", "MAX_STEPS_CODE"]

#: the observer's site, fixed ``atmos_jax.Params`` fields every fit carries (``fixed={"altitude_m": 230}``):
#: altitude above sea level (m, default 0) and surface pressure (hPa, default the standard atmosphere's there)
SITE_NAMES = ("altitude_m", "pressure_hpa")

SOLVERS = ("lm", "dogleg", "gauss-newton", "bfgs")
#: Rows per chunk of the forward model inside residuals.
_CHUNK_ROWS = 2048


class FitArgs(eqx.Module):
    """Everything ``residuals`` needs besides theta.

    Attributes:
        obs: the :class:`~fitting._observation.Observation` (arrays).
        fixed: (7,) values of ``PARAMETER_ORDER`` (c, v, K, p_n, g, aerosol_ssa, ground_albedo) used where not free
            (c physical).
        suns: (U, 3) the distinct sun directions of the rows; sun_index: (N,) which one each row has.
        site: (2,) the observer's ``SITE_NAMES``: altitude above sea level (m) and surface pressure (hPa).
        free: :class:`~fitting._parameters.FreeParameters` (static).
        model: ``atmos_jax.Model`` (static).
        ms_linear: None (the model evaluated whole), or a :class:`MSLinearization`: the multiple-scattering
            part of the model values replaced by its first-order expansion (what :func:`solve` iterates on).
    """

    obs: Observation
    fixed: Float[Array, "7"]
    suns: Float[Array, "U 3"]
    sun_index: Int[Array, " N"]
    site: Float[Array, "2"]
    free: FreeParameters = eqx.field(static=True)
    model: object = eqx.field(static=True)  # atmos_jax.Model
    ms_linear: "MSLinearization | None" = None

    def with_ms_linear(self, lin: "MSLinearization | None") -> "FitArgs":
        """The same data with ``ms_linear`` replaced (None: the whole model)."""
        return dataclasses.replace(self, ms_linear=lin)

    def fixed_dict(self) -> dict:
        """{name: fixed value} of ``PARAMETER_ORDER`` and the site's ``SITE_NAMES`` (traced arrays inside jit)."""
        out = {n: self.fixed[i] for i, n in enumerate(PARAMETER_ORDER)}
        out.update({n: self.site[i] for i, n in enumerate(SITE_NAMES)})
        return out


class MSLinearization(eqx.Module):
    """The multiple-scattering part of the model values to first order about ``theta``.

    ``ms(t) ~ value + jacobian^T (t - theta)`` (clamped at 0), in the model's units before
    ``Observation.scale`` (``atmos_jax.multiple_scattering_scans`` per row). Exact at ``t = theta``,
    values and derivatives.

    Attributes:
        theta: (n,) the expansion point; value: (N, C); jacobian: (n, N, C) d value / d theta.
    """

    theta: Float[Array, " n"]
    value: Float[Array, "N C"]
    jacobian: Float[Array, "n N C"]


def make_args(obs: Observation, free: FreeParameters, model, fixed: dict) -> FitArgs:
    """Build :class:`FitArgs` (``fixed``: {name: value}, c physical; missing names take ``DEFAULT_FIXED``).

    ``fixed`` may also give the observer's site, ``altitude_m`` (m above sea level, default 0) and
    ``pressure_hpa`` (default: the standard atmosphere's at that altitude, ``atmos_jax.standard_pressure_hpa``).

    The model's view nodes are frozen under differentiation
    (``Model.differentiate_nodes=False``): the same residuals, Jacobians about
    6x cheaper and within the quadrature error of the exact ones.
    """
    import atmos_jax

    model = model.replace(differentiate_nodes=False)
    fixed = canonical_values(fixed)
    vec = jnp.asarray([float(fixed.get(n, DEFAULT_FIXED[n])) for n in PARAMETER_ORDER], jnp.result_type(float))
    altitude = float(fixed.get("altitude_m", 0.0))
    pressure = fixed.get("pressure_hpa")
    pressure = float(atmos_jax.standard_pressure_hpa(altitude) if pressure is None else pressure)
    try:
        atmos_jax.Params(altitude_m=altitude, pressure_hpa=pressure)  # a site out of range
    except ValueError as e:
        raise InputError(str(e).partition("; ")[0], "give the observer's altitude (m above sea level) and "
                         "surface pressure (hPa) of the site") from None
    suns, index = np.unique(np.asarray(obs.sun_dirs), axis=0, return_inverse=True)
    return FitArgs(obs=obs, fixed=vec, suns=jnp.asarray(suns, vec.dtype), sun_index=jnp.asarray(index.reshape(-1)),
                   site=jnp.asarray([altitude, pressure], vec.dtype), free=free, model=model)


def params_from_theta(theta: Float[Array, " n"], args: FitArgs):
    """``atmos_jax.Params`` with the fixed values and the free ones from ``theta``."""
    import atmos_jax

    vals = args.fixed_dict()
    vals.update(args.free.values(theta, vals))
    return atmos_jax.Params(**vals)


def predicted_radiance(theta: Float[Array, " n"], args: FitArgs) -> Float[Array, "N C"]:
    """Model values in data units before exposure: ``scale * sky_radiance`` per row (own sun each)."""
    import atmos_jax

    params = params_from_theta(theta, args)
    model = args.model
    dirs = args.obs.view_dirs
    if model.multiple_scattering != "none":
        if args.ms_linear is None:
            # the multiple-scattering field is solved once per distinct sun, not per row
            rad = atmos_jax.sky_radiance_scans(dirs, args.suns, args.sun_index, params, model)
            return rad * args.obs.scale
        single = _single_scattering_rows(params, args, model.replace(multiple_scattering="none"))
        return single + _expanded(theta, args.ms_linear) * args.obs.scale
    return _single_scattering_rows(params, args, model)


def _expanded(theta, lin: "MSLinearization"):
    """The expansion's multiple-scattered values at ``theta`` (N, C), clamped at 0."""
    return jnp.maximum(lin.value + jnp.tensordot(theta - lin.theta, lin.jacobian, axes=1), 0.0)


def multiple_scattering_rows(theta: Float[Array, " n"], args: FitArgs) -> Float[Array, "N C"]:
    """The multiple-scattered part of :func:`predicted_radiance` per row, before ``Observation.scale``."""
    import atmos_jax

    return atmos_jax.multiple_scattering_scans(args.obs.view_dirs, args.suns, args.sun_index,
                                               params_from_theta(theta, args), args.model)


def _single_scattering_rows(params, args: FitArgs, model):
    """``scale * sky_radiance`` per row for a model without multiple scattering (chunks of rows)."""
    import atmos_jax

    dirs = args.obs.view_dirs
    one_sun = args.suns.shape[0] == 1
    n = dirs.shape[0]
    if n <= _CHUNK_ROWS:
        sun = args.suns[0] if one_sun else args.obs.sun_dirs
        return atmos_jax.sky_radiance(dirs, sun, params, model) * args.obs.scale
    # chunks of rows: keeps the Jacobian's working set in cache (about 3x faster than one block)
    k = -(-n // _CHUNK_ROWS)
    pad = k * _CHUNK_ROWS - n
    d = jnp.concatenate([dirs, jnp.broadcast_to(dirs[:1], (pad, 3))]).reshape(k, _CHUNK_ROWS, 3)
    # each step returns its chunk channel-major (C, rows), transposed once after the loop: a
    # (rows, C) result makes XLA fuse the transpose into the band loop (2-3x slower on CPU)
    if one_sun:
        rad = jax.lax.map(lambda dc: atmos_jax.sky_radiance(dc, args.suns[0], params, model).T, d)
    else:
        sd = args.obs.sun_dirs
        sd = jnp.concatenate([sd, jnp.broadcast_to(sd[:1], (pad, 3))]).reshape(k, _CHUNK_ROWS, 3)
        rad = jax.lax.map(lambda ds: atmos_jax.sky_radiance(ds[0], ds[1], params, model).T, (d, sd))
    return jnp.swapaxes(rad, 1, 2).reshape(k * _CHUNK_ROWS, -1)[:n] * args.obs.scale


def profiled_exposure(pred: Float[Array, "N C"], obs: Observation) -> Float[Array, " C"]:
    """Closed-form weighted least-squares exposure per channel (all equal for ``"global"``; 1 for ``"fixed"``)."""
    n_ch = pred.shape[1]
    if obs.exposure == "fixed":
        return jnp.ones((n_ch,), pred.dtype)
    w = obs.weight / obs.sigma ** 2
    num, den = w * obs.observed * pred, w * pred * pred
    tiny = jnp.finfo(pred.dtype).tiny
    if obs.exposure == "global":
        e = jnp.sum(num) / jnp.maximum(jnp.sum(den), tiny)
        return jnp.full((n_ch,), e)
    return jnp.sum(num, axis=0) / jnp.maximum(jnp.sum(den, axis=0), tiny)


def robust_transform(r, kind: str, k: float):
    """``r * sqrt(2 rho(r) / r^2)`` for the Huber / Cauchy loss of scale k (identity for ``none``)."""
    if kind == "none":
        return r
    u = (r / k) ** 2
    if kind == "huber":
        a = jnp.abs(r)
        factor = jnp.where(a <= k, 1.0, jnp.sqrt(jnp.maximum(2.0 * k * a - k * k, 0.0) / jnp.maximum(r * r, 1e-300)))
        return r * factor
    safe = jnp.where(u > 1e-8, u, 1.0)
    ratio = jnp.where(u > 1e-8, jnp.log1p(safe) / safe, 1.0 - 0.5 * u)  # log(1+u)/u, smooth at 0
    return r * jnp.sqrt(ratio)


def whitened_residuals(theta: Float[Array, " n"], args: FitArgs) -> Float[Array, " M"]:
    """``(data - E * model) / sigma`` on used entries (0 elsewhere), flattened; no robust transform."""
    return _whitened(predicted_radiance(theta, args), args.obs)


def _whitened(pred, obs):
    e = profiled_exposure(pred, obs)
    r = jnp.sqrt(obs.weight) * (obs.observed - e[None, :] * pred) / obs.sigma
    return r.reshape(-1)


def aod_residuals(theta: Float[Array, " n"], args: FitArgs) -> Float[Array, " K"]:
    """The direct-sun block ``(tau_model(lambda_k) - tau_measured_k) / sigma_k`` (K,), or (0,) without one.

    ``tau_model`` is ``atmos_jax.aerosol_optical_depth`` (the extinction AOD above the observer, scattering
    / ssa) at the observation's ``aod_wavelength_m``; measured AOD and sigma from
    ``Observation.aod`` / ``aod_sigma`` (:func:`fitting._observation.with_direct_aod`).
    """
    import atmos_jax

    obs = args.obs
    if obs.aod is None:
        return jnp.zeros((0,), theta.dtype)
    tau = atmos_jax.aerosol_optical_depth(params_from_theta(theta, args), obs.aod_wavelength_m)
    return (tau - obs.aod) / obs.aod_sigma


def residuals(theta: Float[Array, " n"], args: FitArgs) -> Float[Array, " M"]:
    """The solver's residual vector (module level): the whitened sky residuals through the robust
    transform, then the direct-sun AOD block :func:`aod_residuals` (Gaussian, no robust transform)
    when the observation carries one."""
    return _residuals_of(theta, predicted_radiance(theta, args), args)


def _residuals_of(theta, pred, args: FitArgs):
    """:func:`residuals` from the model values ``pred`` (N, C) already computed at ``theta``."""
    r = robust_transform(_whitened(pred, args.obs), args.obs.robust, args.obs.robust_scale)
    if args.obs.aod is None:
        return r
    return jnp.concatenate([r, aod_residuals(theta, args)])


def _half_sum_of_squares(theta, args):
    r = residuals(theta, args)
    return 0.5 * jnp.sum(r * r)


# ----------------------------------------------------------------------------- solving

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
        return optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    if name == "dogleg":
        return optx.Dogleg(rtol=rtol, atol=atol)
    if name == "gauss-newton":
        return optx.GaussNewton(rtol=rtol, atol=atol)
    if name == "bfgs":
        return optx.BFGS(rtol=rtol, atol=atol)
    raise InputError(f"unknown solver {name!r}", f"use one of {', '.join(SOLVERS)}")


def _solve_impl(theta0, args, solver, max_steps):
    if isinstance(solver, optx.BFGS):
        sol = optx.minimise(_half_sum_of_squares, solver, theta0, args=args, max_steps=max_steps, throw=False)
    else:
        sol = optx.least_squares(residuals, solver, theta0, args=args, max_steps=max_steps, throw=False)
    r = residuals(sol.value, args)
    return sol.value, sol.result, sol.stats["num_steps"], 0.5 * jnp.sum(r * r)


def _solve_arrays(theta0, args, solver, max_steps):
    """``_solve_impl`` with the outcome as its integer code (a program of arrays only, for ``persistent_call``)."""
    value, result, steps, cost = _solve_impl(theta0, args, solver, max_steps)
    return value, jax.tree_util.tree_leaves(result)[0], steps, cost


def ms_update_arrays(theta, args):
    """At theta: the multiple-scattering part (N, C) and its Jacobian (n, N, C) (one forward pass with n
    tangents), the whole model's cost there, and how far ``args.ms_linear`` (required) was off there: the
    2-norm of the change of the residual vector when it is replaced by the new expansion. A program of
    arrays (vmapped by the batch solver)."""
    eye = jnp.eye(theta.shape[0], dtype=theta.dtype)
    value, jac = jax.vmap(lambda d: jax.jvp(lambda t: multiple_scattering_rows(t, args), (theta,), (d,)),
                          out_axes=(None, 0))(eye)
    # the single-scattered part once, for both residual vectors (old expansion and new one)
    single = _single_scattering_rows(params_from_theta(theta, args), args,
                                     args.model.replace(multiple_scattering="none"))
    scale = args.obs.scale
    r_new = _residuals_of(theta, single + _expanded(theta, MSLinearization(theta, value, jac)) * scale, args)
    r_old = _residuals_of(theta, single + _expanded(theta, args.ms_linear) * scale, args)
    return value, jac, 0.5 * jnp.sum(r_new * r_new), jnp.sqrt(jnp.sum((r_new - r_old) ** 2))


def zero_ms_linearization(theta, shape) -> MSLinearization:
    """An all-zero :class:`MSLinearization` at ``theta`` (n,) for model values of ``shape`` (N, C); with a
    leading batch axis on both (``theta`` (B, n), ``shape`` (B, N, C)) for a stacked batch."""
    theta = jnp.asarray(theta)
    jac_shape = tuple(shape[:-2]) + (theta.shape[-1],) + tuple(shape[-2:])
    return MSLinearization(theta, jnp.zeros(shape, theta.dtype), jnp.zeros(jac_shape, theta.dtype))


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
        value, code, steps, cost = atmos_jax.persistent_call(_solve_arrays, jnp.asarray(theta0), args, opt, max_steps)
        return np.asarray(value), code, int(steps), float(cost), args
    lin = args.ms_linear
    if lin is None or not np.array_equal(np.asarray(lin.theta), theta0):
        lin, _, _ = ms_linearization(theta0, args)
    theta, total_steps, code = theta0, 0, MAX_STEPS_CODE
    for _ in range(MS_MAX_ITERATIONS):
        solved = args.with_ms_linear(lin)
        value, code, steps, _ = atmos_jax.persistent_call(_solve_arrays, jnp.asarray(theta), solved, opt, max_steps)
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
