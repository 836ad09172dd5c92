"""``atmos-fit demo [--out DIR]``: fit the bundled synthetic sky and compare with its truth.

The bundled image (``fitting/data/demo_sky.exr``, 96 x 96 all-sky fisheye,
rendered by ``fitting/data/make_demo_sky.py`` at AOD(550) 0.20, v 3.3, with an
unknown exposure and 2 % noise) is fitted like any photo (free c, v; exposure
profiled out); the estimates are printed beside the truth and all outputs of
``atmos-fit image`` are written to ``--out``.

Example:
    atmos-fit demo --out demo-fit
"""

from __future__ import annotations

from ._common import COUNT, check_chain, check_out_dir, command_line, make_parser, progress, run_guarded, write_outputs


def build_parser():
    p = make_parser("demo", __doc__.split("\n\n")[0] + "\n\n" + __doc__.split("Example:")[1])
    p.add_argument("--out", default="atmos-fit-demo", metavar="DIR", help="output folder (default %(default)s)")
    p.add_argument("--force", action="store_true", help="write into an existing non-empty output folder")
    p.add_argument("--mcmc", action="store_true", help="also sample the posterior (slower)")
    p.add_argument("--walkers", type=COUNT, default=16, metavar="N")
    p.add_argument("--steps", type=COUNT, default=300, metavar="N")
    return p


def data_dir():
    """The folder of the bundled demo files."""
    import pathlib

    return pathlib.Path(__file__).resolve().parents[1] / "data"


def main(argv=None) -> int:
    """Entry point of ``atmos-fit demo``."""
    return run_guarded(_main, argv)


def _main(argv) -> int:
    import json
    import time

    a = build_parser().parse_args(argv)
    out = check_out_dir(a.out, a.force)
    if a.mcmc and (out / "chain.h5").exists():  # --force never deletes a chain: refused before the fit
        check_chain(out / "chain.h5", None, a.walkers, flags=False)
    from ._common import enable_float64

    enable_float64()
    t0 = time.perf_counter()
    import fitting

    d = data_dir()
    truth = json.loads((d / "demo_truth.json").read_text())
    inputs = fitting.load_image_inputs(d / "demo_sky.exr", d / "demo_scene.json")
    progress("fitting the bundled 96x96 demo sky (compiling the model first, ~30 s) ...")
    # defaults only (model and multiple scattering chosen for the scene, g free with the aureole in view)
    res = fitting.fit_image(inputs, noise=fitting.NoiseModel(rel=truth["relative_noise"]),
                            argv=command_line("demo", argv))
    res, _ = write_outputs(res, out, force=a.force, mcmc=(a.walkers, a.steps) if a.mcmc else None,
                           chain_flags=False)
    dv = res.diagnostics
    print(f"{'':10s}{'estimate':>14s}{'std':>11s}{'truth':>14s}{'pull':>8s}")
    for name in res.free:
        v, s, t = dv.values[name], dv.std[name], truth[name]
        print(f"{name:10s}{v:14.5g}{s:11.2g}{t:14.5g}{(v - t) / s:+8.2f}")
    aod, aod_s = dv.derived["aod_550"]
    print(f"{'AOD(550)':10s}{aod:14.5g}{aod_s:11.2g}{truth['aod550']:14.5g}{(aod - truth['aod550']) / aod_s:+8.2f}")
    e, es = float(dv.exposure[0]), float(dv.exposure_std[0]) if dv.exposure_std is not None else float("nan")
    print(f"{'exposure':10s}{e:14.5g}{es:11.2g}{truth['exposure']:14.5g}{(e - truth['exposure']) / es:+8.2f}")
    print(f"status {res.status}, {res.n_steps} steps; warnings: {len(dv.warnings)}; "
          f"total {time.perf_counter() - t0:.1f} s; wrote {out}/")
    return 0
