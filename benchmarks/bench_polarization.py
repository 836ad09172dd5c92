"""Cost of the polarized Rayleigh term (``Model(polarization=...)``): compile and forward time per configuration.

For ``multiple_scattering`` in (``sos-fast``, ``sos``) and ``polarization`` in (``none``, ``rayleigh``):
the compile + first call and the steady time (median of 5) of a jitted float32 ``sky_radiance`` of a
256 x 256 RGB frame (spherical, 8 nodes), of a 64-band spectrum in 128 directions, and of the gradient
of a sum over that spectrum with respect to ``Params`` (what a fit's Jacobian pays).

Usage:
    python -m benchmarks.bench_polarization   # prints a markdown table
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax as aj


def _time(f, *args):
    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        runs.append(time.perf_counter() - t0)
    return first, float(np.median(runs))


def main():
    el = np.linspace(0.01, 1.5, 256)
    az = np.linspace(0, 2 * np.pi, 256)
    E, A = np.meshgrid(el, az, indexing="ij")
    frame = jnp.asarray(np.stack([np.cos(E) * np.sin(A), np.cos(E) * np.cos(A), np.sin(E)], -1), jnp.float32)
    dirs = frame[::32, ::16].reshape(-1, 3)  # 128 directions
    sun = jnp.asarray(aj.sun_direction(50.0, 180.0), jnp.float32)
    p32 = aj.Params().astype(jnp.float32)
    wl = tuple(float(w) for w in np.linspace(400.0, 700.0, 64))
    print("| what | multiple_scattering | polarization | compile + first (s) | run (ms) |")
    print("|---|---|---|---|---|")
    for ms in ("sos-fast", "sos"):
        for pol in ("none", "rayleigh"):
            m = aj.Model(multiple_scattering=ms, polarization=pol)
            ms_ = aj.Model(multiple_scattering=ms, polarization=pol, spectral="spectrum", wavelengths_nm=wl)
            cases = {
                "frame 256x256 rgb": (jax.jit(lambda v, s, p, m=m: aj.sky_radiance(v, s, p, m)), (frame, sun, p32)),
                "spectrum 64 x 128 dirs": (jax.jit(lambda v, s, p, m=ms_: aj.sky_radiance(v, s, p, m)), (dirs, sun, p32)),
                "grad spectrum": (jax.jit(jax.grad(lambda p, v, s, m=ms_: jnp.sum(aj.sky_radiance(v, s, p, m)))),
                                  (p32, dirs, sun)),
            }
            for what, (f, args) in cases.items():
                first, run = _time(f, *args)
                print(f"| {what} | {ms} | {pol} | {first:.1f} | {1e3 * run:.1f} |", flush=True)


if __name__ == "__main__":
    main()
