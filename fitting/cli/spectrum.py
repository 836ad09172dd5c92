"""``atmos-fit spectrum PATH --scene FILE``: fit sky radiance spectra (long CSV).

The CSV holds ``wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance[,sigma]``;
the scene gives the sun and ``radiance_units`` (``W m-2 sr-1 nm-1``: compared
through the ASTM G173 solar spectrum x the Earth-Sun factor of the scene's
date; ``per_toa_irradiance``; or ``relative``: a scale is fitted). Writes
``result.json`` and ``observed_vs_fitted.png`` (+ the chain with ``--mcmc``).

Example:
    python examples/kider_to_csv.py .../2013-05-27___11.45.00 kider/
    atmos-fit spectrum kider/2013-05-27___11.45.00.csv --scene kider/2013-05-27___11.45.00.json --out fit/
"""

from __future__ import annotations

from ._common import (POSITIVE, add_fit_options, command_line, make_parser, progress,
                      run_guarded, start_fit, write_outputs)


def build_parser():
    p = make_parser("spectrum", __doc__.split("\n\n")[0] + "\n\n" + __doc__.split("Example:")[1])
    p.add_argument("path", help="sky spectra CSV (long format)")
    p.add_argument("--scene", required=True, metavar="FILE", help="scene JSON with sun and radiance_units")
    p.add_argument("--bandwidth", type=POSITIVE, metavar="NM",
                   help="spectral averaging width for the solar irradiance (default: scene bandwidth_nm or 10)")
    p.add_argument("--rel-noise", type=POSITIVE, default=0.05, metavar="F",
                   help="relative noise when the CSV has no sigma column (default 0.05)")
    p.add_argument("--multiple-scattering", default="auto", metavar="auto|none|sos-fast|sos",
                   help="multiple scattering: auto (default: chosen with the model for the scene; sos-fast for "
                        "absolute data and a --model given by name) or a fixed setting")
    add_fit_options(p, "c,v,g (absolute units) or c,v (relative)")
    return p


def main(argv=None) -> int:
    """Entry point of ``atmos-fit spectrum``."""
    return run_guarded(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    out = start_fit(a)
    import fitting

    res = fitting.fit_spectra(a.path, a.scene, free=a.free, model=a.model, solver=a.solver,
                              bandwidth_nm=a.bandwidth, noise=fitting.NoiseModel(rel=a.rel_noise, floor_fraction=0.001),
                              robust=a.robust, sun_cone_deg=a.sun_cone, multistart=a.multistart,
                              multiple_scattering=a.multiple_scattering, ssa=a.ssa,
                              argv=command_line("spectrum", argv),
                              on_checked=lambda: progress(f"fitting {a.path} (the first fit compiles, ~30 s) ..."))
    res, _ = write_outputs(res, out, force=a.force, mcmc=(a.walkers, a.steps) if a.mcmc else None,
                           chain=a.chain_mode)
    print(res.summary())
    print(f"wrote {out}/result.json")
    return 0
