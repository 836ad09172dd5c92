"""The model choice judged again at the estimates: kept when the estimates need no more, escalated when they do."""

import numpy as np

import atmos_jax as aj
from fitting._model_choice import auto_model, rechoose_at_estimates


def _low_sun_scene():
    el = np.radians([1.0, 3.0, 6.0, 10.0, 20.0, 40.0, 70.0])
    az = np.radians(np.arange(0.0, 360.0, 45.0))
    E, A = np.meshgrid(el, az)
    views = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    return {"sun_dir": np.asarray(aj.sun_direction(80.0, 0.0)), "view_dirs": views, "exposure_free": True}


def test_a_hazier_sky_than_the_default_gets_a_costlier_model_and_a_refit():
    scene, base = _low_sun_scene(), aj.Model()
    # judged on the quadrature alone (multiple scattering "off"): the compiles stay few
    first, facts = auto_model(base, scene, multiple_scattering="off")
    assert facts["met"]
    kept, kept_facts, refit = rechoose_at_estimates(base, scene, first, facts, aj.Params(c=aj.Params().c * 5.0), "off")
    assert not refit and kept == first
    assert "kept" in kept_facts["note"] and kept_facts["rechecked_at_estimates"]["met"]
    hazy = aj.Params(c=aj.Params().c * 20.0)  # AOD(550) ~ 20x the default's: a low sun's horizon needs more nodes
    again, again_facts, refit = rechoose_at_estimates(base, scene, first, facts, hazy, "off")
    assert refit and aj.relative_cost(again) > aj.relative_cost(first)
    assert again_facts["met"] and again_facts["first_choice"]["nodes"] == first.nodes
    assert "fit repeated" in again_facts["note"]
