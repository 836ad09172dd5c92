"""Model choice: the cheapest ``Model`` configuration a scene needs (``choose_model``).

The rule: the error that counts is the one of the radiance a fit compares
with the data, judged on a sparse sample (at most ``max_samples``) of the
scene's own view directions against a reference with all the physics
(spherical shell, nested sun-path quadrature, 256 x 128 nodes, float64, plus a
converged successive-orders multiple-scattering solve), after a per-channel
exposure factor where the exposure is unknown. Two stages share the budget:
the multiple-scattering solver (from none up a ladder of stream/mode/order
counts; each rung with ``base.polarization``, or scalar then polarized with
``polarization="auto"``; the reference multiple scattering is polarized) and the single-scattering quadrature (geometry x view-node count, in
order of frame times measured on CPU, ``benchmarks.calibrate_auto``: plane-parallel
0.4-0.7 of spherical up to 12 nodes, 1.3x from 16; a geometry is skipped outright
when its most accurate candidate already fails). The chosen pair is verified once as one model.

Example:
    >>> import numpy as np
    >>> from atmos_jax import Model, sun_direction, direction_from_angles
    >>> views = np.asarray(direction_from_angles(np.deg2rad([0.0, 10.0, 20.0]), 0.0))
    >>> scene = {"sun_dir": sun_direction(20.0, 0.0), "view_dirs": views}
    >>> model, info = choose_model(scene, 0.01, candidates=candidate_models(Model(), (2, 4)), multiple_scattering="off")
    >>> model.geometry, info["error_max"] < 0.01
    ('plane-parallel', True)
"""

from __future__ import annotations


import jax
import jax.numpy as jnp
import numpy as np

from ._export_cache import persistent_call
from ._geometry import sun_direction
from ._model import Model
from ._params import Params
from ._multiple import multiple_scattering_radiance
from ._sky import sky_radiance, to_channels

__all__ = ["choose_model", "candidate_models", "relative_cost", "reference_model", "scene_sample", "MS_REFERENCE",
           "MS_LADDER", "MAX_FACTOR", "POLARIZATION_REFERENCE"]

#: Measured frame times (ms) per geometry and view-node count: ``python -m benchmarks.calibrate_auto``
#: (``benchmarks/results/auto_cost.md``: 512x512 RGB float32 ``render_directions`` in one call, ``threads=1``, as
#: a fit's residual evaluates the model; sun zenith 60 deg, medians of round-robin rounds, 2-core Xeon @ 2.60GHz
#: VM, 2026-12-17 20:34 UTC, in a slow phase of the VM, after the spherical kernel's per-ray terms moved back
#: into its tiles; the candidates' order is that of the 13:12 calibration). Plane-parallel is the cheaper
#: geometry up to 12 nodes (0.55-0.81 of spherical) and the dearer one from 16 on (1.14-1.17x: its general
#: kernel has no pixel tiles, the spherical kernel does); a spherical frame is about 2.8 ms per node plus 4
#: nodes' worth of per-pixel work. Only the order matters (:func:`candidate_models`), not the CPU's speed.
#: (A render's parts in threads favour the tiled spherical kernel: ad hoc, with the default ``threads``, 0.87-1.04
#: of plane-parallel's time up to 8 nodes; fits evaluate their model in one program.)
_FRAME_MS = {
    "plane-parallel": {2: 10.1, 3: 11.1, 4: 12.6, 6: 19.0, 8: 25.3, 12: 36.3, 16: 63.8, 24: 94.1, 32: 114.5},
    "spherical": {2: 16.0, 3: 20.3, 4: 21.4, 6: 27.6, 8: 31.3, 12: 44.6, 16: 55.6, 24: 80.5, 32: 100.1},
}
#: The converged multiple-scattering solve of the reference (streams per hemisphere, layers, Fourier
#: modes, orders, output elevations): against 16/32/16/32/91 it differs by 0.06-0.13 % RMS and
#: 0.3-0.55 % at most (horizon views) over fisheye skies of turbidity 2-4, sun zenith 20-75 deg.
MS_REFERENCE = "sos:12,24,24,24,61"
#: The reference's polarization: the Rayleigh phase matrix in the multiple scattering (all the physics; the scalar
#: kernel misses it by 1.6-1.9 % RMS at 400 nm, 0.7 % at 550 nm over skies of sun zenith 30-70 deg, default aerosol).
POLARIZATION_REFERENCE = "rayleigh"
#: Multiple-scattering settings tried, cheapest first (``"none"`` = single scattering only).
MS_LADDER = ("none", "sos-fast", "sos:6,12,12,12,31", "sos", "sos:8,16,16,16,46")
#: The maximum relative error may reach this multiple of the (RMS) tolerance.
MAX_FACTOR = 5.0
#: Node counts tried per geometry.
NODE_COUNTS = (2, 3, 4, 6, 8, 12, 16, 24, 32)


