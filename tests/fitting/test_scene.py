"""Scene files: sun forms, overrides, colour, mask paths and one-line errors."""

import json

import pytest

from fitting._errors import InputError
from fitting._scene import load_scene


def _write(tmp_path, obj, name="scene.json"):
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


BASE = {"sun": {"zenith_deg": 50.0, "azimuth_deg": 135.0},
        "camera": {"model": "pinhole", "width": 320, "height": 240, "hfov_deg": 60.0},
        "color": {"space": "linear-srgb"}, "mask": "sky_mask.png"}


def test_doc_example(tmp_path):
    s = load_scene(_write(tmp_path, BASE))
    assert (s.sun_zenith_deg, s.sun_azimuth_deg, s.sun_source) == (50.0, 135.0, "angles")
    assert s.camera["model"] == "pinhole" and s.camera["width"] == 320
    assert s.mask == tmp_path.resolve() / "sky_mask.png"
    assert s.color_space == "linear-srgb" and s.color_encoding is None and not s.calibrated
    json.dumps(s.to_dict())


def test_sun_from_time_and_comment_fields(tmp_path):
    obj = {"sun": {"time": "2013-05-27T15:45:00Z", "latitude_deg": 42.443449, "longitude_deg": -76.481962},
           "radiance_units": "W m-2 sr-1 nm-1", "_note": 3}
    s = load_scene(_write(tmp_path, obj))
    assert s.sun_source == "time" and abs(s.sun_zenith_deg - 26.6) < 0.06 and abs(s.sun_azimuth_deg - 136.1) < 0.05
    assert s.radiance_units == "W m-2 sr-1 nm-1" and s.extra == {"_note": 3}
    assert s.to_dict()["sun"]["time"] == "2013-05-27T15:45:00Z"


def test_overrides_win(tmp_path):
    s = load_scene(_write(tmp_path, BASE), {"sun": {"time": "2013-05-27T15:45:00Z", "latitude_deg": 42.44,
                                                    "longitude_deg": -76.48},
                                            "camera": {"hfov_deg": 70.0}, "color": {"space": "srgb"},
                                            "mask": "other.png"})
    assert s.sun_source == "time" and s.camera["hfov_deg"] == 70.0 and s.camera["width"] == 320
    assert s.color_space == "srgb" and s.color_encoding == "srgb"
    assert str(s.mask) == "other.png"
    s2 = load_scene(overrides={"sun": {"zenith_deg": 10, "azimuth_deg": 370}})
    assert s2.sun_azimuth_deg == pytest.approx(10.0) and s2.path is None


@pytest.mark.parametrize("sun, match", [
    (None, "no sun position"),
    ({"zenith_deg": 50, "azimuth_deg": 1, "time": "2013-05-27T15:45:00Z", "latitude_deg": 1, "longitude_deg": 1},
     "both angles"),
    ({}, "neither"),
    ({"zenith": 50}, "unknown key 'zenith'; fix: did you mean 'zenith_deg'"),
    ({"zenith_deg": 50}, "lacks azimuth_deg"),
    ({"time": "2013-05-27T15:45:00Z", "latitude_deg": 1}, "lacks longitude_deg"),
    ({"zenith_deg": 200, "azimuth_deg": 0}, r"outside \[0, 180\]"),
    ({"zenith_deg": 93.2, "azimuth_deg": 0}, r"below the horizon \(zenith 93.2 deg\)"),
    ({"zenith_deg": "high", "azimuth_deg": 0}, "not a number"),
    ({"time": "2013-05-27T03:00:00Z", "latitude_deg": 42.44, "longitude_deg": -76.48}, "below the horizon"),
])
def test_sun_errors(tmp_path, sun, match):
    obj = dict(BASE)
    obj.pop("sun")
    if sun is not None:
        obj["sun"] = sun
    with pytest.raises(InputError, match=match) as e:
        load_scene(_write(tmp_path, obj))
    assert "\n" not in str(e.value) and "fix:" in str(e.value)


