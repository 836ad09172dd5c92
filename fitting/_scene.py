"""Scene files (JSON) for ``atmos-fit``: sun, camera, colour, mask, units.

The format is fixed by ``docs/scene-format.md``. :func:`load_scene` reads a
scene file, applies overrides (CLI flags, same nested structure; they win),
validates everything that is not camera-model specific, and returns a
:class:`Scene`. The camera stays a plain dict; ``atmos_jax._camera.
camera_from_dict`` builds and checks it (only a missing ``model`` is checked
here). Errors are :class:`~fitting._errors.InputError` with a one-line message.

Example
-------
>>> s = load_scene(overrides={"sun": {"zenith_deg": 50, "azimuth_deg": 135}})
>>> s.sun_zenith_deg, s.sun_azimuth_deg, s.color_space
(50.0, 135.0, 'linear-srgb')
"""

from __future__ import annotations

import copy
import json
import math
import pathlib
from typing import Any

from ._errors import InputError
from ._scene_color import COLOR_SPACES, parse_color, resolve_color_paths
from ._scene_keys import refuse_unknown_keys
from ._scene_record import Scene
from ._solar_position import parse_time_utc, solar_position

__all__ = ["load_scene", "COLOR_SPACES", "RADIANCE_UNITS", "refuse_unknown_keys"]

RADIANCE_UNITS = ("W m-2 sr-1 nm-1", "per_toa_irradiance", "relative")
_KNOWN = {"sun", "camera", "color", "mask", "calibrated", "radiance_units", "radiometric_factor",
          "toa_spectrum", "airmass", "ground_albedo", "bandwidth_nm", "observer", "frames"}
_OBSERVER_KEYS = {"altitude_m", "pressure_hpa"}
_SUN_ANGLE_KEYS = {"zenith_deg", "azimuth_deg"}
_SUN_TIME_KEYS = {"time", "latitude_deg", "longitude_deg", "altitude_m"}
_SUN_KEYS = _SUN_ANGLE_KEYS | _SUN_TIME_KEYS | {"refraction"}


def _number(value, what: str, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(value) if isinstance(value, str) else None
        except ValueError:
            value = None
        if value is None:
            raise InputError(f"{what} is not a number", fix)
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{what} is {value}, not a finite number", fix)
    return value


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if v is None:
            continue
        if k == "sun" and isinstance(v, dict) and isinstance(out.get("sun"), dict) and (
                set(v) & (_SUN_ANGLE_KEYS | {"time"})):
            out["sun"] = copy.deepcopy(v)  # a new sun form replaces the file's sun
        elif k == "camera" and isinstance(v, dict) and isinstance(out.get("camera"), dict) and (
                "model" in v and v["model"] != out["camera"].get("model")):
            out["camera"] = copy.deepcopy(v)  # another model: drop the old model's fields
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _read_json(path: pathlib.Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"scene file {path} does not exist", "check the path") from None
    except IsADirectoryError:
        raise InputError(f"scene file {path} is a folder", "give the .json file inside it") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read scene file {path}: {e}",
                         "give a readable UTF-8 JSON file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"scene file {path.name} is not valid JSON: {e.msg} at line {e.lineno} "
                         f"column {e.colno}", "correct the JSON syntax there (quotes, commas, braces)") from None
    if not isinstance(data, dict):
        raise InputError(f"scene file {path.name} holds a JSON {type(data).__name__}, not an object",
                         'wrap the fields in {...}, e.g. {"sun": {...}, "camera": {...}}')
    return data


def _observer(raw: dict, scene: Scene, where: str) -> None:
    """The ``observer`` block: ``altitude_m`` (m above sea level) and ``pressure_hpa`` (surface pressure)."""
    obs = raw.get("observer")
    if obs is None:
        return
    if not isinstance(obs, dict):
        raise InputError(f'{where}: "observer" must be an object', 'write "observer": {"altitude_m": 230}')
    scene.extra.update({"observer": c for c in [refuse_unknown_keys(obs, _OBSERVER_KEYS, f"{where}: observer")] if c})
    lo, hi = -500.0, 8000.0  # atmos_jax.ALTITUDE_RANGE_M (not imported here: scene reading stays light)
    if "altitude_m" in obs:
        alt = _number(obs["altitude_m"], "observer altitude_m", "give metres above sea level")
        if not lo <= alt <= hi:
            raise InputError(f"{where}: observer altitude_m {alt:g} is outside {lo:g} ... {hi:g} m",
                             "give the observer's altitude above sea level in metres")
        scene.altitude_m = alt
    if "pressure_hpa" in obs:
        pres = _number(obs["pressure_hpa"], "observer pressure_hpa", "give the surface pressure in hPa")
        if not 100.0 <= pres <= 1100.0:
            raise InputError(f"{where}: observer pressure_hpa {pres:g} is outside 100 ... 1100 hPa",
                             "give the station pressure in hPa (not reduced to sea level), e.g. 985")
        scene.pressure_hpa = pres


