"""The fitting API: ``fit_image``, ``fit_spectra``, ``fit_aeronet``, ``sample_posterior``.

Each builds an :class:`~fitting._observation.Observation`, runs the bounded
least-squares solve (:mod:`fitting._least_squares`), computes the errors and
warnings (:mod:`fitting._diagnostics`) and returns a
:class:`~fitting._result.FitResult`. float64 is required: the API raises if
``jax.config.jax_enable_x64`` is off (it never switches it on itself).

Default free parameters (and why, recorded in the result):

* uncalibrated photo: ``c, v`` (+ the exposure, profiled out): K enters only
  as c*K, p_n is degenerate with the exposure, and g is weakly constrained
  once the sun's aureole is masked;
* absolute / per-TOA spectra: ``c, v, g`` (the absolute level fixes c*K;
  the angular shape near the sun fixes g); relative spectra: ``c, v``.

Aerosol absorption: ``ssa`` (``Params.aerosol_ssa``) is fixed at 1 by default
(no absorption, as before). ``ssa=0.9`` (or ``fixed={"ssa": 0.9}``) fixes it,
``ssa="free"`` (or ``"ssa"`` in ``free``) fits it in [0.5, 1]; ``fit_aeronet``
also takes ``ssa="aeronet"`` (AERONET's own ssa440 from the matched inversion:
a comparison mode that uses AERONET's product as an input). The reported AOD is
always the extinction AOD (scattering / ssa); with ssa = 1 it equals the
scattering AOD that sky radiance measures.

Example:
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> res = fit_image("sky.exr", "scene.json")                  # doctest: +SKIP
    >>> res.diagnostics.values["c"], res.diagnostics.std["c"]     # doctest: +SKIP
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from ._diagnostics import diagnose
from ._errors import InputError
from ._least_squares import make_args, solve
from ._observation import (DEFAULT_MAX_PIXELS, DEFAULT_SUN_CONE_DEG, NoiseModel, choose_model, image_observation,
                           spectra_observation)
from ._parameters import BOUNDS, DEFAULT_FIXED, DEFAULT_START, PARAMETER_ORDER, FreeParameters, parse_free
from ._model_choice import (AUTO_TOLERANCE, atmos_jax_model, auto_model, auto_model_directions,  # noqa: F401
                            image_model, is_auto, mdl_ms, with_multiple_scattering)
from ._result import FitResult, provenance

__all__ = ["fit_image", "fit_spectra", "fit_aeronet", "fit_observation", "sample_posterior",
           "require_float64", "image_model", "DEFAULT_FREE_IMAGE", "DEFAULT_FREE_ABSOLUTE",
           "DEFAULT_MS_ABSOLUTE", "AERONET_MIN_SCATTERING_DEG", "AERONET_ROBUST", "AERONET_CHANNELS_NM"]

DEFAULT_FREE_IMAGE = ("c", "v")
DEFAULT_FREE_ABSOLUTE = ("c", "v", "g")
DEFAULT_FREE_RELATIVE = ("c", "v")
_WHY_FIXED_IMAGE = ("uncalibrated photo: K enters only as c*K (degenerate with c), p_n is degenerate with the "
                    "unknown exposure, g is weakly constrained once the sun's aureole is masked")
_WHY_FIXED_SPECTRA = "not free in this fit (K only as c*K; p_n from Bodhaine et al. 1999)"


def require_float64() -> None:
    """Raise unless float64 is enabled (fits and MCMC need it; the library never enables it)."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError("atmos-jax fitting needs float64: call jax.config.update('jax_enable_x64', True) "
                           "before importing/using jax arrays (the atmos-fit CLI does this)")


