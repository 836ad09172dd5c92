"""Which ``atmos_jax.Model`` a fit uses: a ``--model`` name, ``atmos_jax.choose_model`` for a scene, colours.

:func:`model_from_name` maps ``--model fast|accurate|JSON`` to a Model (``auto`` is no
name of a fixed Model: it needs the scene, so it is refused there). ``auto_model``
runs ``atmos_jax.choose_model`` on a scene (image fits: the camera's
directions) and ``auto_model_directions`` on measured directions (spectra, AERONET
scans: the lowest sun, the shortest/middle/longest wavelengths); both return the
model and the JSON-able facts that go into ``result.json``
(``observation.model_choice``). ``image_model`` sets a photo's spectral fields;
``with_multiple_scattering`` resolves a model name plus the multiple-scattering
default of absolute data.
"""

from __future__ import annotations

import json

import numpy as np

from ._errors import InputError

__all__ = ["AUTO_TOLERANCE", "auto_base_model", "auto_model", "auto_model_directions", "image_model", "is_auto",
           "multiple_scattering_words", "model_from_name", "rechoose_at_estimates",
           "rechoose_directions_at_estimates", "with_multiple_scattering"]


def auto_base_model():
    """The Model that ``auto`` starts from (its geometry and nodes are then chosen for the scene)."""
    import atmos_jax

    return atmos_jax.Model()


def model_from_name(name: str):
    """The forward-model configuration of a ``--model`` name: ``fast``, ``accurate`` or Model fields as JSON.

    Args:
        name: ``"fast"`` (6 nodes, 8 colour bands), ``"accurate"`` (16 nodes, 24 bands,
            nested sun-path quadrature), or a JSON object of ``Model`` fields (text or a
            ``.json`` file name).

    Returns:
        ``atmos_jax.Model`` (the spectral fields are set later from the data).

    Raises:
        InputError: ``"auto"`` (it depends on the scene: give ``model="auto"`` to a ``fit_*``
            function, or call :func:`auto_model`), or text that is no valid Model JSON.

    Example:
        >>> model_from_name("fast").nodes
        6
    """
    import atmos_jax

    if name in (None, "auto"):
        raise InputError("model 'auto' is chosen per scene, it is not a fixed configuration",
                         "pass model='auto' to a fit_* function (or call auto_model with the scene), "
                         "or name fast, accurate or a JSON Model")
    if name == "fast":
        return atmos_jax.Model(nodes=6, n_bands=8)
    if name == "accurate":
        return atmos_jax.Model(nodes=16, n_bands=24, sun_path="quadrature")
    text = str(name)
    try:
        if text.strip().startswith("{"):
            fields = json.loads(text)
        else:
            with open(text, encoding="utf-8") as f:
                fields = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"--model {text[:60]!r} is neither auto/fast/accurate nor readable JSON ({e})",
                         'give auto, fast, accurate, or a JSON object such as \'{"nodes": 12}\'') from None
    if not isinstance(fields, dict):
        raise InputError("--model JSON must be an object of Model fields", 'e.g. \'{"nodes": 12}\'')
    if "wavelengths_nm" in fields and fields["wavelengths_nm"] is not None:
        fields["wavelengths_nm"] = tuple(fields["wavelengths_nm"])
    try:
        return atmos_jax.Model(**fields)
    except (TypeError, ValueError) as e:
        raise InputError(f"--model JSON is not a valid Model: {e}",
                         "use the fields of atmos_jax.Model (nodes, geometry, density, ...)") from None


AUTO_TOLERANCE = 0.01


def is_auto(model) -> bool:
    """Whether a fit's ``model`` argument asks for the per-scene choice (``"auto"`` or None, not a Model or other name)."""
    return isinstance(model, (str, type(None))) and model in (None, "auto")


