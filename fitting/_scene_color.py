"""The scene's ``color`` block and ``frames`` list: colour space, camera response, sensor (CFA, levels), brackets.

Keys (``docs/scene-format.md``):

* ``color.space`` (``linear-srgb`` default, ``srgb``, ``xyz``, ``camera``, ``model``), ``color.encoding``;
* ``color.camera``: a colour-science sensitivity name, or ``color.response``: measured QE curves
  (one CSV ``wavelength_nm,red,green,blue`` or ``{"red": .., "green": .., "blue": ..}`` files;
  :func:`~fitting._camera_response.read_camera_response`), for ``space: "camera"``;
* ``color.cfa`` (``RGGB``, ``BGGR``, ``GRBG``, ``GBRG``: the colour of the 2x2 cell's samples in
  reading order, top-left first): the image file holds a raw Bayer mosaic; ``color.black_level``
  (one number or four, per cell position in reading order) and ``color.white_level`` in the file's
  stored units (DN); ``color.mat_key``: the array's name in a ``.mat`` file;
* ``color.flat_field`` (a file: the relative response of the fitted frame) or ``color.vignetting``
  (``{"coefficients": [a1, ..], "radius_px": R, "center_px": [cx, cy]}``, ``V = 1 + a1 (r/R)^2 + ...``);
* ``color.saturation_halo_px``: pixels within this many (fitted-frame) pixels of a saturated one are dropped;
* ``frames``: an exposure bracket, ``[{"file": .., "exposure_s": .., "gain": .. | "iso": ..,
  "f_number": ..}, ...]``, merged into one linear image (``fitting._sky_frames``).

:func:`parse_color` fills ``Scene.color_space``, ``color_encoding``, ``color_camera`` (a name or an
``atmos_jax.CameraResponse``) and ``Scene.sensor`` (the validated sensor settings, a JSON-able dict,
None when the file is an ordinary RGB image); :func:`resolve_color_paths` makes the block's file
names absolute (relative to the scene file's folder) before overrides are merged.
"""

from __future__ import annotations

import json
import math
import pathlib

from ._errors import InputError
from ._scene_keys import refuse_unknown_keys

__all__ = ["parse_color", "color_to_dict", "resolve_color_paths", "COLOR_SPACES", "ENCODINGS", "CFA_PATTERNS"]

#: "model": the image's channels are the fit model's own (an ``atmos-render`` output; see ``_render_sidecar``)
COLOR_SPACES = ("linear-srgb", "srgb", "xyz", "camera", "model")
ENCODINGS = ("linear", "srgb")
#: Bayer colour-filter-array patterns: the 2x2 cell's colours in reading order (top-left, top-right, ...)
CFA_PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")
_COLOR_KEYS = {"space", "encoding", "camera", "response", "cfa", "black_level", "white_level", "mat_key",
               "flat_field", "vignetting", "saturation_halo_px"}
_VIGNETTING_KEYS = {"coefficients", "radius_px", "center_px"}
_FRAME_KEYS = {"file", "exposure_s", "gain", "iso", "f_number"}


def resolve_color_paths(base: dict, folder: pathlib.Path) -> None:
    """Make ``color.response``, ``color.flat_field`` and ``frames[].file`` of a scene file's JSON absolute
    (relative to ``folder``)."""
    color = base.get("color")
    if isinstance(color, dict):
        if isinstance(color.get("flat_field"), str) and color["flat_field"]:
            color["flat_field"] = str(folder / color["flat_field"])
        resp = color.get("response")
        if isinstance(resp, str) and resp:
            color["response"] = str(folder / resp)
        elif isinstance(resp, dict):
            color["response"] = {k: str(folder / v) if isinstance(v, str) and v else v for k, v in resp.items()}
    frames = base.get("frames")
    if isinstance(frames, list):
        for f in frames:
            if isinstance(f, dict) and isinstance(f.get("file"), str) and f["file"]:
                f["file"] = str(folder / f["file"])


