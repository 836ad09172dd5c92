"""What a camera wrote -> one linear :class:`~fitting._io_image.SkyImage`: RAW files, Bayer mosaics, brackets.

:func:`read_sky_frame` is the photo fit's reader. An ordinary RGB file goes to
:func:`~fitting._io_image.read_image` as before. A camera RAW file (``fitting._io_raw.RAW_EXTENSIONS``)
or a mosaic with ``color.cfa`` in the scene is binned 2x2 (``fitting._io_raw``): linear raw channels
in units of full scale, saturation per channel. With ``frames`` in the scene the listed exposures are
binned and merged by :func:`merge_bracket` into one linear image in units of full scale per unit
exposure factor ``e = exposure_s * gain / f_number**2`` (gain = ISO / 100; f-number 1 when no
frame gives one), saturated and underexposed samples dropped.

Geometry: for raw input the scene's camera may describe the full sensor (as calibration tools give
it: its width and height are the sensor's) or the binned frame; a full-sensor camera is scaled by
1/2 (width, height, cx, cy, fx, fy, radius_px; continuous pixel coordinates, edges at integers, so
a sensor position ``x`` becomes ``x / 2``), and ``result.json``'s ``observation.scene.sensor``
records what was done, with the levels, the CFA and the frames' exposure factors.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from ._errors import InputError
from ._files import file_sha256
from ._io_image import SkyImage, read_image
from ._io_raw import BinnedMosaic, RAW_EXTENSIONS, bin_mosaic, read_mosaic_array, read_raw_mosaic

__all__ = ["read_sky_frame", "merge_bracket", "apply_flat", "saturation_halo", "binned_camera", "BracketMerge", "UNDEREXPOSED_FRACTION",
           "PIXEL_FIELDS"]

#: a raw sample below this fraction of full scale is underexposed (dropped from a bracket merge)
UNDEREXPOSED_FRACTION = 0.01
#: camera fields in pixels, halved by 2x2 binning
PIXEL_FIELDS = ("cx", "cy", "fx", "fy", "radius_px")


@dataclasses.dataclass(frozen=True)
class BracketMerge:
    """A merged bracket: ``radiance`` (H, W, 3) in full scale per unit exposure factor (NaN where no frame
    is usable), ``sigma`` (H, W, 3) its shot-noise standard deviation for ``full_well_e`` electrons at full
    scale and gain 1, ``n_used`` (H, W, 3) frames used, ``saturated`` (H, W): some channel saturated in
    every frame that was not underexposed."""

    radiance: np.ndarray
    sigma: np.ndarray
    n_used: np.ndarray
    saturated: np.ndarray


def merge_bracket(frames, exposure_factors, gains=None, full_well_e: float = 10000.0,
                  underexposed: float = UNDEREXPOSED_FRACTION) -> BracketMerge:
    """Merge binned exposures of one sky into one linear image (shot-noise-optimal weights).

    Args:
        frames: :class:`~fitting._io_raw.BinnedMosaic` (or objects with ``rgb`` and ``saturated``), all of
            one shape; values in units of full scale.
        exposure_factors: ``e_k`` per frame (relative; ``exposure_s * gain / f_number**2``).
        gains: per-frame gain (1 = base); the shot noise of a frame at gain ``G`` has ``full_well_e / G``
            electrons at full scale. None: all 1.
        full_well_e: electrons at full scale at gain 1 (only ``sigma`` depends on it).
        underexposed: samples below this fraction of full scale are dropped.

    With ``v_k`` the usable samples (not saturated, not underexposed) of a pixel's channel, the
    estimate is ``L = sum_k w_k v_k / e_k / sum_k w_k`` with inverse-variance weights
    ``w_k = e_k**2 / var(v_k)`` and ``var(v_k) = v_k G_k / full_well_e``; for equal gains this is
    ``sum_k v_k / sum_k e_k``. ``sigma = 1 / sqrt(sum_k w_k)``, evaluated at ``v_k = L e_k``.
    """
    e = np.asarray(exposure_factors, float)
    g = np.ones_like(e) if gains is None else np.asarray(gains, float)
    shape = frames[0].rgb.shape
    num = np.zeros(shape)
    den = np.zeros(shape)
    used = np.zeros(shape, int)
    clipped = np.zeros(shape, bool)
    for f, ek, gk in zip(frames, e, g):
        ok = ~f.saturated & (f.rgb >= underexposed)
        clipped |= f.saturated
        # w_k / e_k at var(v_k) = v_k G_k / N, v_k = L e_k: w_k = e_k N / (L G_k) -> weights e_k / G_k
        wk = ek / gk
        num += np.where(ok, wk * f.rgb / ek, 0.0)
        den += np.where(ok, wk, 0.0)
        used += ok
    with np.errstate(invalid="ignore", divide="ignore"):
        radiance = np.where(used > 0, num / np.where(den > 0, den, 1.0), np.nan)
        sigma = np.where(used > 0, np.sqrt(np.maximum(radiance, 0.0) / (full_well_e * np.where(den > 0, den, 1.0))),
                         np.nan)
    saturated = np.any((used == 0) & clipped, axis=2)
    return BracketMerge(radiance, sigma, used, saturated)


def binned_camera(camera: dict | None, sensor_shape, where: str) -> tuple[dict | None, str]:
    """The scene's camera for the 2x2-binned frame, and a note: scaled from the sensor's size, or as given."""
    if camera is None:
        return None, "no camera in the scene"
    h, w = int(sensor_shape[0]), int(sensor_shape[1])
    cw, ch = camera.get("width"), camera.get("height")
    if (cw, ch) == (w // 2, h // 2):
        return camera, f"camera given for the binned {w // 2}x{h // 2} frame: used as it is"
    if (cw, ch) != (w, h):
        raise InputError(f"{where}: the camera is {cw}x{ch} but the sensor is {w}x{h} (binned 2x2: "
                         f"{w // 2}x{h // 2})", "give the camera of the full sensor or of the binned frame")
    out = dict(camera, width=w // 2, height=h // 2)
    for key in PIXEL_FIELDS:
        if isinstance(out.get(key), (int, float)) and not isinstance(out.get(key), bool):
            out[key] = out[key] / 2.0
    return out, (f"camera given for the {w}x{h} sensor: scaled by 1/2 for the binned {w // 2}x{h // 2} frame "
                 f"({', '.join(k for k in ('width', 'height') + PIXEL_FIELDS if k in camera)})")


def _read_binned(path, sensor: dict) -> tuple[BinnedMosaic, dict, dict]:
    """One frame binned: (BinnedMosaic, facts, metadata); RAW by extension, else a mosaic with the scene's cfa."""
    if pathlib.Path(path).suffix.lower() in RAW_EXTENSIONS:
        mosaic, meta = read_raw_mosaic(path)
        if sensor.get("cfa") and sensor["cfa"] != mosaic.facts["cfa"]:
            raise InputError(f"the scene's color.cfa {sensor['cfa']} differs from the RAW file's {mosaic.facts['cfa']}",
                             "drop color.cfa (RAW files carry their own pattern) or correct it")
        if sensor.get("black_level") is not None or sensor.get("white_level") is not None:
            raise InputError("the scene gives color.black_level/white_level for a camera RAW file",
                             "drop them: LibRaw reads the file's own levels")
    else:
        if not sensor.get("cfa"):
            raise InputError(f"{pathlib.Path(path).name} is read as a raw Bayer mosaic but the scene gives no "
                             "color.cfa", 'add "color": {"cfa": "RGGB", ...} (the 2x2 cell in reading order)')
        mosaic = read_mosaic_array(path, sensor["cfa"], sensor.get("black_level"), sensor.get("white_level"),
                                   sensor.get("mat_key"))
        meta = {}
    return bin_mosaic(mosaic), mosaic.facts, meta


