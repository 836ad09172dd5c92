#!/usr/bin/env python
"""Convert the Haifa all-sky raw Bayer frame into a linear RGB EXR + mask + scene JSON.

Usage:
    python examples/haifa_allsky_to_linear.py [OUT_DIR] [--src ../shared/data/external/technion-allsky-image]

Input: ``raw_bayer_rggb_1600x1200.png`` (8-bit raw RGGB; R at [0,0], B at [1,1]),
``metadata.json`` (OpenCV fisheye K, D for the full frame; extrinsic R). Output in OUT_DIR:

* ``haifa_2016-10-19T113202Z.exr``: 800x600 linear RGB (float32), made by 2x2
  binning (R, mean(G1, G2), B) after subtracting a black level. The black
  level is estimated per Bayer phase as the median DN of the unexposed border
  (pixels more than 700 px from the image-circle centre, well outside the
  ~622 px circle) - about 2-3 DN. Values are (DN - black) / 255, i.e. relative
  linear units; ``"calibrated": false`` (an exposure scale is fitted). Note the
  R and B samples sit +-0.25 half-res pixel off the binned pixel centre.
* ``..._mask.png``: 255 = use. Kept: view zenith <= 80 deg, more than 12 deg
  from the sun (the shaded sun and its aureole), off the sun-shade arm (a
  band of +-6.5 deg about the great circle fitted to 8 arm-centreline pixels
  read off this frame, ARM_CENTRELINE_PX, from the arm tip through the sun to
  the horizon), not dark (the sun-shade arm,
  trees: DN - black below 35 % of the median sky, grown by 3 px) and not bright
  (buildings: luminance above 5 x the median sky, grown by 3 px).
* ``..._scene.json``: a ``fisheye-kannala-brandt`` camera for the half-res
  image, the sun from the capture time and place, ``color.space``
  ``linear-srgb``. The sensor (IDS UI-155xLE-C) has no sensitivity set in
  colour-science, so its raw RGB is treated as approximately linear sRGB;
  the digitized QE curves are listed under ``_camera_qe`` (a comment key: not read by the fit) for a later,
  better colour model.

Geometry. metadata.json's world frame is x = north, y = west, z = up, with
v = R s and theta = arccos v_z, phi = atan2(-v_y, v_x), pixel = c + f td (cos phi,
sin phi) in OpenCV pixel coordinates (integer = pixel centre). The project
frame is x = east, y = north, z = up and the camera frame x = image-right,
y = image-down, z = optical axis, with pixel centres at (col + 0.5, row + 0.5).
So s_cn = P s with P = [[0,1,0],[-1,0,0],[0,0,1]], the camera frame is
c = diag(1,-1,1) v, and ``rotation = diag(1,-1,1) @ R @ P``. Its determinant is
-1: the raw frame is mirror-imaged (with north up, east is on the right, as
if seen from above); the matrix is orthogonal, so camera_dir = rotation @ d and
d = rotation.T @ camera_dir still hold. Half resolution: fx/2, fy/2 and
c_half = (c_opencv + 0.5) / 2 (continuous coordinates, edges at integers).
Check: the sun (zenith 52.59, azimuth 220.73) lands at ~(468, 410) in the full
frame (OpenCV), i.e. ~(234.4, 205.5) in the half-res image, on the arm.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from fitting import InputError, solar_position

DEFAULT_SRC = pathlib.Path(__file__).resolve().parents[2] / "shared" / "data" / "external" / "technion-allsky-image"
P_ENU_TO_NWU = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
FLIP_Y = np.diag([1.0, -1.0, 1.0])
CAPTURE_TIME = "2016-10-19T11:32:02.613Z"
# sun-shade arm: centreline pixels (half-res, continuous coords) read off this frame; the first is the tip
ARM_TIP_PX = (242.0, 365.0)
ARM_CENTRELINE_PX = ((244, 150), (233, 250), (235, 300), (239, 340), (242, 358), (271, 100), (293, 60), (326, 20))
ARM_HALF_WIDTH_DEG = 6.5


def arm_mask(cam: dict, d: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """True on the sun-shade arm: near the great circle through the arm centreline, beyond the tip."""
    pts = np.array(ARM_CENTRELINE_PX, float)
    u = kb_unproject(cam, pts[:, 0], pts[:, 1])
    n = np.linalg.svd(u)[2][-1]
    tip = kb_unproject(cam, np.array(ARM_TIP_PX[0]), np.array(ARM_TIP_PX[1]))
    e1 = tip - (tip @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    if sun @ e2 < 0:
        e2 = -e2
    off = np.degrees(np.arcsin(np.clip(d @ n, -1, 1)))
    along = np.degrees(np.arctan2(d @ e2, d @ e1))
    return (np.abs(off) < ARM_HALF_WIDTH_DEG) & (along > -4.0)


def world_dir(zenith_deg, azimuth_deg) -> np.ndarray:
    """Unit vector (x east, y north, z up) for zenith/azimuth (clockwise from north) in degrees."""
    z, a = np.radians(zenith_deg), np.radians(azimuth_deg)
    return np.stack([np.sin(z) * np.sin(a), np.sin(z) * np.cos(a), np.cos(z)], axis=-1)


def kb_project(cam: dict, d: np.ndarray) -> np.ndarray:
    """Project world directions (..., 3) with a scene-format fisheye-kannala-brandt dict -> (..., 2) (col, row)."""
    c = np.asarray(d) @ np.asarray(cam["rotation"]).T
    th = np.arctan2(np.hypot(c[..., 0], c[..., 1]), c[..., 2])
    ph = np.arctan2(c[..., 1], c[..., 0])
    k1, k2, k3, k4 = cam["k"]
    td = th * (1 + k1 * th**2 + k2 * th**4 + k3 * th**6 + k4 * th**8)
    return np.stack([cam["cx"] + cam["fx"] * td * np.cos(ph), cam["cy"] + cam["fy"] * td * np.sin(ph)], axis=-1)


def kb_unproject(cam: dict, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """World directions (x east, y north, z up) of pixel positions (continuous coordinates)."""
    mx, my = (cols - cam["cx"]) / cam["fx"], (rows - cam["cy"]) / cam["fy"]
    td = np.hypot(mx, my)
    k1, k2, k3, k4 = cam["k"]
    th = td.copy()
    for _ in range(20):
        t2 = th * th
        f = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - td
        df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        th = np.clip(th - f / df, 0.0, np.pi)
    s = np.where(td > 0, np.sin(th) / np.where(td > 0, td, 1.0), 1.0)
    c = np.stack([s * mx, s * my, np.cos(th)], axis=-1)
    return c @ np.asarray(cam["rotation"])  # = rotation.T @ c per pixel


def opencv_sun_pixel(meta: dict, zenith_deg: float, azimuth_deg: float) -> np.ndarray:
    """Sun pixel in the FULL frame with metadata.json's own convention (OpenCV coords)."""
    intr = meta["intrinsics_opencv_fisheye_fullres_from_.calibration_data.dat"]
    K, D = np.array(intr["K"]), intr["D"]
    R = np.array(meta["extrinsic_rotation_R_from_.extrinsic_data.npy"])
    e, a = np.radians(90.0 - zenith_deg), np.radians(azimuth_deg)
    v = R @ np.array([np.cos(e) * np.cos(a), -np.cos(e) * np.sin(a), np.sin(e)])
    th, ph = np.arccos(v[2]), np.arctan2(-v[1], v[0])
    td = th * (1 + D[0] * th**2 + D[1] * th**4 + D[2] * th**6 + D[3] * th**8)
    return np.array([K[0, 2] + K[0, 0] * td * np.cos(ph), K[1, 2] + K[1, 1] * td * np.sin(ph)])