def fit_observation(obs, info, *, free=DEFAULT_FREE_IMAGE, model=None, fixed=None, start=None, solver="lm",
                    multistart: int = 0, max_steps: int = 100, fixed_reason: str = _WHY_FIXED_SPECTRA,
                    notes=(), observation_facts=None, inputs=None, argv=None,
                    noise_from_model: NoiseModel | None = None) -> FitResult:
    """Fit any :class:`Observation` (the common core of the ``fit_*`` functions).

    Args:
        obs, info: from ``image_observation`` / ``spectra_observation``.
        free: names to fit (any subset of c, v, K, p_n, g, ssa).
        model: ``atmos_jax.Model`` (spectral fields matching the data's channels).
        fixed: values of the parameters not fitted (default ``DEFAULT_FIXED``).
        start: starting values {name: value} (default ``DEFAULT_START``).
        solver: ``lm``, ``dogleg``, ``gauss-newton`` or ``bfgs``.
        multistart: extra random starts drawn from the prior box (lowest cost wins).
        noise_from_model: re-solve once with ``sigma`` from this noise model applied
            to the fitted values (for noise models evaluated on the data).
    """
    require_float64()
    t0 = time.perf_counter()
    fp = FreeParameters.from_names(free)
    fixed_all = dict(DEFAULT_FIXED, **(fixed or {}))
    start_all = dict(DEFAULT_START, **{k: v for k, v in fixed_all.items() if k not in fp.names and k != "c"})
    start_all.update(start or {})
    args = make_args(obs, fp, model, fixed_all)
    theta0 = fp.theta_from_values(start_all)
    starts = fp.random_starts(multistart, seed=1) if multistart else None
    sol = solve(args, theta0, solver, max_steps=max_steps, starts=starts)
    if noise_from_model is not None and sol.success:
        # Weights from the noisy data bias the fit (downward fluctuations weigh more); re-solve once with
        # sigma from the fitted values. Same shapes: the compiled solver is reused.
        obs = _reweighted(obs, sol.theta, args, noise_from_model)
        args = make_args(obs, fp, model, fixed_all)
        sol = solve(args, sol.theta, solver, max_steps=max_steps)
        notes = list(notes) + ["noise sigma recomputed from the fitted values and the fit repeated once "
                               "(weights from noisy data would bias the exposure)"]
    diag = diagnose(args, sol.theta, sol.cost, sigma_calibrated=info.sigma_calibrated, status=sol.status)
    fitted = diag.fitted[: info.n_rows_used]
    observed = np.asarray(obs.observed)[: info.n_rows_used]
    facts = {"n_rows": info.n_rows_used, "n_values": obs.n_used, "channels": list(info.channel_names),
             "exposure": obs.exposure, "robust_loss": obs.robust, "robust_scale": obs.robust_scale,
             "sigma_calibrated": info.sigma_calibrated, "masked": info.masked, "solver": solver,
             "n_starts": sol.n_starts, "start_costs": sol.start_costs}
    if info.max_pixels is not None:
        facts["max_pixels"] = info.max_pixels
    facts.update(observation_facts or {})
    fixed_out = {n: float(fixed_all[n]) for n in PARAMETER_ORDER if n not in fp.names}
    return FitResult(status=sol.status, success=sol.success, n_steps=sol.n_steps, cost=sol.cost,
                     wall_time_s=time.perf_counter() - t0, model=model.describe(), free=fp.names, fixed=fixed_out,
                     fixed_reason=fixed_reason, diagnostics=diag, observation=facts, theta=sol.theta,
                     notes=list(notes) + list(info.notes), provenance=provenance(inputs, argv), fitted=fitted,
                     observed=observed, args=args, info=info)


