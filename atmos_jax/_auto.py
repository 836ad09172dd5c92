"""Choosing the cheapest ``Model`` configuration a scene needs (``Model.auto``).

The rule: list candidate configurations (geometry x view-node count) in order
of a cost model calibrated on CPU timings (plane-parallel node ~ 0.6 of a
spherical node), evaluate each on a sparse sample (at most ``max_samples``) of
the scene's own view directions, and return the first whose maximum relative
error against a converged reference (same physics and spectral mode, spherical
shell, nested sun-path quadrature, 256 x 128 nodes, float64) stays below
``safety * tolerance``. A geometry is skipped outright when its most accurate
candidate already fails (the costliest geometry is walked without this
check), so a low sun does not pay for every plane-parallel node count.

Example:
    >>> import numpy as np
    >>> from atmos_jax import Model, sun_direction, direction_from_angles
    >>> views = np.asarray(direction_from_angles(np.deg2rad([0.0, 10.0, 20.0]), 0.0))
    >>> model, info = choose_model({"sun_dir": sun_direction(20.0, 0.0), "view_dirs": views}, 0.01)
    >>> model.geometry, info["error_max"] < 0.01
    ('plane-parallel', True)
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._geometry import sun_direction
from ._params import Params

__all__ = ["choose_model", "candidate_models", "relative_cost", "reference_model", "scene_sample"]

#: Cost of one view node relative to a spherical node (measured, ``benchmarks/results/summary.md``:
#: 512x512 RGB float32 on a 2-core CPU, plane-parallel 0.5-0.8 of spherical at 4-64 nodes; a
#: spherical frame ~ 7 ms + 2.4 ms per node, i.e. a per-pixel overhead of ~ 3 nodes).
_GEOMETRY_COST = {"plane-parallel": 0.6, "spherical": 1.0}
_PER_PIXEL_OVERHEAD_NODES = 3.0
#: Node counts tried per geometry.
NODE_COUNTS = (2, 3, 4, 6, 8, 12, 16, 24, 32)


def relative_cost(model) -> float:
    """Cost-model estimate of a frame's time (arbitrary units; spherical node = 1 per band)."""
    n_bands = len(model.band_wavelengths_nm)
    per_node = _GEOMETRY_COST[model.geometry] * (1.0 + 0.25 * (n_bands - 1))
    return per_node * (model.nodes + _PER_PIXEL_OVERHEAD_NODES)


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


@functools.partial(jax.jit, static_argnums=3)
def _radiance(views, sun, params, model):
    from ._model import sky_radiance

    return sky_radiance(views, sun, params, model)


def _errors(value, ref):
    ok = ref > 0
    rel = np.where(ok, np.abs(value - ref) / np.where(ok, ref, 1.0), 0.0)
    return float(rel.max()), float(np.sqrt(np.mean(rel[ok] ** 2))) if ok.any() else 0.0


def choose_model(scene, tolerance: float = 0.01, base=None, *, max_samples: int = 256, safety: float = 0.8,
                 dtype=jnp.float32, candidates=None, reference=None):
    """The cheapest configuration whose error on the scene's sample stays under ``tolerance``.

    Args:
        scene: see :func:`scene_sample` (sun, view directions or camera, optional params).
        tolerance: allowed maximum relative error per channel over the sample.
        base: the physics to keep (spectral mode, phase functions, ozone ...);
            only ``geometry``, ``nodes`` (and ``sun_path="chapman"``) are chosen.
        max_samples: directions evaluated (the reference costs ~ 256 x 128 nodes each).
        safety: a candidate must reach ``safety * tolerance`` on the sample, a
            margin for the directions not sampled.
        dtype: the dtype the scene will be rendered in (float32 rounding counts).
        candidates: override the candidate list (any order; sorted by cost).
        reference: override the reference model.

    Returns:
        ``(model, info)`` with ``info = dict(error_max, error_rms, relative_cost,
        ok, n_samples, reference, candidates=[dict(model=..., error_max=...,
        error_rms=..., relative_cost=...) evaluated, cheapest first])``.
        ``ok`` is False when no candidate met the tolerance; the most accurate
        one is returned then.
    """
    from ._model import Model

    base = Model() if base is None else base
    sun, views, params = scene_sample(scene, max_samples)
    ref_model = reference_model(base) if reference is None else reference
    with jax.enable_x64(True):
        p64 = params.astype(jnp.float64)
        ref = np.asarray(_radiance(jnp.asarray(views, jnp.float64), jnp.asarray(sun, jnp.float64), p64, ref_model),
                         np.float64)
    cands = sorted(candidate_models(base) if candidates is None else list(candidates), key=relative_cost)
    v_d = jnp.asarray(views, dtype)
    s_d = jnp.asarray(sun, dtype)
    p_d = params.astype(dtype)
    tried, failed_geometries = [], set()

    def evaluate(m):
        val = np.asarray(_radiance(v_d, s_d, p_d, m), np.float64)
        emax, erms = _errors(val, ref)
        rec = dict(model=m, error_max=emax, error_rms=erms, relative_cost=relative_cost(m))
        tried.append(rec)
        return rec

    # a geometry whose most accurate candidate fails is dropped without trying the rest
    geoms = sorted({m.geometry for m in cands}, key=lambda g: _GEOMETRY_COST[g])
    for geom in geoms[:-1]:  # the costliest geometry is walked anyway
        best = max((m for m in cands if m.geometry == geom), key=lambda m: m.nodes)
        if evaluate(best)["error_max"] > safety * tolerance:
            failed_geometries.add(geom)
    chosen = None
    for m in cands:
        if m.geometry in failed_geometries:
            continue
        rec = next((r for r in tried if r["model"] == m), None) or evaluate(m)
        if rec["error_max"] <= safety * tolerance:
            chosen = rec
            break
    ok = chosen is not None
    if not ok:
        chosen = min(tried, key=lambda r: r["error_max"])
    tried.sort(key=lambda r: r["relative_cost"])
    info = dict(
        error_max=chosen["error_max"],
        error_rms=chosen["error_rms"],
        relative_cost=chosen["relative_cost"],
        ok=ok,
        tolerance=tolerance,
        n_samples=int(views.shape[0]),
        reference=ref_model,
        candidates=tried,
    )
    return chosen["model"], info


_ = dataclasses