def _image(path, rgb, saturated, facts: dict) -> SkyImage:
    p = pathlib.Path(path)
    nonfinite = np.isnan(rgb).any(axis=2) if rgb.dtype.kind == "f" and np.isnan(rgb.sum()) else (
        np.zeros(rgb.shape[:2], bool))  # a bracket's pixels without a usable frame (or NaN in a float mosaic)
    if nonfinite.any():
        rgb = np.where(nonfinite[..., None], 0.0, rgb)
    return SkyImage(pixels=rgb, saturated=saturated, nonfinite=nonfinite, bit_depth=64,
                    is_float=True, format=facts.get("reader", "raw"), encoding="linear", path=p,
                    sha256=file_sha256(p), attributes={})


def _exposure(frame: dict, meta: dict, at: str) -> tuple[float, float, dict]:
    t = frame["exposure_s"] if frame["exposure_s"] is not None else meta.get("exposure_s")
    if t is None:
        raise InputError(f"{at} gives no exposure_s and its file records none",
                         'add "exposure_s": <seconds> to the frame')
    gain = frame["gain"] if frame["gain"] is not None else (meta["iso"] / 100.0 if meta.get("iso") else 1.0)
    fnum = frame["f_number"] if frame["f_number"] is not None else meta.get("f_number")
    factor = t * gain / (fnum ** 2 if fnum else 1.0)
    return factor, gain, {"file": frame["file"], "exposure_s": t, "gain": gain, "f_number": fnum,
                          "exposure_factor": factor,
                          "from_metadata": [k for k in ("exposure_s", "gain", "f_number")
                                            if frame[k] is None and (meta.get(k) or (k == "gain" and meta.get("iso")))]}