def _sun(raw: dict, scene: Scene, where: str) -> None:
    sun = raw.get("sun")
    if sun is None:
        if scene.airmass is not None:
            return
        raise InputError(f"{where} gives no sun position",
                         'add "sun": {"zenith_deg": .., "azimuth_deg": ..} or "sun": {"time": '
                         '"2013-05-27T15:45:00Z", "latitude_deg": .., "longitude_deg": ..}')
    if not isinstance(sun, dict):
        raise InputError(f'{where}: "sun" must be an object, not {json.dumps(sun)[:40]}',
                         'write "sun": {"zenith_deg": 50, "azimuth_deg": 135}')
    has_angles = bool(set(sun) & _SUN_ANGLE_KEYS)
    has_time = bool(set(sun) & {"time", "latitude_deg", "longitude_deg"})
    comments = refuse_unknown_keys(sun, _SUN_KEYS, f"{where}: sun")
    if comments:
        scene.extra["sun"] = comments
    if has_angles and has_time:
        raise InputError(f"{where}: the sun gives both angles (zenith_deg/azimuth_deg) and time/place, "
                         "which may contradict each other", "keep only one of the two forms")
    if not has_angles and not has_time:
        raise InputError(f"{where}: the sun block has neither zenith_deg+azimuth_deg nor time+latitude_deg+"
                         f"longitude_deg (found keys: {', '.join(sorted(sun)) or 'none'})",
                         "give one of the two forms")
    if has_angles:
        missing = sorted(_SUN_ANGLE_KEYS - set(sun))
        if missing:
            raise InputError(f"{where}: the sun lacks {missing[0]}", "give both zenith_deg and azimuth_deg")
        z = _number(sun["zenith_deg"], "sun zenith_deg", "give degrees from straight up")
        a = _number(sun["azimuth_deg"], "sun azimuth_deg", "give degrees clockwise from north")
        scene.sun_source = "angles"
    else:
        missing = [k for k in ("time", "latitude_deg", "longitude_deg") if k not in sun]
        if missing:
            raise InputError(f"{where}: the sun gives a time/place but lacks {missing[0]}",
                             "give time (ISO-8601 UTC, e.g. 2013-05-27T15:45:00Z), latitude_deg and longitude_deg")
        scene.time_utc = parse_time_utc(sun["time"])
        scene.latitude_deg = _number(sun["latitude_deg"], "sun latitude_deg", "give degrees north")
        scene.longitude_deg = _number(sun["longitude_deg"], "sun longitude_deg", "give degrees east")
        alt = _number(sun.get("altitude_m", 0.0), "sun altitude_m", "give metres")
        if "altitude_m" in sun and scene.altitude_m is not None and alt != scene.altitude_m:
            raise InputError(f"{where}: sun altitude_m {alt:g} m and observer altitude_m {scene.altitude_m:g} m "
                             "differ", 'give the altitude once, in "observer": {"altitude_m": ...}')
        scene.altitude_m = alt if scene.altitude_m is None else scene.altitude_m
        z, a = solar_position(scene.time_utc, scene.latitude_deg, scene.longitude_deg,
                              scene.altitude_m, refraction=bool(sun.get("refraction", False)))
        scene.sun_source = "time"
    if not 0.0 <= z <= 180.0:
        raise InputError(f"{where}: sun zenith {z:g} deg is outside [0, 180]",
                         "give the zenith angle in degrees from straight up (0 = overhead, 90 = horizon)")
    if z >= 90.0:
        raise InputError(f"the sun is below the horizon (zenith {z:.1f} deg); single-scattering daylight "
                         "models need the sun above the horizon",
                         "check the sun angles, or the time (UTC!) and the place (longitude east positive)")
    scene.sun_zenith_deg, scene.sun_azimuth_deg = float(z), float(a) % 360.0


def _radiometric_factor(raw: dict, calibrated: bool, units, where: str):
    """``radiometric_factor`` (a number or one per channel, > 0): value x factor = radiance in
    ``radiance_units``; it makes the photo calibrated. None when absent."""
    if "radiometric_factor" not in raw:
        return None
    f = raw["radiometric_factor"]
    vals = f if isinstance(f, list) else [f]
    if (not vals or len(vals) not in (1, 3)
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0
                   for x in vals)):
        raise InputError(f'{where}: "radiometric_factor" is {json.dumps(f)}, not a positive number or a list of '
                         "one per channel (R, G, B)", 'write e.g. "radiometric_factor": 0.85 or [0.9, 0.85, 1.1] '
                         "(pixel value x factor = radiance in radiance_units)")
    if calibrated is False and "calibrated" in raw:
        raise InputError(f'{where}: "radiometric_factor" is given but "calibrated" is false',
                         'drop "calibrated" (a factor makes the photo calibrated) or drop the factor')
    if units not in ("W m-2 sr-1 nm-1", "per_toa_irradiance"):
        raise InputError(f'{where}: "radiometric_factor" needs absolute "radiance_units", not {json.dumps(units)}',
                         'add "radiance_units": "W m-2 sr-1 nm-1" (or "per_toa_irradiance")')
    return tuple(float(x) for x in vals) * (3 if len(vals) == 1 else 1)


