"""Calibrate ``atmos_jax.choose_model``'s cost model: frame time against view nodes, per geometry.

    python -m benchmarks.calibrate_auto [--repeats N] [--out PATH]

Times ``render_directions`` (``threads=1``: one call, one program, as a fit's residual evaluates the
chosen model; a render's parts in threads favour the tiled spherical kernel) of a 512 x 512 RGB float32
frame (``benchmarks.hemisphere_dirs``, sun at
zenith 60 deg, turbidity 3, ``XLA_FLAGS=--xla_cpu_prefer_vector_width=512`` for this process only)
for plane-parallel and spherical geometry at the node counts ``choose_model`` tries (2-32), in
round-robin rounds in one process (medians): the table ``atmos_jax._auto._FRAME_MS`` holds (the
candidates' order). For the record it also fits ``t = a_g (n + o_g)`` per geometry (per-node cost
relative to a spherical node, overhead in nodes). Writes ``benchmarks/results/auto_cost.md``.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_prefer_vector_width=512")

GEOMETRIES = ("plane-parallel", "spherical")


def fit_cost(nodes, times_ms):
    """(per-node ms, overhead in nodes) of the least-squares line ``t = a (n + o)``."""
    import numpy as np

    a, b = np.polyfit(np.asarray(nodes, float), np.asarray(times_ms, float), 1)
    return float(a), float(b / a)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9, help="round-robin rounds (medians)")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "results" / "auto_cost.md"))
    a = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    import atmos_jax as aj

    from . import hemisphere_dirs, machine_info

    info = machine_info()
    frame = jnp.asarray(hemisphere_dirs(512), jnp.float32)
    sun = jnp.asarray(aj.sun_direction(60.0, 135.0), jnp.float32)
    params = aj.Params.from_turbidity(3.0).astype(jnp.float32)
    # the candidates choose_model walks (their node counts per geometry)
    cases = {(m.geometry, m.nodes): m for m in aj.candidate_models(aj.Model(), geometries=GEOMETRIES)}
    node_counts = sorted({n for _, n in cases})
    for m in cases.values():
        jax.block_until_ready(aj.render_directions(frame, sun, params, m, threads=1))
    load_before = os.getloadavg()
    times = {k: [] for k in cases}
    for _ in range(a.repeats):
        for k, m in cases.items():
            t0 = time.perf_counter()
            jax.block_until_ready(aj.render_directions(frame, sun, params, m, threads=1))
            times[k].append(time.perf_counter() - t0)
    load_after = os.getloadavg()
    med = {k: float(np.median(t)) * 1e3 for k, t in times.items()}
    fits = {g: fit_cost(node_counts, [med[g, n] for n in node_counts]) for g in GEOMETRIES}
    a_sph = fits["spherical"][0]
    node_cost = {g: fits[g][0] / a_sph for g in GEOMETRIES}
    overhead = {g: fits[g][1] for g in GEOMETRIES}

    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [
        "# choose_model's cost model: 512 x 512 RGB float32 frame time against view nodes",
        "",
        f"Command: `python -m benchmarks.calibrate_auto --repeats {a.repeats}` ({stamp}). Machine: {info['cpu']}, "
        f"{info['cores']} cores, jax {info['jax']}, `XLA_FLAGS={os.environ['XLA_FLAGS']}`. Load average before "
        f"the timed rounds {tuple(round(x, 2) for x in load_before)}, after {tuple(round(x, 2) for x in load_after)}.",
        "",
        "Frame: `benchmarks.hemisphere_dirs(512)`, sun zenith 60 deg, turbidity 3, `render_directions` with `threads=1` (one call per frame, as a fit evaluates its model); medians of "
        f"{a.repeats} round-robin rounds after compile.",
        "",
        "| nodes | " + " | ".join(f"{g} ms" for g in GEOMETRIES) + " | plane-parallel / spherical |",
        "|---|" + "---|" * (len(GEOMETRIES) + 1),
    ]
    for n in node_counts:
        lines.append(f"| {n} | " + " | ".join(f"{med[g, n]:.1f}" for g in GEOMETRIES)
                     + f" | {med['plane-parallel', n] / med['spherical', n]:.2f} |")
    lines += ["", "Least-squares fit `t = a_g (n + o_g)` over the node counts (for the record; the table above "
              "is what `atmos_jax._auto._FRAME_MS` holds):", "", "| geometry | ms per node | per-node cost (spherical = 1) | "
              "overhead (nodes) |", "|---|---|---|---|"]
    for g in GEOMETRIES:
        lines.append(f"| {g} | {fits[g][0]:.2f} | {node_cost[g]:.2f} | {overhead[g]:.1f} |")
    text = "\n".join(lines) + "\n"
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
