"""Fit a synthetic 128x128 sky photo: ``fitting.LevenbergMarquardt`` (optimistix's, stopping at its
Jacobian's resolution; JAX, automatic Jacobians) vs
``scipy.optimize.least_squares`` with finite-difference Jacobians on the NumPy port of the same model.

Same directions, same synthetic data (1 % Gaussian noise, fixed seed), same free parameters in
the fitting package's coordinates (log AOD(550), v, g; c = AOD(550) / AOD per unit c(v, K)), same
start (the package's default start: AOD(550) 0.15, v 3.5, g 0.7; truth: turbidity 3, v 4, g 0.76),
pixels within 5 deg of the sun masked, float64 both; time to solution (JAX with and without its
one-off compile) and relative error of AOD(550), v and g. Times: medians of round-robin rounds in
one process (the JAX fit, its residual's forward and value + Jacobian passes in 15 rounds, scipy's
fit in the first 3).

The JAX fit differentiates the quadrature with its view nodes frozen
(``Model(differentiate_nodes=False)``, as ``fitting`` does): same residuals, a Jacobian
about 6x cheaper; both solvers then converge to the same point to < 1e-5 of the parameters.
The solver sees the residual through ``fitting.dense_jacobian`` (as ``fitting``'s own solves do):
value and Jacobian in one forward-mode pass per step, the solver's linear map a product with it.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import scipy.optimize

import atmos_jax as aj
import fitting

from . import hemisphere_dirs, numpy_reference

FREE = ("aod550", "v", "g")
MODEL = aj.Model(nodes=8)  # spherical, Chapman sun path, RGB (the data)
FIT_MODEL = MODEL.replace(differentiate_nodes=False)  # the same values; frozen-node Jacobians
NOISE = 0.01
ROUNDS = 15  # round-robin timing rounds of the JAX fit and its floor's passes
SCIPY_ROUNDS = 3  # of which the first also time scipy's fit (about 1 s each)
START = (0.15, 3.5, 0.7)  # fitting.DEFAULT_START: AOD(550), v, g


def params_from_theta(theta, base):
    """theta = (log AOD(550), v, g) -> Params (c from the AOD at this v and the base K)."""
    return base.replace(c=jnp.exp(theta[0]) / fitting.aod_per_unit_c(theta[1], base.K), v=theta[1], g=theta[2])


def residual(theta, args):
    """Module-level residual: (model - data) / sigma, flattened; the model in 2048-pixel chunks
    (as ``fitting`` does: about 3x faster Jacobians than one 16k-pixel block on this CPU)."""
    views, sun, data, sigma, base = args
    model = aj.render_directions(views, sun, params_from_theta(theta, base), FIT_MODEL, chunk_pixels=2048)
    return ((model - data) / sigma).reshape(-1)


#: the residual as the solver sees it: the same values, the Jacobian materialised once per step
SOLVER_RESIDUAL = fitting.dense_jacobian(residual)


def run(quick: bool = False) -> dict:
    n = 64 if quick else 128
    with jax.enable_x64(True):
        sun_np = np.asarray(aj.sun_direction(50.0, 135.0), np.float64)
        views_np = hemisphere_dirs(n)
        views_np = views_np[views_np @ sun_np < np.cos(np.deg2rad(5.0))]  # sun disc / aureole masked, as in photos
        truth = aj.Params.from_turbidity(3.0, g=0.76)
        aod_true = float(truth.c * fitting.aod_per_unit_c(truth.v, truth.K))
        theta_true = np.array([aod_true, float(truth.v), float(truth.g)])  # reported in values, not coordinates
        clean = np.asarray(aj.sky_radiance(jnp.asarray(views_np), jnp.asarray(sun_np), truth, MODEL))
        rng = np.random.default_rng(1)
        data = clean * (1.0 + NOISE * rng.standard_normal(clean.shape))
        sigma = NOISE * clean
        theta0 = np.array([np.log(START[0]), START[1], START[2]])
        base = aj.Params()
        args = (jnp.asarray(views_np), jnp.asarray(sun_np), jnp.asarray(data), jnp.asarray(sigma), base)
        solver = fitting.LevenbergMarquardt(rtol=1e-8, atol=1e-8)

        @jax.jit
        def fit(t0, args):
            sol = optx.least_squares(SOLVER_RESIDUAL, solver, t0, args=args, max_steps=200, throw=False)
            return sol.value, sol.stats["num_steps"]

        th0 = jnp.asarray(theta0)
        t0 = time.perf_counter()
        sol = fit(th0, args)
        jax.block_until_ready(sol)
        jax_first = time.perf_counter() - t0
        th_jax = np.asarray(sol[0])
        steps = int(sol[1])
        # the solve's floor: each step evaluates the residual and its Jacobian once (one forward-mode pass),
        # so ``steps`` of these bound the fit's time from below at this start; the forward alone for scale
        forward = jax.jit(residual)
        # (the JVP of the solver's residual: the value and the whole Jacobian in one pass, as a solver step)
        value_jac = jax.jit(lambda t, a: jax.jvp(lambda x: SOLVER_RESIDUAL(x, a), (t,), (jnp.ones_like(t),)))
        K = float(truth.K)

        def fun(th):
            c = float(np.exp(th[0]) / fitting.aod_per_unit_c(float(th[1]), K))
            m = numpy_reference.sky_radiance(views_np, sun_np, c, th[1], K, float(truth.p_n), th[2],
                                             nodes=MODEL.nodes, spherical=True)
            return ((m - data) / sigma).reshape(-1)

        def scipy_fit():
            return scipy.optimize.least_squares(fun, theta0, jac="2-point", method="lm", xtol=1e-8, ftol=1e-8)

        # round-robin rounds in this process (the VM's speed drifts by up to 2x within a minute): the fit, its
        # floor's two passes and, in the first SCIPY_ROUNDS rounds, scipy's fit; medians of each
        calls = dict(fit=lambda: fit(th0, args), forward=lambda: forward(th0, args),
                     value_jac=lambda: value_jac(th0, args))
        for call in calls.values():  # compile (the fit's is done) and warm up
            jax.block_until_ready(call())
        times = {name: [] for name in (*calls, "scipy")}
        for k in range(ROUNDS):
            for name, call in calls.items():
                t0 = time.perf_counter()
                jax.block_until_ready(call())
                times[name].append(time.perf_counter() - t0)
            if k < SCIPY_ROUNDS:
                t0 = time.perf_counter()
                res = scipy_fit()
                times["scipy"].append(time.perf_counter() - t0)
        jax_time, forward_s, value_jac_s, scipy_time = (float(np.median(times[k])) for k in
                                                         ("fit", "forward", "value_jac", "scipy"))

    def values(th):
        return np.array([np.exp(th[0]), th[1], th[2]])

    err_jax = np.abs(values(th_jax) / theta_true - 1)
    err_sp = np.abs(values(res.x) / theta_true - 1)
    out = dict(pixels=int(views_np.shape[0]), grid=f"{n}x{n}", channels=3, free=FREE, noise=NOISE, model=MODEL.describe(),
               truth=theta_true.tolist(), start=list(START), fit_model=FIT_MODEL.describe(),
               rounds=dict(jax=ROUNDS, scipy=SCIPY_ROUNDS),
               jax=dict(time_s=jax_time, time_with_compile_s=jax_first, steps=steps, theta=values(th_jax).tolist(),
                        rel_error=err_jax.tolist(), cost=float(0.5 * np.sum(np.asarray(residual(
                            jnp.asarray(th_jax), args)) ** 2))),
               scipy=dict(time_s=scipy_time, nfev=int(res.nfev), theta=values(res.x).tolist(), rel_error=err_sp.tolist(),
                          cost=float(res.cost)),
               speedup=scipy_time / jax_time, speedup_with_compile=scipy_time / jax_first,
               floor=dict(forward_ms=forward_s * 1e3, value_and_jacobian_ms=value_jac_s * 1e3,
                          steps_times_value_and_jacobian_ms=steps * value_jac_s * 1e3,
                          speedup_at_floor=scipy_time / (steps * value_jac_s)))
    print(f"  fitting {n}x{n}: jax {jax_time:.2f} s ({jax_first:.2f} s with compile, {steps} steps), scipy FD "
          f"{scipy_time:.2f} s ({res.nfev} fev): x{out['speedup']:.1f}; max rel param err jax {err_jax.max():.2e} "
          f"scipy {err_sp.max():.2e}; floor {steps} x value+Jacobian {value_jac_s * 1e3:.1f} ms "
          f"(forward {forward_s * 1e3:.1f} ms): x{out['floor']['speedup_at_floor']:.1f}", flush=True)
    return out