def test_airmass_without_sun(tmp_path):
    s = load_scene(_write(tmp_path, {"airmass": 1.5, "toa_spectrum": "toa.csv"}))
    assert s.sun_zenith_deg is None and s.airmass == 1.5 and s.toa_spectrum == tmp_path.resolve() / "toa.csv"
    assert load_scene(overrides={"airmass": 2, "toa_spectrum": "transmittance"}).toa_spectrum == "transmittance"
    with pytest.raises(InputError, match="below 1"):
        load_scene(overrides={"airmass": 0.5})


def test_malformed_json_line_number(tmp_path):
    p = _write(tmp_path, '{\n  "sun": {"zenith_deg": 50,\n  "azimuth_deg": 135}\n  "mask": "m.png"\n}')
    with pytest.raises(InputError, match="line 4") as e:
        load_scene(p)
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="does not exist"):
        load_scene(tmp_path / "nope.json")
    with pytest.raises(InputError, match="not an object"):
        load_scene(_write(tmp_path, "[1, 2]"))


def test_color_camera_units_errors(tmp_path):
    with pytest.raises(InputError, match="unknown colour space 'rgb'"):
        load_scene(overrides={**BASE, "color": {"space": "rgb"}})
    with pytest.raises(InputError, match="unknown colour encoding"):
        load_scene(overrides={**BASE, "color": {"space": "xyz", "encoding": "gamma"}})
    with pytest.raises(InputError, match="needs color.camera"):
        load_scene(overrides={**BASE, "color": {"space": "camera"}})
    with pytest.raises(InputError, match="not known to colour-science"):
        load_scene(overrides={**BASE, "color": {"space": "camera", "camera": "Nikon 9999"}})
    s = load_scene(overrides={**BASE, "color": {"space": "camera", "camera": "Nikon 5100 (NPL)"}})
    assert s.color_camera == "Nikon 5100 (NPL)"
    with pytest.raises(InputError, match="has no model"):
        load_scene(overrides={**BASE, "camera": {"width": 3}})
    with pytest.raises(InputError, match="needs \"radiance_units\""):
        load_scene(overrides={**BASE, "calibrated": True})
    with pytest.raises(InputError, match="unknown radiance_units"):
        load_scene(overrides={**BASE, "radiance_units": "W/m2"})
    s = load_scene(overrides={**BASE, "calibrated": True, "radiance_units": "per_toa_irradiance"})
    assert s.calibrated and s.radiance_units == "per_toa_irradiance"


@pytest.mark.parametrize("obj, key, suggestion", [
    ({"masks": "m.png"}, "'masks'", "'mask'"),
    ({"colour": {"space": "srgb"}}, "'colour'", "'color'"),
    ({"sun": {"zenith_deg": 40, "azimuth_deg": 180, "zenit_deg": 3}}, "'zenit_deg'", "'zenith_deg'"),
    ({"color": {"spaces": "srgb"}}, "'spaces'", "'space'"),
])
def test_unknown_keys_are_refused_with_the_nearest_name(tmp_path, obj, key, suggestion):
    base = {"sun": {"zenith_deg": 40, "azimuth_deg": 180}}
    with pytest.raises(InputError) as err:
        load_scene(_write(tmp_path, {**base, **obj}))
    text = str(err.value)
    assert "\n" not in text and f"unknown key {key}" in text and f"did you mean {suggestion}" in text


def test_camera_fields_the_model_does_not_read_are_refused():
    from atmos_jax import camera_from_dict

    cam = {"model": "fisheye-equidistant", "width": 64, "height": 64, "cx": 32, "cy": 32, "radius_px": 32}
    camera_from_dict({**cam, "_note": "comment"})
    with pytest.raises(ValueError, match=r"camera\.nort_deg: unknown field .*did you mean 'north_deg'"):
        camera_from_dict({**cam, "nort_deg": 90})
    with pytest.raises(ValueError, match=r"camera\.hfov_deg: unknown field for model 'fisheye-equidistant'"):
        camera_from_dict({**cam, "hfov_deg": 90})


def test_bandwidth_is_a_checked_scene_field(tmp_path):
    base = {"sun": {"zenith_deg": 40, "azimuth_deg": 180}}
    assert load_scene(_write(tmp_path, {**base, "bandwidth_nm": 5})).bandwidth_nm == 5.0
    with pytest.raises(InputError, match="bandwidth_nm -1 is outside"):
        load_scene(_write(tmp_path, {**base, "bandwidth_nm": -1}))
