"""``atmos-render``'s ``render.json`` beside an image: the scene and the model it was rendered with.

``atmos-render sky --out DIR`` writes ``DIR/sky.exr`` with ``DIR/render.json`` (sun, camera,
``atmos_jax.Model`` fields, parameters). ``atmos-fit image DIR/sky.exr`` without ``--scene``
reads it: the sun and camera become the scene, the image's channels are the model's own
(colour space ``"model"``), and the render's model is the forward model of the fit, so a render
is fitted back with the physics it was made with.

Example:
    >>> sidecar_path("out/sky.exr").name
    'render.json'
"""

from __future__ import annotations

import json
import pathlib

from ._errors import InputError

__all__ = ["RENDER_SIDECAR", "sidecar_path", "read_render_sidecar"]

#: the file name ``atmos-render`` writes beside its images
RENDER_SIDECAR = "render.json"


def sidecar_path(image_path) -> pathlib.Path:
    """Where ``atmos-render``'s sidecar of ``image_path`` would be."""
    return pathlib.Path(image_path).with_name(RENDER_SIDECAR)


def read_render_sidecar(path):
    """(scene dict in the scene-file format, ``atmos_jax.Model``) from a ``render.json``.

    Raises:
        InputError: unreadable JSON, or a sidecar without sun, camera or model.
    """
    import atmos_jax

    path = pathlib.Path(path)
    try:
        side = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: not a readable render.json ({e})",
                         "give --scene FILE, or remove the broken render.json") from None
    if not isinstance(side, dict) or not all(isinstance(side.get(k), dict) for k in ("sun", "camera", "model")):
        raise InputError(f"{path}: a render.json needs sun, camera and model objects",
                         "give --scene FILE (it takes precedence over render.json)")
    fields = dict(side["model"])
    if fields.get("wavelengths_nm") is not None:
        fields["wavelengths_nm"] = tuple(fields["wavelengths_nm"])
    try:
        model = atmos_jax.Model(**fields)
    except (TypeError, ValueError) as e:
        raise InputError(f"{path}: its model is not a valid atmos_jax.Model ({e})",
                         "give --scene FILE and --model") from None
    sun = {k: side["sun"][k] for k in ("zenith_deg", "azimuth_deg") if k in side["sun"]}
    scene = {"sun": sun, "camera": dict(side["camera"]), "color": {"space": "model", "encoding": "linear"}}
    return scene, model
