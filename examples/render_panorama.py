"""Render a sky panorama with the Python API and write a linear EXR and an sRGB PNG.

    python examples/render_panorama.py OUT_DIR [--sun-zenith 60] [--sun-azimuth 120] [--turbidity 3]
        [--width 1024] [--multiple-scattering sos-fast]

Shows the pieces a user combines: ``Params`` (the pytree), ``Model`` (the static
configuration), a camera, ``render`` (chunked, jit-compiled) and the image writer.
"""

from __future__ import annotations

import argparse
import pathlib
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=pathlib.Path)
    ap.add_argument("--sun-zenith", type=float, default=60.0)
    ap.add_argument("--sun-azimuth", type=float, default=120.0)
    ap.add_argument("--turbidity", type=float, default=3.0)
    ap.add_argument("--v", type=float, default=3.3, help="Junge exponent (Angstrom exponent v - 2)")
    ap.add_argument("--width", type=int, default=1024)
    ap.add_argument("--multiple-scattering", default="none", choices=["none", "sos-fast", "sos"])
    a = ap.parse_args(argv)

    import numpy as np

    import atmos_jax as aj
    from atmos_jax import auto_exposure, write_exr, write_png_srgb

    params = aj.Params.from_turbidity(a.turbidity, v=a.v)
    model = aj.Model(spectral="linear-srgb", n_bands=16, solar="astm-g173", multiple_scattering=a.multiple_scattering)
    camera = aj.EquirectangularCamera(a.width, a.width // 2, yaw_deg=0.0)
    sun = aj.sun_direction(a.sun_zenith, a.sun_azimuth)
    t0 = time.perf_counter()
    img = np.asarray(aj.render(camera, sun, params, model))
    print(f"rendered {a.width}x{a.width // 2} in {time.perf_counter() - t0:.1f} s (including compilation); "
          f"AOD(550) = {float(aj.aerosol_optical_depth(params, 550e-9)):.3f}")
    a.out.mkdir(parents=True, exist_ok=True)
    write_exr(a.out / "panorama.exr", img.astype(np.float32), {"atmos_jax:model": str(model.describe())},
              overwrite=True)
    write_png_srgb(a.out / "panorama.png", img * auto_exposure(img, percentile=75.0, target=0.6), overwrite=True)
    print(f"wrote {a.out / 'panorama.exr'} and {a.out / 'panorama.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
