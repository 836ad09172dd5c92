"""Sky-spectra fits: :func:`fit_spectra` (a long CSV or ``SkySpectra`` plus a scene).

Default free parameters: absolute / per-TOA spectra ``c, v, g`` (the absolute
level fixes c*K; the angular shape near the sun fixes g); relative spectra ``c, v``.
Multiple scattering (:data:`DEFAULT_MS_ABSOLUTE` = ``"auto"``) is chosen with the model
for the measured directions against an all-physics reference (single scattering
misses ~50 % of the sky at 400 nm but ~12 % at 870 nm, which a fit turns into a
too steep spectrum); absolute data with a model given by name get ``sos-fast``.

Example:
    >>> res = fit_spectra("kider/2013-05-27___11.45.00.csv", "kider/2013-05-27___11.45.00.json")   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._fit import DEFAULT_FREE_ABSOLUTE, DEFAULT_FREE_RELATIVE, fit_observation, require_float64
from ._io_spectra import SkySpectra, read_sky_spectra_csv
from ._model_choice import (auto_model_directions, is_auto, multiple_scattering_words,
                            rechoose_directions_at_estimates, with_multiple_scattering)
from ._observation import DEFAULT_SUN_CONE_DEG, NoiseModel, check_observation, spectra_observation
from ._parameters import parse_free
from ._radiance_units import fractional_day_of_year, unit_scale
from ._result import FitResult
from ._scene import load_scene
from ._scene_record import Scene
from ._ssa import apply_ssa

__all__ = ["fit_spectra", "DEFAULT_MS_ABSOLUTE"]

#: multiple scattering used for absolute spectra when the model is given by name (sos-fast: within
#: a few % of "sos" on the Haifa fits at ~1/3 of the cost; single scattering biases alpha and AOD)
DEFAULT_MS_ABSOLUTE = "auto"


def fit_spectra(spectra, scene, *, free=None, model="auto", solver="lm", bandwidth_nm: float | None = None,
                noise: NoiseModel = NoiseModel(rel=0.05, floor_fraction=0.001), robust: str = "none",
                robust_scale: float = 3.0, sun_cone_deg: float = DEFAULT_SUN_CONE_DEG, multistart: int = 0,
                fixed=None, start=None, max_steps: int = 100,
                multiple_scattering: str | None = DEFAULT_MS_ABSOLUTE, ssa=None, argv=None,
                on_checked=None) -> FitResult:
    """Fit sky radiance spectra (CSV path or ``SkySpectra``) with a scene giving sun and units.

    ``bandwidth_nm``: the spectral averaging width used for the solar irradiance
    (default: scene ``bandwidth_nm`` or 10 nm). Units from ``scene.radiance_units``
    (absolute, ``per_toa_irradiance`` or ``relative``; missing = relative).
    ``multiple_scattering``: ``"auto"`` (default: chosen with ``model="auto"``; ``sos-fast`` for
    absolute data and a model given by name) or a fixed setting; None or relative data keep
    the named model's setting.
    ``ssa``: None (fixed at 1 or ``fixed["aerosol_ssa"]``), a value in (0, 1] (fixed), or ``"free"``.
    ``on_checked``: called with no argument once the inputs passed every check, before anything is compiled.
    """
    require_float64()
    import atmos_jax

    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    sp = spectra if isinstance(spectra, SkySpectra) else read_sky_spectra_csv(spectra)
    bw = float(bandwidth_nm if bandwidth_nm is not None else sc.bandwidth_nm if sc.bandwidth_nm is not None
               else 10.0)
    notes = []
    scale, exposure = unit_scale(sc.radiance_units, fractional_day_of_year(sc.time_utc), bw, notes)
    default = DEFAULT_FREE_ABSOLUTE if exposure == "fixed" else DEFAULT_FREE_RELATIVE
    free = parse_free(free) if free is not None else default
    fixed = dict(sc.site_fixed(), **(fixed or {}))  # the observer's altitude and pressure from the scene
    free, fixed, ssa_note = apply_ssa(ssa, free, fixed)
    view_dirs = np.asarray(atmos_jax.direction_from_angles(np.radians(sp.view_zenith_deg),
                                                           np.radians(sp.view_azimuth_deg)))
    sun_dir = np.asarray(atmos_jax.sun_direction(sc.sun_zenith_deg, sc.sun_azimuth_deg), float)
    sun_dirs = np.broadcast_to(sun_dir, view_dirs.shape)
    obs, info = spectra_observation(sp.wavelength_nm, view_dirs, sun_dirs, sp.radiance, sigma=sp.sigma,
                                    scale_per_nm=scale, noise=noise, exposure=exposure, robust=robust,
                                    robust_scale=robust_scale, sun_cone_deg=sun_cone_deg)
    check_observation(obs, len(free), "radiance")
    if on_checked is not None:
        on_checked()
    base, ms_mode = with_multiple_scattering(model, multiple_scattering, absolute=exposure == "fixed")
    choice, chosen = None, base
    if is_auto(model):
        chosen, choice = auto_model_directions(base, view_dirs, sun_dirs, info.wavelengths_nm, notes,
                                               multiple_scattering=ms_mode, exposure_free=exposure != "fixed")
    mdl = chosen.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
    ms_note = f"multiple scattering {multiple_scattering_words(mdl)}"
    notes.append(ms_note)
    if ssa_note:
        notes.append(ssa_note)
    inputs = {str(sp.path): sp.sha256} if sp.path else {}
    facts = {"units": sc.radiance_units or "relative", "bandwidth_nm": bw, "sun_cone_deg": sun_cone_deg,
             "scene": sc.to_dict(), "wavelengths_nm": list(info.wavelengths_nm)}
    res = fit_observation(obs, info, free=free, model=mdl, fixed=fixed, start=start, solver=solver,
                          multistart=multistart, max_steps=max_steps, notes=notes, observation_facts=facts,
                          inputs=inputs, argv=argv, noise=noise, model_choice=choice)
    if choice is None:
        return res
    # judged again at the estimates (the first choice saw the default parameters): refit if they need more
    again, choice2, refit = rechoose_directions_at_estimates(base, view_dirs, sun_dirs, info.wavelengths_nm, chosen,
                                                             choice, res.params(), ms_mode, exposure != "fixed")
    swapped = tuple(choice2["note"] if n == choice["note"] else n for n in res.notes)
    if not refit:
        return dataclasses.replace(res, model_choice=choice2, notes=swapped)
    mdl = again.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
    notes = [choice2["note"] if n == choice["note"] else f"multiple scattering {multiple_scattering_words(mdl)}"
             if n == ms_note else n for n in notes]
    return fit_observation(obs, info, free=free, model=mdl, fixed=fixed, start={n: res.estimates[n] for n in free},
                           solver=solver, max_steps=max_steps, notes=notes, observation_facts=facts, inputs=inputs,
                           argv=argv, noise=noise, model_choice=choice2)
