"""MCMC posterior sampling with emcee (affine-invariant ensemble), resumable via HDF5.

The log-probability is jitted and vmapped over walkers and returns float64
NumPy, for ``emcee.EnsembleSampler(..., vectorize=True)``. For a fit it is

    log p(theta) = log prior(theta) - 0.5 * sum(residuals(theta)^2) / s2

with the prior uniform in each parameter's box coordinate (log-uniform in c;
:meth:`FreeParameters.log_prior` adds the logistic's Jacobian), the exposure
profiled out (a profile likelihood) and ``s2`` the reduced chi-square at the
least-squares optimum when the noise is not calibrated (else 1), so that the
posterior width matches the least-squares errors' convention.

Walkers start in a small Gaussian ball (1e-3 of the Gauss-Newton std) around
the optimum. An ``emcee.backends.HDFBackend`` stores the chain: calling again
with the same file continues it (``resume=True``), so an interrupted run loses
nothing. The summary reports median and 16/84 % quantiles, the mean
acceptance fraction and the integrated autocorrelation time
(``get_autocorr_time(tol=0)``), warning when the chain is shorter than 50 tau.

Beside the HDF5 chain, every run also writes an ArviZ NetCDF file
(``posterior.nc`` next to ``chain.h5``; see :func:`write_netcdf`): ArviZ's
emcee converter, after the summary's burn-in (no thinning), one variable per
free parameter named as the parameter and holding its *physical* value (the
``transform`` of the summary; the solver coordinates stay in ``chain.h5``),
walkers as ArviZ chains. ``arviz.from_netcdf("posterior.nc")`` then
``arviz.summary`` / ``arviz.rhat`` / ``arviz.ess`` work on it.

Example:
    >>> summary, sampler = run_emcee(log_prob, theta0, n_walkers=16, n_steps=500,
    ...                              chain_path="chain.h5")          # doctest: +SKIP
    >>> summary["netcdf_file"]                                        # doctest: +SKIP
    'posterior.nc'
"""

from __future__ import annotations

import os
import pathlib
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._least_squares import FitArgs, residuals

__all__ = ["log_probability", "batched_log_probability", "run_emcee", "summarize_chain", "write_netcdf",
           "default_netcdf_path", "MIN_TAU_MULTIPLE"]

MIN_TAU_MULTIPLE = 50


def log_probability(theta, args: FitArgs, chi2_scale):
    """Log posterior (up to a constant) of one theta for a fit (module level)."""
    r = residuals(theta, args)
    lp = args.free.log_prior(theta) - 0.5 * jnp.sum(r * r) / chi2_scale
    return jnp.where(jnp.isfinite(lp), lp, -jnp.inf)


_batched = eqx.filter_jit(jax.vmap(log_probability, in_axes=(0, None, None)))


def batched_log_probability(args: FitArgs, chi2_scale: float = 1.0):
    """A ``f(thetas (W, n)) -> (W,) float64 numpy`` for ``emcee`` with ``vectorize=True``."""
    scale = jnp.asarray(chi2_scale, jnp.result_type(float))

    def f(thetas):
        return np.asarray(_batched(jnp.asarray(thetas), args, scale), dtype=np.float64)

    return f


