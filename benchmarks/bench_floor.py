"""The forward model's floor: 512x512 frame time of the default kernel, round-robin in one process.

    python -m benchmarks.bench_floor [--quick] [--repeats N] [--out PATH]

Times, round-robin in one process (medians of ``--repeats`` rounds, every variant once per round),
on the 512 x 512 zenith x azimuth grid of ``benchmarks.hemisphere_dirs`` with the sun at zenith
60 deg (RGB, float32, ``XLA_FLAGS=--xla_cpu_prefer_vector_width=512`` set for this process only):

* ``render_directions`` with the default ``Model()`` (spherical, 8 view nodes) and with 6 nodes;
* ``render_skyview`` (the sky-view table, its build counted, every frame);
* ``render_rows`` (the grid's rows share a view zenith: 3 Chebyshev points in ``q = view . sun`` per
  row, phase functions exact per pixel; everything counted, every frame);
* the general ``inscattering_quadrature`` path (reached with one sun per direction), which the
  default used before the spherical kernel ``inscattering_spherical``;
* issue 13's reference design (``benchmarks.issue_reference``: the per-pixel kernel the issue
  describes, rebuilt from that description with public functions) at 8, 10 and 12 view nodes;
* the exp floor: one jitted pass of ``exp`` over an (8, 3, P) array and its node sum, the least any
  8-node kernel must do; frame times are also given as multiples of it (a ratio measured in the
  same process, so less sensitive to the load of this shared machine than the milliseconds);
* the floors of the kinds of work a frame does, each the least of its kind: the arithmetic issue 13
  counts per view node of its reference kernel (2 + 3 exps, 1 sqrt, 2 divisions, 1 rsqrt; at 6 and 8
  nodes, tiled as that kernel is), one pass over the frame's memory ((P, 3) in, (P, 3) out), and one
  gather per pixel from a table (a sky-view lookup gathers two);
* ``render`` of a 512 x 512 all-sky fisheye with the default ``Model()`` (a camera: its rays and mask
  counted; the sky fills pi/4 of the frame);
* ``Model(nodes=6)`` with ``threads=1``: the frame in one call (``render_directions`` calls a large
  frame's parts from one thread per core: XLA on CPU runs a ``lax.map``'s tiles on one core), and, with
  more than one core, the 6-node arithmetic's floor with its parts called the same way.

Each variant's maximum relative error over the dome (the ``bench_forward`` direction set: an
equal-angle grid plus rings near the horizon and the sun) against the converged reference
(spherical, nested sun-path quadrature, 256 x 128 nodes, float64; ``--quick``: 128 x 64) for
turbidity 3 and 6 and the sun at zenith 60 deg and 85 deg. Writes ``benchmarks/results/floor.md``.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_prefer_vector_width=512")

SUN_ZENITH = 60.0
ERROR_CASES = ((3.0, 60.0), (3.0, 85.0), (6.0, 60.0), (6.0, 85.0))  # (turbidity, sun zenith deg)
REFERENCE_NODES = (8, 10, 12)
SUN_AZIMUTH = 135.0
N_FRAME = 512


def variants(frame, sun, params):
    """name -> (zero-argument callable rendering the frame, callable(dirs, sun, params) for the error)."""
    import jax
    import jax.numpy as jnp

    import atmos_jax as aj

    from .issue_reference import reference_radiance_fn

    def direct(model, radiance_fn=None):
        return (lambda: aj.render_directions(frame, sun, params, model, radiance_fn=radiance_fn),
                lambda d, s, p: aj.render_directions(d, s, p, model, chunk_pixels=4096, radiance_fn=radiance_fn))

    def table(**kw):
        return (lambda: aj.render_skyview(frame, sun, params, aj.Model(), **kw),
                lambda d, s, p: aj.render_skyview(d, s, p, aj.Model(), **kw))

    def per_direction_sun(v, s, p, m):  # one sun per direction: the general inscattering_quadrature path
        return aj.sky_radiance(v, jnp.broadcast_to(s, v.shape), p, m)

    nodes = jnp.full((8, 3, frame.shape[0]), 0.1, frame.dtype)
    exp_floor = jax.jit(lambda x: sum(jnp.exp(-x[i]) for i in range(x.shape[0])))  # (3, P)
    lookup_table = jnp.linspace(0.5, 1.5, 128 * 64 * 6, dtype=frame.dtype).reshape(128 * 64, 6)
    node_arithmetic = jax.jit(_node_arithmetic_tiled, static_argnums=1)
    directions_pass, one_gather = jax.jit(_directions_pass), jax.jit(_one_gather)
    out = {
        "default Model() (8 nodes)": direct(aj.Model()),
        "Model(nodes=6)": direct(aj.Model(nodes=6)),
        "general path, 8 nodes (the kernel the default used before)": direct(aj.Model(), per_direction_sun),
    }
    for n in REFERENCE_NODES:
        out[f"issue 13's reference design, {n} nodes"] = direct(aj.Model(), reference_radiance_fn(n))
    out.update({
        "sky-view table (default)": table(),
        f"render_rows (3 points in q per row, {aj.Model().nodes} nodes)": (
            lambda: aj.render_rows(frame.reshape(N_FRAME, N_FRAME, 3), sun, params, aj.Model()),
            lambda d, s, p: aj.render_rows(d, s, p, aj.Model())),
        "exp floor (8 x 3 x P exp + node sum)": (lambda: exp_floor(nodes), None),
        NODE_FLOOR: (lambda: node_arithmetic(frame, 6), None),
        "the same at 8 nodes": (lambda: node_arithmetic(frame, 8), None),
        PASS_FLOOR: (lambda: directions_pass(frame), None),
        GATHER_FLOOR: (lambda: one_gather(frame, lookup_table), None),
    })
    n_threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    fisheye = aj.FisheyeEquidistantCamera(N_FRAME, N_FRAME, N_FRAME / 2, N_FRAME / 2, N_FRAME / 2)
    out[f"render(FisheyeEquidistantCamera {N_FRAME} x {N_FRAME}), default Model() (its rays counted)"] = (
        lambda: aj.render(fisheye, sun, params, aj.Model()), None)
    out["Model(nodes=6), threads=1 (the frame in one call)"] = (
        lambda: aj.render_directions(frame, sun, params, aj.Model(nodes=6), threads=1), None)
    if n_threads > 1 and frame.shape[0] % (n_threads * 4096) == 0:
        # the floor on every core as the package's render_directions runs: the frame's parts called from one
        # Python thread each (XLA's CPU client runs calls from different threads at once; a lax.map's tiles run
        # on one core)
        import concurrent.futures

        pool = concurrent.futures.ThreadPoolExecutor(n_threads)
        parts = list(frame.reshape(n_threads, -1, 3))
        out[f"per-node arithmetic, 6 nodes, the frame in {n_threads} parts from {n_threads} threads"] = (
            lambda: list(pool.map(lambda d: node_arithmetic(d, 6).block_until_ready(), parts)), None)
    return out


#: The floor rows (no model: the least work of a kind, timed beside the model in the same rounds).
NODE_FLOOR = "per-node arithmetic, 6 nodes (per node 2 + 3 exp, 1 sqrt, 2 div, 1 rsqrt; 3 channels)"
PASS_FLOOR = "one pass: (P, 3) directions in, (P, 3) radiance out"
GATHER_FLOOR = "one gather per pixel of a 6-value row of a 128 x 64 table, (P, 3) out"


def _node_arithmetic(frame, n_nodes):
    """(3, P): the operations issue 13 counts per view node of its reference kernel (2 exps for the densities,
    3 for the channels' transmittances, 1 sqrt, 2 divisions, 1 rsqrt), on values derived from the directions
    so that nothing folds, summed over ``n_nodes`` nodes: the arithmetic any such kernel must do, without the
    geometry's bookkeeping."""
    import jax
    import jax.numpy as jnp

    mu = frame[:, 2]

    def per_node(mu):  # the channel-independent part, per node: (n, P) each
        col_r = jnp.zeros_like(mu)
        col_m = jnp.zeros_like(mu)
        weight, depth_r, depth_m = [], [], []
        for i in range(n_nodes):
            t = (i + 0.5) / n_nodes
            h = mu * t + 0.01 * t * t
            rho_r, rho_m = jnp.exp(-h * 1.25), jnp.exp(-h * 8.3)
            col_r = col_r + rho_r / (1.0 + h)
            col_m = col_m + rho_m * h / (2.0 + h)
            sun = jnp.sqrt(1.0 + h * h) * jax.lax.rsqrt(1.0 + mu * t)
            weight.append(rho_r + rho_m)
            depth_r.append(col_r * sun)
            depth_m.append(col_m * sun)
        return jnp.stack(weight), jnp.stack(depth_r), jnp.stack(depth_m)

    # computed once into buffers: a conditional's result is one, and its predicate (true for every value, NaN
    # included) is not known to XLA; fused instead, XLA recomputes the node chain per node and channel
    # (jax.lax.optimization_barrier does not stop that on CPU)
    key = mu[0]
    weight, depth_r, depth_m = jax.lax.cond((key == key) | (key != key), per_node,
                                            lambda m: tuple(jnp.zeros((n_nodes,) + m.shape, m.dtype)
                                                            for _ in range(3)), mu)
    k_r = jnp.asarray([0.3, 0.15, 0.08], mu.dtype)[:, None]
    k_m = jnp.asarray([0.2, 0.18, 0.16], mu.dtype)[:, None]
    return sum(weight[i] * jnp.exp(-(k_r * depth_r[i] + k_m * depth_m[i])) for i in range(n_nodes))


def _node_arithmetic_tiled(frame, n_nodes, tile=4096):
    """:func:`_node_arithmetic` over tiles of ``tile`` pixels (``lax.map``), as issue 13's reference kernel runs:
    XLA on CPU gives each exp, sqrt and division a loop of its own, so untiled every one of them is a pass
    over the frame's memory, tiled a pass over a cache-sized buffer."""
    import jax
    import jax.numpy as jnp

    tiles = frame.reshape(-1, tile, 3)
    out = jax.lax.map(lambda f: _node_arithmetic(f, n_nodes), tiles)  # (T, 3, tile)
    return jnp.moveaxis(out, 1, 0).reshape(3, -1)


def _directions_pass(frame):
    """(P, 3) from the (P, 3) directions: one multiply-add per value, the memory traffic of any frame."""
    return frame * 0.5 + 0.25


def _one_gather(frame, table):
    """(P, 3): one row of ``table`` (N, 6) per direction, at an index computed from it, combined linearly: the
    least a per-pixel table lookup does (the sky-view table's gathers two such rows)."""
    import jax.numpy as jnp

    n = table.shape[0]
    i = jnp.clip(((frame[:, 2] + frame[:, 0] * 0.01) * (n - 1)).astype(jnp.int32), 0, n - 1)
    row = table[i]
    return row[:, :3] * frame[:, 2:3] + row[:, 3:]


def row_grid(sun_zenith: float, n_grid: int):
    """(Z, A, 3) directions whose rows share a zenith: equal-angle rows, the 85-90 deg band, rows at the sun.

    Azimuths: ``2 n_grid`` equal steps plus the sun's azimuth and 0.25 ... 5 deg either side of it, so
    the grid crosses the sun's aureole as ``bench_forward.error_directions`` does.
    """
    import numpy as np

    offsets = np.array([0.0, 0.25, 0.5, 1.0, 2.0, 3.5, 5.0])
    zen = np.concatenate([(np.arange(n_grid) + 0.5) * 90.0 / n_grid, np.linspace(85.0, 90.0, 6),
                          sun_zenith + np.concatenate([offsets, -offsets[1:]])])
    zen = np.sort(zen[(zen >= 0.0) & (zen <= 90.0)])
    az = np.sort(np.concatenate([np.arange(2 * n_grid) * 360.0 / (2 * n_grid),
                                 SUN_AZIMUTH + np.concatenate([offsets, -offsets[1:]])]))
    Z, A = np.meshgrid(np.deg2rad(zen), np.deg2rad(az), indexing="ij")
    d = np.stack([np.sin(Z) * np.sin(A), np.sin(Z) * np.cos(A), np.cos(Z)], -1)
    d[..., 2] = np.maximum(d[..., 2], 0.0)
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 16x16 error grid and a 128 x 64-node reference")
    ap.add_argument("--repeats", type=int, default=15, help="round-robin rounds (medians)")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "results" / "floor.md"))
    a = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    import atmos_jax as aj

    from . import hemisphere_dirs, machine_info
    from .bench_forward import reference

    info = machine_info()
    grid, ref_nodes = (16, (128, 64)) if a.quick else (32, (256, 128))
    frame = jnp.asarray(hemisphere_dirs(N_FRAME), jnp.float32)
    sun = jnp.asarray(aj.sun_direction(SUN_ZENITH, SUN_AZIMUTH), jnp.float32)
    params = aj.Params.from_turbidity(3.0).astype(jnp.float32)
    cases = variants(frame, sun, params)

    compile_s = {}
    for name, (fn, _) in cases.items():
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        compile_s[name] = time.perf_counter() - t0
    load_before = os.getloadavg()
    times = {name: [] for name in cases}
    for _ in range(a.repeats):
        for name, (fn, _) in cases.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            times[name].append(time.perf_counter() - t0)
    load_after = os.getloadavg()
    med = {name: float(np.median(t)) * 1e3 for name, t in times.items()}

    errs = {}
    for turb, sz in ERROR_CASES:
        d, s, masks, ref = reference(sz, "rgb", 16, grid, *ref_nodes, turbidity=turb)
        d32, s32 = jnp.asarray(d, jnp.float32), jnp.asarray(s, jnp.float32)
        p32 = aj.Params.from_turbidity(turb).astype(jnp.float32)
        rows = row_grid(sz, grid)
        with jax.enable_x64(True):
            rows_ref = np.asarray(aj.render_directions(jnp.asarray(rows.reshape(-1, 3)), jnp.asarray(s),
                                                       aj.Params.from_turbidity(turb).astype(jnp.float64),
                                                       aj.reference_model(aj.Model(), *ref_nodes), chunk_pixels=64))
        for name, (_, err_fn) in cases.items():
            if err_fn is None:
                continue
            if name.startswith("render_rows"):
                val = np.asarray(err_fn(jnp.asarray(rows, jnp.float32), s32, p32), np.float64).reshape(-1, 3)
                ref_used = rows_ref
            else:
                val = np.asarray(err_fn(d32, s32, p32), np.float64)
                ref_used = ref
            ok = ref_used > 0
            rel = np.where(ok, np.abs(val - ref_used) / np.where(ok, ref_used, 1.0), 0.0)
            errs[(name, turb, sz)] = float(rel.max())

    floor = med["exp floor (8 x 3 x P exp + node sum)"]
    base = med["default Model() (8 nodes)"]
    lines = [
        "# The forward model's floor (512 x 512, RGB, float32)", "",
        f"Command: `python -m benchmarks.bench_floor{' --quick' if a.quick else ''} --repeats {a.repeats}` "
        f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). Machine: {info['cpu']}, {info['cores']} cores, "
        f"jax {info['jax']}, `XLA_FLAGS={info['xla_flags']}`. Load average (1, 5, 15 min) before the timed "
        f"rounds {tuple(round(x, 2) for x in load_before)}, after {tuple(round(x, 2) for x in load_after)} "
        "(the machine is shared: compare the ratios, measured in the same process).", "",
        f"Frame: {N_FRAME} x {N_FRAME} zenith x azimuth grid over the dome, sun zenith {SUN_ZENITH:g} deg, "
        f"turbidity 3. Times: medians of {a.repeats} round-robin rounds after compile. Errors (turbidity T, sun "
        "zenith): max relative error "
        f"over the dome ({grid}x{grid} grid + horizon band + sun rings) against spherical nested quadrature "
        f"{ref_nodes[0]} x {ref_nodes[1]} nodes in float64 (`render_rows`: on a grid of rows, "
        f"`bench_floor.row_grid`, {grid} equal-angle rows + the 85-90 deg band + rows and columns through the "
        "sun's aureole, against the same reference). Issue 13's reference design: "
        "`benchmarks/issue_reference.py`, rebuilt from the issue's description (fixed node map, a = 4, "
        "Gauss-Legendre integration matrix for the view columns).", "",
        "The rows without errors are floors, each the least work of a kind a frame does, timed in the same "
        "rounds: a bare `exp` pass; the arithmetic issue 13 counts per view node of its reference kernel, on "
        "values derived from the directions, the channel-independent part computed once per node and the "
        "channels' exps in one pass, in tiles of 4096 pixels as that kernel runs (no geometry, no quadrature "
        "rule: a kernel at that node count does at least this); one pass over the frame's memory; one "
        "gather per pixel (the sky-view table's lookup does two, and the table's build besides). XLA on "
        "CPU runs a `lax.map`'s tiles on one core: `render_directions` calls a large frame's parts from one "
        "thread per core (`threads=1`: one call), and the threads row of the arithmetic does the same.", "",
        "| variant | ms per frame | x exp floor | x default | first call s | "
        + " | ".join(f"max error, T{t:g} sun {z:g}" for t, z in ERROR_CASES) + " |",
        "|---|---|---|---|---|" + "---|" * len(ERROR_CASES),
    ]
    for name in cases:
        cells = [errs.get((name, t, z)) for t, z in ERROR_CASES]
        lines.append(f"| {name} | {med[name]:.2f} | {med[name] / floor:.1f} | {med[name] / base:.2f} | "
                     f"{compile_s[name]:.2f} | " + " | ".join('' if e is None else f'{e:.3%}' for e in cells) + " |")
        print(lines[-1], flush=True)
    out = pathlib.Path(a.out)
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
