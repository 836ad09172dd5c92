"""Raw sensor input: Bayer mosaics (PNG/TIFF/NPY/MAT with color.cfa) and camera RAW files (rawpy), binned 2x2.

What is exercised: the mosaic readers and binning fully (every CFA pattern, per-position black levels,
per-channel white levels and saturation, camera scaling, the photo-fit reader with its one-line errors);
rawpy's real LibRaw on a minimal uncompressed DNG written here (pattern, per-position black levels,
white level, exposure metadata, values, saturation, through the photo reader) and on a file it must
refuse; LibRaw's per-channel white levels (``camera_white_level_per_channel``, which the DNG does not
set) and a GBRG pattern on a stand-in ``rawpy`` module. Not exercised: a real camera's compressed RAW
formats (CR2/CR3, NEF, ARW: LibRaw's own decoders) and their metadata.
"""

import json
import sys
import types

import numpy as np
import pytest

from fitting import InputError, load_image_inputs, load_scene
from fitting.cli import main
from fitting._io_raw import bin_mosaic, cfa_colors, mosaic_shape, read_mosaic_array, read_raw_mosaic

SUN = {"zenith_deg": 50.0, "azimuth_deg": 135.0}
H2, W2 = 6, 8  # binned size of the small test mosaics


def _levels(seed=0):
    """Binned per-channel DN (H2, W2, 3) and the second green, distinct per channel and pixel."""
    rng = np.random.default_rng(seed)
    rgb = rng.uniform(100, 3000, (H2, W2, 3))
    g2 = rgb[..., 1] + rng.uniform(-50, 50, (H2, W2))
    return rgb, g2


def _mosaic(rgb, g2, cfa, black=(0, 0, 0, 0)):
    """A (2 H2, 2 W2) mosaic of the pattern; the first G in reading order gets rgb[..., 1], the second g2."""
    out = np.zeros((2 * H2, 2 * W2))
    colors = cfa_colors(cfa)
    seen_g = False
    for (a, b), c in np.ndenumerate(colors):
        v = rgb[..., c] if c != 1 or not seen_g else g2
        seen_g |= c == 1
        out[a::2, b::2] = v + black[2 * a + b]
    return out


