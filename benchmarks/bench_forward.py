"""Forward model: 512x512 frame time (median of 9 after compile), compile time, error vs a converged reference.

Error: max and RMS relative error over the visible dome (a sparse direction
set: an equal-angle grid plus rings within 5 deg of the horizon and of the
sun), and separately within 5 deg of the horizon and within 5 deg of the sun,
for sun zenith 50 and 85 deg. Reference: the same physics, spherical shell,
nested sun-path quadrature, many nodes, float64.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax as aj
from atmos_jax import reference_model, render_directions, render_skyview

from . import hemisphere_dirs, timed


@functools.partial(jax.jit, static_argnames=("model", "n_zenith", "n_azimuth", "table_nodes"))
def _build_table(sun_dir, params, model, n_zenith, n_azimuth, table_nodes):
    """``atmos_jax.build_skyview`` alone, jitted as ``render_skyview`` is (its arrays)."""
    table = aj.build_skyview(sun_dir, params, model, n_zenith=n_zenith, n_azimuth=n_azimuth, table_nodes=table_nodes)
    return table.a_r, table.a_m

SUN_ZENITHS = (50.0, 85.0)
SUN_AZIMUTH = 135.0
CHUNK = 16384


def error_directions(sun_zenith: float, n_grid: int):
    """(dirs, region masks) for the error measurement."""
    base = hemisphere_dirs(n_grid)
    zh = np.deg2rad(np.linspace(85.0, 90.0, 6))
    ah = np.deg2rad(np.arange(0, 360, 360 / (2 * n_grid)))
    Z, A = np.meshgrid(zh, ah, indexing="ij")
    hor = np.stack([np.sin(Z) * np.sin(A), np.sin(Z) * np.cos(A), np.cos(Z)], -1).reshape(-1, 3)
    hor[:, 2] = np.maximum(hor[:, 2], 0.0)
    sun = np.asarray(aj.sun_direction(sun_zenith, SUN_AZIMUTH))
    # rings around the sun at 0.25 ... 5 deg
    e1 = np.cross(sun, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(sun, e1)
    rings = []
    for r in np.deg2rad([0.25, 0.5, 1.0, 2.0, 3.5, 5.0]):
        for t in np.linspace(0, 2 * np.pi, 16, endpoint=False):
            rings.append(np.cos(r) * sun + np.sin(r) * (np.cos(t) * e1 + np.sin(t) * e2))
    rings = np.asarray(rings)
    d = np.concatenate([base, hor, rings[rings[:, 2] >= 0]], 0)
    zen = np.degrees(np.arccos(np.clip(d[:, 2], -1, 1)))
    ang = np.degrees(np.arccos(np.clip(d @ sun, -1, 1)))
    return d, sun, dict(dome=np.ones(len(d), bool), horizon=zen >= 85.0, sun=ang <= 5.0)


@functools.lru_cache(maxsize=None)
def reference(sun_zenith: float, spectral: str, n_bands: int, n_grid: int, nodes: int, sun_nodes: int,
              turbidity: float = 3.0):
    d, sun, masks = error_directions(sun_zenith, n_grid)
    m = reference_model(aj.Model(spectral=spectral, n_bands=n_bands), nodes, sun_nodes)
    with jax.enable_x64(True):
        ref = np.asarray(render_directions(jnp.asarray(d), jnp.asarray(sun), aj.Params.from_turbidity(turbidity).astype(
            jnp.float64), m, chunk_pixels=64))
    return d, sun, masks, ref


def errors(value, ref, masks):
    ok = ref > 0
    rel = np.where(ok, np.abs(value - ref) / np.where(ok, ref, 1), 0.0)
    out = {}
    for name, m in masks.items():
        r = rel[m]
        out[f"{name}_max"] = float(r.max())
        out[f"{name}_rms"] = float(np.sqrt(np.mean(r**2)))
    return out


def configurations(quick: bool):
    M = aj.Model
    nodes = (4, 8, 16) if quick else (4, 6, 8, 12, 16, 32, 64)
    cfgs = []
    for n in nodes:
        cfgs.append(("plane-parallel", M(geometry="plane-parallel", nodes=n), "float32"))
        cfgs.append(("spherical", M(nodes=n), "float32"))
    cfgs.append(("spherical", M(nodes=8), "float64"))
    cfgs.append(("spherical 16 bands", M(nodes=8, spectral="linear-srgb", n_bands=16), "float32"))
    if not quick:
        cfgs.append(("spherical 41 bands", M(nodes=8, spectral="linear-srgb", n_bands=41), "float32"))
        cfgs.append(("spherical", M(nodes=256), "float32"))
    cfgs.append(("constant closed-form", M(density="constant", integration="closed-form", geometry="plane-parallel"),
                 "float32"))
    return cfgs


def run(quick: bool = False) -> dict:
    n_frame = 512
    n_grid = 16 if quick else 32
    ref_nodes = (128, 64) if quick else (256, 128)
    p = aj.Params.from_turbidity(3.0)
    frame = hemisphere_dirs(n_frame)
    rows = []
    for label, model, dt in configurations(quick):
        dtype = jnp.float32 if dt == "float32" else jnp.float64
        with jax.enable_x64(dt == "float64"):
            v = jnp.asarray(frame, dtype)
            s = jnp.asarray(aj.sun_direction(50.0, SUN_AZIMUTH), dtype)
            pp = p.astype(dtype)
            # the colour tables (colour-science's import and its colour-matching integrals): Python work once
            # per process and colour mode, timed apart from the trace + compile
            t0 = time.perf_counter()
            model.channel_weights()
            setup = time.perf_counter() - t0
            first, med, ts = timed(lambda: render_directions(v, s, pp, model, chunk_pixels=CHUNK), repeats=9)
            row = dict(label=label, geometry=model.geometry, nodes=model.nodes, spectral=model.spectral,
                       n_bands=len(model.band_wavelengths_nm), dtype=dt, density=model.density,
                       frame_ms=med * 1e3, compile_s=first - med, colour_setup_s=setup,
                       times_ms=[t * 1e3 for t in ts])
            for sz in SUN_ZENITHS:
                d, sun, masks, ref = reference(sz, model.spectral, model.n_bands, n_grid, *ref_nodes)
                val = np.asarray(render_directions(jnp.asarray(d, dtype), jnp.asarray(sun, dtype), pp, model,
                                                   chunk_pixels=4096), np.float64)
                for k, e in errors(val, ref, masks).items():
                    row[f"sz{int(sz)}_{k}"] = e
        rows.append(row)
        print(f"  forward {label:22s} n={model.nodes:3d} {dt}: {row['frame_ms']:8.1f} ms  compile {row['compile_s']:.2f} s"
              f"  max err {row['sz50_dome_max']:.2e} / {row['sz85_dome_max']:.2e}", flush=True)
    # precomputed sky-view table: table build + lookup, one jitted call per frame
    for nz, na, tn in ((128, 64, 16), (256, 64, 16)):
        model = aj.Model()
        v = jnp.asarray(frame, jnp.float32)
        s = jnp.asarray(aj.sun_direction(50.0, SUN_AZIMUTH), jnp.float32)
        pp = p.astype(jnp.float32)
        first, med, ts = timed(lambda: render_skyview(v, s, pp, model, nz, na, tn), repeats=9)
        # the build alone (the rest of a frame is the per-pixel lookup)
        _, build, _ = timed(lambda: _build_table(s, pp, model, nz, na, tn), repeats=9)
        row = dict(label=f"sky-view table {nz}x{na}", geometry="spherical", nodes=tn, spectral="rgb", n_bands=3,
                   dtype="float32", density="exponential", frame_ms=med * 1e3, compile_s=first - med,
                   times_ms=[t * 1e3 for t in ts], build_ms=build * 1e3)
        for sz in SUN_ZENITHS:
            d, sun, masks, ref = reference(sz, "rgb", 16, n_grid, *ref_nodes)
            val = np.asarray(render_skyview(jnp.asarray(d, jnp.float32), jnp.asarray(sun, jnp.float32), pp, model,
                                            nz, na, tn), np.float64)
            for k, e in errors(val, ref, masks).items():
                row[f"sz{int(sz)}_{k}"] = e
        rows.append(row)
        print(f"  forward {row['label']:22s}: {row['frame_ms']:8.1f} ms (build {row['build_ms']:.1f} ms)  max err "
              f"{row['sz50_dome_max']:.2e} / {row['sz85_dome_max']:.2e}", flush=True)
    # rows sharing a view zenith (the frame is zenith x azimuth): 3 Chebyshev points in q per row
    from .bench_floor import row_grid

    v = jnp.asarray(frame.reshape(n_frame, n_frame, 3), jnp.float32)
    s = jnp.asarray(aj.sun_direction(50.0, SUN_AZIMUTH), jnp.float32)
    pp = p.astype(jnp.float32)
    first, med, ts = timed(lambda: aj.render_rows(v, s, pp, aj.Model()), repeats=9)
    row = dict(label="render_rows (3 points in q per row)", geometry="spherical", nodes=aj.Model().nodes, spectral="rgb",
               n_bands=3, dtype="float32", density="exponential", frame_ms=med * 1e3, compile_s=first - med,
               times_ms=[t * 1e3 for t in ts])
    for sz in SUN_ZENITHS:
        grid = row_grid(sz, n_grid)
        sun = np.asarray(aj.sun_direction(sz, SUN_AZIMUTH))
        with jax.enable_x64(True):
            ref = np.asarray(render_directions(jnp.asarray(grid.reshape(-1, 3)), jnp.asarray(sun), p.astype(
                jnp.float64), reference_model(aj.Model(), *ref_nodes), chunk_pixels=64))
        val = np.asarray(aj.render_rows(jnp.asarray(grid, jnp.float32), jnp.asarray(sun, jnp.float32), pp,
                                        aj.Model()), np.float64).reshape(-1, 3)
        flat = grid.reshape(-1, 3)
        zen = np.degrees(np.arccos(np.clip(flat[:, 2], -1, 1)))
        ang = np.degrees(np.arccos(np.clip(flat @ sun, -1, 1)))
        masks = dict(dome=np.ones(len(ref), bool), horizon=zen >= 85.0, sun=ang <= 5.0)
        for k, e in errors(val, ref, masks).items():
            row[f"sz{int(sz)}_{k}"] = e
    rows.append(row)
    print(f"  forward {row['label']:22s}: {row['frame_ms']:8.1f} ms  max err {row['sz50_dome_max']:.2e} / "
          f"{row['sz85_dome_max']:.2e}", flush=True)
    return dict(frame=f"{n_frame}x{n_frame}", reference=dict(nodes=ref_nodes[0], sun_nodes=ref_nodes[1],
                sun_path="quadrature", dtype="float64", error_grid=n_grid), chunk_pixels=CHUNK, rows=rows)
