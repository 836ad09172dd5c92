"""Synthetic RAW round trip (issue 11's target): a multiply scattered sky through known QE curves,
mosaicked (RGGB), with black level, shot and read noise and 12-bit clipping, as a bracket of 3
exposures, fitted back with the defaults of ``fitting.fit_image``.

The sky: an all-sky equidistant fisheye sensor of ``--sensor`` x ``--sensor`` pixels (binned 2x2 by
the reader), sun at zenith 50 deg / azimuth 135 deg (in view: the aureole clips the long exposure),
AOD(550) 0.20 and v 3.3 (alpha(440/870) about 1.3), other parameters at their defaults, rendered with
``Model(nodes=8, multiple_scattering="sos", spectral="camera", camera=<the QE curves>,
solar="astm-g173")`` at the sensor's resolution, each sensor pixel taking its CFA colour. The sensor:
10000 e- at full scale, black level 64 DN, white level 4095 DN, read noise 2 DN; exposures
0.25, 1 and 4 ms (the 1 ms frame puts the median sky at ~30 % of full scale). The QE curves
(Gaussian-like, with the red channel's blue leak of real Bayer filters) are written as a
``wavelength_nm,red,green,blue`` CSV; the frames as ``.npy`` mosaics; the scene names them with
``frames``, ``color.cfa``, the levels and the full-sensor camera (scaled by the reader).

Target: alpha(440/870) within 0.2 and AOD(550) within 15 % of the truth.

Usage:
    python -m benchmarks.raw_round_trip [--sensor 192] [--seed 11] [--out benchmarks/results/raw_round_trip.md]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
SUN = {"zenith_deg": 50.0, "azimuth_deg": 135.0}
AOD550, V = 0.20, 3.3
FULL_WELL_E, BLACK_DN, WHITE_DN, READ_NOISE_DN = 10000.0, 64.0, 4095.0, 2.0
EXPOSURES_S = (0.25e-3, 1e-3, 4e-3)
MEDIAN_FULL_SCALE_AT_1MS = 0.3


def qe_curves():
    """(wavelength_nm, red, green, blue): smooth, overlapping, percent QE (a red blue-leak as real CFAs have)."""
    import numpy as np

    wl = np.arange(390.0, 731.0, 10.0)
    g = lambda mu, s: np.exp(-0.5 * ((wl - mu) / s) ** 2)  # noqa: E731
    red = 38 * g(605, 35) + 3 * g(450, 25)
    green = 40 * g(535, 40)
    blue = 36 * g(460, 30) + 2 * g(600, 40)
    return wl, red, green, blue


def make_bracket(folder: pathlib.Path, sensor: int, seed: int):
    """Write the QE CSV, the 3 mosaics and the scene; return (scene path, first frame, truth dict)."""
    import numpy as np

    import atmos_jax as aj
    import fitting

    wl, red, green, blue = qe_curves()
    qe = folder / "qe.csv"
    qe.write_text("wavelength_nm,red,green,blue\n" + "\n".join(
        f"{w:g},{r:.6g},{g:.6g},{b:.6g}" for w, r, g, b in zip(wl, red, green, blue)) + "\n")
    response, _ = fitting.read_camera_response(qe)
    camera = {"model": "fisheye-equidistant", "width": sensor, "height": sensor, "cx": sensor / 2,
              "cy": sensor / 2, "radius_px": sensor / 2}
    c = AOD550 / float(fitting.aod_per_unit_c(V, aj.Params().K))
    params = aj.Params(c=c, v=V)
    model = aj.Model(nodes=8, multiple_scattering="sos", spectral="camera", camera=response, solar="astm-g173")
    t0 = time.perf_counter()
    sky = np.asarray(aj.render(aj.camera_from_dict(camera), aj.sun_direction(SUN["zenith_deg"], SUN["azimuth_deg"]),
                               params, model))
    render_s = time.perf_counter() - t0
    cfa = np.array([[0, 1], [1, 2]])  # RGGB
    rows, cols = np.mgrid[0:sensor, 0:sensor]
    mono = np.take_along_axis(sky, cfa[rows % 2, cols % 2][..., None], axis=2)[..., 0]  # the CFA's colour per pixel
    inside = mono > 0
    scale = MEDIAN_FULL_SCALE_AT_1MS / np.median(mono[inside]) / 1e-3  # full scale per (radiance * second)
    rng = np.random.default_rng(seed)
    frames, saturated = [], []
    for i, t in enumerate(EXPOSURES_S):
        electrons = rng.poisson(np.clip(mono * scale * t, 0, 50) * FULL_WELL_E)
        dn = BLACK_DN + electrons / FULL_WELL_E * (WHITE_DN - BLACK_DN) + READ_NOISE_DN * rng.standard_normal(mono.shape)
        dn = np.clip(np.round(dn), 0, WHITE_DN).astype(np.uint16)
        saturated.append(float(np.mean(dn[inside] >= WHITE_DN)))
        np.save(folder / f"frame{i}.npy", dn)
        frames.append({"file": f"frame{i}.npy", "exposure_s": t, "iso": 100})
    scene = folder / "scene.json"
    scene.write_text(json.dumps({"sun": SUN, "camera": camera, "frames": frames,
                                 "color": {"space": "camera", "response": "qe.csv", "cfa": "RGGB",
                                           "black_level": BLACK_DN, "white_level": WHITE_DN}}, indent=1))
    truth = {"aod550": AOD550, "alpha_440_870": float(aj.angstrom_exponent(params)), "v": V, "c": c,
             "saturated_fraction_per_frame": saturated, "render_s": render_s}
    return scene, folder / "frame0.npy", truth


def run(sensor: int, seed: int) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import fitting

    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        scene, first, truth = make_bracket(folder, sensor, seed)
        t0 = time.perf_counter()
        inputs = fitting.load_image_inputs(first, scene)
        read_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = fitting.fit_image(inputs)
        fit_s = time.perf_counter() - t0
        d = res.to_dict() if hasattr(res, "to_dict") else None
    derived = (d or {}).get("derived", {})
    alpha = derived.get("angstrom_exponent", {})
    aod = derived.get("aod", {}).get("550", {})
    out = {"sensor": sensor, "seed": seed, "truth": truth, "read_merge_s": read_s, "fit_s": fit_s,
           "status": (d or {}).get("status"), "model": {k: (d or {}).get("model", {}).get(k) for k in
                                                        ("geometry", "nodes", "multiple_scattering")},
           "alpha": alpha, "aod550": aod, "free": (d or {}).get("free"),
           "reduced_chi2": (d or {}).get("diagnostics", {}).get("reduced_chi2"),
           "sensor_facts": {k: inputs.scene.sensor.get(k) for k in ("pixels_without_usable_frame", "camera")}}
    out["alpha_error"] = alpha.get("value", float("nan")) - truth["alpha_440_870"]
    out["aod550_rel_error"] = aod.get("value", float("nan")) / truth["aod550"] - 1.0
    out["met"] = abs(out["alpha_error"]) <= 0.2 and abs(out["aod550_rel_error"]) <= 0.15
    return out


def read_timing(repeats: int = 3) -> dict:
    """Seconds and peak memory of ``fitting.load_image_inputs`` on a 24-megapixel (6000 x 4000) 14-bit RGGB
    ``.npy`` mosaic with a full-sensor fisheye camera: read, bin 2x2, saturation, camera scaling, checks.
    (No real camera RAW file is at hand: LibRaw's own decode time comes on top for CR2/NEF/ARW files.)"""
    import resource

    import numpy as np

    import fitting

    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        rng = np.random.default_rng(0)
        np.save(folder / "big.npy", rng.integers(512, 16383, (4000, 6000), dtype=np.uint16))
        cam = {"model": "fisheye-equidistant", "width": 6000, "height": 4000, "cx": 3000.0, "cy": 2000.0,
               "radius_px": 2000.0}
        (folder / "scene.json").write_text(json.dumps({"sun": SUN, "camera": cam, "color": {
            "space": "linear-srgb", "cfa": "RGGB", "black_level": 512, "white_level": 16383}}))
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            inputs = fitting.load_image_inputs(folder / "big.npy", folder / "scene.json")
            times.append(time.perf_counter() - t0)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"sensor": [4000, 6000], "binned": list(inputs.image.shape), "seconds": times,
            "peak_rss_mib": peak, "rss_before_mib": before}


