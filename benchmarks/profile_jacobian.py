"""Where the fitting time goes: primal vs JVP vs Jacobian of the forward model, and an LM solve.

    python -m benchmarks.profile_jacobian [--n 128]

On the fit-sized problem of ``bench_fitting`` (a 128x128 hemisphere, pixels
within 5 deg of the sun dropped, free c, v, g, float64) it times, after
compilation (median of 5): the forward model in one block and in 2048-pixel
chunks, one JVP, ``jax.jacfwd`` (3 columns) in one block and chunked,
``jax.jacfwd`` with the view-node placement held fixed under differentiation
(``Model(differentiate_nodes=False)``: it shows how much of the Jacobian's
cost is the tangent of the node placement), and two Levenberg-Marquardt solves from the package's
default start (steps and seconds per step): optimistix's on the plain residual, and
``fitting.LevenbergMarquardt`` on the residual through ``fitting.dense_jacobian`` (as the
package's fits and ``bench_fitting`` solve it: one value + Jacobian pass per step).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np


def _median_time(fn, n: int = 5) -> float:
    jax.block_until_ready(fn())
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=128, help="hemisphere grid size (default 128)")
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import optimistix as optx

    import atmos_jax as aj

    from . import hemisphere_dirs
    import fitting

    from .bench_fitting import MODEL, SOLVER_RESIDUAL, START, params_from_theta, residual

    sun = jnp.asarray(aj.sun_direction(50.0, 135.0))
    views = hemisphere_dirs(a.n)
    views = jnp.asarray(views[views @ np.asarray(sun) < np.cos(np.deg2rad(5.0))])
    theta = jnp.asarray([np.log(0.2), 3.9, 0.7])  # (log AOD(550), v, g)
    base = aj.Params()

    def block(t):
        return aj.sky_radiance(views, sun, params_from_theta(t, base), MODEL).reshape(-1)

    def chunked(t, model=MODEL):
        return aj.render_directions(views, sun, params_from_theta(t, base), model, chunk_pixels=2048).reshape(-1)

    def chunked_frozen_nodes(t):  # node placement held fixed under differentiation (no clustering tangents)
        return chunked(t, MODEL.replace(differentiate_nodes=False))

    tangent = jnp.asarray([1.0, 0.0, 0.0])
    rows = {
        "forward, one block": _median_time(lambda f=jax.jit(block): f(theta)),
        "forward, 2048-pixel chunks": _median_time(lambda f=jax.jit(chunked): f(theta)),
        "one JVP, chunks": _median_time(lambda f=jax.jit(lambda t: jax.jvp(chunked, (t,), (tangent,))[1]): f(theta)),
        "jacfwd (3), one block": _median_time(lambda f=jax.jit(jax.jacfwd(block)): f(theta)),
        "jacfwd (3), chunks": _median_time(lambda f=jax.jit(jax.jacfwd(chunked)): f(theta)),
    }
    rows["jacfwd (3), chunks, node clustering detached"] = _median_time(
        lambda f=jax.jit(jax.jacfwd(chunked_frozen_nodes)): f(theta))
    print(f"{int(views.shape[0])} pixels x 3 channels, float64, {MODEL.geometry} {MODEL.nodes} nodes")
    fwd = rows["forward, 2048-pixel chunks"]
    for name, t in rows.items():
        print(f"  {name:48s} {t * 1e3:8.1f} ms  ({t / fwd:5.1f}x the chunked forward)")

    truth = aj.Params.from_turbidity(3.0, g=0.76)
    clean = np.asarray(aj.sky_radiance(views, sun, truth, MODEL))
    data = clean * (1.0 + 0.01 * np.random.default_rng(1).standard_normal(clean.shape))
    args = (views, sun, jnp.asarray(data), jnp.asarray(0.01 * clean), base)
    theta0 = jnp.asarray([np.log(START[0]), START[1], START[2]])
    jac = rows["jacfwd (3), chunks, node clustering detached"]  # the residual's model has its nodes frozen
    for label, fn, solver in (
            ("optimistix LM, plain residual", residual, optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8)),
            ("fitting.LevenbergMarquardt, fitting.dense_jacobian", SOLVER_RESIDUAL,
             fitting.LevenbergMarquardt(rtol=1e-8, atol=1e-8))):
        @jax.jit
        def fit(t0, args, fn=fn, solver=solver):
            sol = optx.least_squares(fn, solver, t0, args=args, max_steps=200, throw=False)
            return sol.value, sol.stats["num_steps"]

        dt = _median_time(lambda fit=fit: fit(theta0, args))
        steps = int(fit(theta0, args)[1])
        print(f"  {label}: {steps} steps in {dt:.3f} s = {dt / steps * 1e3:.0f} ms per step "
              f"({dt / steps / jac:.1f} frozen-node chunked Jacobians per step)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
