"""Batch photo fits, the per-item pieces: inputs -> :class:`PreparedImage` -> (group) -> :class:`FitResult`.

:func:`prepare_image` does for one manifest item what ``fit_image`` does before the model
choice (read and check the files, build the observation, the default free set, ssa), so a bad
item fails here, alone, before anything is compiled. :func:`group_key` says which items may
share one compiled solver. :func:`finish_image` turns an item's solution into the same
:class:`~fitting._result.FitResult` ``fit_observation`` builds (diagnostics, fit quality,
notes), with a note on the batch's model choice.

The code mirrors ``fitting._fit_image.fit_image`` and ``fitting._fit.fit_observation`` through
their public pieces only; a change of the single-fit rules must be made in both places (the
test ``tests/fitting/test_batch.py`` compares the two paths).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

import atmos_jax

from ._diagnostics import diagnose
from ._errors import InputError
from ._fit import WHY_FIXED_IMAGE, WHY_FIXED_IMAGE_G, sigma_source
from ._fit_image import default_free_image, load_image_inputs, min_scattering_angle_deg
from ._fit_quality import assess_fit
from ._model_choice import image_model, is_auto, with_multiple_scattering
from ._observation import NoiseModel, check_observation, image_observation
from ._parameters import DEFAULT_FIXED, DEFAULT_START, PARAMETER_ORDER, FreeParameters, canonical_values, parse_free
from ._photo_calibration import photo_channel_scale
from ._result import FitResult, ImageFit, provenance
from ._ssa import apply_ssa

__all__ = ["PreparedImage", "prepare_image", "group_key", "fixed_and_start", "finish_image",
           "REWEIGHT_NOTE"]

REWEIGHT_NOTE = ("noise sigma recomputed from the fitted values and the fit repeated once "
                 "(weights from noisy data would bias the exposure)")


@dataclasses.dataclass
class PreparedImage:
    """A checked photo item, ready for the model choice and the batched solve.

    obs, info: the observation (rows padded to the budget) and its facts; free: names; fixed: {name: value}
    given; notes; facts: ``result.json`` observation facts; base: the Model before the choice; ms_mode;
    auto: whether the model is chosen; scene_facts: for ``auto_model``; summary: :class:`ImageFit`;
    inputs: {file: sha256}; noise; sun_zenith_deg; options: the item's effective fit options.
    """

    item_id: str
    obs: object
    info: object
    free: tuple
    fixed: dict
    notes: list
    facts: dict
    base: object
    ms_mode: str
    auto: bool
    scene_facts: dict
    summary: ImageFit
    inputs: dict
    noise: NoiseModel
    sun_zenith_deg: float
    options: dict


def prepare_image(item_id: str, data, scene, options: dict) -> PreparedImage:
    """Read and check one photo item (InputError on any problem; nothing compiled).

    ``options``: the effective fit options (``free``, ``ssa``, ``model``, ``multiple_scattering``,
    ``max_pixels``, ``gains``, ``noise``, ``rel_noise``, ``robust``, ``sun_cone``, ``mask``).
    """
    inputs = load_image_inputs(data, scene, mask=options.get("mask"))
    noise = NoiseModel(kind=options.get("noise", "relative"), rel=float(options.get("rel_noise", 0.02)))
    sc, camera, img = inputs.scene, inputs.camera, inputs.image
    fixed = sc.site_fixed()  # the observer's altitude and pressure from the scene
    if sc.ground_albedo is not None:
        fixed["ground_albedo"] = sc.ground_albedo
    calibrated = bool(sc.calibrated)
    channel_scale, calibration_notes = photo_channel_scale(sc, img.pixels.shape[-1])
    dirs = np.asarray(camera.directions(), float)
    valid = np.asarray(camera.valid_mask(), bool)
    sun_cone = float(options.get("sun_cone", 5.0))
    gains = bool(options.get("gains", False))
    obs, info = image_observation(img.pixels, dirs, inputs.sun_dir, usable=inputs.usable, camera_valid=valid,
                                  noise=noise, exposure="per-channel" if gains else ("fixed" if calibrated else "global"),
                                  robust=options.get("robust", "none"), max_pixels=int(options.get("max_pixels", 4096)),
                                  sun_cone_deg=sun_cone, seed=0, channel_scale=channel_scale)
    view_dirs = np.asarray(obs.view_dirs)[np.asarray(obs.weight).any(axis=1)]
    notes = list(calibration_notes)
    ssa = options.get("ssa")
    if ssa == "aeronet":
        raise InputError("ssa 'aeronet' is only for AERONET items", "give a value in (0, 1] or free")
    if options.get("free") is None:
        free, free_note = default_free_image(view_dirs, inputs.sun_dir)
        if ssa is None:
            notes.append(free_note)
    else:
        free = parse_free(options["free"])
    free, fixed, ssa_note = apply_ssa(ssa, free, fixed)
    fixed = dict(fixed or {})
    if ssa_note:
        notes.append(ssa_note)
    check_observation(obs, len(free), "pixel")
    model = options.get("model", "auto")
    base, ms_mode = with_multiple_scattering(model, options.get("multiple_scattering", "auto"), absolute=calibrated)
    if "ground_albedo" in free:
        if ms_mode == "keep" and base.multiple_scattering == "none":
            raise InputError("the ground albedo is free but multiple scattering is off: the albedo acts only "
                             "through multiple scattering", "drop albedo from free, or use model auto")
        ms_mode = "auto-on" if ms_mode == "auto" else ms_mode
    base = image_model(base, sc.color_space, sc.color_camera)
    scene_facts = {"sun_dir": inputs.sun_dir, "view_dirs": view_dirs, "exposure_free": not calibrated,
                   "ground_albedo": float(fixed.get("ground_albedo", 0.0))}
    facts = {"image_shape": list(img.shape), "sun_cone_deg": sun_cone, "scene": sc.to_dict(),
             "color_space": sc.color_space,
             "min_scattering_angle_deg": float(min_scattering_angle_deg(view_dirs, inputs.sun_dir))}
    summary = ImageFit(path=img.path, sha256=img.sha256, pixels=img.pixels, camera=camera, sun_dir=inputs.sun_dir,
                       sky=valid & (dirs[..., 2] > 0), scene=sc)
    zenith = float(np.degrees(np.arccos(np.clip(inputs.sun_dir[2], -1.0, 1.0))))
    return PreparedImage(item_id=item_id, obs=obs, info=info, free=tuple(free), fixed=fixed, notes=notes,
                         facts=facts, base=base, ms_mode=ms_mode, auto=is_auto(model), scene_facts=scene_facts,
                         summary=summary, inputs=inputs.inputs, noise=noise, sun_zenith_deg=zenith, options=options)


def group_key(p: PreparedImage, rows: int, sun_band_deg: float | None) -> tuple:
    """Items with equal keys share one model choice and one compiled solver.

    The key: padded rows, channels, exposure mode, robust loss, free set, base model, multiple-scattering
    mode, solver settings, and (for a chosen model) the sun-zenith band of width ``sun_band_deg``
    (None: one band), so that one group's model, judged at its lowest sun, serves suns close to it.
    """
    o = p.obs
    band = None
    if p.auto and sun_band_deg:
        band = int(p.sun_zenith_deg // float(sun_band_deg))
    return (rows, int(o.observed.shape[1]), o.exposure, o.robust, float(o.robust_scale), p.free, p.base, p.ms_mode,
            p.auto, band, p.options.get("solver", "lm"), int(p.options.get("max_steps", 100)))


def fixed_and_start(free: tuple, fixed: dict) -> tuple[FreeParameters, dict, dict]:
    """(free parameters, every fixed value, start values) as ``fit_observation`` builds them."""
    fp = FreeParameters.from_names(free)
    fixed_all = dict(DEFAULT_FIXED, **canonical_values(fixed))
    start_all = dict(DEFAULT_START, **{k: v for k, v in fixed_all.items() if k not in fp.names and k != "c"})
    for what, values in (("fixed", fixed_all), ("start", start_all)):
        try:
            atmos_jax.check_asymmetry(values["g"])
        except ValueError as e:
            problem = str(e).partition("; ")[0]
            raise InputError(f"{what} {problem}", "give g within the range the model supports") from None
    return fp, fixed_all, start_all


def finish_image(p: PreparedImage, args, sol, theta0, *, model, choice, choice_notes, reweighted: bool,
                 wall_share_s: float, argv=None) -> FitResult:
    """The :class:`FitResult` of one solved item (``args``: the FitArgs solved last; ``sol``: its solution)."""
    t0 = time.perf_counter()
    info = p.info
    diag = diagnose(args, sol.theta, sol.cost, sigma_calibrated=info.sigma_calibrated, status=sol.status)
    quality = assess_fit(args, sol.theta, diag, theta0=theta0, starts=None, channels=info.channel_names,
                         sigma_source=sigma_source(info, p.noise, reweighted=reweighted))
    diag = dataclasses.replace(diag, warnings=list(diag.warnings) + list(quality.warnings))
    notes = list(p.notes)
    notes.append("exposure profiled out in closed form (weighted linear least squares) on every residual "
                 "evaluation" if args.obs.exposure != "fixed" else "calibrated photo: no exposure fitted")
    notes += list(choice_notes)
    if reweighted:
        notes.append(REWEIGHT_NOTE)
    solver = p.options.get("solver", "lm")
    facts = {"n_rows": info.n_rows_used, "n_values": args.obs.n_used, "channels": list(info.channel_names),
             "exposure": args.obs.exposure, "robust_loss": args.obs.robust, "robust_scale": args.obs.robust_scale,
             "sigma_calibrated": info.sigma_calibrated, "masked": info.masked, "solver": solver,
             "n_starts": 1, "start_costs": list(sol.start_costs)}
    if info.max_pixels is not None:
        facts["max_pixels"] = info.max_pixels
    facts.update(p.facts)
    fixed_all = dict(DEFAULT_FIXED, **canonical_values(p.fixed))
    free = tuple(args.free.names)
    observed = np.asarray(args.obs.observed)[: info.n_rows_used]
    return FitResult(solver_result=sol.result, status=quality.status(sol.status), n_steps=sol.n_steps, cost=sol.cost,
                     wall_time_s=wall_share_s + time.perf_counter() - t0, model=model.describe(), free=free,
                     fixed={n: float(fixed_all[n]) for n in PARAMETER_ORDER if n not in free},
                     fixed_reason=WHY_FIXED_IMAGE_G if "g" in free else WHY_FIXED_IMAGE, diagnostics=diag,
                     observation=facts, theta=sol.theta, notes=tuple(notes) + tuple(info.notes),
                     provenance=provenance(p.inputs, argv), fitted=diag.fitted[: info.n_rows_used],
                     observed=observed, fit_args=args, observation_info=info, noise=p.noise, model_choice=choice,
                     image=p.summary, quality=quality)