def saturation_halo(img: SkyImage, grow_px: int) -> tuple[SkyImage, dict]:
    """Mark as saturated every pixel within ``grow_px`` pixels (a square: Chebyshev distance) of a saturated
    one: blooming and glare around a clipped sun or cloud edge. Returns the image and facts."""
    sat = np.asarray(img.saturated, bool)
    grown = sat.copy()
    for axis in (0, 1):  # separable max filter
        src, grown = grown, grown.copy()
        for k in range(1, grow_px + 1):
            if axis == 0:
                grown[k:] |= src[:-k]
                grown[:-k] |= src[k:]
            else:
                grown[:, k:] |= src[:, :-k]
                grown[:, :-k] |= src[:, k:]
    facts = {"grow_px": int(grow_px), "saturated_pixels": int(sat.sum()), "pixels_added": int((grown & ~sat).sum())}
    return dataclasses.replace(img, saturated=grown), facts


def apply_flat(img: SkyImage, flat: dict, inputs: dict) -> tuple[SkyImage, dict]:
    """Divide an image by its relative response: a flat-field file or a radial vignetting polynomial.

    ``flat`` is ``Scene.sensor["flat"]``: ``{"kind": "flat_field", "file": path}`` (an ``.npy`` array
    (H, W) or (H, W, 3), or a linear RGB image, of the fitted frame's size; each channel divided by its
    median over finite positive values, so only its shape matters to an uncalibrated fit) or
    ``{"kind": "vignetting", "coefficients": [a1, ..], "radius_px": R, "center_px": [cx, cy] or None}``:
    ``V = 1 + a1 rho^2 + a2 rho^4 + ...`` with ``rho = r / R``, r the distance (fitted-frame pixels,
    continuous coordinates, pixel centres at +0.5) from the centre (default the image's). Pixels where
    the response is below 0.05 or not finite are left out (``nonfinite``). Returns the image and facts.
    """
    h, w = img.shape
    if flat["kind"] == "vignetting":
        cx, cy = flat["center_px"] or (w / 2.0, h / 2.0)
        cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        rho2 = ((cols - cx) ** 2 + (rows - cy) ** 2) / flat["radius_px"] ** 2
        response = 1.0 + sum(a * rho2 ** (k + 1) for k, a in enumerate(flat["coefficients"]))
        response = np.repeat(response[..., None], 3, axis=2)
        facts = dict(flat)
    else:
        fp = pathlib.Path(flat["file"])
        if fp.suffix.lower() == ".npy":
            if not fp.is_file():
                raise InputError(f"flat field {fp} does not exist", "check color.flat_field (relative to the scene file)")
            try:
                response = np.asarray(np.load(fp, allow_pickle=False), float)
            except (ValueError, OSError) as e:
                raise InputError(f"cannot read flat field {fp.name}: {' '.join(str(e).split())}",
                                 "save it with numpy.save, (H, W) or (H, W, 3)") from None
        else:
            response = read_image(fp, encoding="linear").pixels
        if response.ndim == 2:
            response = np.repeat(response[..., None], 3, axis=2)
        if response.ndim != 3 or response.shape != (h, w, 3):
            raise InputError(f"flat field {fp.name} has the shape {response.shape} but the fitted frame is "
                             f"{w}x{h} (x 3 channels)", "give the flat field of the fitted (binned) frame")
        medians = []
        for c in range(3):
            good = response[..., c][np.isfinite(response[..., c]) & (response[..., c] > 0)]
            if good.size == 0:
                raise InputError(f"flat field {fp.name} has no positive value in channel {c}", "check the file")
            medians.append(float(np.median(good)))
        response = response / np.array(medians)
        inputs[str(fp)] = file_sha256(fp)
        facts = dict(flat, normalised_by_channel_medians=medians)
    with np.errstate(invalid="ignore"):
        bad = ~np.all(np.isfinite(response) & (response >= 0.05), axis=2)
    pixels = np.where(bad[..., None], 0.0, img.pixels / np.where(bad[..., None], 1.0, response))
    ok = ~bad
    facts.update(pixels_left_out=int(bad.sum()),
                 response_range=[float(response[ok].min()), float(response[ok].max())] if ok.any() else None)
    return dataclasses.replace(img, pixels=pixels, nonfinite=img.nonfinite | bad), facts


