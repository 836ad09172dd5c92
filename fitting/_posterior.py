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

Example:
    >>> summary, sampler = run_emcee(log_prob, theta0, n_walkers=16, n_steps=500,
    ...                              chain_path="chain.h5")          # doctest: +SKIP
"""

from __future__ import annotations

import os
import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._least_squares import FitArgs, residuals

__all__ = ["log_probability", "batched_log_probability", "run_emcee", "summarize_chain", "MIN_TAU_MULTIPLE"]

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
              transform=None, names=None):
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
        names: parameter names for the summary.

    Returns:
        (summary dict, emcee.EnsembleSampler).
    """
    import emcee

    theta0 = np.asarray(theta0, float)
    ndim = theta0.size
    n_walkers = max(int(n_walkers), 2 * ndim + 2)
    n_walkers += n_walkers % 2
    backend, resumed = _open_backend(chain_path, n_walkers, ndim, resume)
    rng = np.random.default_rng(seed)
    sampler = emcee.EnsembleSampler(n_walkers, ndim, log_prob_fn, vectorize=True, backend=backend)
    sampler._random = np.random.mtrand.RandomState(seed)  # reproducible moves
    if resumed:
        start = None
    else:
        start = theta0[None, :] + np.asarray(ball_scale, float) * rng.standard_normal((n_walkers, ndim))
    sampler.run_mcmc(start, int(n_steps), progress=progress)
    summary = summarize_chain(sampler, discard=discard, transform=transform, names=names)
    summary["resumed"] = resumed
    summary["chain_file"] = os.path.basename(str(chain_path)) if chain_path is not None else None
    return summary, sampler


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
