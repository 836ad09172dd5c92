"""Synthetic skies shared by the fitting tests (small images, one model, one pixel budget: one compile)."""

import functools

import numpy as np

import atmos_jax as aj
from fitting._io_image import SkyImage
from fitting._model_choice import image_model, model_from_name
from fitting._parameters import aod_per_unit_c
from fitting._scene import load_scene

SUN = {"zenith_deg": 50.0, "azimuth_deg": 135.0}
BUDGET = 384
CAMERAS = {
    "fisheye": {"model": "fisheye-equidistant", "width": 32, "height": 32, "cx": 16.0, "cy": 16.0, "radius_px": 16.0},
    "pinhole": {"model": "pinhole", "width": 32, "height": 24, "hfov_deg": 90.0, "yaw_deg": 100.0, "pitch_deg": 35.0},
}


@functools.lru_cache(maxsize=None)
def fit_model():
    return image_model(model_from_name("fast"))


def truth_params(aod550=0.2, v=3.3):
    c = aod550 / float(aod_per_unit_c(v, 0.6777))
    return {"c": c, "v": v}


@functools.lru_cache(maxsize=None)
def clean_image(camera: str, aod550=0.2, v=3.3):
    cam = aj.camera_from_dict(CAMERAS[camera])
    p = aj.Params(**truth_params(aod550, v))
    return np.asarray(aj.render(cam, aj.sun_direction(SUN["zenith_deg"], SUN["azimuth_deg"]), p, fit_model()))


def noisy_sky(camera: str, seed: int, rel=0.02, exposure=25.0, aod550=0.2, v=3.3) -> SkyImage:
    img = clean_image(camera, aod550, v) * exposure
    rng = np.random.default_rng(seed)
    pix = img * (1.0 + rel * rng.standard_normal(img.shape))
    return SkyImage(pixels=pix, saturated=np.zeros(pix.shape[:2], bool), nonfinite=~np.isfinite(pix).all(2),
                    bit_depth=32, is_float=True, format="openexr", encoding="linear", path=None, sha256="")


def scene(camera: str):
    return load_scene(overrides={"sun": dict(SUN), "camera": dict(CAMERAS[camera])})


def fisheye_observation(seed: int):
    """(Observation, ObservationInfo) of ``noisy_sky("fisheye", seed)`` at the tests' pixel budget."""
    from fitting._observation import image_observation

    sky = noisy_sky("fisheye", seed)
    cam = aj.camera_from_dict(CAMERAS["fisheye"])
    return image_observation(sky.pixels, np.asarray(cam.directions()),
                             np.asarray(aj.sun_direction(SUN["zenith_deg"], SUN["azimuth_deg"])),
                             usable=np.ones(sky.shape, bool), camera_valid=np.asarray(cam.valid_mask()),
                             max_pixels=BUDGET)
