"""Three CPU choices of the code, each against its alternative, round-robin in one process.

    python -m benchmarks.bench_ab [--repeats N] [--out PATH]

* ``band_sums``'s custom JVP against plain autodiff of the same node sums: value + ``jax.jacfwd``
  (5 parameters, 64 x 64 x 3, float64, spherical 8 nodes, view nodes frozen as fits use), and the
  largest difference of the two Jacobians;
* ``render_rows`` through ``jax.jit`` (the model static, as shipped) against ``eqx.filter_jit`` of the
  same function (512 x 512 RGB float32);
* the sky-view lookup with its per-pixel values and table materialised (``_fusion.materialize``, as
  shipped) against the same lookup without (``materialize`` replaced by the identity; 512 x 512 RGB,
  the default 256 x 64 table built in the same call).

The alternatives are made by replacing a module attribute before tracing, so both variants are
compiled in this process and timed in alternation (medians of ``--repeats`` rounds).
Writes ``benchmarks/results/ab.md``.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_prefer_vector_width=512")


def _plain_band_sums(ext_r, ext_m, wr, wm, tau_r, tau_m):
    """``atmos_jax._integrate.band_sums`` without its custom JVP (what autodiff does with the formula)."""
    import jax.numpy as jnp

    from atmos_jax._numerics import sum_leading

    tau = ext_r[None, :, None] * tau_r[:, None, :] + ext_m[None, :, None] * tau_m[:, None, :]
    trans = jnp.exp(-jnp.minimum(tau, 80.0))
    return sum_leading(wr[:, None, :] * trans), sum_leading(wm[:, None, :] * trans)


def cases():
    """name -> (shipped callable, alternative callable, note); both compiled before returning."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import atmos_jax as aj
    import atmos_jax._integrate as integrate
    import atmos_jax._skyview as skyview

    from . import hemisphere_dirs

    def radiance(theta, views, sun, model):  # as bench_gradients: c (1e-16), v, K, p_n, g
        p = aj.Params(c=theta[0] * 1e-16, v=theta[1], K=theta[2], p_n=theta[3], g=theta[4])
        return aj.sky_radiance(views, sun, p, model).reshape(-1)

    out = {}
    views = jnp.asarray(hemisphere_dirs(64))
    sun64 = jnp.asarray(aj.sun_direction(50.0, 135.0))
    p0 = aj.Params.from_turbidity(3.0)
    theta = jnp.asarray([float(p0.c) * 1e16, float(p0.v), float(p0.K), float(p0.p_n), float(p0.g)])
    model = aj.Model(nodes=8, differentiate_nodes=False)
    jacs = []
    for fn in (integrate.band_sums, _plain_band_sums):
        shipped = integrate.band_sums
        integrate.band_sums = fn
        try:
            f = jax.jit(jax.jacfwd(lambda t, fn=fn: (radiance(t, views, sun64, model),) * 2, has_aux=True))
            jacs.append(np.asarray(jax.block_until_ready(f(theta))[0]))
        finally:
            integrate.band_sums = shipped
        jacs.append(f)
    diff = float(np.max(np.abs(jacs[0] - jacs[2])) / np.max(np.abs(jacs[2])))
    out["value + jacfwd, frozen nodes: band_sums JVP / plain autodiff"] = (
        lambda f=jacs[1]: f(theta), lambda f=jacs[3]: f(theta),
        f"64x64x3 float64, 5 parameters; Jacobians differ by {diff:.1e} of their max")

    frame = jnp.asarray(hemisphere_dirs(512), jnp.float32)
    grid = frame.reshape(512, 512, 3)
    sun = jnp.asarray(aj.sun_direction(50.0, 135.0), jnp.float32)
    params = aj.Params.from_turbidity(3.0).astype(jnp.float32)
    rows_filter = eqx.filter_jit(skyview.render_rows.__wrapped__)
    out["render_rows: jax.jit / eqx.filter_jit"] = (
        lambda: aj.render_rows(grid, sun, params, aj.Model()), lambda: rows_filter(grid, sun, params, aj.Model()),
        "512x512 RGB float32, the model's 8 nodes")

    fns = []
    for mat in (skyview.materialize, lambda tree, key: tree):
        shipped = skyview.materialize
        skyview.materialize = mat
        try:
            f = jax.jit(lambda v, s, p: skyview.skyview_radiance(skyview.build_skyview(s, p, aj.Model()), v))
            jax.block_until_ready(f(frame, sun, params))
        finally:
            skyview.materialize = shipped
        fns.append(lambda f=f: f(frame, sun, params))
    out["sky-view table (build + lookup): materialised / fused"] = (
        fns[0], fns[1], "512x512 RGB float32, the default 256x64 table, 16 nodes")
    for shipped, alternative, _ in out.values():
        jax.block_until_ready(shipped())
        jax.block_until_ready(alternative())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15, help="round-robin rounds (medians)")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "results" / "ab.md"))
    a = ap.parse_args(argv)

    import jax
    import numpy as np

    from . import machine_info

    # float64 for the Jacobian case (compiled and called in it: a call outside would trace again, unpatched);
    # the float32 cases pass float32 arrays
    jax.config.update("jax_enable_x64", True)
    info = machine_info()
    todo = cases()
    times = {name: ([], []) for name in todo}
    for _ in range(a.repeats):
        for name, (shipped, alternative, _) in todo.items():
            for fn, ts in zip((shipped, alternative), times[name]):
                t0 = time.perf_counter()
                jax.block_until_ready(fn())
                ts.append(time.perf_counter() - t0)
    lines = ["# One-process A/B of three CPU choices", "",
             f"Command: `python -m benchmarks.bench_ab --repeats {a.repeats}` "
             f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). Machine: {info['cpu']}, {info['cores']} cores, "
             f"jax {info['jax']}, `XLA_FLAGS={info['xla_flags']}`. Medians of {a.repeats} alternating rounds.", "",
             "| comparison (shipped / alternative) | shipped ms | alternative ms | ratio | case |", "|---|---|---|---|---|"]
    for name, (shipped_ts, alt_ts) in times.items():
        s, t = float(np.median(shipped_ts)) * 1e3, float(np.median(alt_ts)) * 1e3
        lines.append(f"| {name} | {s:.2f} | {t:.2f} | {s / t:.2f} | {todo[name][2]} |")
    text = "\n".join(lines) + "\n"
    pathlib.Path(a.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