def load_scene(path=None, overrides: dict | None = None) -> Scene:
    """Read, merge and validate a scene file.

    Parameters
    ----------
    path : str or pathlib.Path or None
        JSON scene file (docs/scene-format.md). None: use ``overrides`` only.
    overrides : dict or None
        Same structure as the file (e.g. ``{"sun": {"zenith_deg": 40,
        "azimuth_deg": 180}, "mask": "m.png"}``); values win over the file's.
        A sun override with a sun form replaces the file's whole sun block.
        Relative paths in overrides are relative to the current directory.

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        Malformed JSON (with line and column), no/contradictory/partial sun,
        sun below the horizon, unknown colour space or units, a camera without
        ``model``, bad airmass, ...

    Example
    -------
    >>> load_scene("scene.json", {"color": {"space": "srgb"}})  # doctest: +SKIP
    """
    base: dict[str, Any] = {}
    folder = pathlib.Path.cwd()
    where = "the scene"
    p = None
    if path is not None:
        p = pathlib.Path(path)
        base = _read_json(p)
        folder = p.resolve().parent
        where = f"scene file {p.name}"
        for key in ("mask", "toa_spectrum"):  # resolve file-relative paths before merging
            v = base.get(key)
            if isinstance(v, str) and v and not (key == "toa_spectrum" and v == "transmittance"):
                base[key] = str((folder / v))
        resolve_color_paths(base, folder)
    if overrides is not None and not isinstance(overrides, dict):
        raise InputError("scene overrides must be a dict with the scene file's structure",
                         'pass e.g. {"sun": {"zenith_deg": 40, "azimuth_deg": 180}}')
    raw = _merge(base, overrides or {})
    scene = Scene(path=p, raw=raw)
    scene.extra.update(refuse_unknown_keys(raw, _KNOWN, where))
    if raw.get("bandwidth_nm") is not None:
        bw = _number(raw["bandwidth_nm"], f"{where}: bandwidth_nm", "give the spectral averaging width in nm")
        if not 0.0 < bw <= 200.0:
            raise InputError(f"{where}: bandwidth_nm {bw:g} is outside (0, 200] nm",
                             "give the instrument's spectral width in nm, e.g. 10")
        scene.bandwidth_nm = bw

    am = raw.get("airmass")
    if am is not None:
        am = _number(am, f"{where}: airmass", "give the relative optical air mass (>= 1)")
        if am < 1.0:
            raise InputError(f"{where}: airmass {am:g} is below 1", "give the relative optical air mass (>= 1)")
        scene.airmass = am
    _observer(raw, scene, where)
    _sun(raw, scene, where)

    cam = raw.get("camera")
    if cam is not None:
        if not isinstance(cam, dict):
            raise InputError(f'{where}: "camera" must be an object', 'write "camera": {"model": "pinhole", ...}')
        if "model" not in cam:
            raise InputError(f"{where}: the camera has no model",
                             'add "model": one of pinhole, fisheye-equidistant, equirectangular, '
                             "fisheye-kannala-brandt")
        scene.camera = copy.deepcopy(cam)
    parse_color(raw, scene, where)

    mask = raw.get("mask")
    if mask is not None:
        if not isinstance(mask, str) or not mask:
            raise InputError(f'{where}: "mask" must be a file name', 'write "mask": "sky_mask.png"')
        scene.mask = pathlib.Path(mask)

    cal = raw.get("calibrated", False)
    if not isinstance(cal, bool):
        raise InputError(f'{where}: "calibrated" is {json.dumps(cal)}, not true/false', "write true or false")
    units = raw.get("radiance_units")
    if units is not None and units not in RADIANCE_UNITS:
        raise InputError(f"{where}: unknown radiance_units {units!r}",
                         f"use one of {', '.join(repr(u) for u in RADIANCE_UNITS)}")
    factor = _radiometric_factor(raw, cal, units, where)
    cal = cal or factor is not None
    if cal and units is None:
        raise InputError(f'{where}: "calibrated": true needs "radiance_units"',
                         'add "radiance_units": "W m-2 sr-1 nm-1", or set "calibrated": false')
    scene.calibrated, scene.radiance_units, scene.radiometric_factor = cal, units, factor

    albedo = raw.get("ground_albedo")
    if albedo is not None:
        if isinstance(albedo, bool) or not isinstance(albedo, (int, float)) or not 0.0 <= albedo <= 0.9:
            raise InputError(f'{where}: "ground_albedo" is {json.dumps(albedo)}, not a number in [0, 0.9]',
                             'write the Lambertian ground albedo, e.g. "ground_albedo": 0.15 (grass ~0.2, '
                             'snow ~0.8), or leave it out (0)')
        scene.ground_albedo = float(albedo)

    toa = raw.get("toa_spectrum")
    if toa is not None:
        if not isinstance(toa, str) or not toa:
            raise InputError(f'{where}: "toa_spectrum" must be a CSV file name or "transmittance"',
                             'write "toa_spectrum": "toa.csv" or "transmittance"')
        scene.toa_spectrum = toa if toa == "transmittance" else pathlib.Path(toa)
    return scene