@pytest.mark.parametrize("cfa", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_binning_gives_r_mean_g_b_less_black_over_full_scale(cfa, tmp_path):
    rgb, g2 = _levels()
    black = (60.0, 64.0, 62.0, 58.0)
    np.save(tmp_path / "m.npy", np.round(_mosaic(rgb, g2, cfa, black)).astype(np.uint16))
    m = read_mosaic_array(tmp_path / "m.npy", cfa, list(black), 4095.0)
    b = bin_mosaic(m)
    colors = cfa_colors(cfa)
    blk = {c: np.mean([black[2 * a + bb] for (a, bb), cc in np.ndenumerate(colors) if cc == c]) for c in range(3)}
    want = np.stack([rgb[..., 0], 0.5 * (rgb[..., 1] + g2), rgb[..., 2]], axis=2)
    for c in range(3):
        np.testing.assert_allclose(b.rgb[..., c] * (4095.0 - blk[c]), want[..., c], atol=0.51)
    assert b.rgb.shape == (H2, W2, 3) and b.sensor_shape == (2 * H2, 2 * W2) and not b.saturated.any()
    assert m.facts["cfa"] == cfa and m.facts["black_level_source"] == "scene color.black_level"


def test_saturation_is_per_channel_and_per_cell(tmp_path):
    rgb, g2 = _levels()
    mos = _mosaic(rgb, g2, "RGGB")
    mos[0, 0] = 4095  # R of cell (0, 0) clips
    mos[3, 2] = 4095  # the second G (row 1 of the cell, col 0) of cell (1, 1) clips
    np.save(tmp_path / "m.npy", mos.astype(np.uint16))
    b = bin_mosaic(read_mosaic_array(tmp_path / "m.npy", "RGGB", None, 4095))
    assert b.saturated[0, 0].tolist() == [True, False, False]
    assert b.saturated[1, 1].tolist() == [False, True, False]
    assert b.saturated.sum() == 2


def test_png_tiff_and_mat_mosaics_read_like_npy(tmp_path):
    import OpenImageIO as oiio
    import scipy.io

    rgb, g2 = _levels()
    mos = np.round(_mosaic(rgb, g2, "GRBG")).astype(np.uint16)
    for name in ("m.png", "m.tif"):
        out = oiio.ImageOutput.create(str(tmp_path / name))
        out.open(str(tmp_path / name), oiio.ImageSpec(mos.shape[1], mos.shape[0], 1, oiio.UINT16))
        out.write_image(mos[..., None])  # (H, W, 1): OIIO reads a 2-D array otherwise
        out.close()
    scipy.io.savemat(tmp_path / "m.mat", {"img_array": mos, "other": np.zeros((3, 3))})
    np.save(tmp_path / "m.npy", mos)
    ref = bin_mosaic(read_mosaic_array(tmp_path / "m.npy", "GRBG"))
    for name in ("m.png", "m.tif", "m.mat"):
        m = read_mosaic_array(tmp_path / name, "GRBG", mat_key="img_array" if name.endswith("mat") else None)
        np.testing.assert_array_equal(bin_mosaic(m).rgb, ref.rgb)
        assert m.facts["white_level_dn"] == [65535.0] * 3  # the uint16 maximum without color.white_level
        assert mosaic_shape(tmp_path / name, "img_array") == (2 * H2, 2 * W2)


@pytest.mark.parametrize("make, kwargs, words", [
    (lambda d: np.save(d / "m.npy", np.zeros((4, 4), np.float32)), {}, "no color.white_level"),
    (lambda d: np.save(d / "m.npy", np.zeros((4, 4, 3), np.uint16)), {}, "3-D"),
    (lambda d: (d / "m.npy").write_bytes(b"not an array"), {}, "cannot read mosaic"),
    (lambda d: __import__("scipy.io").io.savemat(d / "m.mat", {"a": np.zeros((4, 4)), "b": np.ones((4, 4))}),
     {}, "holds 2 2-D arrays"),
    (lambda d: __import__("scipy.io").io.savemat(d / "m.mat", {"a": np.zeros((4, 4))}),
     {"mat_key": "img"}, "no 2-D numeric array 'img'"),
    (lambda d: (d / "m.mat").write_bytes(b"garbage"), {}, "cannot read MAT file"),
])
def test_bad_mosaic_files_are_one_line(tmp_path, make, kwargs, words):
    make(tmp_path)
    name = next(p for p in tmp_path.iterdir()).name
    with pytest.raises(InputError, match=words) as e:
        read_mosaic_array(tmp_path / name, "RGGB", **kwargs)
    assert "\n" not in str(e.value) and "fix:" in str(e.value)


def _fisheye(w, h):
    return {"model": "fisheye-equidistant", "width": w, "height": h, "cx": w / 2, "cy": h / 2,
            "radius_px": min(w, h) / 2}


def _scene_file(d, camera, color, **extra):
    p = d / "scene.json"
    p.write_text(json.dumps({"sun": SUN, "camera": camera, "color": color, **extra}))
    return p


def _sky_mosaic(d, sensor=(64, 96), name="sky.npy"):
    """A plausible sky mosaic: smooth, mostly blue, black 64 DN, 12-bit."""
    h, w = sensor
    yy, xx = np.mgrid[0:h // 2, 0:w // 2]
    sky = 400 + 10 * yy[..., None] * np.array([0.5, 0.8, 1.0]) + 5 * xx[..., None]
    np.save(d / name, np.round(_mosaic_at(sky, "RGGB", 64.0)).astype(np.uint16))
    return d / name


def _mosaic_at(rgb, cfa, black):
    out = np.zeros((2 * rgb.shape[0], 2 * rgb.shape[1]))
    for (a, b), c in np.ndenumerate(cfa_colors(cfa)):
        out[a::2, b::2] = rgb[..., c] + black
    return out


def test_photo_reader_bins_and_scales_a_full_sensor_camera(tmp_path):
    path = _sky_mosaic(tmp_path)
    scene = _scene_file(tmp_path, _fisheye(96, 64), {"space": "linear-srgb", "cfa": "RGGB", "black_level": 64,
                                                      "white_level": 4095})
    inputs = load_image_inputs(path, scene)
    assert inputs.image.shape == (32, 48) and inputs.camera.width == 48 and inputs.camera.height == 32
    assert inputs.scene.camera["cx"] == 24.0 and inputs.scene.camera["radius_px"] == 16.0
    sensor = json.loads(json.dumps(inputs.scene.to_dict()))["sensor"]
    assert sensor["cfa"] == "RGGB" and sensor["black_level_dn"] == [64.0] * 4 and "scaled by 1/2" in sensor["camera"]
    assert sensor["saturated_pixels_per_channel"] == [0, 0, 0] and "no demosaicking" in sensor["binning"]
    np.testing.assert_allclose(inputs.image.pixels[0, 0] * (4095 - 64), [400, 400, 400], atol=0.5)
    # a camera given for the binned frame is used as it is
    scene2 = _scene_file(tmp_path, _fisheye(48, 32), {"cfa": "RGGB", "black_level": 64, "white_level": 4095})
    inputs2 = load_image_inputs(path, scene2)
    assert inputs2.scene.camera == _fisheye(48, 32) and "used as it is" in inputs2.scene.sensor["camera"]
    assert str(path) in inputs2.inputs


@pytest.mark.parametrize("camera, color, words", [
    (_fisheye(90, 60), {"cfa": "RGGB"}, "the camera is 90x60 but the sensor is 96x64"),
    (_fisheye(96, 64), {}, "3-D|colour channel|unsupported extension"),
    (_fisheye(96, 64), {"cfa": "RGBG"}, "unknown color.cfa"),
    (_fisheye(96, 64), {"black_level": 64}, "without color.cfa"),
    (_fisheye(96, 64), {"cfa": "RGGB", "black_level": [1, 2, 3]}, "has 3 values"),
    (_fisheye(96, 64), {"cfa": "RGGB", "black_level": 5000, "white_level": 4095}, "not below"),
    (_fisheye(96, 64), {"cfa": "RGGB", "encoding": "srgb"}, "cannot be sRGB-encoded"),
])
def test_raw_input_problems_are_one_line_before_any_compile(tmp_path, camera, color, words):
    path = _sky_mosaic(tmp_path)
    with pytest.raises(InputError, match=words) as e:
        load_image_inputs(path, _scene_file(tmp_path, camera, color))
    assert "\n" not in str(e.value)


def test_cli_refuses_a_mosaic_without_its_pattern_in_one_line(tmp_path, capsys):
    png = tmp_path / "sky.png"
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(png))
    out.open(str(png), oiio.ImageSpec(96, 64, 1, oiio.UINT16))
    out.write_image(np.full((64, 96, 1), 500, np.uint16))
    out.close()
    scene = _scene_file(tmp_path, _fisheye(96, 64), {"space": "linear-srgb"})
    code = main(["image", str(png), "--scene", str(scene), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "1 colour channel" in err
    _scene_file(tmp_path, _fisheye(96, 64), {"space": "linear-srgb", "cfa": "RGGB", "white_level": 400})
    code = main(["image", str(png), "--scene", str(scene), "--out", str(tmp_path / "out2")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "saturated" in err  # every sample at the white level
    assert not (tmp_path / "out2" / "result.json").exists()


class _FakeRaw:
    """The parts of ``rawpy.RawPy`` the reader uses, for a GBRG sensor with per-channel levels."""

    def __init__(self, values):
        self.color_desc = b"RGBG"
        self.raw_pattern = np.array([[1, 2], [0, 3]])  # G B / R G2 in color_desc indices
        self.raw_colors_visible = np.tile(self.raw_pattern, (values.shape[0] // 2, values.shape[1] // 2))
        self.raw_image_visible = values
        self.black_level_per_channel = [512, 510, 514, 508]  # R, G, B, G2
        self.white_level = 16383
        self.camera_white_level_per_channel = [15000, 16000, 15500, 15900]
        self.other = types.SimpleNamespace(shutter_speed=0.004, iso_speed=200.0, aperture=8.0, timestamp=1.7e9,
                                           focal_length=8.0)
        self.sizes = types.SimpleNamespace(height=values.shape[0], width=values.shape[1])

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_the_raw_path_takes_libraws_pattern_levels_and_metadata(tmp_path, monkeypatch):
    values = np.full((4, 6), 2000, np.uint16)
    values[0::2, 0::2] = 3000  # G
    values[0::2, 1::2] = 1514  # B
    values[1::2, 0::2] = 15000  # R at its own white level: saturated
    values[1::2, 1::2] = 2508  # G2
    fake = types.SimpleNamespace(imread=lambda path: _FakeRaw(values))
    monkeypatch.setitem(sys.modules, "rawpy", fake)
    (tmp_path / "x.cr2").write_bytes(b"stand-in")
    m, meta = read_raw_mosaic(tmp_path / "x.cr2")
    assert m.facts["cfa"] == "GBRG" and m.black_level.tolist() == [[510, 514], [512, 508]]
    assert m.white_level.tolist() == [15000, 15900, 15500]  # G: the lower of G and G2
    assert meta == {"exposure_s": 0.004, "iso": 200.0, "f_number": 8.0, "timestamp": 1.7e9}
    b = bin_mosaic(m)
    np.testing.assert_allclose(b.rgb[0, 0], [(15000 - 512) / (15000 - 512), 0.5 * (2490 + 2000) / (15900 - 509),
                                             1000 / (15500 - 514)])
    assert b.saturated[..., 0].all() and not b.saturated[..., 1:].any()
    assert mosaic_shape(tmp_path / "x.cr2") == (4, 6)


def test_a_file_libraw_cannot_read_is_one_line(tmp_path):
    pytest.importorskip("rawpy")
    (tmp_path / "broken.dng").write_bytes(b"II*\x00" + bytes(100))
    with pytest.raises(InputError, match="cannot read RAW file broken.dng") as e:
        read_raw_mosaic(tmp_path / "broken.dng")
    assert "\n" not in str(e.value)


def test_a_24_megapixel_mosaic_bins_quickly_and_in_float64(tmp_path):
    import time

    mos = np.random.default_rng(1).integers(0, 4096, (4000, 6000), dtype=np.uint16)
    np.save(tmp_path / "big.npy", mos)
    t0 = time.perf_counter()
    b = bin_mosaic(read_mosaic_array(tmp_path / "big.npy", "RGGB", None, 4095))
    took = time.perf_counter() - t0
    assert b.rgb.shape == (2000, 3000, 3) and b.rgb.dtype == np.float64
    assert took < 10.0  # generous: a shared 2-core VM; the benchmark records the real figure


def _write_dng(path, mosaic, cfa=(0, 1, 1, 2), black=(64, 66, 62, 64), white=4095, exposure=(1, 250),
               fnumber=(8, 1)):
    """A minimal uncompressed CFA DNG (one IFD, 16-bit samples): the tags LibRaw needs, nothing more."""
    import struct

    h, w = mosaic.shape
    data = np.ascontiguousarray(mosaic.astype("<u2")).tobytes()
    fmt = {1: "B", 3: "H", 4: "I", 5: "II", 10: "ii"}
    entries = []

    def add(tag, typ, values):
        if typ == 2:
            b = values.encode() + b"\0"
        elif typ in (5, 10):
            b = b"".join(struct.pack("<" + fmt[typ], *v) for v in values)
        else:
            b = struct.pack("<" + fmt[typ] * len(values), *values)
        entries.append((tag, typ, len(b) if typ == 2 else len(values), b))

    add(254, 4, [0]); add(256, 4, [w]); add(257, 4, [h]); add(258, 3, [16]); add(259, 3, [1])  # noqa: E702
    add(262, 3, [32803]); add(271, 2, "Test"); add(272, 2, "Synthetic"); add(273, 4, [0])  # noqa: E702
    add(274, 3, [1]); add(277, 3, [1]); add(278, 4, [h]); add(279, 4, [len(data)]); add(284, 3, [1])  # noqa: E702
    add(33421, 3, [2, 2]); add(33422, 1, list(cfa)); add(33434, 5, [exposure]); add(33437, 5, [fnumber])  # noqa: E702
    add(50706, 1, [1, 4, 0, 0]); add(50708, 2, "Synthetic"); add(50713, 3, [2, 2])  # noqa: E702
    add(50714, 4, list(black)); add(50717, 4, [white]); add(50778, 3, [21])  # noqa: E702
    add(50721, 10, [(1, 1), (0, 1), (0, 1), (0, 1), (1, 1), (0, 1), (0, 1), (0, 1), (1, 1)])
    entries.sort()
    extra_off = 8 + 2 + 12 * len(entries) + 4
    extra, packed = b"", []
    for tag, typ, count, b in entries:
        if len(b) <= 4:
            packed.append((tag, typ, count, b.ljust(4, b"\0")))
        else:
            packed.append((tag, typ, count, struct.pack("<I", extra_off + len(extra))))
            extra += b + (b"\0" if len(b) % 2 else b"")
    strip = extra_off + len(extra)
    out = bytearray(b"II" + struct.pack("<HI", 42, 8) + struct.pack("<H", len(entries)))
    for tag, typ, count, val in packed:
        out += struct.pack("<HHI", tag, typ, count) + (struct.pack("<I", strip) if tag == 273 else val)
    path.write_bytes(bytes(out + struct.pack("<I", 0) + extra + data))


def test_rawpy_reads_a_dng_written_here_to_linear_values_with_its_levels_and_saturation(tmp_path):
    pytest.importorskip("rawpy")
    rgb, g2 = _levels(seed=5)  # 6 x 8 binned: LibRaw wants at least ~22 px a side, so tile it 4 x 4
    rgb, g2 = np.tile(rgb, (4, 4, 1)), np.tile(g2, (4, 4))
    black = (64, 66, 62, 60)  # R, G, G2, B positions of the RGGB cell
    mos = np.zeros((2 * rgb.shape[0], 2 * rgb.shape[1]))
    mos[0::2, 0::2], mos[0::2, 1::2] = rgb[..., 0] + black[0], rgb[..., 1] + black[1]
    mos[1::2, 0::2], mos[1::2, 1::2] = g2 + black[2], rgb[..., 2] + black[3]
    mos = np.round(mos)
    mos[0, 0] = 4095  # R of the first cell clips
    _write_dng(tmp_path / "sky.dng", mos, black=black)
    m, meta = read_raw_mosaic(tmp_path / "sky.dng")
    assert m.facts["cfa"] == "RGGB" and m.black_level.tolist() == [[64, 66], [62, 60]]
    assert m.white_level.tolist() == [4095, 4095, 4095] and meta["exposure_s"] == pytest.approx(1 / 250)
    assert meta["f_number"] == 8.0 and meta["iso"] is None
    np.testing.assert_array_equal(m.values, mos.astype(np.uint16))  # the visible area, unrotated
    # through the photo reader, with a full-sensor camera: binned, levels applied, saturation per channel
    h, w = mos.shape
    scene = _scene_file(tmp_path, _fisheye(w, h), {"space": "linear-srgb"})
    inputs = load_image_inputs(tmp_path / "sky.dng", scene)
    px = inputs.image.pixels
    want_g = 0.5 * ((mos[0::2, 1::2] - 66) + (mos[1::2, 0::2] - 62)) / (4095 - 64)
    np.testing.assert_allclose(px[..., 1], want_g, rtol=1e-12)
    np.testing.assert_allclose(px[1:, 1:, 0], (mos[2::2, 2::2] - 64) / (4095 - 64), rtol=1e-12)
    np.testing.assert_allclose(px[..., 2], (mos[1::2, 1::2] - 60) / (4095 - 60), rtol=1e-12)
    assert inputs.image.saturated.sum() == 1 and inputs.image.saturated[0, 0] and not inputs.usable[0, 0]
    sensor = inputs.scene.sensor
    assert sensor["reader"] == "rawpy (LibRaw)" and sensor["saturated_pixels_per_channel"] == [1, 0, 0]
    assert sensor["metadata"]["exposure_s"] == pytest.approx(1 / 250) and inputs.camera.width == w // 2
    with pytest.raises(InputError, match="drop them: LibRaw reads"):
        load_image_inputs(tmp_path / "sky.dng", _scene_file(tmp_path, _fisheye(w, h), {"cfa": "RGGB",
                                                                                        "black_level": 64}))
