"""Cost of the polarized Rayleigh term (``Model(polarization=...)``): compile and forward time per configuration.

For ``multiple_scattering`` in (``sos-fast``, ``sos``) and ``polarization`` in (``none``, ``rayleigh``):
the compile + first call and the steady time (median of 5) of a jitted float32 ``sky_radiance`` of a
256 x 256 RGB frame (spherical, 8 nodes), of a 64-band spectrum in 128 directions, and of the gradient
of a sum over that spectrum with respect to ``Params`` (what a fit's Jacobian pays).

``--judge``: instead, ``choose_model(..., polarization="auto")`` on a 400/550/700 nm sky (128 random
directions above the horizon, sun zenith 50 deg, default ``Params``, tolerance 0.01, with and without a
per-channel exposure factor) prints each multiple-scattering candidate's error against the polarized reference.

Usage:
    python -m benchmarks.bench_polarization [--judge]   # prints markdown tables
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


def judge():
    """The model choice with polarization as a choice: every rung scalar, then polarized."""
    rng = np.random.default_rng(0)
    z = rng.uniform(0.02, 1.0, 128)
    az = rng.uniform(0.0, 2 * np.pi, 128)
    s = np.sqrt(1 - z * z)
    views = np.stack([s * np.cos(az), s * np.sin(az), z], -1)
    base = aj.Model(spectral="spectrum", wavelengths_nm=(400.0, 550.0, 700.0))
    print("| exposure factor | multiple_scattering | polarization | error rms % | error max % |")
    print("|---|---|---|---|---|")
    for exposure_free in (False, True):
        scene = dict(sun_dir=aj.sun_direction(50.0, 0.0), view_dirs=views, exposure_free=exposure_free)
        model, info = aj.choose_model(scene, 0.01, base, max_samples=128, polarization="auto")
        for c in info["multiple_scattering"]["candidates"]:
            print(f"| {exposure_free} | {c['multiple_scattering']} | {c['polarization']} | {100 * c['error_rms']:.2f} | "
                  f"{100 * c['error_max']:.2f} |")
        print(f"| {exposure_free} | chosen: {model.multiple_scattering} | {model.polarization} | "
              f"{100 * info['error_rms']:.2f} (verified) | {100 * info['error_max']:.2f} |", flush=True)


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
    import sys

    if "--judge" in sys.argv[1:]:
        jax.config.update("jax_enable_x64", True)
        judge()
    else:
        main()
