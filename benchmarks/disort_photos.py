"""Synthetic sky photographs made from the DISORT reference skies (issue 15).

Independent of atmos_jax's own spectral pipeline: atmos_jax is used only for
the camera geometry (``camera_from_dict(...).directions()`` / ``valid_mask()``),
so the scene.json written beside each photo describes exactly the camera that
made it. Everything else is numpy + colour-science + OpenImageIO:

1. Geometry. Per pixel the world direction gives the view zenith
   ``vza = acos(z)`` and ``raz = |view azimuth - sun azimuth|`` folded into
   [0, 180] deg (azimuth clockwise from north: ``atan2(x east, y north)``).
   Pixels with vza > 88 deg (below the DISORT grid) and those within
   ``SUN_MASK_DEG`` of the sun are masked (mask.png, 255 = use; value 0 there).
2. Radiance. Bilinear interpolation of log(DISORT radiance) in (vza, raz) per
   DISORT wavelength (400..870 nm, 8 values; 1/sr per unit TOA irradiance,
   diffuse sky only).
3. Spectrum. The per-TOA radiance ratio is interpolated linearly in
   (log wavelength, log radiance) onto 380-780 nm at 5 nm; below 400 nm the
   400-440 nm power law is extended (a gentle extrapolation). It is multiplied
   by the ASTM G173 AM0 solar spectrum (the repo's 1 nm table, box-averaged
   over each 5 nm cell) and integrated with colour-science's CIE 1931 2 deg
   CMFs (``colour.colorimetry.msds_to_XYZ_integration``, the solar spectrum as
   the illuminant, k = 1), then XYZ -> linear sRGB with ``colour.XYZ_to_RGB``
   (sRGB primaries, no chromatic adaptation / white balance: the camera
   records colorimetric linear sRGB of the sunlit sky).
4. Exposure and noise. The brightest usable pixel channel is set to
   ``u * FULL_WELL`` electrons with a seeded random ``u`` in [0.6, 0.95]
   (unknown exposure), then Poisson shot noise + Gaussian read noise
   (``READ_NOISE`` e-) per channel, clipped to [0, FULL_WELL] (saturation).
   The noise is applied to the linear sRGB channels directly.
5. Encodings (the same exposure, two files):
   * ``photo.exr``: float32 linear, ``electrons / FULL_WELL * s`` with a
     further seeded random scale ``s = 10**U(-1, 1)`` (EXR values carry no
     absolute scale); scene ``color = {"space": "linear-srgb", "encoding": "linear"}``.
   * ``photo.png``: ``electrons / FULL_WELL`` -> ``colour.cctf_encoding``
     (sRGB) -> round(255 x) uint8; scene ``color = {"space": "srgb"}``
     (decoded with the sRGB transfer function by the reader).

Cameras (``CAMERAS``): ``fisheye`` = 128x128 equidistant all-sky fisheye
looking up (radius 64 px = 90 deg, north up, east left); ``pinhole`` = 160x120,
65 deg horizontal FOV, pointing at elevation 30 deg and azimuth sun + 90 deg
(the sun and its aureole are out of view at every sun zenith 20-75 deg: the
classic "side of the sky" photograph).

Usage::

    python -m benchmarks.disort_photos [--out /tmp/disort_photos] [--cases ...] [--cameras ...]

writes ``OUT/<case>/<camera>/{photo.exr, photo.png, mask.png, scene_exr.json,
scene_png.json, truth.json}``. Deterministic (seeds from the case/camera names).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import zlib

import numpy as np

DISORT_DIR = pathlib.Path("/work/shared/data/reference/disort")
ASTM_CSV = pathlib.Path(__file__).resolve().parents[1] / "atmos_jax" / "data" / "astm_g173_am0_1nm.csv"
TARGET_CASES = [f"v3.5_aod{a}_sza{s}" for a in ("0.05", "0.15", "0.4") for s in (20, 50, 75)]
EXTRA_CASES = ["v3.5_aod0.15_sza50_alb0.2"]
SUN_AZIMUTH_DEG = 135.0   # sun in the south-east
SUN_MASK_DEG = 4.0        # photographer's mask around the sun (fitter adds its own 5 deg cone)
MAX_VZA_DEG = 88.0        # the DISORT grid ends here
FULL_WELL = 20000.0       # electrons at saturation
READ_NOISE = 5.0          # electrons rms
WL_NM = np.arange(380.0, 781.0, 5.0)

CAMERAS = {
    "fisheye": {"model": "fisheye-equidistant", "width": 128, "height": 128, "cx": 64.0, "cy": 64.0,
                "radius_px": 64.0, "fov_deg": 180.0, "north_deg": 0.0, "east": "left"},
    "pinhole": {"model": "pinhole", "width": 160, "height": 120, "hfov_deg": 65.0,
                "yaw_deg": (SUN_AZIMUTH_DEG + 90.0) % 360.0, "pitch_deg": 30.0, "roll_deg": 0.0},
}


def load_case(case: str) -> dict:
    """The arrays of one DISORT case (``<case>.npz``) as a dict of numpy arrays."""
    with np.load(DISORT_DIR / f"{case}.npz") as d:
        return {k: np.asarray(d[k]) for k in d.files}


def pixel_geometry(camera: dict, sun_azimuth_deg: float):
    """(vza_deg, raz_deg, valid) per pixel of a scene-format camera dict, via atmos_jax's camera."""
    import atmos_jax as aj

    cam = aj.camera_from_dict(camera)
    d = np.asarray(cam.directions(), dtype=np.float64)
    valid = np.asarray(cam.valid_mask(), bool)
    vza = np.degrees(np.arccos(np.clip(d[..., 2], -1.0, 1.0)))
    az = np.degrees(np.arctan2(d[..., 0], d[..., 1]))  # clockwise from north
    raz = np.abs((az - sun_azimuth_deg + 180.0) % 360.0 - 180.0)
    return vza, raz, valid