def apply_ssa(ssa, free: tuple, fixed: dict | None) -> tuple[tuple, dict | None, str | None]:
    """(free, fixed, note) with the ``ssa`` option applied.

    ``ssa``: None (keep ``free`` / ``fixed``: ssa fixed at ``fixed["ssa"]`` or 1), a number in (0, 1]
    (fixed there), or ``"free"`` (added to the free set, box [0.5, 1]).

    Raises:
        InputError: another word, a number outside (0, 1], or a fixed ssa while ``free`` names ssa.
    """
    if ssa is None:
        return free, fixed, None
    if isinstance(ssa, str):
        word = ssa.strip().lower()
        if word == "free":
            lo, hi = BOUNDS["ssa"]
            return parse_free(tuple(free) + (("ssa",) if "ssa" not in free else ())), fixed, \
                f"ssa free (box {lo:g}..{hi:g})"
        try:
            ssa = float(word)
        except ValueError:
            raise InputError(f"ssa {ssa!r} is neither a number nor 'free'",
                             "give a single-scattering albedo in (0, 1], e.g. 0.9, or 'free'") from None
    ssa = float(ssa)
    if not (0.0 < ssa <= 1.0):
        raise InputError(f"ssa {ssa:g} is outside (0, 1]", "give a single-scattering albedo in (0, 1], e.g. 0.9")
    if "ssa" in free:
        raise InputError(f"ssa is both fixed ({ssa:g}) and free", "drop ssa from the free list, or give ssa free")
    return free, dict(fixed or {}, ssa=ssa), f"ssa fixed at {ssa:g}"


def _reweighted(obs, theta, args, noise: NoiseModel):
    """``obs`` with ``sigma`` recomputed from the fitted values ``E * model`` (padding rows keep sigma 1)."""
    import equinox as eqx

    from ._least_squares import predicted_radiance, profiled_exposure

    pred = predicted_radiance(theta, args)
    fitted = np.asarray(profiled_exposure(pred, obs)[None, :] * pred)
    used = np.asarray(obs.weight) > 0
    sigma = np.where(used, noise.sigma(fitted, used), 1.0)
    return eqx.tree_at(lambda o: o.sigma, obs, jnp.asarray(sigma, obs.sigma.dtype))


def _sun_vector(scene):
    import atmos_jax

    return np.asarray(atmos_jax.sun_direction(scene.sun_zenith_deg, scene.sun_azimuth_deg), float)