def halfres_camera(meta: dict) -> dict:
    intr = meta["intrinsics_opencv_fisheye_fullres_from_.calibration_data.dat"]
    K = np.array(intr["K"])
    R = np.array(meta["extrinsic_rotation_R_from_.extrinsic_data.npy"])
    rot = FLIP_Y @ R @ P_ENU_TO_NWU
    return {"model": "fisheye-kannala-brandt", "width": 800, "height": 600,
            "fx": K[0, 0] / 2, "fy": K[1, 1] / 2, "cx": (K[0, 2] + 0.5) / 2, "cy": (K[1, 2] + 0.5) / 2,
            "k": [float(x) for x in intr["D"]], "rotation": rot.tolist()}


def _read_raw(path: pathlib.Path) -> np.ndarray:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"cannot read {path}: {oiio.geterror()}", "check the shared data folder")
    a = inp.read_image(oiio.UNKNOWN)
    inp.close()
    a = np.asarray(a)
    return a[:, :, 0] if a.ndim == 3 else a


def _grow(m: np.ndarray, n: int) -> np.ndarray:
    out = m.copy()
    for _ in range(n):
        g = out.copy()
        g[1:] |= out[:-1]; g[:-1] |= out[1:]; g[:, 1:] |= out[:, :-1]; g[:, :-1] |= out[:, 1:]
        out = g
    return out


def _write(path: pathlib.Path, arr: np.ndarray, typ, attrs: dict | None = None) -> None:
    import OpenImageIO as oiio

    if arr.ndim == 2:
        arr = arr[:, :, None]  # OpenImageIO 3.2 mis-writes 2-D arrays; give (H, W, 1)
    arr = np.ascontiguousarray(arr)
    h, w, nch = arr.shape
    spec = oiio.ImageSpec(w, h, nch, typ)
    for k, v in (attrs or {}).items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise InputError(f"cannot write {path}: {oiio.geterror()}", "give a writable output folder")
    ok = out.write_image(arr)
    out.close()
    if not ok:
        raise InputError(f"cannot write {path}: {oiio.geterror()}", "give a writable output folder")


