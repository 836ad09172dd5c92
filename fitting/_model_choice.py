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
           "multiple_scattering_words", "model_from_name", "with_multiple_scattering"]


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


def auto_model(base, scene: dict, tolerance: float = AUTO_TOLERANCE, wavelengths_nm=(400.0, 550.0, 700.0)):
    """``atmos_jax.choose_model`` for a scene: (model, JSON-able facts about the choice for ``result.json``).

    The cheapest geometry / node count whose maximum relative error on a sample
    of the scene's own directions (128) at ``wavelengths_nm`` (three bands
    spanning the scene's spectrum), against the converged reference of the same
    single-scattering physics, stays under ``0.8 * tolerance`` (see
    ``atmos_jax.choose_model``). Multiple scattering, where ``base`` has it, is kept
    in the returned model but not part of the judgement (its own error is
    measured in ``benchmarks/validation.md``).
    """
    import atmos_jax

    # judged on three bands spanning the spectrum (the node/geometry error is smooth in wavelength):
    # the candidates' compiles and the reference then cost far less than with every band
    wl = tuple(float(w) for w in wavelengths_nm)
    proxy = base.replace(spectral="spectrum", wavelengths_nm=wl, solar="flat", camera=None,
                         multiple_scattering="none")
    chosen, info = atmos_jax.choose_model(scene, tolerance, proxy, max_samples=128)
    mdl = base.replace(geometry=chosen.geometry, nodes=chosen.nodes, integration=chosen.integration,
                       sun_path=chosen.sun_path)
    bands = "/".join(f"{w:g}" for w in wl)
    facts = {"rule": f"cheapest (geometry, nodes) with max relative error <= 0.8 x tolerance at {bands} nm on "
                      "the scene's sampled directions (single scattering) against a spherical, nested-quadrature "
                      "256x128-node float64 reference",
             "tolerance": tolerance, "met": bool(info["ok"]), "error_max": float(info["error_max"]),
             "error_rms": float(info["error_rms"]), "n_samples": int(info["n_samples"]),
             "geometry": mdl.geometry, "nodes": mdl.nodes, "judged_wavelengths_nm": list(wl),
             "candidates": [{"geometry": c["model"].geometry, "nodes": c["model"].nodes,
                             "error_max": float(c["error_max"])} for c in info["candidates"]]}
    return mdl, facts


def auto_model_directions(base, view_dirs, sun_dirs, wavelengths_nm, notes: list, tolerance: float = AUTO_TOLERANCE):
    """``auto_model`` for measured directions (spectra, AERONET scans): (model, facts); appends a note.

    With several suns the lowest one is judged (errors grow toward the horizon),
    so one configuration (one compile) serves every row; the bands judged are
    the shortest, middle and longest measured wavelengths.
    """
    sun_dirs = np.asarray(sun_dirs, float).reshape(-1, 3)
    sun = sun_dirs[int(np.argmin(sun_dirs[:, 2]))]
    view_dirs = np.unique(np.round(np.asarray(view_dirs, float).reshape(-1, 3), 9), axis=0)
    wl = np.sort(np.asarray(wavelengths_nm, float))
    bands = (wl[0], wl[len(wl) // 2], wl[-1]) if len(wl) >= 3 else tuple(wl)
    mdl, facts = auto_model(base, {"sun_dir": sun, "view_dirs": view_dirs}, tolerance, bands)
    facts["judged_sun_zenith_deg"] = float(np.degrees(np.arccos(np.clip(sun[2], -1.0, 1.0))))
    notes.append(f"model auto: {mdl.geometry}, {mdl.nodes} nodes; estimated max relative error "
                 f"{facts['error_max']:.2e} (single scattering) on {facts['n_samples']} of the measured directions "
                 f"at sun zenith {facts['judged_sun_zenith_deg']:.1f} deg")
    return mdl, facts


def image_model(base, color_space: str = "linear-srgb", color_camera: str | None = None):
    """The base Model with the spectral fields of a photo's colour space (solar-weighted colours)."""
    spectral = {"linear-srgb": "linear-srgb", "srgb": "linear-srgb", "xyz": "xyz", "camera": "camera"}[color_space]
    return base.replace(spectral=spectral, camera=color_camera if spectral == "camera" else None,
                        solar="astm-g173", wavelengths_nm=None)


def multiple_scattering_words(model) -> str:
    """The multiple-scattering setting of a Model, in words."""
    return "off (single scattering)" if model.multiple_scattering == "none" else model.multiple_scattering


def with_multiple_scattering(model, multiple_scattering: str | None):
    """The base Model: a Model object as given; ``auto`` starts from :func:`auto_base_model`; a name via
    :func:`model_from_name`; plus ``multiple_scattering`` (unless the JSON named that field itself, or
    ``multiple_scattering`` is None)."""
    if not isinstance(model, (str, type(None))):
        return model
    base = auto_base_model() if is_auto(model) else model_from_name(model)
    named = isinstance(model, str) and "multiple_scattering" in model
    if multiple_scattering is not None and not named:
        base = base.replace(multiple_scattering=multiple_scattering)
    return base
