"""Photo fits: validated image inputs (:func:`load_image_inputs`) and :func:`fit_image`.

Every check of a photo's inputs happens once, in :func:`load_image_inputs`, before
anything is compiled: the scene has a camera, the camera builds and has the image's
size, the image and its mask are readable and leave enough usable pixels. It reads
the image once (with the scene's colour encoding) and returns an
:class:`ImageInputs` that :func:`fit_image` takes as it is (a path or a
``SkyImage`` is passed through :func:`load_image_inputs` first).

Default free parameters of an uncalibrated photo: ``c, v`` (+ the exposure,
profiled out), and ``g`` when the aureole is in view (:func:`default_free_image`):
K enters only as c*K, p_n is degenerate with the exposure, and g is weakly
constrained once the sun's aureole is out of view. The model is chosen on the
fitted samples themselves (``atmos_jax.choose_model``: geometry, nodes and
multiple scattering against a reference with all the physics), judged after the
profiled exposure.

Example:
    >>> inputs = load_image_inputs("sky.exr", "scene.json")            # doctest: +SKIP
    >>> res = fit_image(inputs)                                        # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._errors import InputError
from ._files import file_sha256
from ._fit import DEFAULT_FREE_IMAGE, WHY_FIXED_IMAGE, WHY_FIXED_IMAGE_G, fit_observation, require_float64
from ._io_image import SkyImage, read_mask, validate_image
from ._model_choice import auto_model, image_model, is_auto, rechoose_at_estimates, with_multiple_scattering
from ._observation import DEFAULT_MAX_PIXELS, DEFAULT_SUN_CONE_DEG, NoiseModel, check_observation, image_observation
from ._parameters import parse_free
from ._photo_calibration import photo_channel_scale
from ._result import FitResult, ImageFit
from ._scene import load_scene
from ._scene_record import Scene
from ._sky_frames import read_sky_frame
from ._ssa import apply_ssa

__all__ = ["ImageInputs", "load_image_inputs", "fit_image", "default_free_image", "min_scattering_angle_deg",
           "AUREOLE_DEG", "AUREOLE_MIN_SAMPLES"]

#: the aerosol phase parameter g is fitted by default when at least AUREOLE_MIN_SAMPLES of the fitted
#: samples lie within AUREOLE_DEG of the sun (outside the sun mask): the aureole's shape constrains g
AUREOLE_DEG = 30.0
AUREOLE_MIN_SAMPLES = 20


def min_scattering_angle_deg(view_dirs, sun_dir) -> float:
    """Smallest scattering angle (deg) among the fitted view directions (180 when there are none)."""
    if len(view_dirs) == 0:
        return 180.0
    cos_t = np.clip(np.asarray(view_dirs, float) @ np.asarray(sun_dir, float), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos_t.max())))


def default_free_image(view_dirs, sun_dir):
    """The default free set of a photo and the note that says why: (names, note).

    ``c, v`` always (+ the exposure, profiled out); ``g`` too when the aureole is in view:
    at least :data:`AUREOLE_MIN_SAMPLES` fitted samples within :data:`AUREOLE_DEG` deg of the sun.
    K (only c*K enters), p_n (degenerate with the exposure) stay fixed.
    """
    cos_t = np.clip(np.asarray(view_dirs, float) @ np.asarray(sun_dir, float), -1.0, 1.0)
    n_aureole = int(np.sum(cos_t >= np.cos(np.radians(AUREOLE_DEG))))
    if n_aureole >= AUREOLE_MIN_SAMPLES:
        return ("c", "v", "g"), (f"default free set c, v, g: the aureole is in view ({n_aureole} fitted samples "
                                 f"within {AUREOLE_DEG:g} deg of the sun) and its shape constrains g; fixed: "
                                 f"{WHY_FIXED_IMAGE_G}")
    return DEFAULT_FREE_IMAGE, (f"default free set c, v: g fixed at its default because the aureole is not in "
                                f"view ({n_aureole} fitted samples within {AUREOLE_DEG:g} deg of the sun, fewer "
                                f"than {AUREOLE_MIN_SAMPLES}); fixed: {WHY_FIXED_IMAGE}")


@dataclasses.dataclass(frozen=True)
class ImageInputs:
    """A photo fit's validated inputs.

    Attributes:
        image: the :class:`~fitting._io_image.SkyImage` (read once).
        scene: the :class:`~fitting._scene_record.Scene`; camera: its ``atmos_jax`` camera (image-sized).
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
    frame_inputs = {}
    if isinstance(image, SkyImage):
        img = image
    else:  # RGB files as before; RAW files, Bayer mosaics and brackets binned (sc's camera then for the binned frame)
        img, sc, frame_inputs = read_sky_frame(image, sc)
    try:
        camera = atmos_jax.camera_from_dict(sc.camera)
    except ValueError as e:
        raise InputError(str(e)) from None
    h, w = img.shape
    if (camera.width, camera.height) != (w, h):
        raise InputError(f"the camera is {camera.width}x{camera.height} but the image is {w}x{h}",
                         "give the camera width/height of the image actually fitted")
    inputs = {str(img.path): img.sha256} if getattr(img, "path", None) else {}
    inputs.update(frame_inputs)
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
              max_steps: int = 100, seed: int = 0, ssa=None, multiple_scattering: str | None = "auto",
              argv=None, on_checked=None, notes=()) -> FitResult:
    """Fit a sky photograph (uncalibrated unless the scene says ``"calibrated": true``).

    Args:
        image: :class:`ImageInputs` (from :func:`load_image_inputs`; then ``scene``, ``overrides``
            and ``mask`` must be None), an image file path, or a ``SkyImage``.
        scene, overrides, mask: see :func:`load_image_inputs`.
        free: names to fit (default :func:`default_free_image`: ``c, v``, plus ``g`` when the aureole is in
            view); model: ``auto|fast|accurate|JSON`` or a Model.
        multiple_scattering: ``"auto"`` (default: chosen with ``model="auto"`` for the scene) or a fixed
            setting (``none``, ``sos-fast``, ``sos``, ``sos:N,L,M,K``).
        noise: :class:`NoiseModel`; gains: fit one exposure per channel (white balance).
        robust: ``none``, ``huber`` or ``cauchy`` (residual scale ``robust_scale`` sigmas).
        max_pixels: pixel budget (subsampled, seeded); sun_cone_deg: masked radius around the sun.
        ssa: None (fixed at 1 or ``fixed["aerosol_ssa"]``), a value in (0, 1] (fixed), or ``"free"``
            (degenerate with the exposure of an uncalibrated photo: a warning says so).
        on_checked: called with no argument once the inputs passed every check, before anything
            is compiled (the CLI prints its progress line there, so bad input stays one line).
        notes: lines to put first in the result's notes (what the caller did to the inputs).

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
    user_free = parse_free(free) if free is not None else None
    notes = list(notes)  # the caller's (e.g. the sky masks of a first fit), then this fit's own
    sc, camera, img = data.scene, data.camera, data.image
    fixed = dict(sc.site_fixed(), **(fixed or {}))  # the observer's altitude and pressure from the scene
    if sc.ground_albedo is not None and "ground_albedo" not in fixed and "albedo" not in fixed:
        fixed["ground_albedo"] = sc.ground_albedo
    calibrated = bool(sc.calibrated)
    channel_scale, calibration_notes = photo_channel_scale(sc, img.pixels.shape[-1])
    dirs = np.asarray(camera.directions(), float)
    valid = np.asarray(camera.valid_mask(), bool)
    obs, info = image_observation(img.pixels, dirs, data.sun_dir, usable=data.usable, camera_valid=valid,
                                  noise=noise, exposure="per-channel" if gains else ("fixed" if calibrated else "global"),
                                  robust=robust, robust_scale=robust_scale, max_pixels=max_pixels,
                                  sun_cone_deg=sun_cone_deg, seed=seed, channel_scale=channel_scale)
    view_dirs = np.asarray(obs.view_dirs)[np.asarray(obs.weight).any(axis=1)]
    if user_free is None:
        free, free_note = default_free_image(view_dirs, data.sun_dir)
        if ssa is None:
            notes.append(free_note)
    else:
        free = user_free
    free, fixed, ssa_note = apply_ssa(ssa, free, fixed)
    if ssa_note:
        notes.append(ssa_note)
    check_observation(obs, len(free), "pixel")
    if on_checked is not None:
        on_checked()
    base, ms_mode = with_multiple_scattering(model, multiple_scattering, absolute=calibrated)
    if "ground_albedo" in free:
        if ms_mode == "keep" and base.multiple_scattering == "none":
            raise InputError("the ground albedo is free but multiple scattering is off: the albedo acts only "
                             "through multiple scattering", "drop albedo from --free, or use --model auto (the "
                             "default) or a model with multiple_scattering")
        ms_mode = "auto-on" if ms_mode == "auto" else ms_mode
    choice = None
    base = image_model(base, sc.color_space, sc.color_camera)
    if is_auto(model):
        scene_facts = {"sun_dir": data.sun_dir, "view_dirs": view_dirs, "exposure_free": not calibrated,
                       "ground_albedo": float(fixed.get("ground_albedo", 0.0))}
        mdl, choice = auto_model(base, scene_facts, multiple_scattering=ms_mode,
                                 where="of the fitted samples")
    else:
        mdl = base
    if calibrated:
        notes.extend(calibration_notes)
    else:
        notes.append("exposure profiled out in closed form (weighted linear least squares) on every residual "
                     "evaluation")
    if choice is not None:
        notes.append(choice["note"])
    facts = {"image_shape": list(img.shape), "sun_cone_deg": sun_cone_deg, "scene": sc.to_dict(),
             "color_space": sc.color_space,
             "min_scattering_angle_deg": float(min_scattering_angle_deg(view_dirs, data.sun_dir))}
    summary = ImageFit(path=img.path, sha256=img.sha256, pixels=img.pixels, camera=camera, sun_dir=data.sun_dir,
                       sky=valid & (dirs[..., 2] > 0), scene=sc)
    def fit(model, model_choice, fit_notes, start_values, starts):
        return fit_observation(obs, info, free=free, model=model, fixed=fixed, start=start_values, solver=solver,
                               multistart=starts, max_steps=max_steps,
                               fixed_reason=WHY_FIXED_IMAGE_G if "g" in free else WHY_FIXED_IMAGE, notes=fit_notes,
                               observation_facts=facts, inputs=data.inputs, argv=argv, noise=noise, reweight=True,
                               model_choice=model_choice, image=summary)

    res = fit(mdl, choice, notes, start, multistart)
    if choice is None:
        return res
    # the choice was judged at the default parameters; judged again at the estimates, a hazier or more
    # forward-scattering sky than the default may need a costlier configuration: then the fit is repeated
    mdl2, choice2, refit = rechoose_at_estimates(base, scene_facts, mdl, choice, res.params(), ms_mode,
                                                 where="of the fitted samples")
    def swapped(seq):  # the choice's note replaced by the re-judged one, in place
        return [choice2["note"] if n == choice["note"] else n for n in seq]

    if not refit:
        return dataclasses.replace(res, model_choice=choice2, notes=tuple(swapped(res.notes)))
    return fit(mdl2, choice2, swapped(notes), {n: res.estimates[n] for n in free}, 0)
