"""Value + Jacobian (jax.jacfwd w.r.t. c, v, K, p_n, g) time for a fit-sized problem against forward time."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax as aj

from . import hemisphere_dirs, timed

NAMES = ("c", "v", "K", "p_n", "g")


def _radiance(theta, views, sun, model):
    p = aj.Params(c=theta[0] * 1e-16, v=theta[1], K=theta[2], p_n=theta[3], g=theta[4])
    return aj.sky_radiance(views, sun, p, model).reshape(-1)


def run(quick: bool = False) -> dict:
    rows = []
    n = 64
    with jax.enable_x64(True):
        views = jnp.asarray(hemisphere_dirs(n))
        sun = jnp.asarray(aj.sun_direction(50.0, 135.0))
        p0 = aj.Params.from_turbidity(3.0)
        theta = jnp.asarray([float(p0.c) * 1e16, float(p0.v), float(p0.K), float(p0.p_n), float(p0.g)])
        for model in (aj.Model(geometry="plane-parallel", nodes=8), aj.Model(nodes=8)):
            fwd = jax.jit(lambda t, m=model: _radiance(t, views, sun, m))
            vjac = jax.jit(jax.jacfwd(lambda t, m=model: (_radiance(t, views, sun, m),) * 2, has_aux=True))
            c_f, t_f, _ = timed(lambda: fwd(theta), 7)
            c_j, t_j, _ = timed(lambda: vjac(theta), 7)
            jac, val = vjac(theta)
            rows.append(dict(geometry=model.geometry, nodes=model.nodes, pixels=n * n, channels=3, dtype="float64",
                             forward_ms=t_f * 1e3, value_and_jacobian_ms=t_j * 1e3, ratio=t_j / t_f,
                             compile_forward_s=c_f - t_f, compile_jacobian_s=c_j - t_j,
                             jacobian_finite=bool(np.all(np.isfinite(np.asarray(jac))))))
            print(f"  gradients {model.geometry:15s}: forward {t_f*1e3:.1f} ms, value+jacfwd(5) {t_j*1e3:.1f} ms "
                  f"(x{t_j/t_f:.2f})", flush=True)
    return dict(parameters=NAMES, rows=rows)
