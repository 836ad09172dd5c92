"""GPU: 1920x1080 frame time and fits per second; recorded as skipped without a GPU."""

from __future__ import annotations

import jax


def run(quick: bool = False) -> dict:
    dev = jax.devices()[0]
    if dev.platform != "gpu":
        print(f"  gpu: skipped (device {dev.platform})", flush=True)
        return dict(skipped=True, reason=f"no GPU (jax.devices()[0].platform == {dev.platform!r})")
    import time

    import jax.numpy as jnp
    import numpy as np

    import atmos_jax as aj
    from atmos_jax import PinholeCamera, render

    from . import bench_fitting, timed

    cam = PinholeCamera(1920, 1080, 90.0, pitch_deg=30.0)
    sun = jnp.asarray(aj.sun_direction(50.0, 135.0), jnp.float32)
    p = aj.Params.from_turbidity(3.0).astype(jnp.float32)
    out = dict(skipped=False, device=str(dev))
    for m in (aj.Model(nodes=8), aj.Model(geometry="plane-parallel", nodes=8)):
        first, med, _ = timed(lambda: render(cam, sun, p, m, chunk_pixels=1920 * 1080), 10)
        out[f"frame_1080p_{m.geometry}_ms"] = med * 1e3
        out[f"fps_1080p_{m.geometry}"] = 1.0 / med
    t0 = time.perf_counter()
    fit = bench_fitting.run(quick=True)
    out["fit_64x64_s"] = fit["jax"]["time_s"]
    out["fits_per_s_64x64"] = 1.0 / fit["jax"]["time_s"]
    out["fit_wall_s"] = time.perf_counter() - t0
    _ = np
    return out
