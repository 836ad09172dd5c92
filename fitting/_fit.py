"""The fit core: any :class:`~fitting._observation.Observation` -> one :class:`~fitting._result.FitResult`.

:func:`fit_observation` builds the solver's data (:func:`~fitting._least_squares.make_args`),
runs the bounded least-squares solve (optionally from several starts, and once more
with the noise recomputed from the fitted values), computes the errors and
warnings (:mod:`fitting._diagnostics`) and builds the result ONCE with every
field it reports. The data-specific fronts (``fit_image``, ``fit_spectra``,
``fit_aeronet``) only turn their files into an observation and call it. float64
is required: :func:`require_float64` raises if ``jax.config.jax_enable_x64`` is
off (the package never switches it on itself).

Example:
    >>> obs, info = spectra_observation(wl, view_dirs, sun_dirs, radiance)      # doctest: +SKIP
    >>> res = fit_observation(obs, info, free=("c", "v"), model=model)          # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax

from ._diagnostics import diagnose, linearize
from ._errors import InputError
from ._fit_quality import assess_fit
from ._least_squares import make_args
from ._observation import NoiseModel, check_observation
from ._parameters import DEFAULT_FIXED, DEFAULT_START, PARAMETER_ORDER, FreeParameters, canonical_values, parse_free
from ._result import FitResult, provenance
from ._solve import solve

__all__ = ["fit_observation", "require_float64", "sigma_source", "DEFAULT_FREE_IMAGE", "DEFAULT_FREE_ABSOLUTE",
           "DEFAULT_FREE_RELATIVE", "WHY_FIXED_IMAGE", "WHY_FIXED_IMAGE_G", "WHY_FIXED_SPECTRA"]

DEFAULT_FREE_IMAGE = ("c", "v")
DEFAULT_FREE_ABSOLUTE = ("c", "v", "g")
DEFAULT_FREE_RELATIVE = ("c", "v")
WHY_FIXED_IMAGE = ("uncalibrated photo: K enters only as c*K (degenerate with c), p_n is degenerate with the "
                   "unknown exposure, g is weakly constrained once the sun's aureole is masked")
WHY_FIXED_IMAGE_G = ("uncalibrated photo: K enters only as c*K (degenerate with c), p_n is degenerate with the "
                     "unknown exposure")
WHY_FIXED_SPECTRA = "not free in this fit (K only as c*K; p_n from Bodhaine et al. 1999)"


def require_float64() -> None:
    """Raise unless float64 is enabled (fits and MCMC need it; the library never enables it)."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError("atmos-jax fitting needs float64: call jax.config.update('jax_enable_x64', True) "
                           "before importing/using jax arrays (the atmos-fit CLI does this)")