def scattering_angle_deg(vza, raz, sza):
    """Angle between the view direction and the sun (deg)."""
    v, r, s = np.radians(vza), np.radians(raz), np.radians(sza)
    c = np.cos(v) * np.cos(s) + np.sin(v) * np.sin(s) * np.cos(r)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def interpolate_radiance(data: dict, vza, raz) -> np.ndarray:
    """Bilinear interpolation of log radiance in (vza, raz): (..., 8) in 1/sr per TOA irradiance."""
    gv, gr = data["vza_deg"].astype(float), data["raz_deg"].astype(float)
    logL = np.log(np.maximum(data["radiance"].astype(float), 1e-30))  # (8, nv, nr)
    v = np.clip(vza, gv[0], gv[-1])
    r = np.clip(raz, gr[0], gr[-1])
    i = np.clip(np.searchsorted(gv, v) - 1, 0, gv.size - 2)
    j = np.clip(np.searchsorted(gr, r) - 1, 0, gr.size - 2)
    tv = (v - gv[i]) / (gv[i + 1] - gv[i])
    tr = (r - gr[j]) / (gr[j + 1] - gr[j])
    out = ((1 - tv) * (1 - tr))[..., None] * np.moveaxis(logL[:, i, j], 0, -1)
    out += (tv * (1 - tr))[..., None] * np.moveaxis(logL[:, i + 1, j], 0, -1)
    out += ((1 - tv) * tr)[..., None] * np.moveaxis(logL[:, i, j + 1], 0, -1)
    out += (tv * tr)[..., None] * np.moveaxis(logL[:, i + 1, j + 1], 0, -1)
    return np.exp(out)


def to_visible_grid(radiance: np.ndarray, wl_nm: np.ndarray) -> np.ndarray:
    """(..., 8) per-TOA radiance at wl_nm -> (..., 81) on WL_NM, linear in log-log (power law below 400 nm)."""
    x, xq = np.log(wl_nm), np.log(WL_NM)
    y = np.log(radiance)
    k = np.clip(np.searchsorted(x, xq) - 1, 0, x.size - 2)  # segment; extrapolates the end segments
    t = (xq - x[k]) / (x[k + 1] - x[k])
    return np.exp(y[..., k] * (1 - t) + y[..., k + 1] * t)


def solar_5nm() -> np.ndarray:
    """ASTM G173 AM0 irradiance (W m-2 nm-1) box-averaged over the 5 nm cells of WL_NM."""
    rows = [ln.split(",") for ln in ASTM_CSV.read_text().splitlines() if ln and ln[0].isdigit()]
    wl, e = np.array(rows, dtype=float).T
    return np.array([e[(wl >= w - 2) & (wl <= w + 2)].mean() for w in WL_NM])


