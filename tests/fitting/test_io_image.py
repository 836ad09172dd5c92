"""Image and mask readers (OpenImageIO): decoding, saturation, non-finite pixels, errors."""

import numpy as np
import OpenImageIO as oiio
import pytest

from fitting._errors import InputError
from fitting._io_image import read_image, read_mask, validate_image


def _write(path, arr, typ):
    arr = np.ascontiguousarray(arr if arr.ndim == 3 else arr[:, :, None])
    h, w, c = arr.shape
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, c, typ))
    assert out.write_image(arr)
    out.close()
    return path


def _srgb_decode(v):
    v = np.asarray(v, float)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def test_png8_srgb_decode_and_saturation(tmp_path):
    a = np.zeros((4, 5, 3), np.uint8)
    a[..., 0] = 128
    a[1, 2, 1] = 255
    img = read_image(_write(tmp_path / "s.png", a, oiio.UINT8))
    assert img.pixels.shape == (4, 5, 3) and img.pixels.dtype == np.float64
    assert img.pixels[0, 0, 0] == pytest.approx(_srgb_decode(128 / 255), rel=1e-6)
    assert img.saturated.sum() == 1 and img.saturated[1, 2]
    assert img.bit_depth == 8 and img.format == "png" and img.encoding == "srgb" and len(img.sha256) == 64
    lin = read_image(tmp_path / "s.png", encoding="linear")
    assert lin.pixels[0, 0, 0] == pytest.approx(128 / 255)
    lvl = read_image(tmp_path / "s.png", encoding="linear", saturation_level=0.5)
    assert lvl.saturated.all()


def test_png16_rgba_alpha_dropped(tmp_path):
    a = np.full((3, 3, 4), 1000, np.uint16)
    a[..., 3] = 65535
    a[0, 0, 2] = 65535
    img = read_image(_write(tmp_path / "a.png", a, oiio.UINT16), encoding="linear")
    assert img.pixels.shape == (3, 3, 3) and img.bit_depth == 16
    assert img.pixels[1, 1, 0] == pytest.approx(1000 / 65535)
    assert img.saturated.sum() == 1  # alpha at max does not count


def test_exr_linear_and_nonfinite(tmp_path):
    a = np.full((6, 7, 3), 0.25, np.float32)
    a[2, 3, 1] = np.nan
    a[4, 4, 0] = np.inf
    img = read_image(_write(tmp_path / "f.exr", a, oiio.FLOAT))
    assert img.encoding == "linear" and img.is_float and not img.saturated.any()
    assert img.nonfinite.sum() == 2 and img.pixels[0, 0, 0] == 0.25
    usable = validate_image(img)
    assert usable.sum() == 40
    half = read_image(_write(tmp_path / "h.exr", a, oiio.HALF))
    assert half.bit_depth == 16


def test_validate_image_errors(tmp_path):
    nan = read_image(_write(tmp_path / "n.exr", np.full((4, 4, 3), np.nan, np.float32), oiio.FLOAT))
    with pytest.raises(InputError, match="no finite pixel"):
        validate_image(nan)
    sat = read_image(_write(tmp_path / "s.png", np.full((4, 4, 3), 255, np.uint8), oiio.UINT8))
    with pytest.raises(InputError, match="saturated"):
        validate_image(sat)
    black = read_image(_write(tmp_path / "b.png", np.zeros((4, 4, 3), np.uint8), oiio.UINT8))
    with pytest.raises(InputError, match="black"):
        validate_image(black)
    ok = read_image(_write(tmp_path / "o.png", np.full((4, 4, 3), 100, np.uint8), oiio.UINT8))
    with pytest.raises(InputError, match="only 2 usable"):
        m = np.zeros((4, 4), bool)
        m[0, :2] = True
        validate_image(ok, m)


def test_read_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_image(tmp_path / "missing.png")
    bad = tmp_path / "corrupt.png"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 300, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match="corrupt.png") as e:
        read_image(bad)
    assert "\n" not in str(e.value)
    (tmp_path / "x.bmpx").write_bytes(b"abc")
    with pytest.raises(InputError, match="unsupported extension"):
        read_image(tmp_path / "x.bmpx")
    grey = _write(tmp_path / "g.png", np.zeros((3, 3), np.uint8), oiio.UINT8)
    with pytest.raises(InputError, match="needs 3 channels"):
        read_image(grey)
    with pytest.raises(InputError, match="unknown image encoding"):
        read_image(grey, encoding="gamma")


def test_read_mask(tmp_path):
    m = np.zeros((240, 320), np.uint8)
    m[10:20, 30:40] = 255
    p = _write(tmp_path / "sky_mask.png", m, oiio.UINT8)
    mask = read_mask(p, (240, 320, 3))
    assert mask.dtype == bool and mask.sum() == 100
    with pytest.raises(InputError) as e:
        read_mask(p, (200, 320))
    assert str(e.value) == ("mask sky_mask.png is 320x240 but the image is 320x200; fix: give a mask of the "
                            "image's size")
    with pytest.raises(InputError, match="marks no pixel"):
        read_mask(_write(tmp_path / "z.png", np.zeros((4, 4), np.uint8), oiio.UINT8), (4, 4))


def test_haifa_allsky_example(shared_dir, tmp_path):
    """examples/haifa_allsky_to_linear.py: outputs readable, sun projects onto the expected pixel."""
    import importlib.util
    import json
    import pathlib

    from fitting._scene import load_scene

    src = shared_dir / "data/external/technion-allsky-image"
    if not (src / "raw_bayer_rggb_1600x1200.png").is_file():
        pytest.skip("Haifa all-sky frame absent")
    path = pathlib.Path(__file__).resolve().parents[2] / "examples/haifa_allsky_to_linear.py"
    spec = importlib.util.spec_from_file_location("haifa_allsky_to_linear", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.convert(tmp_path, src)
    np.testing.assert_allclose(r["sun_pixel_fullres_opencv"], (468, 410), atol=1.5)
    # half-res continuous coords = (opencv + 0.5) / 2
    np.testing.assert_allclose(r["sun_pixel_halfres"], (np.asarray(r["sun_pixel_fullres_opencv"]) + 0.5) / 2, atol=1e-6)
    scene = load_scene(r["scene"])
    cam = scene.camera
    assert cam["model"] == "fisheye-kannala-brandt" and (cam["width"], cam["height"]) == (800, 600)
    rot = np.array(cam["rotation"])
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-6)
    sun = mod.world_dir(scene.sun_zenith_deg, scene.sun_azimuth_deg)
    np.testing.assert_allclose(mod.kb_project(cam, sun), (234.25, 205.25), atol=1.0)
    back = mod.kb_unproject(cam, *mod.kb_project(cam, sun))
    np.testing.assert_allclose(back, sun, atol=1e-6)
    img = read_image(r["image"])
    mask = read_mask(scene.mask, img.shape)
    assert img.pixels.shape == (600, 800, 3) and img.encoding == "linear"
    assert 0.3 < mask.mean() < 0.6 and not mask[205, 234]
    validate_image(img, mask)
    assert json.loads(pathlib.Path(r["scene"]).read_text())["calibrated"] is False
    import atmos_jax  # the camera helper must agree

    c = atmos_jax.camera_from_dict(cam)
    cols, rows, *_ = c.project(sun[None, :])
    np.testing.assert_allclose([float(cols[0]), float(rows[0])], (234.25, 205.25), atol=1.0)