def write_markdown(r: dict, path: pathlib.Path) -> None:
    t = r["truth"]
    lines = [
        "# Synthetic RAW round trip (issue 11 target)", "",
        "`python -m benchmarks.raw_round_trip` (see its docstring): a multiply scattered sky (sos) through known",
        "QE curves, RGGB mosaic, black 64 DN, white 4095 DN, 10000 e- full scale, read noise 2 DN, bracket of",
        f"{', '.join(f'{t * 1e3:g}' for t in EXPOSURES_S)} ms, sun in view; fitted with `fitting.fit_image` defaults.", "",
        f"- sensor {r['sensor']} x {r['sensor']} (binned {r['sensor'] // 2} x {r['sensor'] // 2}), seed {r['seed']}",
        f"- saturated share of the sky samples per frame: {', '.join(f'{s:.1%}' for s in t['saturated_fraction_per_frame'])}",
        f"- pixels without a usable frame after the merge: {r['sensor_facts']['pixels_without_usable_frame']}",
        f"- status: {r['status']}; model: {r['model']}; free: {r['free']}; reduced chi2 {r['reduced_chi2']}",
        "", "| quantity | truth | fitted | std | error | target |", "|---|---|---|---|---|---|",
        f"| alpha(440/870) | {t['alpha_440_870']:.3f} | {r['alpha'].get('value', float('nan')):.3f} | "
        f"{r['alpha'].get('std', float('nan')):.3f} | {r['alpha_error']:+.3f} | within 0.2 |",
        f"| AOD(550) | {t['aod550']:.3f} | {r['aod550'].get('value', float('nan')):.4f} | "
        f"{r['aod550'].get('std', float('nan')):.4f} | {r['aod550_rel_error']:+.1%} | within 15 % |", "",
        f"Target met: **{'yes' if r['met'] else 'no'}**. Times (this machine): render {t['render_s']:.1f} s, read + "
        f"bin + merge {r['read_merge_s']:.2f} s, fit {r['fit_s']:.1f} s (compiles included).", ""]
    path.write_text("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensor", type=int, default=192, help="sensor width = height in pixels (even)")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "results" / "raw_round_trip.md")
    ap.add_argument("--read-timing", action="store_true",
                    help="only time reading a 24-megapixel mosaic (writes raw_read_timing.md beside --out)")
    a = ap.parse_args(argv)
    if a.read_timing:
        t = read_timing()
        text = ("# Reading a 24-megapixel Bayer mosaic\n\n`python -m benchmarks.raw_round_trip --read-timing`: "
                "`fitting.load_image_inputs` on a 6000 x 4000 uint16 RGGB `.npy` mosaic (read, 2x2 binning to "
                f"{t['binned'][1]} x {t['binned'][0]}, per-channel saturation, camera scaling, checks): "
                f"{', '.join(f'{x:.2f}' for x in t['seconds'])} s (3 calls in one process; the first includes importing "
                "jax and atmos_jax and building the camera); peak RSS {t['peak_rss_mib']:.0f} MiB "
                f"(process before: {t['rss_before_mib']:.0f} MiB). Target: under 2 s. A camera RAW file adds LibRaw's "
                "decode (not measured here: no RAW file at hand).\n")
        a.out.with_name("raw_read_timing.md").write_text(text)
        print(text)
        return 0
    r = run(a.sensor, a.seed)
    print(json.dumps(r, indent=1, default=str))
    write_markdown(r, a.out)
    a.out.with_suffix(".json").write_text(json.dumps(r, indent=1, default=str) + "\n")
    print("wrote", a.out)
    return 0 if r["met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
