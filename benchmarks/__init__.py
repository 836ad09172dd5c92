"""Benchmarks of atmos-jax: speed against error, gradients, fitting, MCMC, scaling, GPU.

Run ``python -m benchmarks.run_all [--quick]``; see ``benchmarks/README.md``.
Shared helpers live here.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["timed", "hemisphere_dirs", "machine_info"]


def timed(fn, repeats: int = 5, warmup: int = 3, warmup_s: float = 0.5):
    """(first-call seconds (compile + run), median seconds of ``repeats`` later calls, all times).

    Between the first call and the timed ones, ``warmup`` untimed calls (fewer when they take over
    ``warmup_s`` in all, at least one): the first calls after a compile pay one-off costs (the
    allocator's first pages for the outputs, cold caches) that a steady stream of frames does not;
    on the 2-core VM they put a 512 x 512 ``render_rows`` frame at 1.0-1.7 ms against 0.55-0.75 ms
    steady (ad hoc, blocks of 9 calls in one process).
    """
    import jax

    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(max(1, warmup)):
        jax.block_until_ready(fn())
        if time.perf_counter() - t0 > warmup_s:
            break
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return first, float(np.median(ts)), ts


def hemisphere_dirs(n: int, dtype=np.float64):
    """(n*n, 3) directions on an equal-angle grid over the visible dome (zenith 0..90, azimuth 0..360)."""
    z = (np.arange(n) + 0.5) * (0.5 * np.pi / n)
    a = (np.arange(n) + 0.5) * (2 * np.pi / n)
    Z, A = np.meshgrid(z, a, indexing="ij")
    d = np.stack([np.sin(Z) * np.sin(A), np.sin(Z) * np.cos(A), np.cos(Z)], -1)
    return d.reshape(-1, 3).astype(dtype)


def machine_info() -> dict:
    import os
    import platform

    import jax

    try:
        load = os.getloadavg()
    except OSError:
        load = None
    cpu = platform.processor() or ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return dict(cpu=cpu, cores=os.cpu_count(), python=platform.python_version(), jax=jax.__version__,
                device=str(jax.devices()[0]), platform=jax.devices()[0].platform,
                xla_flags=os.environ.get("XLA_FLAGS", ""), load_average_at_start=load)