def fit_observation(obs, info, *, free=DEFAULT_FREE_IMAGE, model=None, fixed=None, start=None, solver="lm",
                    multistart: int = 0, max_steps: int = 100, fixed_reason: str = WHY_FIXED_SPECTRA,
                    notes=(), observation_facts=None, inputs=None, argv=None, noise: NoiseModel | None = None,
                    reweight: bool = False, model_choice: dict | None = None, image=None,
                    reference=None) -> FitResult:
    """Fit any :class:`Observation` (the common core of the ``fit_*`` functions).

    Args:
        obs, info: from ``image_observation`` / ``spectra_observation``.
        free: names to fit (any subset of c, v, K, p_n, g, aerosol_ssa, ground_albedo).
        model: ``atmos_jax.Model`` (spectral fields matching the data's channels).
        fixed: values of the parameters not fitted (default ``DEFAULT_FIXED``; ``ssa`` accepted).
        start: starting values {name: value} (default ``DEFAULT_START``).
        solver: ``lm``, ``dogleg``, ``gauss-newton`` or ``bfgs``.
        multistart: extra random starts drawn from the prior box (lowest cost wins).
        noise: the noise model of the data (recorded in the result).
        reweight: re-solve once with ``sigma`` from ``noise`` applied to the fitted values
            (for noise models evaluated on the data).
        model_choice, image: declared result fields (see :class:`FitResult`).
        reference: a callable ``(diagnostics) -> dict`` or a dict (another retrieval beside ours).
    """
    require_float64()
    t0 = time.perf_counter()
    noise = noise if noise is not None else NoiseModel()
    notes = list(notes)
    free = parse_free(free)
    if model is not None and model.aerosol_phase == "mie" and "g" in free:
        # the Mie table's phase function is set by v; g would be a column of zeros in the Jacobian
        free = tuple(n for n in free if n != "g")
        notes.append("g not fitted: with aerosol_phase='mie' the phase function follows from v (the Mie table)")
    fp = FreeParameters.from_names(free)
    check_observation(obs, len(fp.names))  # the fronts check first, before model choice; API callers here
    fixed_all = dict(DEFAULT_FIXED, **canonical_values(fixed))
    start_all = dict(DEFAULT_START, **{k: v for k, v in fixed_all.items() if k not in fp.names and k != "c"})
    start_all.update(canonical_values(start))
    for what, values in (("fixed", fixed_all), ("start", start_all)):
        try:
            atmos_jax.check_asymmetry(values["g"])
        except ValueError as e:
            problem = str(e).partition("; ")[0]  # check_asymmetry's "g = ... is outside ...; use ..."
            raise InputError(f"{what} {problem}", "give g within the range the model supports") from None
    args = make_args(obs, fp, model, fixed_all)
    theta0 = fp.theta_from_values(start_all)
    starts = fp.random_starts(multistart, seed=1) if multistart else None
    sol = solve(args, theta0, solver, max_steps=max_steps, starts=starts)
    args = sol.fit_args  # with multiple scattering: carries its expansion at the estimates (exact there)
    if reweight and sol.success:
        # Weights from the noisy data bias the fit (downward fluctuations weigh more); re-solve once with
        # sigma from the fitted values. Same shapes: the compiled solver is reused.
        obs = _reweighted(obs, sol.theta, args, noise)
        args = make_args(obs, fp, model, fixed_all).with_ms_linear(args.ms_linear)
        sol = solve(args, sol.theta, solver, max_steps=max_steps)
        args = sol.fit_args
        notes.append("noise sigma recomputed from the fitted values and the fit repeated once "
                     "(weights from noisy data would bias the exposure)")
    diag = diagnose(args, sol.theta, sol.cost, sigma_calibrated=info.sigma_calibrated, status=sol.status)
    # a poor fit says so, calibrated or not: reduced chi-square with the sigma used, residual structure
    quality = assess_fit(args, sol.theta, diag, theta0=theta0, starts=starts, channels=info.channel_names,
                         sigma_source=sigma_source(info, noise, reweighted=reweight and sol.success))
    diag = dataclasses.replace(diag, warnings=list(diag.warnings) + list(quality.warnings))
    status = quality.status(sol.status)
    facts = {"n_rows": info.n_rows_used, "n_values": obs.n_used, "channels": list(info.channel_names),
             "exposure": obs.exposure, "robust_loss": obs.robust, "robust_scale": obs.robust_scale,
             "sigma_calibrated": info.sigma_calibrated, "masked": info.masked, "solver": solver,
             "n_starts": sol.n_starts, "start_costs": list(sol.start_costs)}
    if info.max_pixels is not None:
        facts["max_pixels"] = info.max_pixels
    facts.update(observation_facts or {})
    return FitResult(solver_result=sol.result, status=status, n_steps=sol.n_steps, cost=sol.cost,
                     wall_time_s=time.perf_counter() - t0, model=model.describe(), free=fp.names,
                     fixed={n: float(fixed_all[n]) for n in PARAMETER_ORDER if n not in fp.names},
                     fixed_reason=fixed_reason, diagnostics=diag, observation=facts, theta=sol.theta,
                     notes=tuple(notes) + tuple(info.notes), provenance=provenance(inputs, argv),
                     fitted=diag.fitted[: info.n_rows_used], observed=np.asarray(obs.observed)[: info.n_rows_used],
                     fit_args=args, observation_info=info, noise=noise, model_choice=model_choice, image=image,
                     reference=reference(diag) if callable(reference) else reference, quality=quality)


def sigma_source(info, noise: NoiseModel, *, reweighted: bool) -> str:
    """Which sigma the residuals were divided by, in words (for the fit-quality report)."""
    if info.sigma_calibrated:
        return "calibrated: sigma given with the data"
    on = "the fitted values" if reweighted else "the data"
    if noise.kind == "poisson-gaussian":
        model = f"poisson-gaussian sqrt({noise.gain:g} |y| + {noise.read_noise:g}^2)"
    else:
        model = f"relative {noise.rel:g} |y| + {noise.floor_fraction:g} x channel median"
    return f"noise model (not calibrated): {model}, y = {on}"


def _reweighted(obs, theta, args, noise: NoiseModel):
    """``obs`` with ``sigma`` recomputed from the fitted values ``E * model`` (padding rows keep sigma 1)."""
    import equinox as eqx

    # the diagnostics' jitted linearization gives the same values and is compiled anyway
    (pred, exposure), _ = linearize(jnp.asarray(theta), args)
    fitted = np.asarray(exposure)[None, :] * np.asarray(pred)
    used = np.asarray(obs.weight) > 0
    sigma = np.where(used, noise.sigma(fitted, used), 1.0)
    return eqx.tree_at(lambda o: o.sigma, obs, jnp.asarray(sigma, obs.sigma.dtype))