def fit_image(image, scene=None, *, overrides=None, mask=None, free=None, model="auto", solver="lm",
              noise: NoiseModel = NoiseModel(), gains: bool = False, robust: str = "none",
              robust_scale: float = 3.0, max_pixels: int = DEFAULT_MAX_PIXELS,
              sun_cone_deg: float = DEFAULT_SUN_CONE_DEG, multistart: int = 0, fixed=None, start=None,
              max_steps: int = 100, seed: int = 0, ssa=None, argv=None) -> FitResult:
    """Fit a sky photograph (uncalibrated unless the scene says ``"calibrated": true``).

    Args:
        image: path of an image file, or a ``SkyImage`` (``fitting.read_image``).
        scene: scene file path or a ``Scene`` (``fitting.load_scene``); needs sun and camera.
        overrides: scene overrides (CLI flags), applied when ``scene`` is a path or None.
        mask: mask image path or (H, W) bool array (overrides the scene's mask).
        free: names to fit (default ``c, v``); model: ``auto|fast|accurate|JSON`` or a Model.
        noise: :class:`NoiseModel`; gains: fit one exposure per channel (white balance).
        robust: ``none``, ``huber`` or ``cauchy`` (residual scale ``robust_scale`` sigmas).
        max_pixels: pixel budget (subsampled, seeded); sun_cone_deg: masked radius around the sun.
        ssa: None (fixed at 1 or ``fixed["ssa"]``), a value in (0, 1] (fixed), or ``"free"``
            (degenerate with the exposure of an uncalibrated photo: a warning says so).

    Returns:
        :class:`FitResult` (``result.info.mask`` marks the pixels used).

    Raises:
        InputError: missing geometry, bad files, masks that leave too few pixels, ...
    """
    require_float64()
    from atmos_jax._camera import camera_from_dict

    from ._io_image import SkyImage, read_image, read_mask, validate_image
    from ._scene import Scene, load_scene

    sc = scene if isinstance(scene, Scene) else load_scene(scene, overrides)
    if sc.camera is None:
        raise InputError("no camera geometry is given for the image",
                         "add a \"camera\" block to the scene file, or give --camera and its flags")
    img = image if isinstance(image, SkyImage) else read_image(image, encoding=sc.color_encoding)
    try:
        camera = camera_from_dict(sc.camera)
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
        mpath = mask if mask is not None else sc.mask
        user_mask = read_mask(mpath, img.shape)
        from ._io_image import file_sha256

        inputs[str(mpath)] = file_sha256(mpath)
    usable = validate_image(img, user_mask)
    auto_info = None
    if is_auto(model):
        mdl, auto_info = auto_model(image_model(atmos_jax_model(), sc.color_space, sc.color_camera),
                                    {"sun_dir": _sun_vector(sc), "camera": camera})
    else:
        base = model if not isinstance(model, (str, type(None))) else choose_model(
            model, {"kind": "image", "sun_zenith_deg": sc.sun_zenith_deg})
        mdl = image_model(base, sc.color_space, sc.color_camera)
    calibrated = bool(sc.calibrated)
    dirs = np.asarray(camera.directions(), float)
    valid = np.asarray(camera.valid_mask(), bool)
    obs, info = image_observation(img.pixels, dirs, _sun_vector(sc), usable=usable, camera_valid=valid, noise=noise,
                                  exposure="per-channel" if gains else ("fixed" if calibrated else "global"),
                                  robust=robust, robust_scale=robust_scale, max_pixels=max_pixels,
                                  sun_cone_deg=sun_cone_deg, seed=seed)
    free = parse_free(free) if free is not None else DEFAULT_FREE_IMAGE
    notes = []
    if free == DEFAULT_FREE_IMAGE and ssa is None:
        notes.append(f"default free set c, v for a photo; fixed: {_WHY_FIXED_IMAGE}")
    free, fixed, ssa_note = apply_ssa(ssa, free, fixed)
    if ssa_note:
        notes.append(ssa_note)
    notes.append("exposure profiled out in closed form (weighted linear least squares) on every residual "
                 "evaluation" if not calibrated else "calibrated photo: no exposure fitted")
    facts = {"image_shape": list(img.shape), "noise": noise.describe(), "sun_cone_deg": sun_cone_deg,
             "scene": sc.to_dict(), "color_space": sc.color_space}
    if auto_info is not None:
        facts["model_choice"] = auto_info
        notes.append(f"model auto: {mdl.geometry}, {mdl.nodes} nodes; estimated max relative error "
                     f"{auto_info['error_max']:.2e} on {auto_info['n_samples']} of the scene's directions")
    res = fit_observation(obs, info, free=free, model=mdl, fixed=fixed, start=start, solver=solver,
                          multistart=multistart, max_steps=max_steps, fixed_reason=_WHY_FIXED_IMAGE, notes=notes,
                          observation_facts=facts, inputs=inputs, argv=argv,
                          noise_from_model=noise)
    res.extra = {"camera": camera, "sun_dir": _sun_vector(sc), "image": img, "scene": sc}
    return res


#: multiple scattering used for absolute spectra when the model is given by name (sos-fast: within
#: a few % of "sos" on the Haifa fits at ~1/3 of the cost; single scattering biases alpha and AOD)
DEFAULT_MS_ABSOLUTE = "sos-fast"
#: AERONET defaults: scattering angles masked below this (HG cannot follow the aureole), the loss, the channels
AERONET_MIN_SCATTERING_DEG = 10.0
AERONET_ROBUST = "cauchy"
AERONET_CHANNELS_NM = (440, 500, 675, 870, 1020)


def _day_of_year(t) -> float | None:
    if t is None:
        return None
    tt = t.timetuple()
    return tt.tm_yday + (tt.tm_hour + tt.tm_min / 60.0) / 24.0