def convert(out_dir, src=DEFAULT_SRC) -> dict:
    """Run the conversion; returns paths, the black levels and the sun pixels (half-res)."""
    src, out = pathlib.Path(src), pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = json.loads((src / "metadata.json").read_text())
    raw = _read_raw(src / "raw_bayer_rggb_1600x1200.png").astype(np.float64)
    if raw.shape != (1200, 1600):
        raise InputError(f"raw frame is {raw.shape[1]}x{raw.shape[0]}, expected 1600x1200", "use the original file")
    cam = halfres_camera(meta)
    cm = meta["capture_metadata_from_pkl"]
    zen, az = solar_position(CAPTURE_TIME, cm["latitude"], cm["longitude"], cm["altitude"])

    # black level per Bayer phase, from the unexposed border
    yy, xx = np.mgrid[0:1200, 0:1600]
    border = np.hypot(xx - 811.0, yy - 593.0) > 700.0
    phases = {"R": (0, 0), "G1": (0, 1), "G2": (1, 0), "B": (1, 1)}
    black = {k: float(np.median(raw[r::2, c::2][border[r::2, c::2]])) for k, (r, c) in phases.items()}
    ch = {k: raw[r::2, c::2] - black[k] for k, (r, c) in phases.items()}
    rgb = np.stack([ch["R"], 0.5 * (ch["G1"] + ch["G2"]), ch["B"]], axis=-1) / 255.0

    # mask
    cols, rows = np.meshgrid(np.arange(800) + 0.5, np.arange(600) + 0.5)
    d = kb_unproject(cam, cols, rows)
    vz = np.degrees(np.arccos(np.clip(d[..., 2], -1, 1)))
    sun = world_dir(zen, az)
    sun_sep = np.degrees(np.arccos(np.clip(d @ sun, -1, 1)))
    lum = rgb.mean(axis=-1)
    sky = (vz <= 80.0) & (sun_sep > 12.0) & ~arm_mask(cam, d, sun)
    med = float(np.median(lum[sky]))
    dark = _grow(lum < 0.35 * med, 3)
    bright = _grow(lum > 5.0 * med, 3)
    mask = sky & ~dark & ~bright

    stem = "haifa_2016-10-19T113202Z"
    exr, png, scene_p = out / f"{stem}.exr", out / f"{stem}_mask.png", out / f"{stem}_scene.json"
    import OpenImageIO as oiio
    _write(exr, rgb.astype(np.float32), oiio.FLOAT,
           {"atmos:source": "technion-allsky-image raw_bayer_rggb_1600x1200.png, 2x2 binned",
            "atmos:black_level_dn": json.dumps(black), "atmos:capture_time": CAPTURE_TIME})
    _write(png, (mask * 255).astype(np.uint8), oiio.UINT8)
    qe = sorted(str(p) for p in (src / "camera_QE").glob("*.csv"))
    scene = {
        "sun": {"time": CAPTURE_TIME, "latitude_deg": cm["latitude"], "longitude_deg": cm["longitude"],
                "altitude_m": cm["altitude"]},
        "camera": cam,
        "color": {"space": "linear-srgb", "encoding": "linear"},
        "mask": png.name,
        "calibrated": False,
        "_camera_qe": qe,
        "_note": ("Haifa all-sky frame (IDS UI-155xLE-C raw RGGB, 8-bit, 164.2 us). 2x2 binned, black level "
                  f"{black} DN subtracted, /255. Raw camera RGB treated as linear sRGB (approximation). "
                  "rotation has det -1: the raw frame is mirrored (see examples/haifa_allsky_to_linear.py)."),
    }
    scene_p.write_text(json.dumps(scene, indent=2) + "\n", encoding="utf-8")
    full = opencv_sun_pixel(meta, zen, az)
    return {"image": exr, "mask": png, "scene": scene_p, "black_level_dn": black,
            "sun_zenith_deg": zen, "sun_azimuth_deg": az, "sun_pixel_halfres": kb_project(cam, sun),
            "sun_pixel_fullres_opencv": full, "mask_fraction": float(mask.mean())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", default="haifa_out")
    ap.add_argument("--src", default=str(DEFAULT_SRC), help="the technion-allsky-image folder")
    a = ap.parse_args(argv)
    try:
        r = convert(a.out_dir, a.src)
    except (InputError, OSError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {r['image']}, {r['mask']}, {r['scene']}")
    print(f"black level (DN): {r['black_level_dn']}; mask keeps {100 * r['mask_fraction']:.1f} % of pixels")
    print(f"sun zenith {r['sun_zenith_deg']:.2f}, azimuth {r['sun_azimuth_deg']:.2f} deg -> half-res pixel "
          f"({r['sun_pixel_halfres'][0]:.1f}, {r['sun_pixel_halfres'][1]:.1f}); full-res OpenCV "
          f"({r['sun_pixel_fullres_opencv'][0]:.1f}, {r['sun_pixel_fullres_opencv'][1]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
