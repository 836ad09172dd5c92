"""Photo fits: validated image inputs (:func:`load_image_inputs`) and :func:`fit_image`.

Every check of a photo's inputs happens once, in :func:`load_image_inputs`, before
anything is compiled: the scene has a camera, the camera builds and has the image's
size, the image and its mask are readable and leave enough usable pixels. It reads
the image once (with the scene's colour encoding) and returns an
:class:`ImageInputs` that :func:`fit_image` takes as it is (a path or a
``SkyImage`` is passed through :func:`load_image_inputs` first).

Default free parameters of an uncalibrated photo: ``c, v`` (+ the exposure,
profiled out): K enters only as c*K, p_n is degenerate with the exposure, and g
is weakly constrained once the sun's aureole is masked.

Example:
    >>> inputs = load_image_inputs("sky.exr", "scene.json")            # doctest: +SKIP
    >>> res = fit_image(inputs)                                        # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._errors import InputError
from ._files import file_sha256
from ._fit import DEFAULT_FREE_IMAGE, WHY_FIXED_IMAGE, fit_observation, require_float64
from ._io_image import SkyImage, read_image, read_mask, validate_image
from ._model_choice import auto_base_model, auto_model, image_model, is_auto, model_from_name
from ._observation import DEFAULT_MAX_PIXELS, DEFAULT_SUN_CONE_DEG, NoiseModel, image_observation
from ._parameters import parse_free
from ._result import FitResult, ImageFit
from ._scene import Scene, load_scene
from ._ssa import apply_ssa

__all__ = ["ImageInputs", "load_image_inputs", "fit_image"]


@dataclasses.dataclass(frozen=True)
class ImageInputs:
    """A photo fit's validated inputs.

    Attributes:
        image: the :class:`~fitting._io_image.SkyImage` (read once).
        scene: the :class:`~fitting._scene.Scene`; camera: its ``atmos_jax`` camera (image-sized).
        sun_dir: (3,) unit vector toward the sun.
        usable: (H, W) pixels inside the mask, finite and not saturated.
        inputs: {file: sha256} of the image and mask files (provenance).
    """

    image: SkyImage
    scene: Scene
    camera: object
    sun_dir: np.ndarray
    usable: np.ndarray
    inputs: dict


def load_image_inputs(image, scene=None, *, overrides=None, mask=None) -> ImageInputs:
    """Read and check a photo's inputs (one-line :class:`InputError` on any problem; nothing compiled).

    Args:
        image: image file path or a ``SkyImage``.
        scene: scene file path or a ``Scene`` (needs sun and camera); None: ``overrides`` only.
        overrides: scene overrides (CLI flags), applied when ``scene`` is a path or None.
        mask: mask image path or (H, W) bool array (overrides the scene's mask).
    """
    import atmos_jax

    sc = scene if isinstance(scene, Scene) else load_scene(scene, overrides)
    if sc.camera is None:
        raise InputError("no camera geometry is given for the image",
                         "add a \"camera\" block to the scene file, or give --camera and its flags")
    img = image if isinstance(image, SkyImage) else read_image(image, encoding=sc.color_encoding)
    try:
        camera = atmos_jax.camera_from_dict(sc.camera)
    except ValueError as e:
        raise InputError(str(e)) from None
    h, w = img.shape
    if (camera.width, camera.height) != (w, h):
        raise InputError(f"the camera is {camera.width}x{camera.height} but the image is {w}x{h}",
                         "give the camera width/height of the image actually fitted")
    inputs = {str(img.path): img.sha256} if getattr(img, "path", None) else {}
    user_mask = None
    if isinstance(mask, np.ndarray):
        user_mask = mask.astype(bool)
    elif mask is not None or sc.mask is not None:
        mask_path = mask if mask is not None else sc.mask
        user_mask = read_mask(mask_path, img.shape)
        inputs[str(mask_path)] = file_sha256(mask_path)
    usable = validate_image(img, user_mask)
    sun_dir = np.asarray(atmos_jax.sun_direction(sc.sun_zenith_deg, sc.sun_azimuth_deg), float)
    return ImageInputs(image=img, scene=sc, camera=camera, sun_dir=sun_dir, usable=usable, inputs=inputs)


def fit_image(image, scene=None, *, overrides=None, mask=None, free=None, model="auto", solver="lm",
              noise: NoiseModel = NoiseModel(), gains: bool = False, robust: str = "none",
              robust_scale: float = 3.0, max_pixels: int = DEFAULT_MAX_PIXELS,
              sun_cone_deg: float = DEFAULT_SUN_CONE_DEG, multistart: int = 0, fixed=None, start=None,
              max_steps: int = 100, seed: int = 0, ssa=None, argv=None) -> FitResult:
    """Fit a sky photograph (uncalibrated unless the scene says ``"calibrated": true``).

    Args:
        image: :class:`ImageInputs` (from :func:`load_image_inputs`; then ``scene``, ``overrides``
            and ``mask`` must be None), an image file path, or a ``SkyImage``.
        scene, overrides, mask: see :func:`load_image_inputs`.
        free: names to fit (default ``c, v``); model: ``auto|fast|accurate|JSON`` or a Model.
        noise: :class:`NoiseModel`; gains: fit one exposure per channel (white balance).
        robust: ``none``, ``huber`` or ``cauchy`` (residual scale ``robust_scale`` sigmas).
        max_pixels: pixel budget (subsampled, seeded); sun_cone_deg: masked radius around the sun.
        ssa: None (fixed at 1 or ``fixed["aerosol_ssa"]``), a value in (0, 1] (fixed), or ``"free"``
            (degenerate with the exposure of an uncalibrated photo: a warning says so).

    Returns:
        :class:`FitResult` with ``image`` set (``result.observation_info.mask`` marks the pixels used).

    Raises:
        InputError: missing geometry, bad files, masks that leave too few pixels, ...
    """
    require_float64()
    if isinstance(image, ImageInputs):
        if scene is not None or overrides is not None or mask is not None:
            raise ValueError("fit_image(ImageInputs, ...) takes no scene, overrides or mask: they are in the inputs")
        data = image
    else:
        data = load_image_inputs(image, scene, overrides=overrides, mask=mask)
    free = parse_free(free) if free is not None else DEFAULT_FREE_IMAGE
    notes = []
    if free == DEFAULT_FREE_IMAGE and ssa is None:
        notes.append(f"default free set c, v for a photo; fixed: {WHY_FIXED_IMAGE}")
    free, fixed, ssa_note = apply_ssa(ssa, free, fixed)
    if ssa_note:
        notes.append(ssa_note)
    sc, camera, img = data.scene, data.camera, data.image
    choice = None
    if is_auto(model):
        mdl, choice = auto_model(image_model(auto_base_model(), sc.color_space, sc.color_camera),
                                 {"sun_dir": data.sun_dir, "camera": camera})
    else:
        base = model if not isinstance(model, str) else model_from_name(model)
        mdl = image_model(base, sc.color_space, sc.color_camera)
    calibrated = bool(sc.calibrated)
    dirs = np.asarray(camera.directions(), float)
    valid = np.asarray(camera.valid_mask(), bool)
    obs, info = image_observation(img.pixels, dirs, data.sun_dir, usable=data.usable, camera_valid=valid,
                                  noise=noise, exposure="per-channel" if gains else ("fixed" if calibrated else "global"),
                                  robust=robust, robust_scale=robust_scale, max_pixels=max_pixels,
                                  sun_cone_deg=sun_cone_deg, seed=seed)
    notes.append("exposure profiled out in closed form (weighted linear least squares) on every residual "
                 "evaluation" if not calibrated else "calibrated photo: no exposure fitted")
    if choice is not None:
        notes.append(f"model auto: {mdl.geometry}, {mdl.nodes} nodes; estimated max relative error "
                     f"{choice['error_max']:.2e} on {choice['n_samples']} of the scene's directions")
    facts = {"image_shape": list(img.shape), "sun_cone_deg": sun_cone_deg, "scene": sc.to_dict(),
             "color_space": sc.color_space}
    summary = ImageFit(path=img.path, sha256=img.sha256, pixels=img.pixels, camera=camera, sun_dir=data.sun_dir,
                       sky=valid & (dirs[..., 2] > 0), scene=sc)
    return fit_observation(obs, info, free=free, model=mdl, fixed=fixed, start=start, solver=solver,
                           multistart=multistart, max_steps=max_steps, fixed_reason=WHY_FIXED_IMAGE, notes=notes,
                           observation_facts=facts, inputs=data.inputs, argv=argv, noise=noise, reweight=True,
                           model_choice=choice, image=summary)
