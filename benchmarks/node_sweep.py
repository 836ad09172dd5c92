"""View-node count against error over turbidity and sun zenith (spherical, float32, RGB).

    python -m benchmarks.node_sweep [--quick]

For each (turbidity, sun zenith) the maximum relative error over the visible dome
(the direction set of ``bench_forward``: an equal-angle grid plus rings within 5 deg
of the horizon and of the sun) of 4 ... 16 spherical view nodes against the converged
reference (spherical, nested sun-path quadrature, 256 x 128 nodes, float64). Writes
``benchmarks/results/node_sweep.md``; the README's node-count claims come from it.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

NODES = (4, 6, 8, 12, 16)
CASES = ((1.5, 20.0), (1.5, 70.0), (2.0, 50.0), (2.0, 85.0), (3.0, 20.0), (3.0, 50.0), (3.0, 70.0), (3.0, 85.0),
         (6.0, 50.0), (6.0, 85.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 16x16 grid and a 128 x 64-node reference")
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import atmos_jax as aj
    from atmos_jax import reference_model, render_directions

    from .bench_forward import error_directions, errors

    grid, ref_nodes = (16, (128, 64)) if a.quick else (32, (256, 128))
    t0 = time.perf_counter()
    lines = ["# View nodes against error", "", f"Command: `python -m benchmarks.node_sweep{' --quick' if a.quick else ''}`"
             f" ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). Max relative error over the dome "
             f"({grid}x{grid} grid + horizon band + sun rings), spherical, Chapman sun path, float32 RGB, against "
             f"spherical nested quadrature {ref_nodes[0]} x {ref_nodes[1]} nodes in float64.", "",
             "| turbidity | sun zenith | " + " | ".join(f"{n} nodes" for n in NODES) + " |",
             "|---|---|" + "---|" * len(NODES)]
    worst = {n: 0.0 for n in NODES}
    for turbidity, sun_zenith in CASES:
        p = aj.Params.from_turbidity(turbidity)
        d, sun, masks = error_directions(sun_zenith, grid)
        ref = np.asarray(render_directions(jnp.asarray(d), jnp.asarray(sun), p,
                                           reference_model(aj.Model(), *ref_nodes), chunk_pixels=64))
        row = []
        for n in NODES:
            val = np.asarray(render_directions(jnp.asarray(d, jnp.float32), jnp.asarray(sun, jnp.float32),
                                               p.astype(jnp.float32), aj.Model(nodes=n), chunk_pixels=4096), float)
            e = errors(val, ref, masks)["dome_max"]
            worst[n] = max(worst[n], e)
            row.append(f"{e:.2%}")
        lines.append(f"| {turbidity:g} | {sun_zenith:g} | " + " | ".join(row) + " |")
        print(lines[-1], flush=True)
    lines.append("| **worst** | | " + " | ".join(f"**{worst[n]:.2%}**" for n in NODES) + " |")
    lines += ["", f"({time.perf_counter() - t0:.0f} s)"]
    out = pathlib.Path(__file__).parent / "results" / f"node_sweep{'_quick' if a.quick else ''}.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
