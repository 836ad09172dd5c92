#!/usr/bin/env python
"""Posterior predictive check for a spectra / AERONET fit: model spectra for posterior draws vs the data.

Usage:
    python examples/plot_posterior_predictive.py FIT_DIR DATA.csv SCENE.json [--draws 30] [--out ppc.png]

Refits nothing: it draws parameter sets from ``FIT_DIR/chain.h5``, evaluates
``atmos_jax.sky_radiance`` (the model recorded in result.json) at the CSV's
directions and plots the 16-84 % band of the predicted radiance against the
observed values per wavelength, as a function of the scattering angle.
"""

import argparse
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fit_dir", type=pathlib.Path)
    ap.add_argument("data")
    ap.add_argument("scene")
    ap.add_argument("--draws", type=int, default=30)
    ap.add_argument("--out", type=pathlib.Path)
    a = ap.parse_args(argv)
    import json

    from plot_corner import physical_samples

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import atmos_jax as aj
    from fitting import fractional_day_of_year, load_scene, read_sky_spectra_csv

    res = json.loads((a.fit_dir / "result.json").read_text())
    samples, names = physical_samples(a.fit_dir)
    sc, sp = load_scene(a.scene), read_sky_spectra_csv(a.data)
    m = dict(res["model"])
    m["wavelengths_nm"] = tuple(np.unique(sp.wavelength_nm))
    model = aj.Model(**m)
    fixed = {k: v["value"] for k, v in res["estimates"].items()}
    sun = aj.sun_direction(sc.sun_zenith_deg, sc.sun_azimuth_deg)
    zen, az = np.radians(sp.view_zenith_deg), np.radians(sp.view_azimuth_deg)
    dirs = aj.direction_from_angles(zen, az)
    col = np.searchsorted(np.asarray(model.wavelengths_nm), sp.wavelength_nm)
    scale = 1.0
    if sc.radiance_units == "W m-2 sr-1 nm-1":
        doy = fractional_day_of_year(sc.time_utc)
        scale = aj.solar_irradiance_at(model.wavelengths_nm, res["observation"].get("bandwidth_nm", 10.0))[col]
        scale = scale * (aj.earth_sun_distance_factor(doy) if doy else 1.0)
    rng = np.random.default_rng(0)
    preds = []
    for i in rng.choice(len(samples), size=min(a.draws, len(samples)), replace=False):
        p = aj.Params(**{**fixed, **dict(zip(names, samples[i]))})
        rad = np.asarray(aj.sky_radiance(dirs, sun, p, model))
        preds.append(rad[np.arange(len(col)), col] * scale)
    preds = np.asarray(preds)
    ang = np.degrees(np.arccos(np.clip(np.asarray(dirs) @ np.asarray(sun), -1, 1)))
    fig, ax = plt.subplots(figsize=(8, 5))
    for j, w in enumerate(model.wavelengths_nm):
        sel = np.flatnonzero(col == j)
        o = np.argsort(ang[sel])
        s = sel[o]
        lo, hi = np.percentile(preds[:, s], [16, 84], axis=0)
        ax.fill_between(ang[s], lo, hi, alpha=0.3)
        ax.plot(ang[s], sp.radiance[s], ".", ms=3, label=f"{w:g} nm")
    ax.set_yscale("log")
    ax.set_xlabel("scattering angle (deg)")
    ax.set_ylabel(sc.radiance_units or "radiance")
    ax.legend(fontsize=7, ncol=2)
    out = a.out or a.fit_dir / "posterior_predictive.png"
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
