#!/usr/bin/env python
"""The Technion all-sky frame end to end: raw Bayer .mat + QE curves + fisheye intrinsics -> a fit, beside
our own fit of the AERONET almucantar taken in the same minutes.

Usage:
    python examples/technion_raw_fit.py [OUT_DIR] [--src ../shared/data/external/technion-allsky-image]
        [--alm ../shared/data/external/aeronet-technion-haifa/data/aeronet/2016_10/161001_161031_Technion_Haifa_IL.alm]
        [--no-aeronet] [--ir-cut NM] [--sky-masks]

What it does (every step a documented command or API call):

1. ``examples/haifa_allsky_to_linear.py``'s ``convert`` gives the sky mask of the 800x600 binned frame
   (view zenith <= 80 deg, 12 deg about the sun, the sun-shade arm, dark and bright regions) and the
   black level per Bayer position from the unexposed border (2-3 DN).
2. A scene file ``technion_raw_scene.json`` that fits the RAW data themselves: the ``.mat`` mosaic
   (``color.cfa: "RGGB"``, ``mat_key: "img_array"``, those black levels, ``white_level: 255``: the frame
   is 8-bit), binned 2x2 by the reader; ``color.space: "camera"`` with the camera's datasheet QE curves
   (``color.response``, one file per channel); the OpenCV-fisheye intrinsics of the FULL 1600x1200
   sensor (``fx, fy`` of K; ``cx, cy`` = K's + 0.5, continuous coordinates) with the extrinsic rotation
   (``rotation = diag(1,-1,1) @ R @ P``, see the converter's docstring), which the reader scales to the
   binned frame; the sun from the capture time and place; the observer at 331 m.
3. ``atmos-fit image <mat> --scene technion_raw_scene.json --out OUT/camera_fit`` (defaults: c, v, g
   free as the aureole allows, exposure profiled, model and multiple scattering chosen for the scene).
4. ``atmos-fit aeronet <alm> --time 2016-10-19T11:26:51Z --out OUT/aeronet_fit``: the almucantar sequence
   of 11:26:51-11:32:34 UTC (no direct-sun file of October 2016 is in the shared data: sky radiances only).
5. ``OUT/comparison.md``: AOD(500), AOD(550), alpha(440/870) of both, and the targets of issue 11
   (AOD(500) within 0.05, alpha within 0.3).

``--sky-masks`` fits once more with the clouds and occluders that ``fitting.sky_masks`` finds against the
first fit's clear sky removed (mask PNGs and result.json in ``OUT/camera_fit_masked``).

``--ir-cut NM`` multiplies the datasheet curves (sensor only, 400-1046 nm) by an ideal IR-cut edge at NM
(40 nm wide): IDS colour cameras are usually fitted with an IR-cut filter (not verified for this unit),
which the sensor's datasheet QE does not include.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import haifa_allsky_to_linear as haifa  # noqa: E402  (the sibling example: mask, black levels, geometry)

DEFAULT_ALM = (HERE.parents[1] / "shared" / "data" / "external" / "aeronet-technion-haifa" / "data" / "aeronet" /
               "2016_10" / "161001_161031_Technion_Haifa_IL.alm")
ALM_TIME = "2016-10-19T11:26:51Z"


def fullres_camera(meta: dict) -> dict:
    """The scene-format fisheye-kannala-brandt camera of the full 1600x1200 sensor (continuous coordinates)."""
    intr = meta["intrinsics_opencv_fisheye_fullres_from_.calibration_data.dat"]
    K = np.array(intr["K"])
    R = np.array(meta["extrinsic_rotation_R_from_.extrinsic_data.npy"])
    rot = haifa.FLIP_Y @ R @ haifa.P_ENU_TO_NWU
    return {"model": "fisheye-kannala-brandt", "width": 1600, "height": 1200,
            "fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]) + 0.5, "cy": float(K[1, 2]) + 0.5,
            "k": [float(x) for x in intr["D"]], "rotation": rot.tolist()}


def ir_cut_curves(src: pathlib.Path, out: pathlib.Path, edge_nm: float, width_nm: float = 40.0) -> dict:
    """Per-channel QE files: the datasheet curves times an IR-cut filter (1 below edge - width/2, 0 above
    edge + width/2, linear between), written to ``out``; a hypothesis test, not a measured filter."""
    files = {}
    for c in ("red", "green", "blue"):
        rows = [ln.split(",") for ln in (src / "camera_QE" / f"UI-1551LE-C_QE-{c}_auto.csv").read_text().splitlines()
                if ln.strip()]
        wl, qe = np.array([float(r[0]) for r in rows]), np.array([float(r[1]) for r in rows])
        t = np.clip((edge_nm + width_nm / 2 - wl) / width_nm, 0.0, 1.0)
        files[c] = str(out / f"qe_{c}_ircut{edge_nm:g}.csv")
        pathlib.Path(files[c]).write_text("".join(f"{w:.4f},{q:.6g}\n" for w, q in zip(wl, qe * t)))
    return files


def write_scene(out: pathlib.Path, src: pathlib.Path, ir_cut_nm: float | None = None):
    conv = haifa.convert(out / "linear", src)
    meta = json.loads((src / "metadata.json").read_text())
    cm = meta["capture_metadata_from_pkl"]
    b = conv["black_level_dn"]
    qe = src / "camera_QE"
    response = ({c: str(qe / f"UI-1551LE-C_QE-{c}_auto.csv") for c in ("red", "green", "blue")}
                if ir_cut_nm is None else ir_cut_curves(src, out, ir_cut_nm))
    scene = {
        "sun": {"time": haifa.CAPTURE_TIME, "latitude_deg": cm["latitude"], "longitude_deg": cm["longitude"]},
        "observer": {"altitude_m": float(cm["altitude"])},
        "camera": fullres_camera(meta),
        "color": {"space": "camera",
                  "response": response,
                  "cfa": "RGGB", "mat_key": "img_array", "white_level": 255,
                  "black_level": [b["R"], b["G1"], b["G2"], b["B"]]},
        "mask": str(conv["mask"]),
        "calibrated": False,
        "_note": ("IDS UI-155xLE-C raw RGGB, 8-bit, exposure 164.2 us, gain 0 dB; black levels from the unexposed "
                  "border (examples/haifa_allsky_to_linear.py); QE curves digitised from the IDS datasheet "
                  "(400-1046 nm; the model integrates 360-830 nm)."),
    }
    path = out / "technion_raw_scene.json"
    path.write_text(json.dumps(scene, indent=1) + "\n")
    return path, src / "1476876720.0_2016_10_19_11_32_00_2.mat", conv


def _aods(result: dict) -> dict:
    import atmos_jax as aj

    est = {k: v["value"] for k, v in result["estimates"].items()}
    p = aj.Params(c=est["c"], v=est["v"], K=est["K"], p_n=est["p_n"], g=est["g"], aerosol_ssa=est["aerosol_ssa"],
                  ground_albedo=est["ground_albedo"])
    d = result["derived"]
    return {"aod500": float(aj.aerosol_optical_depth(p, 500e-9)), "aod550": d["aod"]["550"]["value"],
            "aod550_std": d["aod"]["550"]["std"], "alpha": d["angstrom_exponent"]["value"],
            "alpha_std": d["angstrom_exponent"]["std"], "status": result["status"],
            "reduced_chi2": result["diagnostics"].get("reduced_chi2"),
            "free": result.get("free"), "warnings": result["diagnostics"].get("warnings", [])}


def refit_with_sky_masks(mat, scene, folder: pathlib.Path) -> dict:
    """Fit, mask clouds and occluders against the fitted clear sky, write the masks, fit again (API calls)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import fitting

    inputs = fitting.load_image_inputs(mat, scene)
    first = fitting.fit_image(inputs)
    masks = fitting.sky_masks(first, inputs.usable)
    fitting.write_mask_images(masks, folder)
    second = fitting.fit_image(fitting.without_masked(inputs, masks))
    d = second.to_dict()
    d["observation"]["sky_masks"] = masks["facts"]
    fitting.write_json(folder / "result.json", d)
    print(f"sky masks: {masks['facts']}; wrote {folder / 'result.json'}")
    return _aods(d)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", default="technion_out")
    ap.add_argument("--src", default=str(haifa.DEFAULT_SRC), help="the technion-allsky-image folder")
    ap.add_argument("--alm", default=str(DEFAULT_ALM), help="the AERONET almucantar file of October 2016")
    ap.add_argument("--no-aeronet", action="store_true", help="fit the camera frame only")
    ap.add_argument("--sky-masks", action="store_true",
                    help="after the camera fit, mask clouds and occluders against its fitted clear sky "
                         "(fitting.sky_masks; PNGs in OUT/camera_fit_masked) and fit again")
    ap.add_argument("--ir-cut", type=float, default=None, metavar="NM",
                    help="multiply the datasheet QE curves by an ideal IR-cut filter edge at NM (a hypothesis test)")
    a = ap.parse_args(argv)
    out, src = pathlib.Path(a.out_dir), pathlib.Path(a.src)
    out.mkdir(parents=True, exist_ok=True)
    from fitting.cli import main as atmos_fit

    scene, mat, conv = write_scene(out, src, a.ir_cut)
    print(f"wrote {scene}; black level (DN) {conv['black_level_dn']}; mask keeps {conv['mask_fraction']:.1%}")
    rc = atmos_fit(["image", str(mat), "--scene", str(scene), "--out", str(out / "camera_fit"), "--force"])
    if rc != 0:
        return rc
    label = "camera (RAW, datasheet QE)" if a.ir_cut is None else f"camera (RAW, QE x IR-cut at {a.ir_cut:g} nm)"
    rows = {label: _aods(json.loads((out / "camera_fit" / "result.json").read_text()))}
    if a.sky_masks:
        rows[label + ", cloud/occluder masked"] = refit_with_sky_masks(mat, scene, out / "camera_fit_masked")
    if not a.no_aeronet:
        rc = atmos_fit(["aeronet", a.alm, "--time", ALM_TIME, "--out", str(out / "aeronet_fit"), "--force"])
        if rc != 0:
            return rc
        rows["AERONET almucantar (our fit)"] = _aods(json.loads((out / "aeronet_fit" / "result.json").read_text()))
    lines = ["| fit | AOD(500) | AOD(550) | alpha(440/870) | reduced chi2 | status |", "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['aod500']:.3f} | {r['aod550']:.3f} +- {r['aod550_std']:.3f} | "
                     f"{r['alpha']:.2f} +- {r['alpha_std']:.2f} | {r['reduced_chi2']:.2f} | {r['status']} |")
    alm = rows.get("AERONET almucantar (our fit)")
    if alm is not None:
        lines.append("")
        for name, cam in rows.items():
            if cam is not alm:
                lines.append(f"{name}: AOD(500) difference {cam['aod500'] - alm['aod500']:+.3f} (target within 0.05), "
                             f"alpha difference {cam['alpha'] - alm['alpha']:+.2f} (target within 0.3).")
    text = "\n".join(lines) + "\n"
    (out / "comparison.md").write_text(text)
    (out / "comparison.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