def _unit_scale(units: str | None, day_of_year, bandwidth_nm, notes: list):
    """(scale_per_nm, exposure mode) for a radiance unit."""
    from atmos_jax import earth_sun_distance_factor, solar_irradiance_at

    if units == "W m-2 sr-1 nm-1":
        esd = 1.0 if day_of_year is None else earth_sun_distance_factor(day_of_year)
        if day_of_year is None:
            notes.append("no date: the Earth-Sun distance factor is taken as 1 (error up to 3.5 %)")
        notes.append(f"absolute radiances compared via ASTM G173 irradiance averaged over {bandwidth_nm:g} nm "
                     f"x Earth-Sun factor {esd:.4f}")
        return (lambda wl: float(solar_irradiance_at((wl,), bandwidth_nm)[0]) * esd), "fixed"
    if units == "per_toa_irradiance":
        return None, "fixed"
    notes.append("relative radiances: an overall scale is profiled out")
    return None, "global"


def fit_spectra(spectra, scene, *, free=None, model="auto", solver="lm", bandwidth_nm: float | None = None,
                noise: NoiseModel = NoiseModel(rel=0.05, floor_fraction=0.001), robust: str = "none",
                robust_scale: float = 3.0, sun_cone_deg: float = DEFAULT_SUN_CONE_DEG, multistart: int = 0,
                fixed=None, start=None, max_steps: int = 100,
                multiple_scattering: str | None = DEFAULT_MS_ABSOLUTE, ssa=None, argv=None) -> FitResult:
    """Fit sky radiance spectra (CSV path or ``SkySpectra``) with a scene giving sun and units.

    ``bandwidth_nm``: the spectral averaging width used for the solar irradiance
    (default: scene ``bandwidth_nm`` or 10 nm). Units from ``scene.radiance_units``
    (absolute, ``per_toa_irradiance`` or ``relative``; missing = relative).
    ``multiple_scattering``: for absolute / per-TOA data and a model given by name,
    ``Model.multiple_scattering`` (default ``sos-fast``: single scattering misses
    ~50 % of the sky at 400 nm but ~12 % at 870 nm, which a fit turns into a too
    steep spectrum); None or relative data keep the named model's setting.
    ``ssa``: None (fixed at 1 or ``fixed["ssa"]``), a value in (0, 1] (fixed), or ``"free"``.
    """
    require_float64()
    import atmos_jax

    from ._io_spectra import SkySpectra, read_sky_spectra_csv
    from ._scene import Scene, load_scene

    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    sp = spectra if isinstance(spectra, SkySpectra) else read_sky_spectra_csv(spectra)
    bw = float(bandwidth_nm if bandwidth_nm is not None else sc.extra.get("bandwidth_nm", 10.0))
    notes = []
    scale, exposure = _unit_scale(sc.radiance_units, _day_of_year(sc.time_utc), bw, notes)
    vd = np.asarray(atmos_jax.direction_from_angles(np.radians(sp.view_zenith_deg), np.radians(sp.view_azimuth_deg)))
    sd = np.broadcast_to(_sun_vector(sc), vd.shape)
    obs, info = spectra_observation(sp.wavelength_nm, vd, sd, sp.radiance, sigma=sp.sigma, scale_per_nm=scale,
                                    noise=noise, exposure=exposure, robust=robust, robust_scale=robust_scale,
                                    sun_cone_deg=sun_cone_deg)
    base = with_multiple_scattering(model, {"kind": "spectra"}, multiple_scattering if exposure == "fixed" else None)
    choice = None
    if is_auto(model):
        base, choice = auto_model_directions(base, vd, sd, info.wavelengths_nm, notes)
    mdl = base.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
    notes.append(f"multiple scattering {mdl_ms(mdl)}")
    default = DEFAULT_FREE_ABSOLUTE if exposure == "fixed" else DEFAULT_FREE_RELATIVE
    free = parse_free(free) if free is not None else default
    free, fixed, ssa_note = apply_ssa(ssa, free, fixed)
    if ssa_note:
        notes.append(ssa_note)
    inputs = {str(sp.path): sp.sha256} if sp.path else {}
    facts = {"units": sc.radiance_units or "relative", "bandwidth_nm": bw, "noise": noise.describe(),
             "sun_cone_deg": sun_cone_deg, "scene": sc.to_dict(), "wavelengths_nm": list(info.wavelengths_nm)}
    if choice is not None:
        facts["model_choice"] = choice
    return fit_observation(obs, info, free=free, model=mdl, fixed=fixed, start=start, solver=solver,
                           multistart=multistart, max_steps=max_steps, notes=notes, observation_facts=facts,
                           inputs=inputs, argv=argv)


