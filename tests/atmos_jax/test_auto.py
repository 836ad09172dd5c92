"""choose_model: cheap configurations for easy scenes, accurate ones for hard scenes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import Model
from atmos_jax import candidate_models, choose_model, reference_model, relative_cost, scene_sample
from atmos_jax._auto import _radiance  # the jitted radiance choose_model compiles: shares its compile cache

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
    model, info = choose_model(scene, 0.01, candidates=candidate_models(Model(), NODES))
    assert info["ok"]
    assert model.geometry == "plane-parallel" and model.nodes <= 4
    assert info["error_max"] <= 0.01
    assert _full_scene_error(model, scene) <= 0.01


def test_low_sun_horizon_views_need_spherical_and_more_nodes():
    scene = dict(sun_zenith_deg=85.0, sun_azimuth_deg=90.0,
                 view_dirs=_grid(np.array([80.0, 84.0, 87.0, 89.0, 90.0]), np.arange(0, 360, 40)))
    model, info = choose_model(scene, 0.01, Model(), candidates=candidate_models(Model(), NODES))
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
