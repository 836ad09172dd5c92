"""The posterior of a fit: :func:`sample_posterior` (emcee around a least-squares result).

The sampler itself is :mod:`fitting._posterior`; this module only supplies a
fit's log-probability, its starting ball and the map from the solver's theta to
physical values (with multiple scattering the walkers evaluate the fit's own
first-order expansion of the multiple-scattered part about the estimates, and
:func:`expansion_check` then compares it with the whole model on posterior draws:
``summary["multiple_scattering_expansion"]``, a warning when they differ), and returns a NEW :class:`~fitting._result.FitResult` with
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

__all__ = ["sample_posterior", "expansion_check", "EXPANSION_CHECK_SAMPLES", "EXPANSION_MIN_ESS"]

#: posterior samples at which the whole model checks the multiple-scattering expansion the walkers used
EXPANSION_CHECK_SAMPLES = 32
#: the check passes when the importance weights whole / expanded keep this fraction of the samples effective
#: (0.9: the log-density differences spread by about 0.3 or less across the posterior)
EXPANSION_MIN_ESS = 0.9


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
    exact = result.fit_args.with_ms_linear(None)  # the whole model
    # with multiple scattering the walkers see the fit's own first-order expansion of the multiple-scattered
    # part about the estimates (the single-scattered part exact), checked against the whole model afterwards
    expanded = result.fit_args.ms_linear is not None  # the fit's args carry one exactly when multiple scattering is on
    args = result.fit_args if expanded else exact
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
    if expanded:
        summary["multiple_scattering_expansion"] = expansion_check(sampler, summary["discard"], args, exact, scale2,
                                                                   seed)
        if not summary["multiple_scattering_expansion"]["ok"]:
            summary["warnings"].append(summary["multiple_scattering_expansion"]["message"])
    chain = sampler.get_chain()
    physical_chain = transform(chain.reshape(-1, chain.shape[-1])).reshape(chain.shape)
    samples = physical_chain[summary["discard"]:].reshape(-1, chain.shape[-1])
    posterior = Posterior(summary=summary, names=tuple(fp.names), samples=samples, chain=physical_chain)
    return dataclasses.replace(result, posterior=posterior)


def expansion_check(sampler, discard: int, expanded_args, exact_args, chi2_scale: float, seed: int = 0) -> dict:
    """How far the expanded posterior is from the whole model's, on :data:`EXPANSION_CHECK_SAMPLES` draws.

    At draws spread over the chain after ``discard`` burn-in steps, ``d = log p_whole - log p_expanded``
    (the whole model solving its multiple scattering at each draw); a constant offset does not change the
    posterior, its spread does. Returns JSON-able facts: the samples, ``delta_std`` (of ``d``),
    ``delta_max_abs`` (about its mean), ``ess_fraction`` (of the importance weights ``exp(d)``: 1 when the
    two posteriors agree) and ``ok`` (``ess_fraction >= EXPANSION_MIN_ESS``), with a ``message``.
    """
    flat = sampler.get_chain(discard=int(discard), flat=True)
    if flat.shape[0] == 0:
        flat = sampler.get_chain(flat=True)
    rng = np.random.default_rng(seed)
    pick = flat[np.sort(rng.choice(flat.shape[0], size=min(EXPANSION_CHECK_SAMPLES, flat.shape[0]), replace=False))]
    lp_expanded = batched_log_probability(expanded_args, chi2_scale)(pick)
    lp_exact = batched_log_probability(exact_args, chi2_scale)(pick)
    ok_rows = np.isfinite(lp_expanded) & np.isfinite(lp_exact)
    d = (lp_exact - lp_expanded)[ok_rows]
    if d.size == 0:
        return dict(n_samples=int(pick.shape[0]), ok=False, delta_std=None, delta_max_abs=None, ess_fraction=0.0,
                    message="the multiple-scattering expansion check found no draw where both models are finite")
    w = np.exp(d - d.max())
    ess = float(w.sum() ** 2 / (d.size * np.sum(w * w)))
    centred = d - d.mean()
    ok = ess >= EXPANSION_MIN_ESS
    words = (f"the whole model and the walkers' multiple-scattering expansion differ in log density by "
             f"{float(np.std(d)):.3g} (std) over {d.size} posterior draws; importance ESS {ess:.2f}")
    message = words + (" (the expanded posterior stands)" if ok else
                       f" < {EXPANSION_MIN_ESS}: the posterior is approximate; refit from these estimates "
                       "(the expansion is taken about the fit's optimum) or widen the data")
    return dict(n_samples=int(d.size), ok=bool(ok), delta_std=float(np.std(d)),
                delta_max_abs=float(np.max(np.abs(centred))), ess_fraction=ess, message=message)
