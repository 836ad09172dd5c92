"""A poor fit says so: reduced chi-square with the sigma used, binned residual structure, status qualifiers.

One 48x48 fisheye sky (one model, one pixel budget: one compile) rendered correctly, with the camera
rotated 90 deg in azimuth, with R and B swapped and sRGB-encoded but declared linear (the binning and
thresholds on synthetic residual arrays: ``test_residual_structure.py``).
"""

import dataclasses
import functools
import json

import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from fitting import fit_image
from fitting._diagnostics import linearize
from fitting._fit_quality import FitQuality, assess_fit
from fitting._io_image import SkyImage
from fitting._least_squares import make_args
from fitting._observation import Observation
from fitting._parameters import DEFAULT_FIXED, FreeParameters
from fitting._scene import load_scene

from ._synthetic import SUN, fit_model, truth_params

CAM = {"model": "fisheye-equidistant", "width": 48, "height": 48, "cx": 24.0, "cy": 24.0, "radius_px": 24.0}
PIXELS = 1000
FREE = ("c", "v")


def test_status_words_keep_the_converged_prefix():
    base = dict(reduced_chi2=1.0, dof=10, sigma_source="x", tables={}, channel_offsets={}, significant=[],
                asymmetry=[], pattern=None, channel_share=0.0, poor_fit=False, did_not_move=False,
                std_not_finite=False, warnings=[])
    assert FitQuality(**base).status("converged") == "converged"
    assert FitQuality(**dict(base, poor_fit=True)).status("converged") == "converged (poor fit: see warnings)"
    both = FitQuality(**dict(base, did_not_move=True, std_not_finite=True)).status("converged")
    assert both == "converged (estimates did not move; standard errors not finite: see warnings)"
    assert FitQuality(**dict(base, poor_fit=True)).status("failed: max steps") == "failed: max steps"


# ----------------------------------------------------------------------------- photos

@functools.lru_cache(maxsize=None)
def _render(north_deg=0.0):
    """25 x the fit's own model at the truth on every pixel (the fit's compiled linearization, in chunks of
    the pixel budget: no separate render compile)."""
    cam = aj.camera_from_dict(dict(CAM, north_deg=north_deg))
    dirs = np.asarray(cam.directions(), float).reshape(-1, 3)
    dirs = np.where(np.isfinite(dirs).all(axis=1, keepdims=True), dirs, [0.0, 0.0, 1.0])
    sun = np.asarray(aj.sun_direction(SUN["zenith_deg"], SUN["azimuth_deg"]), float)
    free = FreeParameters.from_names(FREE)
    theta = jnp.asarray(free.theta_from_values(truth_params()))
    out = []
    for k in range(0, dirs.shape[0], PIXELS):
        chunk = dirs[k:k + PIXELS]
        view = np.concatenate([chunk, np.tile([0.0, 0.0, 1.0], (PIXELS - chunk.shape[0], 1))])
        ones = jnp.ones((PIXELS, 3))
        obs = Observation(view_dirs=jnp.asarray(view), sun_dirs=jnp.asarray(np.tile(sun, (PIXELS, 1))),
                          observed=ones, sigma=ones, weight=ones, scale=ones, exposure="global")
        (m, _), _ = linearize(theta, make_args(obs, free, fit_model(), DEFAULT_FIXED))
        out.append(np.asarray(m)[: chunk.shape[0]])
    return 25.0 * np.concatenate(out).reshape(CAM["height"], CAM["width"], 3)


def _srgb(x):
    x = x / x.max()
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def _fit(pixels):
    sky = SkyImage(pixels=pixels, saturated=np.zeros(pixels.shape[:2], bool), nonfinite=~np.isfinite(pixels).all(2),
                   bit_depth=32, is_float=True, format="openexr", encoding="linear", path=None, sha256="")
    scene = load_scene(overrides={"sun": dict(SUN), "camera": dict(CAM)})
    return fit_image(sky, scene, model=fit_model(), max_pixels=PIXELS, free=FREE)


@functools.lru_cache(maxsize=None)
def _case(name):
    rng = np.random.default_rng({"correct": 3, "rotated": 4, "swapped": 5, "srgb": 6}[name])
    img = {"correct": lambda: _render(), "rotated": lambda: _render(90.0),
           "swapped": lambda: _render()[..., ::-1], "srgb": lambda: _srgb(_render())}[name]()
    return _fit(img * (1.0 + 0.02 * rng.standard_normal(img.shape)))


def _poor(res):
    return [w for w in res.diagnostics.warnings if w.startswith("poor fit")]


def test_correct_photo_with_realistic_noise_stays_quiet():
    res = _case("correct")
    q = res.quality
    assert res.status == "converged", res.diagnostics.warnings
    assert not _poor(res) and not q.poor_fit and q.pattern is None and q.significant == []
    assert q.reduced_chi2 < 3 and "noise model" in q.sigma_source and "fitted values" in q.sigma_source
    d = json.loads(json.dumps(res.to_dict()))
    fq = d["diagnostics"]["fit_quality"]
    assert fq["poor_fit"] is False and fq["sigma"] == q.sigma_source
    table = fq["binned_residuals"]["scattering_angle"]
    assert table["edges_deg"][0] == 0 and len(table["n"]) == len(table["edges_deg"]) - 1
    assert sum(sum(row) for row in fq["binned_residuals"]["view_zenith"]["n"]) == res.observation["n_values"]


def test_estimates_that_did_not_move_or_have_no_finite_errors_are_not_plain_converged():
    res = _case("correct")
    args, diag = res.fit_args, res.diagnostics
    q = assess_fit(args, res.theta, diag, theta0=res.theta, sigma_source="x")
    assert q.did_not_move and q.status("converged") == "converged (estimates did not move: see warnings)"
    bad = dataclasses.replace(diag, std=dict(diag.std, v=float("nan")))
    q = assess_fit(args, res.theta, bad, theta0=np.zeros_like(res.theta), sigma_source="x")
    assert q.std_not_finite and not q.did_not_move and "standard errors not finite" in q.status("converged")


def test_camera_rotated_in_azimuth_warns_geometry():
    res = _case("rotated")
    q = res.quality
    assert res.status.startswith("converged") and "poor fit" in res.status
    (w,) = _poor(res)
    assert q.pattern == "geometry" and q.asymmetry
    assert "solar meridian" in w and "most likely the camera geometry or north" in w


@pytest.mark.parametrize("name", ["swapped", "srgb"])
def test_wrong_colour_warns_colour(name):
    res = _case(name)
    q = res.quality
    assert res.status.startswith("converged") and "poor fit" in res.status
    (w,) = _poor(res)
    assert q.pattern == "colour"
    assert "colours do not match" in w and "most likely the colour space" in w
