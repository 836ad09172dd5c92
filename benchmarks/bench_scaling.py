"""Time and peak memory against pixel count (64^2 ... 2048^2, 4096x2048 panorama) and node count.

Each size runs in its own subprocess; peak memory is the subprocess's resident-set high-water mark
(``VmHWM`` of ``/proc/self/status``, which starts afresh with the subprocess's own address space;
``getrusage``'s ``ru_maxrss`` is not used where ``/proc`` exists: Linux carries it over from the
parent through fork and exec, so it reported the benchmark runner's own peak) after the render,
and that minus the mark after importing and building the inputs (XLA allocations are invisible to
tracemalloc).
"""

from __future__ import annotations

import json
import subprocess
import sys

_CHILD = r"""
import json, resource, sys, time
import jax, jax.numpy as jnp
import atmos_jax as aj
from atmos_jax import EquirectangularCamera, render
W, H, nodes, geometry = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
cam = EquirectangularCamera(W, H)
sun = jnp.asarray(aj.sun_direction(50.0, 135.0), jnp.float32)
p = aj.Params.from_turbidity(3.0).astype(jnp.float32)
m = aj.Model(nodes=nodes, geometry=geometry)
def high_water_kb():
    try:
        with open("/proc/self/status") as f:
            return next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM:"))
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
base = high_water_kb()
t0 = time.perf_counter(); render(cam, sun, p, m, chunk_pixels=16384).block_until_ready(); first = time.perf_counter() - t0
ts = []
for _ in range(3):
    t0 = time.perf_counter(); render(cam, sun, p, m, chunk_pixels=16384).block_until_ready(); ts.append(time.perf_counter() - t0)
ts.sort()
peak = high_water_kb()
print(json.dumps(dict(width=W, height=H, pixels=W * H, nodes=nodes, geometry=geometry, time_ms=ts[1] * 1e3,
                      compile_s=first - ts[1], peak_rss_delta_mb=(peak - base) / 1024.0, peak_rss_mb=peak / 1024.0)))
"""


def _one(w, h, nodes, geometry="spherical"):
    out = subprocess.run([sys.executable, "-c", _CHILD, str(w), str(h), str(nodes), geometry], capture_output=True,
                         text=True, timeout=900)
    if out.returncode != 0:
        return dict(width=w, height=h, nodes=nodes, error=out.stderr.strip().splitlines()[-1:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> dict:
    sizes = [(64, 64), (256, 256), (512, 512), (1024, 1024)] + ([] if quick else [(2048, 2048), (4096, 2048)])
    pixels = []
    for w, h in sizes:
        r = _one(w, h, 8)
        pixels.append(r)
        print(f"  scaling {w}x{h}: {r.get('time_ms', float('nan')):.1f} ms, peak +{r.get('peak_rss_delta_mb', float('nan')):.0f} MB",
              flush=True)
    nodes = []
    for n in ((4, 8, 16) if quick else (4, 8, 16, 32, 64)):
        r = _one(512, 512, n)
        nodes.append(r)
        print(f"  scaling nodes={n}: {r.get('time_ms', float('nan')):.1f} ms", flush=True)
    ok = [r for r in pixels if "time_ms" in r and r["pixels"] >= 256 * 256]
    slope = None
    if len(ok) >= 2:
        import numpy as np

        slope = float(np.polyfit(np.log([r["pixels"] for r in ok]), np.log([r["time_ms"] for r in ok]), 1)[0])
    return dict(pixels=pixels, nodes=nodes, log_log_slope_time_vs_pixels=slope, chunk_pixels=16384)