def fit_aeronet(path_or_sequence, time=None, *, free=None, model="auto", solver="lm", bandwidth_nm: float = 10.0,
                noise: NoiseModel = NoiseModel(rel=0.05, floor_fraction=0.001), robust: str = AERONET_ROBUST,
                sun_cone_deg: float = AERONET_MIN_SCATTERING_DEG, fixed=None, max_steps: int = 100,
                channels_nm=AERONET_CHANNELS_NM, multiple_scattering: str | None = DEFAULT_MS_ABSOLUTE,
                ssa=None, argv=None) -> list[FitResult]:
    """Fit AERONET almucantar/principal-plane sequences (all wavelengths together, absolute radiances).

    Defaults (measured on the Haifa 2017 sequences, ``benchmarks/real_data.py``):
    multiple scattering ``sos-fast`` (single scattering misses 10-50 % of the sky
    and turns that into a wrong spectrum), scattering angles below 10 deg
    masked (the HG phase cannot follow the real aureole peak), a Cauchy loss
    (isolated outliers), and the channels 440-1020 nm (1640 nm dropped: K/Junge
    with one v cannot follow it; see the benchmark).

    Args:
        path_or_sequence: a .alm/.ppl file or an ``AeronetSequence``.
        time: ISO time of one sequence's 1020 nm scan start (None: every sequence of the file).
        sun_cone_deg: points at scattering angles below this are masked (default 10 deg).
        channels_nm: nominal AERONET channels to fit (None: all in the file).
        multiple_scattering: ``Model.multiple_scattering`` applied when ``model`` is a
            name (``auto|fast|accurate|JSON`` without that field); a ``Model`` object is used as given.
        ssa: None (fixed at 1 or ``fixed["ssa"]``: the AOD then equals the scattering AOD), a value in
            (0, 1] (fixed), ``"free"`` (weakly separated from the AOD: the warnings give the correlation),
            or ``"aeronet"``: fixed at AERONET's own ssa440 of the matched inversion (AERONET's product
            used as an INPUT, labelled so in notes and ``observation["ssa_source"]``; 1 with a note when
            no inversion matched).

    Returns:
        One :class:`FitResult` per sequence, with ``reference`` holding AERONET's own
        inversion (alpha 440-870, tau 440) beside our values.
    """
    require_float64()
    from ._io_aeronet import AeronetSequence, find_sequence, load_aeronet_sequences
    from ._io_image import file_sha256

    if isinstance(path_or_sequence, AeronetSequence):
        seqs, inputs = [path_or_sequence], {}
    else:
        seqs = load_aeronet_sequences(path_or_sequence)
        inputs = {str(path_or_sequence): file_sha256(path_or_sequence)}
        if time is not None:
            seqs = [find_sequence(seqs, time)]
    if not seqs:
        raise InputError("the AERONET file holds no complete scan sequence", "give another file")
    base = with_multiple_scattering(model, {"kind": "aeronet"}, multiple_scattering)
    keep_nm = None if channels_nm is None else {int(c) for c in channels_nm}
    scans = [_aeronet_points(q, keep_nm) for q in seqs]  # (points, view dirs, sun dirs) per sequence
    choice, choice_notes = None, []
    if is_auto(model):
        # one configuration for the whole file (judged at its lowest sun): every sequence reuses one compile
        base, choice = auto_model_directions(base, np.concatenate([vd for _, vd, _ in scans]),
                                             np.concatenate([sd for _, _, sd in scans]),
                                             np.unique(np.concatenate([p["wavelength_nm"] for p, _, _ in scans])),
                                             choice_notes)
    out = []
    for q, (p, vd, sd) in zip(seqs, scans):
        notes = choice_notes + [f"AERONET {q.kind} sequence starting {q.start_time.isoformat()} at {q.site.name}; "
                                "each scan uses its own sun zenith"]
        scale, _ = _unit_scale("W m-2 sr-1 nm-1", _day_of_year(q.start_time), bandwidth_nm, notes)
        n_rows = len(np.unique(np.round(np.concatenate([vd, sd], axis=1), 9), axis=0))
        obs, info = spectra_observation(p["wavelength_nm"], vd, sd, p["radiance"], scale_per_nm=scale, noise=noise,
                                        exposure="fixed", robust=robust, sun_cone_deg=sun_cone_deg,
                                        pad_to=-(-n_rows // 64) * 64)  # padded: sequences reuse the compiled solver
        notes.append(f"fitted channels {', '.join(info.channel_names)}; scattering angles < {sun_cone_deg:g} deg "
                     f"masked; robust loss {robust}; multiple scattering {mdl_ms(base)}")
        mdl = base.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
        names = parse_free(free) if free is not None else DEFAULT_FREE_ABSOLUTE
        names, fixed_q, ssa_source = _aeronet_ssa(ssa, q, names, fixed, notes)
        facts = {"ssa_source": ssa_source, "units": "W m-2 sr-1 nm-1", "bandwidth_nm": bandwidth_nm, "noise": noise.describe(),
                 "sun_cone_deg": sun_cone_deg, "channels_nm": None if keep_nm is None else sorted(keep_nm),
                 "site": vars(q.site), "kind": q.kind,
                 "sequence_start": q.start_time.isoformat(), "wavelengths_nm": list(info.wavelengths_nm)}
        if choice is not None:
            facts["model_choice"] = choice
        res = fit_observation(obs, info, free=names, model=mdl, fixed=fixed_q, solver=solver, max_steps=max_steps,
                              notes=notes, observation_facts=facts, inputs=inputs, argv=argv)
        res.reference = _aeronet_reference(q, res)
        out.append(res)
    return out


def _aeronet_points(q, keep_nm):
    """(points, view directions, sun directions) of sequence ``q``, restricted to the channels ``keep_nm``."""
    import atmos_jax

    p = q.points()
    if keep_nm is not None:
        sel = np.isin(p["nominal_nm"].astype(int), list(keep_nm))
        if not sel.any():
            raise InputError(f"the sequence at {q.start_time.isoformat()} has none of the channels "
                             f"{sorted(keep_nm)} nm", "give other channels_nm (or None for all)")
        p = {k: v[sel] for k, v in p.items()}
    vd = np.asarray(atmos_jax.direction_from_angles(np.radians(p["view_zenith_deg"]),
                                                    np.radians(p["view_azimuth_deg"])))
    sd = np.asarray(atmos_jax.direction_from_angles(np.radians(p["sun_zenith_deg"]),
                                                    np.radians(p["sun_azimuth_deg"])))
    return p, vd, sd


def _aeronet_ssa(ssa, q, names, fixed, notes: list):
    """(free names, fixed, ssa source in words) for ``fit_aeronet``'s ``ssa`` option on sequence ``q``."""
    if isinstance(ssa, str) and ssa.strip().lower() == "aeronet":
        inv = q.inversion
        value = None if inv is None else (inv.ssa or {}).get(441)
        if value is None:
            notes.append("ssa=aeronet but no AERONET inversion (ssa440) matched this sequence: ssa fixed at 1")
            return names, dict(fixed or {}, ssa=1.0), "default 1 (ssa=aeronet asked, no AERONET ssa440 matched)"
        if "ssa" in names:
            raise InputError("ssa is both free and fixed to AERONET's ssa440", "drop ssa from the free list")
        notes.append(f"ssa fixed at AERONET's own ssa440 = {value:.3f} of the inversion at {inv.time.isoformat()}: "
                     "AERONET's product is used as an INPUT (comparison mode, not an independent retrieval)")
        return names, dict(fixed or {}, ssa=float(value)), "AERONET inversion ssa440 (input from AERONET's product)"
    names, fixed_q, note = apply_ssa(ssa, names, fixed)
    if note:
        notes.append(note)
    if "ssa" in names:
        return names, fixed_q, "fitted"
    value = float((fixed_q or {}).get("ssa", DEFAULT_FIXED["ssa"]))
    return names, fixed_q, f"fixed {value:g}" + (" (default: no absorption; AOD = scattering AOD)"
                                                 if ssa is None and value == 1.0 else "")


def _aeronet_reference(q, res) -> dict:
    inv = q.inversion
    ours = {"alpha440_870": res.diagnostics.derived["angstrom_exponent_440_870"],
            "aod440": res.diagnostics.derived["aod_440"],  # extinction AOD (1/ssa included)
            "scattering_aod440": res.diagnostics.derived["scattering_aod_440"]}
    ref = {"source": "AERONET V2 almucantar inversion (.ssa/.pfn)", "available": inv is not None,
           "ours": {k: {"value": v[0], "std": v[1]} for k, v in ours.items()}}
    if inv is not None:
        ref.update(time=inv.time.isoformat(), alpha440_870=inv.alpha440_870, tau440=inv.tau440_measured,
                   ssa=inv.ssa, sky_error_pct=inv.sky_error_pct, level=inv.level)
    return ref


def sample_posterior(result: FitResult, *, n_walkers: int = 32, n_steps: int = 1000, chain_path=None,
                     resume: bool = True, seed: int = 0, progress: bool = True) -> dict:
    """emcee posterior around a least-squares result (see :mod:`fitting._posterior`).

    The summary is stored in ``result.posterior`` and returned: per parameter
    median/q16/q84 (physical units), acceptance, autocorrelation times, chain file.
    """
    require_float64()
    from ._posterior import batched_log_probability, run_emcee

    args = result.args
    d = result.diagnostics
    scale2 = d.reduced_chi2 if d.covariance_scaled else 1.0
    fp = args.free
    # ball: 1e-3 of the Gauss-Newton std, expressed in theta (d theta = d value / (d value / d theta))
    dv = np.abs(np.diag(np.asarray(jax.jacfwd(lambda t: fp.value_vector(t, args.fixed_dict()))(
        jnp.asarray(result.theta)))))
    std_scaled = np.array([d.std[n] / (1e-17 if n == "c" else 1.0) for n in fp.names])
    ball = 1e-3 * np.where(dv > 0, std_scaled / np.maximum(dv, 1e-300), 1e-3) + 1e-8

    def to_values(thetas):
        fixed = args.fixed_dict()
        vals = jax.vmap(lambda t: jnp.stack(list(fp.values(t, fixed).values())))(jnp.asarray(thetas))
        return np.asarray(vals)

    summary, sampler = run_emcee(batched_log_probability(args, scale2), result.theta, n_walkers=n_walkers,
                                 n_steps=n_steps, ball_scale=ball, chain_path=chain_path, resume=resume, seed=seed,
                                 progress=progress, transform=to_values, names=fp.names)
    summary["likelihood"] = ("profile likelihood (exposure profiled out), residuals scaled by the reduced "
                             f"chi-square {scale2:.4g}" if scale2 != 1.0 else "Gaussian likelihood, given sigmas")
    summary["prior"] = "uniform in each box coordinate (log-uniform in c): " + ", ".join(
        f"{n} in [{lo:.4g}, {hi:.4g}]" for n, lo, hi in zip(fp.names, fp.lower, fp.upper))
    result.posterior = summary
    result.sampler = sampler
    return summary

