#!/usr/bin/env python
"""Regenerate the bundled demo sky (``demo_sky.exr``, ``demo_scene.json``, ``demo_truth.json``).

A 96 x 96 all-sky equidistant fisheye, sun at zenith 50 deg / azimuth 135 deg,
rendered with ``atmos_jax.Model(nodes=8, multiple_scattering="sos")`` (spherical, polarized Rayleigh by default, single
scattering plus successive orders) in linear sRGB with the ASTM G173 solar spectrum, at AOD(550) = 0.20 and v = 3.3 (Angstrom 1.3), other
parameters at their defaults; multiplied by an exposure of 40 and given 2 %
Gaussian relative noise (seed 20240601).

Usage:
    python fitting/data/make_demo_sky.py
"""

import json
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import atmos_jax as aj  # noqa: E402
import fitting  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
SCENE = {"sun": {"zenith_deg": 50.0, "azimuth_deg": 135.0},
         "camera": {"model": "fisheye-equidistant", "width": 96, "height": 96, "cx": 48.0, "cy": 48.0,
                    "radius_px": 48.0},
         "color": {"space": "linear-srgb"}}
AOD550, V, EXPOSURE, REL_NOISE, SEED = 0.20, 3.3, 40.0, 0.02, 20240601


def main():
    c = AOD550 / float(fitting.aod_per_unit_c(V, aj.Params().K))
    params = aj.Params(c=c, v=V)
    # linear sRGB, ASTM G173 solar spectrum, multiple scattering on (what a real sky has)
    model = aj.Model(nodes=8, multiple_scattering="sos").replace(spectral="linear-srgb", camera=None,
                                                                 solar="astm-g173", wavelengths_nm=None)
    cam = aj.camera_from_dict(SCENE["camera"])
    sun = aj.sun_direction(SCENE["sun"]["zenith_deg"], SCENE["sun"]["azimuth_deg"])
    clean = np.asarray(aj.render(cam, sun, params, model)) * EXPOSURE
    rng = np.random.default_rng(SEED)
    noisy = clean * (1.0 + REL_NOISE * rng.standard_normal(clean.shape))
    aj.write_exr(HERE / "demo_sky.exr", noisy, {"atmos:note": "synthetic demo sky; truth in demo_truth.json"},
              overwrite=True)
    (HERE / "demo_scene.json").write_text(json.dumps(SCENE, indent=2) + "\n")
    truth = {"c": c, "v": V, "K": float(params.K), "p_n": float(params.p_n), "g": float(params.g),
             "aod550": AOD550, "exposure": EXPOSURE, "relative_noise": REL_NOISE, "seed": SEED,
             "model": model.describe(), "note": "rendered by fitting/data/make_demo_sky.py"}
    (HERE / "demo_truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    print("wrote", HERE / "demo_sky.exr", "c =", c)


if __name__ == "__main__":
    main()
