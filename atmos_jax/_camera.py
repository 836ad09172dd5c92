"""Scene-file ``camera`` objects (``scene-format.md``) -> camera instances, with one-line field errors.

``camera_from_dict`` checks every field of a scene file's ``camera`` object
(numbers finite and in range, sizes positive integers, rotations orthonormal)
and builds the camera of ``atmos_jax._camera_models`` that its ``model`` names
(``CAMERA_MODELS``). ``fisheye_defaults`` fills an all-sky fisheye's image
circle from its image size.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._camera_models import EquirectangularCamera, FisheyeEquidistantCamera, KannalaBrandtCamera, PinholeCamera

__all__ = ["camera_from_dict", "CAMERA_MODELS", "CAMERA_FIELDS", "fisheye_defaults"]


_REQUIRED = object()


def _fail(field: str, problem: str, fix: str):
    raise ValueError(f"camera.{field}: {problem}; fix: {fix}")


def _number(d: dict, field: str, hint: str, default=_REQUIRED, ok=lambda v: True):
    """``d[field]`` as a float (``default`` if absent), checked by ``ok``; else a one-line ValueError."""
    value = d.get(field)
    if value is None:
        if default is _REQUIRED:
            _fail(field, f"missing (required for model {d.get('model')!r})", f'add "{field}": <{hint}>')
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or abs(value) == float("inf"):
        _fail(field, f"must be a finite number, got {value!r}", f'give "{field}" as {hint}')
    if not ok(value):
        _fail(field, f"{value!r} is out of range", f'give "{field}" as {hint}')
    return float(value)


def _size(d: dict, field: str) -> int:
    value = _number(d, field, "pixels, a positive integer", ok=lambda v: v >= 1 and v == int(v))
    return int(value)


def _rotation_field(d: dict):
    if d.get("rotation") is None:
        return None
    fix = 'give "rotation" as 3 rows of 3 numbers mapping world (x east, y north, z up) to camera axes'
    try:
        rot = [[float(v) for v in row] for row in d["rotation"]]
    except (TypeError, ValueError):
        _fail("rotation", "must be a 3x3 matrix of numbers", fix)
    if len(rot) != 3 or any(len(row) != 3 for row in rot):
        _fail("rotation", "must be a 3x3 matrix (3 rows of 3 numbers)", fix)
    arr = jnp.asarray(rot, jnp.result_type(float))
    if not bool(jnp.allclose(arr @ arr.T, jnp.eye(3), atol=1e-4)):
        _fail("rotation", "is not orthonormal (R @ R.T != I)", fix)
    return arr


_DEG_AZIMUTH = "degrees clockwise from north"
_DEG_PITCH = ("degrees above the horizon, -90 to 90", lambda v: -90.0 <= v <= 90.0)
_POSITIVE = lambda v: v > 0  # noqa: E731


def _pinhole(d):
    return PinholeCamera(
        _size(d, "width"), _size(d, "height"),
        _number(d, "hfov_deg", "degrees, between 0 and 180", ok=lambda v: 0.0 < v < 180.0),
        _number(d, "yaw_deg", _DEG_AZIMUTH, 0.0),
        _number(d, "pitch_deg", _DEG_PITCH[0], 0.0, _DEG_PITCH[1]),
        _number(d, "roll_deg", "degrees", 0.0),
        cx=_number(d, "cx", "pixels", None), cy=_number(d, "cy", "pixels", None),
        rotation=_rotation_field(d))


def _fisheye_equidistant(d):
    east = d.get("east", "left")
    if east not in ("left", "right"):
        _fail("east", f'must be "left" or "right", got {east!r}',
              'use "left" for a normal all-sky image seen from below, "right" for a mirrored one')
    return FisheyeEquidistantCamera(
        _size(d, "width"), _size(d, "height"), _number(d, "cx", "pixels"), _number(d, "cy", "pixels"),
        _number(d, "radius_px", "pixels, positive", ok=_POSITIVE),
        fov_deg=_number(d, "fov_deg", "degrees, between 0 and 360", 180.0, lambda v: 0.0 < v <= 360.0),
        north_deg=_number(d, "north_deg", "degrees clockwise from image-up", 0.0),
        east=east, rotation=_rotation_field(d))


def _kannala_brandt(d):
    k = d.get("k", [0.0, 0.0, 0.0, 0.0])
    if (not isinstance(k, (list, tuple)) or len(k) != 4
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in k)):
        _fail("k", f"must be a list of 4 numbers [k1, k2, k3, k4], got {k!r}", 'give "k": [k1, k2, k3, k4]')
    return KannalaBrandtCamera(
        _size(d, "width"), _size(d, "height"),
        _number(d, "fx", "pixels, positive", ok=_POSITIVE), _number(d, "fy", "pixels, positive", ok=_POSITIVE),
        _number(d, "cx", "pixels"), _number(d, "cy", "pixels"), k=[float(v) for v in k],
        yaw_deg=_number(d, "yaw_deg", _DEG_AZIMUTH, 180.0),
        pitch_deg=_number(d, "pitch_deg", _DEG_PITCH[0], 90.0, _DEG_PITCH[1]),
        roll_deg=_number(d, "roll_deg", "degrees", 0.0), rotation=_rotation_field(d))


def _equirectangular(d):
    return EquirectangularCamera(_size(d, "width"), _size(d, "height"), _number(d, "yaw_deg", _DEG_AZIMUTH, 0.0),
                                 rotation=_rotation_field(d))


#: the fields each camera model reads (besides ``model``, ``width``, ``height``, ``rotation``)
CAMERA_FIELDS = {
    "pinhole": ("hfov_deg", "yaw_deg", "pitch_deg", "roll_deg", "cx", "cy"),
    "fisheye-equidistant": ("cx", "cy", "radius_px", "fov_deg", "north_deg", "east"),
    "fisheye-kannala-brandt": ("fx", "fy", "cx", "cy", "k", "yaw_deg", "pitch_deg", "roll_deg"),
    "equirectangular": ("yaw_deg",),
}


def _refuse_unknown_fields(d: dict, model: str) -> None:
    """A one-line ValueError for the first field the model does not read (``_``-prefixed: comments)."""
    import difflib

    known = ("model", "width", "height", "rotation") + CAMERA_FIELDS[model]
    for key in d:
        if str(key).startswith("_") or key in known:
            continue
        near = difflib.get_close_matches(str(key), known, n=1, cutoff=0.5)
        hint = f"did you mean {near[0]!r}? " if near else ""
        _fail(str(key), f"unknown field for model {model!r}",
              f"{hint}fields of {model}: {', '.join(known)} (prefix a comment with '_')")


CAMERA_MODELS = {
    "pinhole": _pinhole,
    "fisheye-equidistant": _fisheye_equidistant,
    "fisheye-kannala-brandt": _kannala_brandt,
    "equirectangular": _equirectangular,
}


def camera_from_dict(d: dict):
    """A camera from a scene file's ``camera`` object (``scene-format.md``).

    A field the model does not read (:data:`CAMERA_FIELDS`) is refused with the nearest
    known name suggested (a misspelt ``nort_deg`` would otherwise be ignored); fields starting
    with ``_`` are comments. Any problem raises ``ValueError`` with one line naming the
    field and how to fix it.

    Example:
        >>> cam = camera_from_dict({"model": "pinhole", "width": 320, "height": 240,
        ...                         "hfov_deg": 60.0, "yaw_deg": 175.0, "pitch_deg": 25.0})
        >>> type(cam).__name__, cam.width
        ('PinholeCamera', 320)
    """
    if not isinstance(d, dict):
        raise ValueError(f"camera: must be a JSON object, got {type(d).__name__}; "
                         f'fix: give "camera": {{"model": ..., "width": ..., "height": ...}}')
    names = ", ".join(CAMERA_MODELS)
    model = d.get("model")
    if model is None:
        _fail("model", "missing", f'add "model": one of {names}')
    if model not in CAMERA_MODELS:
        _fail("model", f"unknown model {model!r}", f"use one of {names}")
    _refuse_unknown_fields(d, model)
    return CAMERA_MODELS[model](d)


def fisheye_defaults(camera: dict) -> dict:
    """A copy of a ``fisheye-equidistant`` camera object with its image circle filled from the image size.

    Where absent: ``cx = width / 2``, ``cy = height / 2`` and ``radius_px =
    min(width, height) / 2`` (pixels; a full circle touching the shorter
    side). Other models, and objects whose ``width`` / ``height`` are not
    numbers, are returned unchanged (as a copy).

    Example:
        >>> fisheye_defaults({"model": "fisheye-equidistant", "width": 200, "height": 100})["radius_px"]
        50.0
    """
    cam = dict(camera)
    if cam.get("model") == "fisheye-equidistant" and all(
            isinstance(cam.get(k), (int, float)) and not isinstance(cam.get(k), bool) for k in ("width", "height")):
        cam.setdefault("cx", cam["width"] / 2)
        cam.setdefault("cy", cam["height"] / 2)
        cam.setdefault("radius_px", min(cam["width"], cam["height"]) / 2)
    return cam
