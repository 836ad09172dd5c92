"""Flat field and vignetting (color.flat_field / color.vignetting): the image is divided by its relative response."""

import json

import numpy as np
import pytest

from atmos_jax import write_exr
from fitting import InputError, load_image_inputs

SUN = {"zenith_deg": 50.0, "azimuth_deg": 135.0}
H, W = 24, 32


def _scene(d, color):
    cam = {"model": "fisheye-equidistant", "width": W, "height": H, "cx": W / 2, "cy": H / 2, "radius_px": H / 2}
    p = d / "scene.json"
    p.write_text(json.dumps({"sun": SUN, "camera": cam, "color": {"space": "linear-srgb", **color}}))
    return p


def _vignetted(d, response):
    sky = np.linspace(0.2, 0.6, H * W * 3).reshape(H, W, 3)
    write_exr(d / "sky.exr", (sky * response).astype(np.float32), overwrite=True)
    return sky


def test_a_radial_polynomial_is_divided_out(tmp_path):
    cols, rows = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    v = 1.0 - 0.3 * ((cols - 15.0) ** 2 + (rows - 11.0) ** 2) / 20.0 ** 2
    sky = _vignetted(tmp_path, v[..., None])
    inputs = load_image_inputs(tmp_path / "sky.exr", _scene(tmp_path, {"vignetting": {
        "coefficients": [-0.3], "radius_px": 20.0, "center_px": [15.0, 11.0]}}))
    np.testing.assert_allclose(inputs.image.pixels, sky, rtol=1e-6)
    assert inputs.scene.sensor["flat"]["kind"] == "vignetting" and inputs.scene.sensor["flat"]["pixels_left_out"] == 0


def test_a_flat_field_file_is_normalised_and_divided_out_and_dead_pixels_are_left_out(tmp_path):
    rng = np.random.default_rng(4)
    flat = rng.uniform(0.7, 1.0, (H, W, 3)) * 1000.0  # any scale: normalised by its channel medians
    flat[3, 5] = 0.0  # a dead pixel
    medians = np.array([np.median(flat[..., c][flat[..., c] > 0]) for c in range(3)])
    sky = _vignetted(tmp_path, flat / medians)
    np.save(tmp_path / "flat.npy", flat)
    inputs = load_image_inputs(tmp_path / "sky.exr", _scene(tmp_path, {"flat_field": "flat.npy"}))
    ok = ~inputs.image.nonfinite
    assert not ok[3, 5] and ok.sum() == H * W - 1 and not inputs.usable[3, 5]
    np.testing.assert_allclose(inputs.image.pixels[ok], sky[ok], rtol=1e-5)
    assert str(tmp_path / "flat.npy") in inputs.inputs


@pytest.mark.parametrize("color, words", [
    ({"flat_field": "flat.npy", "vignetting": {"coefficients": [0.1], "radius_px": 10}}, "both flat_field and"),
    ({"vignetting": {"coefficients": [], "radius_px": 10}}, "1 to 6 numbers"),
    ({"vignetting": {"coefficients": [0.1]}}, "radius_px is null"),
    ({"vignetting": {"coefficients": [0.1], "radius_px": 10, "centre_px": [1, 2]}}, "did you mean 'center_px'"),
    ({"flat_field": "small.npy"}, "has the shape \\(4, 4, 3\\)"),
    ({"flat_field": "none.npy"}, "does not exist"),
])
def test_bad_flat_fields_are_one_line(tmp_path, color, words):
    _vignetted(tmp_path, 1.0)
    np.save(tmp_path / "flat.npy", np.ones((H, W)))
    np.save(tmp_path / "small.npy", np.ones((4, 4, 3)))
    with pytest.raises(InputError, match=words) as e:
        load_image_inputs(tmp_path / "sky.exr", _scene(tmp_path, color))
    assert "\n" not in str(e.value)


def test_a_saturation_halo_drops_the_neighbours_of_clipped_pixels(tmp_path):
    sky = np.full((H, W, 3), 0.3)
    sky[10, 12] = 1.0  # clipped in a 16-bit PNG written linear
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(tmp_path / "sky.png"))
    out.open(str(tmp_path / "sky.png"), oiio.ImageSpec(W, H, 3, oiio.UINT16))
    out.write_image(np.round(sky * 65535).astype(np.uint16))
    out.close()
    inputs = load_image_inputs(tmp_path / "sky.png", _scene(tmp_path, {"encoding": "linear", "saturation_halo_px": 2}))
    assert inputs.image.saturated.sum() == 25 and inputs.image.saturated[8:13, 10:15].all()
    assert inputs.scene.sensor["saturation_halo"] == {"grow_px": 2, "saturated_pixels": 1, "pixels_added": 24}
    with pytest.raises(InputError, match="not an integer in 0 ... 50"):
        load_image_inputs(tmp_path / "sky.png", _scene(tmp_path, {"saturation_halo_px": 2.5}))
