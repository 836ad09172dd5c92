"""Log-probability evaluations per second (jit+vmap over walkers vs one Python call per walker) and
effective samples per second with emcee, for a 200-sample sky spectrum (one view direction).
"""

from __future__ import annotations

import time

import emcee
import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax as aj

from . import timed

WL = tuple(np.linspace(400.0, 800.0, 200))
MODEL = aj.Model(spectral="spectrum", wavelengths_nm=WL, nodes=8)
LO = np.array([0.2, 2.0, 0.0])
HI = np.array([30.0, 5.0, 0.95])


def spectrum_case(model=MODEL):
    """The benchmark's spectrum: (view, sun, data, sigma, theta_true) rendered with ``model`` (1 % noise)."""
    view = jnp.asarray(aj.direction_from_angles(np.deg2rad(60.0), np.deg2rad(300.0)))
    sun = jnp.asarray(aj.sun_direction(50.0, 135.0))
    truth = aj.Params.from_turbidity(3.0)
    clean = aj.sky_radiance(view, sun, truth, model)
    rng = np.random.default_rng(2)
    data = clean * (1 + 0.01 * jnp.asarray(rng.standard_normal(clean.shape)))
    theta_true = np.array([float(truth.c) * 1e16, float(truth.v), float(truth.g)])
    return view, sun, data, 0.01 * clean, theta_true


def params_of(theta):
    """``atmos_jax.Params`` of the benchmark's theta (c in 1e-16, v, g)."""
    return aj.Params(c=theta[0] * 1e-16, v=theta[1], g=theta[2])


def log_prob_from(radiance, data, sigma):
    """log_prob(theta) of ``radiance(theta)`` against ``data`` (Gaussian ``sigma``, uniform box prior)."""

    def log_prob(theta):
        r = (radiance(theta) - data) / sigma
        inside = jnp.all((theta > LO) & (theta < HI))
        # the sum of squares as a product with ones, as fitting's log_probability (a plain jnp.sum fused
        # into the residual's loop runs about 1.7x slower on CPU)
        return jnp.where(inside, -0.5 * ((r * r) @ jnp.ones(r.shape[-1], r.dtype)), -jnp.inf)

    return log_prob


def log_prob_factory(model=MODEL):
    """(log_prob(theta), theta_true) of the 200-sample spectrum rendered and judged with ``model`` (free c, v, g)."""
    view, sun, data, sigma, theta_true = spectrum_case(model)
    return log_prob_from(lambda t: aj.sky_radiance(view, sun, params_of(t), model), data, sigma), theta_true


def run(quick: bool = False) -> dict:
    with jax.enable_x64(True):
        log_prob, theta_true = log_prob_factory()
        single = jax.jit(log_prob)
        batched = jax.jit(jax.vmap(log_prob))
        n_walkers = 32
        rng = np.random.default_rng(3)
        walkers = theta_true * (1 + 1e-3 * rng.standard_normal((n_walkers, 3)))
        rates = {}
        for batch in (32, 1024):
            w = jnp.asarray(theta_true * (1 + 1e-3 * rng.standard_normal((batch, 3))))
            # the median of 9 calls after the compile and warm-up calls (``timed``), as every timing here
            _, seconds, _ = timed(lambda: batched(w), repeats=9)
            rates[f"vmap_{batch}"] = batch / seconds
        jax.block_until_ready(single(jnp.asarray(walkers[0])))
        t0 = time.perf_counter()
        for w in walkers:
            float(single(jnp.asarray(w)))
        rates["python_loop"] = n_walkers / (time.perf_counter() - t0)

        sampler = emcee.EnsembleSampler(n_walkers, 3, lambda th: np.asarray(batched(jnp.asarray(th))),
                                        vectorize=True)
        n_steps = 600 if quick else 3000
        t0 = time.perf_counter()
        sampler.run_mcmc(walkers, n_steps, progress=False)
        wall = time.perf_counter() - t0
        burn = n_steps // 4
        tau = emcee.autocorr.integrated_time(sampler.get_chain(discard=burn), quiet=True)
        ess = (n_steps - burn) * n_walkers / float(np.max(tau))
    out = dict(spectrum_samples=len(WL), parameters=("c", "v", "g"), evals_per_s=rates, n_walkers=n_walkers,
               n_steps=n_steps, wall_s=wall, autocorr_time=[float(t) for t in tau], ess=ess, ess_per_s=ess / wall,
               acceptance=float(np.mean(sampler.acceptance_fraction)))
    print(f"  mcmc: {rates['vmap_1024']:.3g} evals/s (vmap 1024), {rates['vmap_32']:.3g} (vmap 32), "
          f"{rates['python_loop']:.3g} (python loop); emcee ESS/s {out['ess_per_s']:.1f}", flush=True)
    return out