def spectra_to_linear_srgb(per_toa: np.ndarray) -> np.ndarray:
    """(..., 81) per-TOA radiance on WL_NM -> linear sRGB (arbitrary common scale), all via colour-science."""
    import colour

    shape = colour.SpectralShape(WL_NM[0], WL_NM[-1], 5)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    sun = colour.SpectralDistribution(dict(zip(WL_NM, solar_5nm())), name="ASTM G173 AM0")
    xyz = colour.colorimetry.msds_to_XYZ_integration(per_toa, cmfs=cmfs, illuminant=sun, k=1.0, shape=shape)
    return colour.XYZ_to_RGB(xyz, colour.RGB_COLOURSPACES["sRGB"], illuminant=None,
                             chromatic_adaptation_transform=None, apply_cctf_encoding=False)


def _write_oiio(path: pathlib.Path, pixels: np.ndarray, fmt: str) -> None:
    import OpenImageIO as oiio

    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise OSError(f"cannot write {path}: {oiio.geterror()}")
    out.write_image(pixels)
    out.close()


def make_photo(case: str, camera_name: str, out_dir: pathlib.Path) -> pathlib.Path:
    """Write photo.exr, photo.png, mask.png, scene_{exr,png}.json and truth.json; return the folder."""
    import colour

    data = load_case(case)
    sza = float(data["sun_zenith_deg"])
    camera = CAMERAS[camera_name]
    rng = np.random.default_rng(zlib.crc32(f"{case}/{camera_name}".encode()))
    vza, raz, valid = pixel_geometry(camera, SUN_AZIMUTH_DEG)
    use = valid & (vza <= MAX_VZA_DEG) & (scattering_angle_deg(vza, raz, sza) > SUN_MASK_DEG)

    rad = interpolate_radiance(data, vza, raz)                     # (h, w, 8), 1/sr
    rgb = spectra_to_linear_srgb(to_visible_grid(rad, data["wavelength_nm"].astype(float)))
    rgb = np.where(use[..., None], np.maximum(rgb, 0.0), 0.0)

    u = rng.uniform(0.6, 0.95)                                      # exposure: brightest = u * full well
    electrons = rgb / rgb[use].max() * u * FULL_WELL
    electrons = rng.poisson(electrons).astype(float) + rng.normal(0.0, READ_NOISE, electrons.shape)
    linear = np.clip(electrons, 0.0, FULL_WELL) / FULL_WELL
    linear[~use] = 0.0
    s = 10.0 ** rng.uniform(-1.0, 1.0)

    folder = out_dir / case / camera_name
    folder.mkdir(parents=True, exist_ok=True)
    _write_oiio(folder / "photo.exr", (linear * s).astype(np.float32), "float")
    png = np.round(255.0 * np.asarray(colour.cctf_encoding(linear, function="sRGB"))).astype(np.uint8)
    _write_oiio(folder / "photo.png", png, "uint8")
    _write_oiio(folder / "mask.png", np.where(use, 255, 0).astype(np.uint8)[..., None], "uint8")
    sun = {"zenith_deg": sza, "azimuth_deg": SUN_AZIMUTH_DEG}
    for enc, color in (("exr", {"space": "linear-srgb", "encoding": "linear"}), ("png", {"space": "srgb"})):
        scene = {"sun": sun, "camera": camera, "color": color, "mask": "mask.png"}
        (folder / f"scene_{enc}.json").write_text(json.dumps(scene, indent=2) + "\n")
    wl = data["wavelength_nm"].astype(float)
    truth = {"case": case, "camera": camera_name, "sun_zenith_deg": sza, "sun_azimuth_deg": SUN_AZIMUTH_DEG,
             "surface_albedo": float(data["surface_albedo"]),
             "aod": {f"{w:g}": float(a) for w, a in zip(wl, data["truth_aod"])},
             "angstrom_440_870": float(data["truth_angstrom_440_870"]),
             "exposure_fraction_of_full_well": u, "exr_scale": s, "usable_pixels": int(use.sum()),
             "saturated_pixels": int(np.any(linear >= 1.0, axis=2)[use].sum()),
             "sun_mask_deg": SUN_MASK_DEG, "max_vza_deg": MAX_VZA_DEG,
             "full_well_e": FULL_WELL, "read_noise_e": READ_NOISE}
    (folder / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="/tmp/disort_photos", help="output folder (default /tmp/disort_photos)")
    ap.add_argument("--cases", nargs="*", default=TARGET_CASES + EXTRA_CASES)
    ap.add_argument("--cameras", nargs="*", default=list(CAMERAS), choices=list(CAMERAS))
    a = ap.parse_args(argv)
    for case in a.cases:
        for cam in a.cameras:
            print(make_photo(case, cam, pathlib.Path(a.out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