def _positive(value, what: str, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{what} is {json.dumps(value)}, not a positive number", fix)
    return float(value)


def _camera_name(cam, where: str) -> str:
    if not isinstance(cam, str) or not cam:
        raise InputError(f'{where}: colour space "camera" needs color.camera (a spectral-sensitivity set) or '
                         "color.response (measured QE curves)",
                         'add e.g. "camera": "Nikon 5100 (NPL)" or "response": "qe.csv" '
                         "(wavelength_nm,red,green,blue)")
    import colour  # lazy: heavy import, only for this check

    known = list(colour.MSDS_CAMERA_SENSITIVITIES.keys())
    if cam not in known:
        import difflib
        near = difflib.get_close_matches(cam, known, n=3, cutoff=0.3)
        raise InputError(f"{where}: camera sensitivities {cam!r} are not known to colour-science",
                         f"use one of {', '.join(near or known[:5])}, ... (colour.MSDS_CAMERA_SENSITIVITIES), "
                         'or give measured curves as "response"')
    return cam


def _levels(color: dict, where: str) -> dict:
    """The sensor settings of a Bayer mosaic: cfa, black_level (4 values or None), white_level, mat_key."""
    cfa = color.get("cfa")
    if cfa is None:
        for key in ("black_level", "white_level", "mat_key"):
            if key in color:
                raise InputError(f"{where}: color.{key} is given without color.cfa",
                                 'add the Bayer pattern, e.g. "cfa": "RGGB", or drop the key (camera RAW files '
                                 "carry their own levels)")
        return {}
    if not isinstance(cfa, str) or cfa.upper() not in CFA_PATTERNS:
        raise InputError(f"{where}: unknown color.cfa {json.dumps(cfa)}",
                         f"use one of {', '.join(CFA_PATTERNS)} (the 2x2 cell's colours in reading order)")
    out = {"cfa": cfa.upper(), "black_level": None, "white_level": None, "mat_key": None}
    black = color.get("black_level")
    if black is not None:
        fix = 'give the black level in stored units (DN): one number or four, e.g. "black_level": [2, 3, 3, 2]'
        vals = black if isinstance(black, list) else [black]
        if len(vals) not in (1, 4):
            raise InputError(f"{where}: color.black_level has {len(vals)} values", fix)
        vals = [v if v == 0 else _positive(v, f"{where}: color.black_level", fix) for v in vals]
        out["black_level"] = [float(v) for v in vals] * (4 if len(vals) == 1 else 1)
    if color.get("white_level") is not None:
        out["white_level"] = _positive(color["white_level"], f"{where}: color.white_level",
                                       "give the sensor's clipping level in stored units (DN), e.g. 4095")
        if out["black_level"] and max(out["black_level"]) >= out["white_level"]:
            raise InputError(f"{where}: color.black_level {max(out['black_level']):g} is not below "
                             f"color.white_level {out['white_level']:g}", "check both levels (DN)")
    if color.get("mat_key") is not None:
        if not isinstance(color["mat_key"], str) or not color["mat_key"]:
            raise InputError(f"{where}: color.mat_key must be a name", 'write e.g. "mat_key": "img_array"')
        out["mat_key"] = color["mat_key"]
    return out


def _frames(frames, where: str) -> list[dict]:
    if not isinstance(frames, list) or len(frames) < 2:
        raise InputError(f'{where}: "frames" must list at least two exposures',
                         'write "frames": [{"file": "a.dng", "exposure_s": 0.001}, {"file": "b.dng", '
                         '"exposure_s": 0.004}, ...]')
    out = []
    for i, f in enumerate(frames):
        at = f"{where}: frames[{i}]"
        if not isinstance(f, dict) or not isinstance(f.get("file"), str) or not f["file"]:
            raise InputError(f"{at} has no file", 'give each frame as {"file": "a.dng", "exposure_s": 0.001}')
        refuse_unknown_keys(f, _FRAME_KEYS, at)
        if "gain" in f and "iso" in f:
            raise InputError(f"{at} gives both gain and iso", "give one of the two (iso is taken as gain iso/100)")
        frame = {"file": f["file"], "exposure_s": None, "gain": None, "f_number": None}
        if f.get("exposure_s") is not None:
            frame["exposure_s"] = _positive(f["exposure_s"], f"{at} exposure_s", "give the exposure time in s")
        if f.get("gain") is not None:
            frame["gain"] = _positive(f["gain"], f"{at} gain", "give the linear gain (1 = base)")
        if f.get("iso") is not None:
            frame["gain"] = _positive(f["iso"], f"{at} iso", "give the ISO speed, e.g. 100") / 100.0
        if f.get("f_number") is not None:
            frame["f_number"] = _positive(f["f_number"], f"{at} f_number", "give the aperture's f-number, e.g. 8")
        out.append(frame)
    if len({f["file"] for f in out}) != len(out):
        raise InputError(f"{where}: frames lists a file twice", "list each exposure once")
    given = [f["f_number"] is not None for f in out]
    if any(given) and not all(given):
        raise InputError(f"{where}: some frames give f_number and others do not",
                         "give the aperture of every frame, or of none (then it is taken as equal)")
    return out


def _flat(color: dict, where: str) -> dict | None:
    """``color.flat_field`` (a file) or ``color.vignetting`` (a radial polynomial): the relative response to divide by."""
    ff, vig = color.get("flat_field"), color.get("vignetting")
    if ff is not None and vig is not None:
        raise InputError(f"{where}: color gives both flat_field and vignetting",
                         "keep one: the measured flat field, or the radial polynomial")
    if ff is not None:
        if not isinstance(ff, str) or not ff:
            raise InputError(f"{where}: color.flat_field must be a file name", '"flat_field": "flat.npy"')
        return {"kind": "flat_field", "file": ff}
    if vig is None:
        return None
    fix = ('give "vignetting": {"coefficients": [a1, a2, ...], "radius_px": R, "center_px": [cx, cy]}: '
           "V = 1 + a1 (r/R)^2 + a2 (r/R)^4 + ..., in the fitted frame's pixels")
    if not isinstance(vig, dict):
        raise InputError(f"{where}: color.vignetting must be an object", fix)
    refuse_unknown_keys(vig, _VIGNETTING_KEYS, f"{where}: color.vignetting")
    coef = vig.get("coefficients")
    if not isinstance(coef, list) or not 1 <= len(coef) <= 6 or any(
            isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) for a in coef):
        raise InputError(f"{where}: color.vignetting.coefficients must be 1 to 6 numbers", fix)
    radius = _positive(vig.get("radius_px"), f"{where}: color.vignetting.radius_px", fix)
    center = vig.get("center_px")
    if center is not None and (not isinstance(center, list) or len(center) != 2 or any(
            isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) for a in center)):
        raise InputError(f"{where}: color.vignetting.center_px must be two numbers (column, row)", fix)
    return {"kind": "vignetting", "coefficients": [float(a) for a in coef], "radius_px": radius,
            "center_px": None if center is None else [float(a) for a in center]}


