"""Least-squares retrieval of (c, v, g) from DISORT sky spectra (optimistix Levenberg-Marquardt, float64).

The residual is ``log L_model - log L_obs`` over a subsample of the DISORT dome (vza every
6 deg up to 84, relative azimuth every 15 deg, scattering angle >= 5 deg) at the 8 bands.
K and p_n stay at their defaults, SSA and ground albedo at the case's truth; the geometry is
plane-parallel (as DISORT). Reported: Angstrom exponent from our AOD(440)/AOD(870), AOD(550).

Example:
    >>> from benchmarks._references import load_disort  # doctest: +SKIP
    >>> fit_case(load_disort(shared, "v3.5_aod0.15_sza50"), "sos")["aod550_rel_error"]  # doctest: +SKIP
"""

from __future__ import annotations

import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import atmos_jax as aj

__all__ = ["fit_case", "residual", "subsample"]


class _Static(eqx.Module):
    model: aj.Model = eqx.field(static=True)


def _params(theta, base: aj.Params) -> aj.Params:
    return base.replace(c=1e-16 * jnp.exp(theta[0]), v=theta[1], g=jnp.clip(theta[2], -0.95, 0.95))


def residual(theta, args):
    """Log-radiance residual (P * B,) of the parameters ``theta = (log(c / 1e-16), v, g)``."""
    dirs, sun, log_obs, base, static = args
    L = aj.sky_spectral_radiance(dirs, sun, _params(theta, base), static.model)
    return (jnp.log(jnp.maximum(L, 1e-30)) - log_obs).ravel()


def subsample(d):
    """Directions (P, 3), sun (3,), observed radiance (P, B) of a DISORT case's fitting subsample."""
    vza = np.deg2rad(d["vza_deg"])
    raz = np.deg2rad(d["raz_deg"])
    iv = np.arange(0, vza.size, 3)
    iv = iv[d["vza_deg"][iv] <= 84]
    ir = np.arange(0, raz.size, 3)
    V, R = np.meshgrid(vza[iv], raz[ir], indexing="ij")
    dirs = np.stack([np.sin(V) * np.sin(R), np.sin(V) * np.cos(R), np.cos(V)], -1).reshape(-1, 3)
    sza = np.deg2rad(d["sun_zenith_deg"])
    sun = np.array([0.0, np.sin(sza), np.cos(sza)])
    obs = d["radiance"][:, iv][:, :, ir].transpose(1, 2, 0).reshape(-1, d["radiance"].shape[0])
    keep = np.rad2deg(np.arccos(np.clip(dirs @ sun, -1, 1))) >= 5.0
    return dirs[keep], sun, obs[keep]


_solve_cache: dict = {}


def _solver(model):
    if model not in _solve_cache:
        solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10)

        @jax.jit
        def solve(theta0, dirs, sun, log_obs, base):
            sol = optx.least_squares(residual, solver, theta0, args=(dirs, sun, log_obs, base, _Static(model)), max_steps=60, throw=False)
            return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful

        _solve_cache[model] = solve
    return _solve_cache[model]


def fit_case(d, ms: str, nodes: int = 16) -> dict:
    """Fit one DISORT case with ``Model(multiple_scattering=ms)``; errors against the truth."""
    wl = tuple(float(w) for w in d["wavelength_nm"])
    model = aj.Model(spectral="spectrum", wavelengths_nm=wl, geometry="plane-parallel", multiple_scattering=ms, nodes=nodes)
    dirs, sun, obs = subsample(d)
    ssa = float(np.nan_to_num(d["truth_ssa_aerosol"], nan=1.0)[3]) or 1.0
    base = aj.Params(aerosol_ssa=ssa, ground_albedo=float(d["surface_albedo"]))
    theta0 = jnp.array([np.log(1.31), 4.0, 0.7])
    t0 = time.perf_counter()
    theta, steps, ok = jax.block_until_ready(_solver(model)(theta0, jnp.asarray(dirs), jnp.asarray(sun), jnp.log(jnp.asarray(obs)), base))
    seconds = time.perf_counter() - t0
    p = _params(theta, base)
    aod = np.asarray(aj.aerosol_optical_depth(p, np.array([440e-9, 550e-9, 870e-9])))
    alpha = float(-np.log(aod[0] / aod[2]) / np.log(440.0 / 870.0))
    true_aod = float(d["truth_aod"][3])
    true_alpha = float(d["truth_angstrom_440_870"])
    rms = float(np.sqrt(np.mean(np.asarray(residual(theta, (dirs, sun, np.log(obs), base, _Static(model)))) ** 2)))
    return dict(
        ms=ms, alpha=alpha, alpha_error=alpha - true_alpha, aod550=float(aod[1]),
        aod550_rel_error=float(aod[1] / true_aod - 1.0), g=float(p.g), v=float(p.v), c=float(p.c),
        steps=int(steps), converged=bool(ok), seconds=seconds, log_rms=rms, n_directions=int(dirs.shape[0]),
    )