def _open_backend(chain_path, n_walkers: int, ndim: int, resume: bool):
    import emcee

    if chain_path is None:
        return None, False
    path = pathlib.Path(chain_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    existed = path.exists()
    backend = emcee.backends.HDFBackend(str(path), name="mcmc")
    if existed and resume and backend.iteration > 0:
        shape = backend.shape
        if tuple(shape) != (n_walkers, ndim):
            raise ValueError(f"chain file {path} holds {shape[0]} walkers x {shape[1]} parameters, "
                             f"not {n_walkers} x {ndim}")
        return backend, True
    backend.reset(n_walkers, ndim)
    return backend, False


def run_emcee(log_prob_fn, theta0, *, n_walkers: int = 32, n_steps: int = 1000, ball_scale=1e-3,
              chain_path=None, resume: bool = True, seed: int = 0, progress: bool = True, discard: int | None = None,
              transform=None, names=None, netcdf_path=None):
    """Run (or continue) an emcee ensemble and summarise it.

    Args:
        log_prob_fn: ``(W, n) -> (W,)`` float64 numpy (vectorised).
        theta0: (n,) centre of the initial ball (ignored when resuming a chain).
        n_walkers: walkers (at least 2 n; raised if smaller).
        n_steps: steps to run in this call (a resumed chain grows by this many).
        ball_scale: scalar or (n,) standard deviation of the initial ball.
        chain_path: HDF5 file for the chain (None: in memory).
        resume: continue the chain in ``chain_path`` when it holds one.
        seed: RNG seed (initial ball and the sampler's moves).
        progress: emcee's tqdm progress bar.
        discard: burn-in steps dropped from the summary (default: a quarter of the chain).
        transform: maps a (S, n) theta sample to physical values (S, n) for the summary.
        names: parameter names for the summary (and the NetCDF variables).
        netcdf_path: where to write the ArviZ NetCDF posterior. None (default): beside
            ``chain_path`` (:func:`default_netcdf_path`, ``posterior.nc`` for ``chain.h5``), nothing
            when the chain is in memory; False: never; a path: there.

    Returns:
        (summary dict, emcee.EnsembleSampler). The summary's ``netcdf_file`` is the NetCDF
        file's name (None when none was written).
    """
    import emcee

    theta0 = np.asarray(theta0, float)
    ndim = theta0.size
    n_walkers = max(int(n_walkers), 2 * ndim + 2)
    n_walkers += n_walkers % 2
    backend, resumed = _open_backend(chain_path, n_walkers, ndim, resume)
    rng = np.random.default_rng(seed)
    sampler = emcee.EnsembleSampler(n_walkers, ndim, log_prob_fn, vectorize=True, backend=backend)
    sampler.random_state = np.random.RandomState(seed).get_state()  # reproducible moves
    if resumed:
        start = None
    else:
        start = theta0[None, :] + np.asarray(ball_scale, float) * rng.standard_normal((n_walkers, ndim))
    sampler.run_mcmc(start, int(n_steps), progress=progress)
    summary = summarize_chain(sampler, discard=discard, transform=transform, names=names)
    summary["resumed"] = resumed
    summary["chain_file"] = os.path.basename(str(chain_path)) if chain_path is not None else None
    if netcdf_path is None:
        netcdf_path = default_netcdf_path(chain_path) if chain_path is not None else False
    summary["netcdf_file"] = None
    if netcdf_path is not False:
        written = write_netcdf(sampler, netcdf_path, names=summary["parameters"].keys(),
                               discard=summary["discard"], transform=transform,
                               attrs={"chain_file": summary["chain_file"] or ""})
        summary["netcdf_file"] = written.name
    return summary, sampler


def default_netcdf_path(chain_path) -> pathlib.Path:
    """The NetCDF posterior beside an HDF5 chain: ``posterior.nc`` for ``chain.h5``, else ``<stem>_posterior.nc``.

    >>> default_netcdf_path("out/chain.h5").as_posix(), default_netcdf_path("out/c.h5").as_posix()
    ('out/posterior.nc', 'out/c_posterior.nc')
    """
    p = pathlib.Path(chain_path)
    return p.with_name("posterior.nc" if p.stem == "chain" else f"{p.stem}_posterior.nc")


def write_netcdf(sampler, path, *, names=None, discard: int = 0, thin: int = 1, transform=None,
                 attrs=None) -> pathlib.Path:
    """Write an emcee sampler's chain as an ArviZ NetCDF file (h5netcdf engine); return the path.

    ``arviz.from_emcee`` converts the sampler (``posterior``: one variable per name, dims
    ``(chain, draw)`` with the walkers as chains; ``sample_stats``: ``lp``); the first ``discard``
    steps are dropped and every ``thin``-th step kept (``draw`` keeps the step index). With
    ``transform`` ((S, n) theta -> (S, n) values, as for :func:`summarize_chain`) the posterior
    variables hold the transformed (physical) values. ``attrs`` go to the posterior group's
    attributes, with ``burn_in``, ``thin`` and ``parameter_space``. Works with ArviZ 0.x
    (InferenceData) and 1.x (xarray DataTree).
    """
    with warnings.catch_warnings():   # ArviZ 0.x announces its 1.x refactor on import
        warnings.simplefilter("ignore", FutureWarning)
        import arviz as az

    ndim = sampler.ndim
    names = [str(n) for n in names] if names is not None else [f"theta{i}" for i in range(ndim)]
    if len(names) != ndim:
        raise ValueError(f"{len(names)} names for {ndim} parameters")
    discard, thin = int(discard), max(int(thin), 1)
    data = az.from_emcee(sampler, var_names=names)
    data = data.isel(draw=slice(discard, None, thin))
    post = data["posterior"]
    if transform is not None:
        chain = sampler.get_chain(discard=discard, thin=thin)          # (S, W, n)
        s, w, n = chain.shape
        vals = np.asarray(transform(chain.reshape(s * w, n)), dtype=np.float64).reshape(s, w, n)
        for i, name in enumerate(names):
            da = post[name]
            by_dim = {"draw": 0, "chain": 1}
            arr = np.transpose(vals[:, :, i], [by_dim[d] for d in da.dims])
            post[name] = da.copy(data=arr)
    post.attrs.update({"burn_in": discard, "thin": thin,
                       "parameter_space": "physical values" if transform is not None else "sampler coordinates",
                       **(attrs or {})})
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    data.to_netcdf(str(path), engine="h5netcdf")
    return path


def summarize_chain(sampler, *, discard: int | None = None, transform=None, names=None) -> dict:
    """Median and 16/84 % quantiles per parameter, acceptance fraction, autocorrelation time, warnings."""
    n_total = sampler.iteration
    if discard is None:
        discard = n_total // 4
    chain = sampler.get_chain(discard=discard, flat=True)
    values = np.asarray(transform(chain)) if transform is not None else chain
    ndim = values.shape[1]
    names = list(names) if names is not None else [f"theta{i}" for i in range(ndim)]
    tau = np.asarray(sampler.get_autocorr_time(tol=0, discard=discard), float)
    warnings = []
    n_used = n_total - discard
    if np.any(~np.isfinite(tau)) or n_used < MIN_TAU_MULTIPLE * np.nanmax(tau):
        warnings.append(f"the chain ({n_used} steps after {discard} burn-in) is shorter than {MIN_TAU_MULTIPLE} "
                        f"autocorrelation times (tau up to {np.nanmax(tau):.1f}); run more steps (resumable)")
    acc = float(np.mean(sampler.acceptance_fraction))
    if not 0.1 < acc < 0.9:
        warnings.append(f"mean acceptance fraction {acc:.2f} is unusual (0.2-0.5 is typical)")
    params = {}
    for i, n in enumerate(names):
        q16, q50, q84 = np.percentile(values[:, i], [16, 50, 84])
        params[n] = {"median": float(q50), "q16": float(q16), "q84": float(q84),
                     "mean": float(np.mean(values[:, i])), "std": float(np.std(values[:, i])),
                     "autocorr_time": float(tau[i])}
    return {"parameters": params, "acceptance_fraction": acc, "autocorr_time": tau.tolist(),
            "n_steps": int(n_total), "n_walkers": int(sampler.nwalkers), "discard": int(discard),
            "n_samples": int(values.shape[0]), "warnings": warnings}
