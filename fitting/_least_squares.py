"""The residuals of weighted, bounded, robust nonlinear least squares (the data, the model, the loss).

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

The solver that minimises them: :mod:`fitting._solve`.

Example:
    >>> r = residuals(theta, make_args(obs, free, model, fixed))   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._dense_jacobian import dense_jacobian
from ._errors import InputError
from ._observation import Observation
from ._parameters import DEFAULT_FIXED, PARAMETER_ORDER, FreeParameters, canonical_values

__all__ = ["FitArgs", "residuals", "predicted_radiance", "profiled_exposure", "make_args", "params_from_theta",
           "whitened_residuals", "robust_transform", "aod_residuals", "SITE_NAMES", "MSLinearization",
           "multiple_scattering_rows", "single_scattering_rows", "expanded_multiple_scattering",
           "residuals_from_prediction", "zero_ms_linearization", "sum_of_squares", "solver_residuals"]

#: the observer's site, fixed ``atmos_jax.Params`` fields every fit carries (``fixed={"altitude_m": 230}``):
#: altitude above sea level (m, default 0) and surface pressure (hPa, default the standard atmosphere's there)
SITE_NAMES = ("altitude_m", "pressure_hpa")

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
        single = single_scattering_rows(params, args, model.replace(multiple_scattering="none"))
        return single + expanded_multiple_scattering(theta, args.ms_linear) * args.obs.scale
    return single_scattering_rows(params, args, model)


def expanded_multiple_scattering(theta, lin: "MSLinearization"):
    """The multiple-scattering expansion ``lin`` at ``theta``: the expansion's multiple-scattered values at ``theta`` (N, C), clamped at 0."""
    return jnp.maximum(lin.value + jnp.tensordot(theta - lin.theta, lin.jacobian, axes=1), 0.0)


def multiple_scattering_rows(theta: Float[Array, " n"], args: FitArgs) -> Float[Array, "N C"]:
    """The multiple-scattered part of :func:`predicted_radiance` per row, before ``Observation.scale``."""
    import atmos_jax

    return atmos_jax.multiple_scattering_scans(args.obs.view_dirs, args.suns, args.sun_index,
                                               params_from_theta(theta, args), args.model)


def single_scattering_rows(params, args: FitArgs, model):
    """``scale * sky_radiance`` (N, C) per row of ``args.obs`` for ``params`` (``atmos_jax.Params``) and a
    model without multiple scattering (chunks of rows)."""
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
    return residuals_from_prediction(theta, predicted_radiance(theta, args), args)


#: :func:`residuals` as the Gauss-Newton solvers see it: same values, its derivative a dense Jacobian computed in
#: one forward-mode pass (``fitting._dense_jacobian``), so every use of the solver's linear map is a small product
solver_residuals = dense_jacobian(residuals)


def residuals_from_prediction(theta, pred, args: FitArgs):
    """:func:`residuals` from the model values ``pred`` (N, C) already computed at ``theta``."""
    r = robust_transform(_whitened(pred, args.obs), args.obs.robust, args.obs.robust_scale)
    if args.obs.aod is None:
        return r
    return jnp.concatenate([r, aod_residuals(theta, args)])


def zero_ms_linearization(theta, shape) -> MSLinearization:
    """An all-zero :class:`MSLinearization` at ``theta`` (n,) for model values of ``shape`` (N, C); with a
    leading batch axis on both (``theta`` (B, n), ``shape`` (B, N, C)) for a stacked batch."""
    theta = jnp.asarray(theta)
    jac_shape = tuple(shape[:-2]) + (theta.shape[-1],) + tuple(shape[-2:])
    return MSLinearization(theta, jnp.zeros(shape, theta.dtype), jnp.zeros(jac_shape, theta.dtype))


def sum_of_squares(r: Float[Array, " N"]) -> Float[Array, ""]:
    """``sum(r^2)`` of a 1-d residual (units of ``r`` squared), as a product with ones.

    The one sum of squares of the fitting package (the costs the solvers report, the BFGS objective,
    the log-probability). Same value as ``jnp.sum(r * r)``, but XLA on CPU fuses a plain ``sum`` into
    the loop that produces the residual and runs it about 1.7x slower: the 200-band spectrum
    log-probability of ``benchmarks.bench_mcmc``, vmapped over 1024 walkers in float64, took 20.9 us
    per walker with ``jnp.sum`` and 12.1 us with this (the residual alone: 12.0 us).

    Example:
        >>> float(sum_of_squares(jnp.array([3.0, 4.0])))
        25.0
    """
    return (r * r) @ jnp.ones(r.shape[-1], r.dtype)