def auto_model(base, scene: dict, tolerance: float = AUTO_TOLERANCE, wavelengths_nm=(400.0, 550.0, 700.0),
               multiple_scattering: str = "auto", where: str = "of the scene's directions"):
    """``atmos_jax.choose_model`` for a scene: (model, JSON-able facts about the choice for ``result.json``).

    The cheapest configuration (geometry, view nodes and, with
    ``multiple_scattering="auto"``, the multiple-scattering solver) whose error on
    a sample of the scene's own directions (128; for photos the fitted samples) at
    ``wavelengths_nm`` (three bands spanning the scene's spectrum), against a
    converged reference with all the physics (spherical nested-quadrature single
    scattering plus a converged successive-orders solve), stays under the
    tolerance, judged after the profiled exposure when the scene's
    ``exposure_free`` is true (see ``atmos_jax.choose_model``).
    ``multiple_scattering``: ``"auto"`` (chosen) or ``"keep"`` (``base``'s setting
    is kept and judged). ``facts["note"]`` is the sentence for the result's notes.
    """
    import atmos_jax

    # judged on three bands spanning the spectrum (the errors are smooth in wavelength):
    # the candidates' compiles and the reference then cost far less than with every band
    wl = tuple(float(w) for w in wavelengths_nm)
    proxy = base.replace(spectral="spectrum", wavelengths_nm=wl, solar="flat", camera=None)
    scene = dict(scene)
    albedo = float(scene.pop("ground_albedo", 0.0) or 0.0)
    scene.setdefault("params", atmos_jax.Params(ground_albedo=albedo))
    chosen, info = atmos_jax.choose_model(scene, tolerance, proxy, max_samples=128,
                                          multiple_scattering=multiple_scattering)
    mdl = base.replace(geometry=chosen.geometry, nodes=chosen.nodes, integration=chosen.integration,
                       sun_path=chosen.sun_path, multiple_scattering=chosen.multiple_scattering)
    bands = "/".join(f"{w:g}" for w in wl)
    ms = info["multiple_scattering"]
    facts = {"rule": info["rule"] + f" (judged at {bands} nm)",
             "tolerance": tolerance, "met": bool(info["ok"]), "error_max": float(info["error_max"]),
             "error_rms": float(info["error_rms"]), "n_samples": int(info["n_samples"]),
             "exposure_profiled": bool(info["exposure_free"]),
             "geometry": mdl.geometry, "nodes": mdl.nodes, "multiple_scattering": mdl.multiple_scattering,
             "judged_wavelengths_nm": list(wl),
             "single_scattering_error": info["single_scattering_error"],
             "multiple_scattering_error": {k: ms[k] for k in ("error_max", "error_rms")},
             "multiple_scattering_reference": ms["reference"],
             "candidates": [{"geometry": c["model"].geometry, "nodes": c["model"].nodes,
                             "error_max": float(c["error_max"]), "error_rms": float(c["error_rms"])}
                            for c in info["candidates"]],
             "multiple_scattering_candidates": ms["candidates"]}
    met = "" if info["ok"] else " (NOT met: the most accurate candidate is used)"
    facts["note"] = (f"model auto: {mdl.geometry}, {mdl.nodes} nodes, multiple scattering "
                     f"{multiple_scattering_words(mdl)}; estimated relative error max {facts['error_max']:.2e}, "
                     f"rms {facts['error_rms']:.2e} on {facts['n_samples']} {where} against the "
                     f"all-physics reference{met}")
    return mdl, facts


def _cost_rank(model) -> tuple:
    """Order of configurations by cost: the multiple-scattering rung first, then the quadrature's cost."""
    import atmos_jax

    ladder = atmos_jax.MS_LADDER
    rung = ladder.index(model.multiple_scattering) if model.multiple_scattering in ladder else len(ladder)
    return rung, atmos_jax.relative_cost(model)


def rechoose_at_estimates(base, scene: dict, model, facts: dict, params, multiple_scattering: str = "auto",
                          where: str = "of the scene's directions"):
    """The model choice judged again at the fitted parameters: (model, facts, refit).

    The first choice is judged at the default parameters (the fit's start); a hazy or strongly
    forward-scattering sky may need more (multiple scattering grows with the optical depth and
    the aureole with g). The candidates' programs are compiled already, so this costs their run
    time only. When the choice at ``params`` is no costlier than ``model`` (same rung of
    ``MS_LADDER`` or lower, and a quadrature no dearer), ``model`` is kept and ``facts`` record
    the check; otherwise the costlier choice is returned with ``refit=True`` (the fit is repeated
    with it, from the estimates) and its facts keep the first choice under ``"first_choice"``.
    """
    again, again_facts = auto_model(base, dict(scene, params=params), facts["tolerance"],
                                    tuple(facts["judged_wavelengths_nm"]), multiple_scattering, where)
    check = {"geometry": again.geometry, "nodes": again.nodes, "multiple_scattering": again.multiple_scattering,
             "met": again_facts["met"], "error_max": again_facts["error_max"], "error_rms": again_facts["error_rms"]}
    if _cost_rank(again) <= _cost_rank(model):
        kept = dict(facts, rechecked_at_estimates=check)
        kept["note"] = (facts["note"] + "; judged again at the estimates, the cheapest configuration there is "
                        f"{again.geometry}, {again.nodes} nodes, multiple scattering {multiple_scattering_words(again)}"
                        " (no costlier than the one fitted: kept)")
        return model, kept, False
    first = {k: facts[k] for k in ("geometry", "nodes", "multiple_scattering", "error_max", "error_rms")}
    again_facts = dict(again_facts, first_choice=first, rechecked_at_estimates=check)
    again_facts["note"] = (again_facts["note"] + f"; chosen again at the estimates of a first fit with {model.geometry}, "
                           f"{model.nodes} nodes, multiple scattering {multiple_scattering_words(model)} (judged at "
                           "the default parameters, which needed less), and the fit repeated from those estimates")
    return again, again_facts, True


