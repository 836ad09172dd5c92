"""choose_model: cheap configurations for easy scenes, accurate ones for hard scenes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import Model
from atmos_jax import candidate_models, choose_model, reference_model, relative_cost, scene_sample
from atmos_jax._auto import _diffuse, _radiance  # the jitted functions choose_model compiles: shared compile cache

NODES = (2, 4, 8, 16)  # a short candidate list keeps the compiles few


def _grid(zen_deg, az_deg):
    Z, A = np.meshgrid(np.deg2rad(zen_deg), np.deg2rad(az_deg), indexing="ij")
    return np.asarray(aj.direction_from_angles(Z, A)).reshape(-1, 3)


def _full_scene_error(model, scene):
    sun, views, params = scene_sample(scene, max_samples=10**6)
    with jax.enable_x64(True):
        ref = np.asarray(_radiance(jnp.asarray(views), jnp.asarray(sun), params.astype(jnp.float64),
                                         reference_model(Model())))
    val = np.asarray(_radiance(jnp.asarray(views, jnp.float32), jnp.asarray(sun, jnp.float32),
                                     params.astype(jnp.float32), model), np.float64)
    return float(np.max(np.abs(val / ref - 1.0)))


def test_cost_order_and_candidates():
    c = candidate_models(Model(), NODES)
    costs = [relative_cost(m) for m in c]
    assert costs == sorted(costs)
    assert relative_cost(Model(geometry="plane-parallel", nodes=8)) < relative_cost(Model(nodes=8))
    assert relative_cost(Model(nodes=4)) < relative_cost(Model(nodes=8))


def test_high_sun_narrow_upward_view_is_cheap():
    scene = dict(sun_zenith_deg=20.0, sun_azimuth_deg=0.0, view_dirs=_grid(np.linspace(0, 25, 6), np.arange(0, 360, 45)))
    model, info = choose_model(scene, 0.01, candidates=candidate_models(Model(), NODES), multiple_scattering="off")
    assert info["ok"]
    assert model.geometry == "plane-parallel" and model.nodes <= 4
    assert info["error_max"] <= 0.01
    assert _full_scene_error(model, scene) <= 0.01


def test_low_sun_horizon_views_need_spherical_and_more_nodes():
    scene = dict(sun_zenith_deg=85.0, sun_azimuth_deg=90.0,
                 view_dirs=_grid(np.array([80.0, 84.0, 87.0, 89.0, 90.0]), np.arange(0, 360, 40)))
    model, info = choose_model(scene, 0.01, Model(), candidates=candidate_models(Model(), NODES),
                               multiple_scattering="off")
    assert info["ok"]
    assert model.geometry == "spherical" and model.nodes >= 8
    assert _full_scene_error(model, scene) <= 0.01
    evaluated = {(r["model"].geometry, r["model"].nodes) for r in info["candidates"]}
    assert ("plane-parallel", 2) not in evaluated  # plane-parallel dropped after its best candidate failed


def test_scene_sample_keeps_extremes_and_validates():
    views = _grid(np.linspace(0, 90, 40), np.arange(0, 360, 5))
    sun = np.asarray(aj.sun_direction(60.0, 30.0))
    s, v, p = scene_sample(dict(sun_dir=sun, view_dirs=views), max_samples=50)
    assert v.shape == (50, 3)
    assert np.isclose(v[:, 2].min(), views[:, 2].min())
    assert np.isclose((v @ sun).max(), (views @ sun).max())
    with pytest.raises(ValueError):
        scene_sample(dict(view_dirs=views))
    with pytest.raises(ValueError):
        scene_sample(dict(sun_dir=sun, view_dirs=-views[views[:, 2] > 0.1]))


def test_multiple_scattering_is_switched_on_when_the_tolerance_asks_for_it():
    """Judged against the all-physics reference, single scattering misses the tolerance by far (a third
    of a hazy sky is light scattered more than once): the choice turns multiple scattering on, and the
    chosen model meets the tolerance on every direction of the scene (here the sample is the scene)."""
    base = Model(spectral="spectrum", wavelengths_nm=(450.0, 650.0))
    views = _grid(np.array([0.0, 30.0, 60.0, 80.0]), np.arange(0, 360, 60))
    params = aj.Params.from_turbidity(3.0, v=3.3)
    scene = dict(sun_zenith_deg=40.0, sun_azimuth_deg=0.0, view_dirs=views, params=params, exposure_free=True)
    tol = 0.05
    model, info = choose_model(scene, tol, base, candidates=candidate_models(base, (4, 8)),
                               multiple_scattering=("none", "sos-fast", "sos"))
    ms = {c["multiple_scattering"]: c for c in info["multiple_scattering"]["candidates"]}
    assert ms["none"]["error_rms"] > tol                       # single scattering alone fails
    assert model.multiple_scattering in ("sos-fast", "sos")
    assert info["ok"] and info["error_rms"] <= tol and info["error_max"] <= aj.MAX_FACTOR * tol
    # check on the whole scene: the chosen model against spherical nested-quadrature single scattering +
    # the reference multiple scattering, after the best per-channel exposure factor
    sun = np.asarray(aj.sun_direction(40.0, 0.0))
    with jax.enable_x64(True):
        p64 = params.astype(jnp.float64)
        ref = np.asarray(_radiance(jnp.asarray(views), jnp.asarray(sun), p64, reference_model(base)))
        ref = ref + np.asarray(_diffuse(jnp.asarray(views[:, 2]), jnp.asarray(np.clip(views @ sun, -1, 1)),
                                        jnp.asarray(sun[2]), p64, base.replace(multiple_scattering=aj.MS_REFERENCE),
                                        base.band_wavelengths_nm))
    val = np.asarray(_radiance(jnp.asarray(views, jnp.float32), jnp.asarray(sun, jnp.float32),
                               params.astype(jnp.float32), model), np.float64)
    q = val / ref
    rel = np.abs(q * (q.sum(0) / (q * q).sum(0)) - 1.0)
    assert np.sqrt(np.mean(rel ** 2)) <= tol and rel.max() <= aj.MAX_FACTOR * tol