def _frame_ms(geometry: str, nodes: int) -> float:
    """:data:`_FRAME_MS` at ``nodes``: linear between the measured counts, extrapolated from the end pairs."""
    table = _FRAME_MS[geometry]
    counts = sorted(table)
    if nodes in table:
        return table[nodes]
    i = int(np.clip(np.searchsorted(counts, nodes), 1, len(counts) - 1))
    n0, n1 = counts[i - 1], counts[i]
    t0, t1 = table[n0], table[n1]
    return max(t0 + (t1 - t0) * (nodes - n0) / (n1 - n0), 0.1 * table[counts[0]])


def relative_cost(model) -> float:
    """Cost-model estimate of a frame's time: ms of a 512x512 frame on the calibration CPU (:data:`_FRAME_MS`,
    measured in RGB), times ``1 + 0.25 (bands - 1)`` / 3 bands' worth for other band counts."""
    n_bands = len(model.band_wavelengths_nm)
    band_factor = (1.0 + 0.25 * (n_bands - 1)) / 1.5
    return _frame_ms(model.geometry, int(model.nodes)) * band_factor


def reference_model(base, nodes: int = 256, sun_nodes: int = 128):
    """The converged reference for ``base``'s physics: spherical, nested sun-path quadrature."""
    return base.replace(geometry="spherical", integration="quadrature", sun_path="quadrature", nodes=nodes,
                        sun_nodes=sun_nodes)


def candidate_models(base, node_counts=NODE_COUNTS, geometries=("plane-parallel", "spherical")):
    """Candidate configurations derived from ``base``, cheapest first (by :func:`relative_cost`)."""
    out = [base.replace(geometry=g, integration="quadrature", sun_path="chapman", nodes=int(n))
           for g in geometries for n in node_counts]
    return sorted(out, key=relative_cost)


def _get(scene, *names, default=None):
    for n in names:
        if isinstance(scene, dict) and n in scene:
            return scene[n]
        if not isinstance(scene, dict) and hasattr(scene, n):
            return getattr(scene, n)
    return default