def _directions_scene(view_dirs, sun_dirs, wavelengths_nm, exposure_free: bool):
    """(scene, judged bands, sun zenith deg) of measured directions: the lowest sun, band edges and middle."""
    sun_dirs = np.asarray(sun_dirs, float).reshape(-1, 3)
    sun = sun_dirs[int(np.argmin(sun_dirs[:, 2]))]
    view_dirs = np.unique(np.round(np.asarray(view_dirs, float).reshape(-1, 3), 9), axis=0)
    wl = np.sort(np.asarray(wavelengths_nm, float))
    bands = (wl[0], wl[len(wl) // 2], wl[-1]) if len(wl) >= 3 else tuple(wl)
    sun_zenith = float(np.degrees(np.arccos(np.clip(sun[2], -1.0, 1.0))))
    return {"sun_dir": sun, "view_dirs": view_dirs, "exposure_free": exposure_free}, bands, sun_zenith


def auto_model_directions(base, view_dirs, sun_dirs, wavelengths_nm, notes: list, tolerance: float = AUTO_TOLERANCE,
                          multiple_scattering: str = "auto", exposure_free: bool = False):
    """``auto_model`` for measured directions (spectra, AERONET scans): (model, facts); appends a note.

    With several suns the lowest one is judged (errors grow toward the horizon),
    so one configuration (one compile) serves every row; the bands judged are
    the shortest, middle and longest measured wavelengths.
    """
    scene, bands, sun_zenith = _directions_scene(view_dirs, sun_dirs, wavelengths_nm, exposure_free)
    mdl, facts = auto_model(base, scene, tolerance, bands, multiple_scattering,
                            where=f"of the measured directions at sun zenith {sun_zenith:.1f} deg")
    facts["judged_sun_zenith_deg"] = sun_zenith
    notes.append(facts["note"])
    return mdl, facts


def rechoose_directions_at_estimates(base, view_dirs, sun_dirs, wavelengths_nm, model, facts: dict, params,
                                     multiple_scattering: str = "auto", exposure_free: bool = False):
    """:func:`rechoose_at_estimates` for measured directions (the scene of :func:`auto_model_directions`)."""
    scene, _, sun_zenith = _directions_scene(view_dirs, sun_dirs, wavelengths_nm, exposure_free)
    mdl, again, refit = rechoose_at_estimates(base, scene, model, facts, params, multiple_scattering,
                                              where=f"of the measured directions at sun zenith {sun_zenith:.1f} deg")
    again["judged_sun_zenith_deg"] = sun_zenith
    return mdl, again, refit


def image_model(base, color_space: str = "linear-srgb", color_camera: str | None = None):
    """The base Model with the spectral fields of a photo's colour space (solar-weighted colours).

    ``"model"``: the image holds the model's own channels (an ``atmos-render`` output), kept as they are.
    """
    if color_space == "model":
        return base
    spectral = {"linear-srgb": "linear-srgb", "srgb": "linear-srgb", "xyz": "xyz", "camera": "camera"}[color_space]
    return base.replace(spectral=spectral, camera=color_camera if spectral == "camera" else None,
                        solar="astm-g173", wavelengths_nm=None)


def multiple_scattering_words(model) -> str:
    """The multiple-scattering setting of a Model, in words."""
    return "off (single scattering)" if model.multiple_scattering == "none" else model.multiple_scattering


def with_multiple_scattering(model, multiple_scattering: str | None, absolute: bool = False):
    """(base Model, multiple-scattering mode for :func:`auto_model`) of a fit's ``model`` / ``multiple_scattering``.

    ``model="auto"``: :func:`auto_base_model`, and the mode is ``"auto"`` (chosen per scene) unless
    ``multiple_scattering`` names a setting (``none``, ``sos-fast``, ``sos``, ``sos:N,L,M,K``), which is
    kept. A Model object is used as given (mode ``"keep"``). A name (``fast``, ``accurate``, JSON) via
    :func:`model_from_name`, with ``multiple_scattering`` applied unless it is ``auto``/None or the JSON
    named that field itself; ``auto`` with a named model on absolute data gives ``sos-fast`` (single
    scattering misses a third of such a sky).
    """
    ms = None if multiple_scattering in (None, "auto") else multiple_scattering
    if not isinstance(model, (str, type(None))):
        return model, "keep"
    if is_auto(model):
        base = auto_base_model()
        return (base, "auto") if ms is None else (base.replace(multiple_scattering=ms), "keep")
    base = model_from_name(model)
    named = isinstance(model, str) and "multiple_scattering" in model
    if not named:
        if ms is not None:
            base = base.replace(multiple_scattering=ms)
        elif absolute and base.multiple_scattering == "none":
            base = base.replace(multiple_scattering="sos-fast")
    return base, "keep"
