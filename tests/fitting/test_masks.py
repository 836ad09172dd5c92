"""Cloud and occluder masks against the clear-sky prediction, on synthetic frames with painted clouds and an arm."""

import types

import numpy as np

from fitting import ImageInputs
from fitting._masks import cloud_mask, occluder_mask, sky_masks, without_masked, write_mask_images

H, W = 60, 80


def _clear_sky():
    """A smooth blue sky: R/B rising toward the horizon (as a real sky's does), brighter toward one side."""
    yy, xx = np.mgrid[0:H, 0:W] / np.array([H, W])[:, None, None]
    lum = 1.0 + 0.8 * xx + 0.3 * yy
    rb = 0.45 + 0.25 * yy  # R/B of the clear sky
    return np.stack([rb * lum, 0.7 * lum, lum], axis=-1)


def _painted(seed=0):
    rng = np.random.default_rng(seed)
    model = _clear_sky()
    photo = model * 37.0 * np.array([1.05, 1.0, 0.97])  # exposure and a white-balance offset: no cloud
    photo *= 1.0 + 0.01 * rng.standard_normal(photo.shape)
    cloud = np.zeros((H, W), bool)
    yy, xx = np.mgrid[0:H, 0:W]
    cloud |= (yy - 15) ** 2 + (xx - 20) ** 2 < 36  # a round cumulus
    cloud |= (np.abs(yy - 40) < 3) & (xx > 45) & (xx < 75)  # a streak
    grey = photo.mean(axis=-1, keepdims=True)
    photo[cloud] = 0.3 * photo[cloud] + 0.9 * grey[cloud]  # whiter, a little brighter
    arm = (np.abs(xx - 0.6 * yy - 50) < 2) & (yy < 35)  # a dark sun-shade arm
    photo[arm] *= 0.15
    return photo, model, cloud, arm


def test_painted_clouds_are_found_by_their_red_blue_ratio_and_the_arm_by_its_darkness():
    photo, model, cloud, arm = _painted()
    used = np.ones((H, W), bool)
    found = cloud_mask(photo, model, used) & ~arm
    assert (found & cloud).sum() >= 0.95 * (cloud & ~arm).sum()  # recall
    # the clear sky, balance offset and all, is no cloud (beyond the 2 px the 5x5 smoothing spreads a cloud)
    assert (found & ~_grown(cloud, 2)).sum() <= 0.002 * (~cloud).sum()
    occ = occluder_mask(photo, model, used, grow_px=1)
    assert occ[arm].all() and (occ & ~arm).sum() < 3 * arm.sum()  # the arm, grown by a pixel
    assert not (occ & cloud & ~_grown(arm)).any()  # brighter clouds are no occluders


def _grown(m, n=1):
    out = m.copy()
    for _ in range(n):
        g = out.copy()
        g[1:] |= out[:-1]; g[:-1] |= out[1:]; g[:, 1:] |= out[:, :-1]; g[:, :-1] |= out[:, 1:]  # noqa: E702
        out = g
    return out


def test_a_clear_frame_has_no_cloud_and_no_occluder():
    photo, model, _, _ = _painted()
    clear = model * 37.0 * (1.0 + 0.01 * np.random.default_rng(2).standard_normal(model.shape))
    used = np.ones((H, W), bool)
    assert cloud_mask(clear, model, used).sum() == 0 and occluder_mask(clear, model, used).sum() == 0


def test_sky_masks_of_a_fit_write_images_and_narrow_the_inputs(tmp_path):
    import OpenImageIO as oiio

    photo, model, cloud, arm = _painted()
    result = types.SimpleNamespace(image=types.SimpleNamespace(pixels=photo, sky=np.ones((H, W), bool)),
                                   fitted_image=lambda: model * 37.0)
    usable = np.ones((H, W), bool)
    usable[:, :5] = False  # the user's mask: these pixels stay out whatever the masks say
    masks = sky_masks(result, usable)
    assert not masks["cloud"][:, :5].any() and not masks["used"][:, :5].any()
    assert masks["facts"]["cloud_pixels"] == int(masks["cloud"].sum()) > 0
    paths = write_mask_images(masks, tmp_path / "out")
    assert [p.name for p in paths] == ["mask_cloud.png", "mask_occluder.png", "mask_used.png"]
    back = np.asarray(oiio.ImageInput.open(str(paths[2])).read_image(oiio.UNKNOWN))[..., 0]
    np.testing.assert_array_equal(back > 0, masks["used"])  # the used mask reads back as a user mask
    inputs = ImageInputs(image=None, scene=None, camera=None, sun_dir=np.zeros(3), usable=usable, inputs={})
    narrowed = without_masked(inputs, masks)
    np.testing.assert_array_equal(narrowed.usable, usable & ~masks["cloud"] & ~masks["occluder"])
    assert inputs.usable[:, 5:].all()  # the original is left as it was


def test_per_pixel_noise_is_not_taken_for_cloud():
    # 5 % noise per value (a dim 8-bit frame): ln(R/B) scatters by ~0.07 per pixel, but not over 5x5 pixels
    model = _clear_sky()
    noisy = model * (1.0 + 0.05 * np.random.default_rng(3).standard_normal(model.shape))
    used = np.ones((H, W), bool)
    assert cloud_mask(noisy, model, used).mean() < 0.002
    assert cloud_mask(noisy, model, used, smooth_px=0).mean() > 0.01  # unsmoothed it would be