def scene_sample(scene, max_samples: int = 256, seed: int = 0):
    """(sun_dir (3,), view_dirs (N <= max_samples, 3), params) from a scene description.

    ``scene`` is a dict or object with ``sun_dir`` (unit vector) or
    ``sun_zenith_deg`` + ``sun_azimuth_deg``; the view directions as
    ``view_dirs`` / ``directions`` (``(..., 3)``) or a ``camera`` (pixels on a
    coarse grid, those it sees); optional ``params`` (default ``Params()``).
    Directions below the horizon are dropped; a random subset of at most
    ``max_samples`` is kept, always including the lowest and the nearest-to-sun
    directions (where errors peak).
    """
    sun = _get(scene, "sun_dir")
    if sun is None:
        zen, az = _get(scene, "sun_zenith_deg"), _get(scene, "sun_azimuth_deg", default=180.0)
        if zen is None:
            raise ValueError("scene needs sun_dir or sun_zenith_deg (+ sun_azimuth_deg)")
        sun = sun_direction(float(zen), float(az))
    sun = np.asarray(sun, np.float64)
    views = _get(scene, "view_dirs", "directions")
    if views is None:
        cam = _get(scene, "camera")
        if cam is None:
            raise ValueError("scene needs view_dirs (..., 3) or a camera")
        n = 32
        cols = (np.arange(n) + 0.5) * cam.width / n
        rows = (np.arange(n) + 0.5) * cam.height / n
        C, R = np.meshgrid(cols, rows)
        d = np.asarray(cam.pixel_directions(jnp.asarray(C), jnp.asarray(R)), np.float64)
        ok = np.asarray(cam.pixel_valid(jnp.asarray(C), jnp.asarray(R)))
        views = d[ok]
    views = np.asarray(views, np.float64).reshape(-1, 3)
    views = views[views[:, 2] >= 0.0]
    if views.shape[0] == 0:
        raise ValueError("no view direction of the scene is above the horizon")
    if views.shape[0] > max_samples:
        keep = {int(np.argmin(views[:, 2])), int(np.argmax(views @ sun))}
        rng = np.random.default_rng(seed)
        rest = [i for i in rng.permutation(views.shape[0]) if i not in keep][: max_samples - len(keep)]
        views = views[sorted(keep) + sorted(rest)]
    params = _get(scene, "params", default=None)
    return sun, views, (Params() if params is None else params)


def _radiance_program(views, sun, params, model):
    return sky_radiance(views, sun, params, model)


#: the candidates run once, on a few hundred values: compiling them costs far more than running them,
#: so XLA's backend optimizations are skipped (-30-40 % compile time; the values are the same to
#: rounding). The references are the exception: their nested rules and converged solve run 2x slower
#: unoptimised (128 directions, 16 bands, float64, quiet 2-core VM: single scattering 0.70 -> 0.35 s,
#: multiple scattering 0.76 -> 0.34 s per call, for about 4 s more compile once per machine).
_RUN_ONCE = {"xla_backend_optimization_level": 0}


def _radiance(views, sun, params, model, optimize: bool = False):
    """``sky_radiance`` of one candidate (``optimize``: the reference), compiled once per (model, shapes), kept
    across processes."""
    return persistent_call(_radiance_program, views, sun, params, model,
                           compiler_options=None if optimize else _RUN_ONCE)


def _errors(value, ref):
    ok = ref > 0
    rel = np.where(ok, np.abs(value - ref) / np.where(ok, ref, 1.0), 0.0)
    return float(rel.max()), float(np.sqrt(np.mean(rel[ok] ** 2))) if ok.any() else 0.0


def _profiled(value, ref):
    """``value`` times the per-channel factor that best matches ``ref`` in relative terms (an unknown exposure)."""
    ok = ref > 0
    q = np.where(ok, value / np.where(ok, ref, 1.0), 0.0)
    factor = np.sum(q, axis=0) / np.maximum(np.sum(q * q, axis=0), 1e-300)
    return value * factor


def _diffuse_program(mu_view, cos_theta, mu_sun, params, model, wavelengths_nm):
    wl = jnp.asarray(np.asarray(wavelengths_nm) * 1e-9, mu_view.dtype)
    return to_channels(multiple_scattering_radiance(mu_view, cos_theta, mu_sun, params, model, wl), model)


def _diffuse(mu_view, cos_theta, mu_sun, params, model, wavelengths_nm, optimize: bool = False):
    """The multiple-scattering term alone, in the model's channels (as ``sky_radiance`` adds it)."""
    return persistent_call(_diffuse_program, mu_view, cos_theta, mu_sun, params, model, tuple(wavelengths_nm),
                           compiler_options=None if optimize else _RUN_ONCE)


