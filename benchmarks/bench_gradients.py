"""Value + Jacobian (jax.jacfwd w.r.t. c, v, K, p_n, g) time for a fit-sized problem against forward time.

Rows: plane-parallel and spherical with exact derivatives (the view nodes move with the
extinction), and spherical with the view nodes frozen under differentiation
(``Model(differentiate_nodes=False)``, the Jacobian the fitting package uses); the frozen
Jacobian's largest deviation from the exact one is reported (relative to each column's max).
"""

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
        exact = {}
        for model in (aj.Model(geometry="plane-parallel", nodes=8), aj.Model(nodes=8),
                      aj.Model(nodes=8, differentiate_nodes=False)):
            fwd = jax.jit(lambda t, m=model: _radiance(t, views, sun, m))
            vjac = jax.jit(jax.jacfwd(lambda t, m=model: (_radiance(t, views, sun, m),) * 2, has_aux=True))
            c_f, t_f, _ = timed(lambda: fwd(theta), 7)
            c_j, t_j, _ = timed(lambda: vjac(theta), 7)
            jac, val = vjac(theta)
            jac = np.asarray(jac)
            key = (model.geometry, model.nodes)
            if model.differentiate_nodes:
                exact[key] = jac
                dev = 0.0
            else:
                dev = float(np.max(np.abs(jac - exact[key]) / np.abs(exact[key]).max(axis=0)))
            rows.append(dict(geometry=model.geometry, nodes=model.nodes, pixels=n * n, channels=3, dtype="float64",
                             differentiate_nodes=model.differentiate_nodes, jacobian_deviation_from_exact=dev,
                             forward_ms=t_f * 1e3, value_and_jacobian_ms=t_j * 1e3, ratio=t_j / t_f,
                             compile_forward_s=c_f - t_f, compile_jacobian_s=c_j - t_j,
                             jacobian_finite=bool(np.all(np.isfinite(np.asarray(jac))))))
            tag = "" if model.differentiate_nodes else " (frozen nodes)"
            print(f"  gradients {model.geometry + tag:30s}: forward {t_f*1e3:.1f} ms, value+jacfwd(5) {t_j*1e3:.1f} ms "
                  f"(x{t_j/t_f:.2f})", flush=True)
    return dict(parameters=NAMES, rows=rows)
