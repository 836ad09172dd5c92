"""Calibrated photos (``fitting._photo_calibration``): a radiometric factor, absolute units, no exposure."""

import json

import numpy as np
import pytest

import atmos_jax as aj
from fitting import InputError, fit_image, load_image_inputs
from fitting._io_image import SkyImage
from fitting._model_choice import image_model, model_from_name
from fitting._parameters import aod_per_unit_c
from fitting._scene import load_scene
from tests.fitting._synthetic import BUDGET, CAMERAS, SUN

CAMERA = "Nikon 5100 (NPL)"
FACTOR = [0.8, 1.25, 2.0]  # pixel x factor = W m-2 sr-1 nm-1
ABSOLUTE = "W m-2 sr-1 nm-1"


def _model():
    return image_model(model_from_name("fast"), "camera", CAMERA)


def _scene(**extra):
    return dict({"sun": dict(SUN), "camera": dict(CAMERAS["fisheye"]),
                 "color": {"space": "camera", "camera": CAMERA}, "radiance_units": ABSOLUTE,
                 "radiometric_factor": FACTOR}, **extra)


def _photo(aod550=0.2, v=3.3, rel=0.01, seed=3):
    """A camera-space sky in W m-2 sr-1 nm-1 (response-weighted) divided by FACTOR, with 1 % noise."""
    cam = aj.camera_from_dict(CAMERAS["fisheye"])
    p = aj.Params(c=aod550 / float(aod_per_unit_c(v, 0.6777)), v=v)
    chan = np.asarray(aj.render(cam, aj.sun_direction(SUN["zenith_deg"], SUN["azimuth_deg"]), p, _model()))
    pix = chan * aj.channel_radiance_factor("camera", CAMERA) / np.asarray(FACTOR)
    pix = pix * (1.0 + rel * np.random.default_rng(seed).standard_normal(pix.shape))
    return SkyImage(pixels=pix, saturated=np.zeros(pix.shape[:2], bool), nonfinite=~np.isfinite(pix).all(2),
                    bit_depth=32, is_float=True, format="openexr", encoding="linear", path=None, sha256="")


def _fit(scene):
    inputs = load_image_inputs(_photo(), load_scene(overrides=scene))
    return fit_image(inputs, model=_model(), max_pixels=BUDGET)


def test_an_absolute_photo_is_fitted_without_exposure_and_its_level_is_data():
    res = _fit(_scene())
    assert res.status == "converged"
    aod = res.diagnostics.derived["aod_550"][0]
    assert abs(aod - 0.2) < 0.01 and abs(res.estimates["v"] - 3.3) < 0.05
    d = res.to_dict()
    assert d["diagnostics"]["exposure"]["mode"] == "fixed" and d["observation"]["scene"]["radiometric_factor"] == FACTOR
    assert any("response-weighted mean spectral radiance" in n for n in res.notes)
    used = res.observation_info.mask
    ratio = res.fitted_image()[used] / _photo().pixels[used]  # the fitted photo in the photo's own units
    np.testing.assert_allclose(np.median(ratio, axis=0), 1.0, atol=0.02)
    # the level carries information: a factor 30 % too high makes the sky brighter, so the fit finds more
    # aerosol (the same compiled solver: only the data's scale changed)
    brighter = _fit(_scene(radiometric_factor=[1.3 * f for f in FACTOR]))
    assert brighter.diagnostics.derived["aod_550"][0] > aod + 0.05


def test_calibration_bad_inputs_are_one_line():
    with pytest.raises(InputError, match="no sensor response"):
        fit_image(load_image_inputs(_photo(), load_scene(overrides=_scene(color={"space": "linear-srgb"}))),
                  model=_model(), max_pixels=BUDGET)
    for bad, words in [({"radiometric_factor": [1.0, 2.0]}, "one per channel"),
                       ({"radiometric_factor": 0}, "not a positive number"),
                       ({"radiance_units": "relative"}, "needs absolute"),
                       ({"calibrated": False}, "calibrated\" is false")]:
        with pytest.raises(InputError, match=words) as e:
            load_scene(overrides=_scene(**bad))
        assert "\n" not in str(e.value), json.dumps(bad)