def _judged_errors(value, total, exposure_free):
    """(max, rms) relative error of ``value`` against ``total``, after the exposure factor if it is unknown."""
    return _errors(_profiled(value, total) if exposure_free else value, total)


def _multiple_scattering_stage(sun, views, params, base, single_ref, budget, dtype, exposure_free, ladder,
                               polarizations):
    """The cheapest multiple-scattering setting of ``ladder`` (each rung with each of ``polarizations``, in
    order) whose error, with the reference single scattering, stays under ``budget`` (rms) and
    ``MAX_FACTOR * budget`` (max) against the reference total (polarized multiple scattering)."""
    if ladder == ():  # "off": single scattering judged alone
        return (dict(multiple_scattering="none", polarization=base.polarization, error_max=0.0, error_rms=0.0,
                     value=0.0), [], single_ref)
    bands = tuple(base.band_wavelengths_nm)
    mu_v, cos_t = views[:, 2], np.clip(views @ sun, -1.0, 1.0)
    with jax.enable_x64(True):
        ms_ref = np.asarray(_diffuse(jnp.asarray(mu_v), jnp.asarray(cos_t), jnp.asarray(sun[2]),
                                     params.astype(jnp.float64),
                                     base.replace(multiple_scattering=MS_REFERENCE, polarization=POLARIZATION_REFERENCE),
                                     bands, optimize=True))
    total = single_ref + ms_ref
    tried, chosen, values = [], None, {}
    rungs = [(name, pol) for name in ladder for pol in ((base.polarization,) if name == "none" else polarizations)]
    for name, pol in rungs:
        ms = 0.0
        if name != "none":
            ms = np.asarray(_diffuse(jnp.asarray(mu_v, dtype), jnp.asarray(cos_t, dtype), jnp.asarray(sun[2], dtype),
                                     params.astype(dtype), base.replace(multiple_scattering=name, polarization=pol),
                                     bands), np.float64)
        emax, erms = _judged_errors(single_ref + ms, total, exposure_free)
        rec = dict(multiple_scattering=name, polarization=pol, error_max=emax, error_rms=erms)
        tried.append(rec)
        values[name, pol] = ms
        if erms <= budget and emax <= MAX_FACTOR * budget:
            chosen = rec
            break
    if chosen is None:
        chosen = min(tried, key=lambda r: r["error_rms"])
    # the chosen term's values (in the model's channels) travel with it: the verification reuses them
    return dict(chosen, value=values[chosen["multiple_scattering"], chosen["polarization"]]), tried, total