def read_sky_frame(path, scene) -> tuple[SkyImage, object, dict]:
    """Read a photo fit's image as the scene describes it: ``(SkyImage, scene, {file: sha256})``.

    The returned scene is the given one, or for raw input a copy with the camera for the binned
    frame (:func:`binned_camera`) and ``sensor`` completed with what the reader used (levels, CFA,
    binning, frames). The inputs hold the camera-response files and, for a bracket, every frame.
    """
    inputs = {}
    cam = scene.color_camera
    for src in getattr(cam, "sources", ()):
        inputs[src] = file_sha256(src)
    sensor = dict(scene.sensor or {})
    flat = sensor.pop("flat", None)
    halo = sensor.pop("saturation_halo_px", 0)
    p = pathlib.Path(path)
    if not (sensor.get("cfa") or sensor.get("frames")) and p.suffix.lower() not in RAW_EXTENSIONS:
        img = read_image(path, encoding=scene.color_encoding)
        if flat is None and not halo:
            return img, scene, inputs
        facts = {}
        if flat is not None:
            img, facts["flat"] = apply_flat(img, flat, inputs)
        if halo:
            img, facts["saturation_halo"] = saturation_halo(img, halo)
        return img, dataclasses.replace(scene, sensor=facts), inputs
    where = f"scene file {scene.path.name}" if scene.path else "the scene"
    frames = sensor.pop("frames", None)
    if frames:
        if str(p.resolve()) not in {str(pathlib.Path(f["file"]).resolve()) for f in frames}:
            raise InputError(f"{p.name} is not one of the scene's frames",
                             "give one of the bracket's files as the image (the scene's frames are all merged)")
        binned, facts, records, factors, gains = [], None, [], [], []
        for i, f in enumerate(frames):
            b, facts_i, meta = _read_binned(f["file"], sensor)
            if binned and b.rgb.shape != binned[0].rgb.shape:
                raise InputError(f"{where}: frames[{i}] {pathlib.Path(f['file']).name} is "
                                 f"{b.sensor_shape[1]}x{b.sensor_shape[0]} but frames[0] is "
                                 f"{binned[0].sensor_shape[1]}x{binned[0].sensor_shape[0]}",
                                 "give exposures of one camera at one size")
            factor, gain, record = _exposure(f, meta, f"{where}: frames[{i}]")
            binned.append(b)
            facts = facts or facts_i
            records.append(dict(record, saturated_fraction=float(b.saturated.any(axis=2).mean()),
                                black_level_dn=facts_i["black_level_dn"], white_level_dn=facts_i["white_level_dn"]))
            factors.append(factor)
            gains.append(gain)
            inputs[str(f["file"])] = file_sha256(f["file"])
        merged = merge_bracket(binned, factors, gains)
        facts = dict(facts, frames=records, merge=(
            "weighted mean of value / exposure_factor over the frames where a channel is neither saturated nor "
            f"below {UNDEREXPOSED_FRACTION:g} of full scale (weights exposure_factor / gain: shot-noise optimal); "
            "units: full scale per unit exposure factor"),
            pixels_without_usable_frame=int(np.sum(np.any(merged.n_used == 0, axis=2))))
        img = _image(p, merged.radiance, merged.saturated, facts)
        shape = binned[0].sensor_shape
    else:
        b, facts, meta = _read_binned(p, sensor)
        facts = dict(facts, metadata=meta) if meta else facts
        img = _image(p, b.rgb, b.saturated.any(axis=2), facts)
        facts["saturated_pixels_per_channel"] = b.saturated.reshape(-1, 3).sum(axis=0).tolist()
        shape = b.sensor_shape
    if flat is not None:
        img, facts["flat"] = apply_flat(img, flat, inputs)
    if halo:
        img, facts["saturation_halo"] = saturation_halo(img, halo)
    camera, note = binned_camera(scene.camera, shape, where)
    facts.update(binning="2x2 (R, mean of the two G, B per CFA cell; no demosaicking)", camera=note,
                 values="(DN - black) / (white - black) per channel: linear, no white balance, tone curve or "
                        "colour matrix", orientation="sensor readout order (no EXIF rotation applied)")
    return img, dataclasses.replace(scene, camera=camera, sensor=facts), inputs