def parse_color(raw: dict, scene, where: str) -> None:
    """Validate ``raw["color"]`` and ``raw["frames"]`` into ``scene`` (colour fields and ``scene.sensor``)."""
    color = raw.get("color", {})
    if isinstance(color, str):
        color = {"space": color}
    if not isinstance(color, dict):
        raise InputError(f'{where}: "color" must be an object', 'write "color": {"space": "linear-srgb"}')
    comments = refuse_unknown_keys(color, _COLOR_KEYS, f"{where}: color")
    space = color.get("space", "linear-srgb")
    if space not in COLOR_SPACES:
        raise InputError(f"{where}: unknown colour space {space!r}", f"use one of {', '.join(COLOR_SPACES)}")
    enc = color.get("encoding")
    if enc is not None and enc not in ENCODINGS:
        raise InputError(f"{where}: unknown colour encoding {enc!r}", "use linear or srgb")
    if space == "srgb" and enc is None:
        enc = "srgb"
    cam, response = color.get("camera"), color.get("response")
    if response is not None and space != "camera":
        raise InputError(f'{where}: color.response is given but color.space is {space!r}',
                         'set "space": "camera" to fit through the measured curves, or drop "response"')
    if space == "camera":
        if response is not None:
            if cam is not None:
                raise InputError(f"{where}: color gives both camera and response",
                                 "keep one: a colour-science name or the measured curves")
            if not (isinstance(response, str) and response) and not isinstance(response, dict):
                raise InputError(f"{where}: color.response must be a CSV file name or a per-channel object",
                                 '"response": "qe.csv" or {"red": "r.csv", "green": "g.csv", "blue": "b.csv"}')
            from ._camera_response import read_camera_response

            cam, _ = read_camera_response(response)  # the files' sha256 go to provenance with the image's
        else:
            cam = _camera_name(cam, where)
    sensor = _levels(color, where)
    if raw.get("frames") is not None:
        sensor = dict(sensor, frames=_frames(raw["frames"], where))
    if sensor and enc == "srgb":
        raise InputError(f"{where}: a raw sensor image (cfa or frames) cannot be sRGB-encoded",
                         "drop color.encoding (raw values are linear)")
    flat = _flat(color, where)
    if flat:
        sensor = dict(sensor, flat=flat)
    halo = color.get("saturation_halo_px")
    if halo is not None:
        if isinstance(halo, bool) or not isinstance(halo, int) or not 0 <= halo <= 50:
            raise InputError(f"{where}: color.saturation_halo_px is {json.dumps(halo)}, not an integer in 0 ... 50",
                             "give the halo (blooming, glare) to drop around saturated pixels, in fitted-frame pixels")
        if halo:
            sensor = dict(sensor, saturation_halo_px=halo)
    if comments:
        scene.extra["color"] = comments
    scene.color_space, scene.color_encoding, scene.color_camera = space, enc, cam
    scene.sensor = sensor or None


def color_to_dict(scene) -> dict:
    """The ``color`` entry of ``Scene.to_dict``: the camera as its name or its response's description."""
    cam = scene.color_camera
    return {"space": scene.color_space, "encoding": scene.color_encoding,
            "camera": cam.describe() if hasattr(cam, "describe") else cam}