def choose_model(scene, tolerance: float = 0.01, base=None, *, max_samples: int = 256, safety: float = 0.8,
                 dtype=jnp.float32, candidates=None, reference=None, multiple_scattering: str = "auto",
                 multiple_scattering_share: float = 0.5, polarization: str = "keep"):
    """The cheapest configuration whose error on the scene's sample stays under ``tolerance``.

    The error is that of the radiance a fit compares with the data: relative to a
    reference with all the physics (spherical shell, nested sun-path quadrature,
    256 x 128 view/sun nodes, float64, plus the converged successive-orders solve
    :data:`MS_REFERENCE` for light scattered more than once and reflected by the
    ground, with the Rayleigh phase matrix: :data:`POLARIZATION_REFERENCE`), in the model's own channels, after a per-channel exposure factor
    when the scene's ``exposure_free`` is true (an uncalibrated photo), on the
    scene's sampled directions. A configuration meets ``tolerance`` when its RMS
    relative error stays under ``tolerance`` and its maximum under
    :data:`MAX_FACTOR` x ``tolerance`` (a least-squares fit is biased by the RMS
    misfit; the maximum bounds what a few pixels near the horizon may carry).

    Two stages share the budget ``safety * tolerance``: the single-scattering
    quadrature (geometry, view nodes; its maximum relative error below
    ``(1 - share) * safety * tolerance``, cheapest by :func:`relative_cost`)
    with the reference multiple scattering added, and then the multiple-scattering
    solver (``multiple_scattering="auto"``: the first of :data:`MS_LADDER`, from
    ``"none"`` up, whose error with the reference single scattering stays under
    ``share * safety * tolerance``). The chosen pair is then verified once, as one
    model, against the reference (``info["error_max"]``, ``["error_rms"]``).

    Args:
        scene: see :func:`scene_sample` (sun, view directions or camera, optional params;
            ``exposure_free``: judge after a per-channel exposure factor).
        tolerance: allowed RMS relative error (the maximum may reach ``MAX_FACTOR`` times it).
        base: the physics to keep (spectral mode, phase functions, ozone ...);
            ``geometry``, ``nodes`` (``sun_path="chapman"``) and, unless ``multiple_scattering="keep"``,
            ``multiple_scattering`` are chosen.
        max_samples: directions evaluated (the reference costs ~ 256 x 128 nodes each).
        safety: margin for the directions not sampled.
        dtype: the dtype the scene will be rendered in (float32 rounding counts).
        candidates: override the single-scattering candidate list (any order; sorted by cost).
        reference: override the single-scattering reference model.
        multiple_scattering: ``"auto"`` (choose from :data:`MS_LADDER`), ``"auto-on"`` (the same
            without ``"none"``), ``"keep"`` (``base``'s setting, judged), a tuple of settings to try, or
            ``"off"``: single scattering judged against the single-scattering reference alone (the
            quadrature's own error, with the whole budget; for studies of the quadrature, not for fits).
        multiple_scattering_share: the share of the budget given to the multiple-scattering stage.
        polarization: ``"keep"`` (every rung with ``base.polarization``, judged) or ``"auto"`` (each rung
            scalar, then polarized: ``Model.polarization`` chosen like the solver).

    Returns:
        ``(model, info)`` with ``info = dict(error_max, error_rms, ok, tolerance, n_samples,
        exposure_free, reference, rule, single_scattering_error=dict(error_max, error_rms),
        candidates=[dict(model=..., error_max=..., error_rms=..., relative_cost=...) of the
        single-scattering stage, cheapest first], multiple_scattering=dict(chosen, reference,
        error_max, error_rms, candidates=[...]))``. ``ok`` is False when the verified model misses
        the tolerance; the most accurate candidates are returned then.
    """
    base = Model() if base is None else base
    sun, views, params = scene_sample(scene, max_samples)
    exposure_free = bool(_get(scene, "exposure_free", default=False))
    if multiple_scattering == "off":
        ladder = ()
    elif multiple_scattering == "keep":
        ladder = (base.multiple_scattering,)
    elif multiple_scattering in ("auto", "auto-on"):
        ladder = MS_LADDER if multiple_scattering == "auto" else tuple(m for m in MS_LADDER if m != "none")
    else:
        ladder = tuple(multiple_scattering)
    if polarization not in ("keep", "auto"):
        raise ValueError(f"choose_model(polarization=...) must be 'keep' or 'auto', got {polarization!r}")
    polarizations = (base.polarization,) if polarization == "keep" else ("none", "rayleigh")
    single = base.replace(multiple_scattering="none")
    ref_model = reference_model(single) if reference is None else reference.replace(multiple_scattering="none")
    with jax.enable_x64(True):
        p64 = params.astype(jnp.float64)
        single_ref = np.asarray(_radiance(jnp.asarray(views, jnp.float64), jnp.asarray(sun, jnp.float64), p64,
                                          ref_model, optimize=True), np.float64)
    budget = safety * tolerance
    # with single scattering kept (nothing to choose or judge there) the whole budget is the quadrature's
    ms_budget = 0.0 if ladder == () else multiple_scattering_share * budget
    ss_budget = budget - ms_budget
    ms_chosen, ms_tried, total = _multiple_scattering_stage(sun, views, params, single, single_ref, ms_budget,
                                                               dtype, exposure_free, ladder, polarizations)
    ms_extra = total - single_ref  # the reference multiple scattering, added to every single-scattering candidate
    cands = sorted(candidate_models(single) if candidates is None else
                   [c.replace(multiple_scattering="none") for c in candidates], key=relative_cost)
    v_d, s_d, p_d = jnp.asarray(views, dtype), jnp.asarray(sun, dtype), params.astype(dtype)
    tried, failed_geometries = [], set()

    single_values = {}

    def evaluate(m):
        single_values[m] = np.asarray(_radiance(v_d, s_d, p_d, m), np.float64)
        emax, erms = _judged_errors(single_values[m] + ms_extra, total, exposure_free)
        rec = dict(model=m, error_max=emax, error_rms=erms, relative_cost=relative_cost(m))
        tried.append(rec)
        return rec

    # a geometry whose most accurate candidate fails is dropped without trying the rest
    geoms = sorted({m.geometry for m in cands}, key=lambda g: _frame_ms(g, 8))
    for geom in geoms[:-1]:  # the costliest geometry is walked anyway
        best = max((m for m in cands if m.geometry == geom), key=lambda m: m.nodes)
        if evaluate(best)["error_max"] > ss_budget:
            failed_geometries.add(geom)
    chosen = None
    for m in cands:
        if m.geometry in failed_geometries:
            continue
        rec = next((r for r in tried if r["model"] == m), None) or evaluate(m)
        if rec["error_max"] <= ss_budget:
            chosen = rec
            break
    if chosen is None:
        chosen = min(tried, key=lambda r: r["error_max"])
    tried.sort(key=lambda r: r["relative_cost"])
    model = chosen["model"].replace(multiple_scattering=ms_chosen["multiple_scattering"],
                                    polarization=ms_chosen["polarization"])
    # the chosen pair, verified as one model. The model's radiance is the single-scattering quadrature
    # plus the multiple-scattering term (channels are linear in the spectrum), and that term depends on
    # the geometry (the beam's air mass) but not on the view nodes: with the geometry the term was judged
    # in, the sum of the two values already computed IS the model's radiance (no compile); else render it.
    if model.geometry == single.geometry or model.multiple_scattering == "none":
        final = single_values[chosen["model"]] + ms_chosen["value"]
    else:
        final = np.asarray(_radiance(v_d, s_d, p_d, model), np.float64)
    emax, erms = _judged_errors(final, total, exposure_free)
    ok = erms <= tolerance and emax <= MAX_FACTOR * tolerance
    info = dict(
        error_max=emax,
        error_rms=erms,
        relative_cost=chosen["relative_cost"],
        ok=ok,
        tolerance=tolerance,
        n_samples=int(views.shape[0]),
        exposure_free=exposure_free,
        reference=ref_model.replace(multiple_scattering=MS_REFERENCE if ladder else "none",
                                    polarization=POLARIZATION_REFERENCE if ladder else ref_model.polarization),
        rule=(f"cheapest configuration with rms relative error <= tolerance and max <= {MAX_FACTOR:g} x tolerance "
              "on the sampled directions against a reference with all the physics (spherical, nested-quadrature "
              "256x128-node float64 single scattering"
              + (f" + {MS_REFERENCE} polarized multiple scattering)" if ladder else "; multiple scattering off)")
              + (", after a per-channel exposure factor" if exposure_free else "")),
        single_scattering_error=dict(error_max=chosen["error_max"], error_rms=chosen["error_rms"]),
        candidates=tried,
        multiple_scattering=dict(chosen=ms_chosen["multiple_scattering"], reference=MS_REFERENCE,
                                 polarization=ms_chosen["polarization"], reference_polarization=POLARIZATION_REFERENCE,
                                 error_max=ms_chosen["error_max"], error_rms=ms_chosen["error_rms"],
                                 candidates=ms_tried),
    )
    return model, info
