"""The posterior of a fit: :func:`sample_posterior` (emcee around a least-squares result).

The sampler itself is :mod:`fitting._posterior`; this module only supplies a
fit's log-probability, its starting ball and the map from the solver's theta to
physical values, and returns a NEW :class:`~fitting._result.FitResult` with
the declared ``posterior`` field set (``dataclasses.replace``): the input result
is not modified.

The chain file behaves as :func:`fitting._posterior.run_emcee` writes it: atomic
snapshots (readable with ``h5py`` or ``emcee.backends.HDFBackend(path,
read_only=True)`` while the sampler runs), continued by a later call with the
same file (``resume=True``, the default: ``n_steps`` more steps, the posterior
from the whole chain), every completed step saved when Ctrl-C stops it
(``SamplingInterrupted``, a ``KeyboardInterrupt`` saying how many).

Example:
    >>> res = sample_posterior(res, n_steps=500, chain_path="chain.h5")   # doctest: +SKIP
    >>> res.posterior.summary["parameters"]["v"]["median"]                # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._fit import require_float64
from ._parameters import C_UNIT
from ._posterior import batched_log_probability, run_emcee
from ._result import FitResult, Posterior

__all__ = ["sample_posterior"]


def sample_posterior(result: FitResult, *, n_walkers: int = 32, n_steps: int = 1000, chain_path=None,
                     resume: bool = True, seed: int = 0, progress: bool = True,
                     snapshot_seconds: float | None = None) -> FitResult:
    """emcee posterior around a least-squares result; returns a new result with ``posterior`` set.

    ``result.posterior.summary`` (also ``result.json``'s ``posterior``): per parameter
    median/q16/q84 (physical units), acceptance, autocorrelation times, chain file;
    ``samples`` / ``chain`` hold the draws in physical units (the whole chain, a resumed one
    included). ``n_walkers`` / ``n_steps`` >= 1 (walkers raised to 2 n + 2); ``resume``: continue
    the chain in ``chain_path`` (same walkers and free parameters, else ``InputError``) or, False,
    replace it; ``snapshot_seconds``: between two snapshots of the chain file (default 10).
    Raises ``SamplingInterrupted`` (a ``KeyboardInterrupt``) after saving every completed step.
    """
    require_float64()
    args = result.fit_args.with_ms_linear(None)  # the whole model (no expansion about the estimates)
    d = result.diagnostics
    scale2 = d.reduced_chi2 if d.covariance_scaled else 1.0
    fp = args.free
    fixed = args.fixed_dict()
    # ball: 1e-3 of the Gauss-Newton std, expressed in theta (d theta = d value / (d value / d theta))
    dv = np.abs(np.diag(np.asarray(jax.jacfwd(lambda t: fp.scaled_values(t, fixed))(jnp.asarray(result.theta)))))
    std_scaled = np.array([d.std[n] / (C_UNIT if n == "c" else 1.0) for n in fp.names])
    ball = 1e-3 * np.where(dv > 0, std_scaled / np.maximum(dv, 1e-300), 1e-3) + 1e-8
    to_values = jax.jit(jax.vmap(lambda t: jnp.stack(list(fp.values(t, fixed).values()))))

    def transform(thetas):
        return np.asarray(to_values(jnp.asarray(thetas)))

    summary, sampler = run_emcee(batched_log_probability(args, scale2), result.theta, n_walkers=n_walkers,
                                 n_steps=n_steps, ball_scale=ball, chain_path=chain_path, resume=resume, seed=seed,
                                 progress=progress, transform=transform, names=fp.names,
                                 snapshot_seconds=snapshot_seconds)
    summary["likelihood"] = ("profile likelihood (exposure profiled out), residuals scaled by the reduced "
                             f"chi-square {scale2:.4g}" if scale2 != 1.0 else "Gaussian likelihood, given sigmas")
    summary["prior"] = "uniform in each box coordinate (log-uniform in c): " + ", ".join(
        f"{n} in [{lo:.4g}, {hi:.4g}]" for n, lo, hi in zip(fp.names, fp.lower, fp.upper))
    chain = sampler.get_chain()
    physical_chain = transform(chain.reshape(-1, chain.shape[-1])).reshape(chain.shape)
    samples = physical_chain[summary["discard"]:].reshape(-1, chain.shape[-1])
    posterior = Posterior(summary=summary, names=tuple(fp.names), samples=samples, chain=physical_chain)
    return dataclasses.replace(result, posterior=posterior)
