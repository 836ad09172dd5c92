"""Measured camera response curves in the scene (color.space "camera", color.response): reading and checks."""

import json

import numpy as np
import pytest

import atmos_jax as aj
from fitting import InputError, load_scene
from fitting._camera_response import read_camera_response

SUN = {"zenith_deg": 50, "azimuth_deg": 135}


def _write(path, text):
    path.write_text(text)
    return path


def _one_file(d, rows=None, header="wavelength_nm,red,green,blue"):
    rows = rows or ["400,0.1,0.2,0.9", "500,0.2,0.9,0.3", "600,0.9,0.3,0.05", "700,0.5,0.05,0.01"]
    return _write(d / "qe.csv", "\n".join(["# digitised", header] + rows) + "\n")


def _channel_files(d, header=False):
    out = {}
    for c, peak in (("red", 600), ("green", 530), ("blue", 450)):
        wl = np.arange(400.0, 701.0, 25.0)
        qe = 40 * np.exp(-0.5 * ((wl - peak) / 40) ** 2)
        lines = (["wavelength_nm,qe_percent"] if header else []) + [f"{w}, {q}" for w, q in zip(wl, qe)]
        out[c] = str(_write(d / f"cam_{c}.csv", "\n".join(lines)))
    return out


def test_one_file_and_per_channel_files_read_into_a_response(tmp_path):
    resp, files = read_camera_response(_one_file(tmp_path))
    assert resp.wavelengths_nm[0] == (400.0, 500.0, 600.0, 700.0) and resp.response[2][0] == 0.9
    assert list(files) == [str(tmp_path / "qe.csv")] and len(next(iter(files.values()))) == 64
    for header in (False, True):
        resp, files = read_camera_response(_channel_files(tmp_path, header))
        assert len(files) == 3 and len(resp.wavelengths_nm[1]) == 13
        assert resp.wavelengths_nm[1][resp.response[1].index(max(resp.response[1]))] == 525.0


def test_columns_in_another_order_are_read_by_name(tmp_path):
    resp, _ = read_camera_response(_one_file(tmp_path, ["400,0.9,0.2,0.1", "700,0.01,0.05,0.5"],
                                             header="Wavelength_nm,Blue,Green,Red"))
    assert resp.response[0] == (0.1, 0.5) and resp.response[2] == (0.9, 0.01)


@pytest.mark.parametrize("header, rows, words", [
    ("wavelength,red,green,blue", None, "lacking wavelength_nm"),
    ("wavelength_nm,red,green", None, "lacking blue"),
    ("wavelength_nm,red,green,blue", ["400,1,1,1", "500,1,1"], "row 3 has a different number"),
    ("wavelength_nm,red,green,blue", ["400,1,1,1", "500,1,x,1"], "non-number"),
    ("wavelength_nm,red,green,blue", ["500,1,1,1", "400,1,1,1"], "not strictly increasing"),
    ("wavelength_nm,red,green,blue", ["400,1,1,1", "500,1,-1,1"], "non-negative"),
    ("wavelength_nm,red,green,blue", ["400,1,1,1"], "1 data row"),
])
def test_bad_response_csvs_are_one_line(tmp_path, header, rows, words):
    with pytest.raises(InputError, match=words) as e:
        read_camera_response(_one_file(tmp_path, rows, header))
    assert "\n" not in str(e.value) and "fix:" in str(e.value)


def test_bad_per_channel_sets_are_one_line(tmp_path):
    files = _channel_files(tmp_path)
    with pytest.raises(InputError, match="lacking blue"):
        read_camera_response({"red": files["red"], "green": files["green"]})
    _write(tmp_path / "cam_green.csv", "400, 1\n450, 2, 3\n")
    with pytest.raises(InputError, match="row 2 has 3 cells"):
        read_camera_response(files)
    with pytest.raises(InputError, match="does not exist"):
        read_camera_response(dict(_channel_files(tmp_path), blue=str(tmp_path / "nope.csv")))


def test_scene_reads_the_response_relative_to_its_folder_and_records_it(tmp_path):
    files = _channel_files(tmp_path)
    scene = {"sun": SUN, "color": {"space": "camera", "response": {c: f"cam_{c}.csv" for c in files}}}
    p = _write(tmp_path / "scene.json", json.dumps(scene))
    sc = load_scene(p)
    assert isinstance(sc.color_camera, aj.CameraResponse) and sc.color_camera.sources[0] == files["red"]
    d = json.loads(json.dumps(sc.to_dict()))
    assert d["color"]["camera"]["channels"]["green"]["peak_nm"] == 525.0 and d["sensor"] is None
    one = load_scene(overrides={"sun": SUN, "color": {"space": "camera", "response": str(_one_file(tmp_path))}})
    assert one.color_camera.name == "qe"


@pytest.mark.parametrize("color, words", [
    ({"space": "linear-srgb", "response": "qe.csv"}, "space is 'linear-srgb'"),
    ({"space": "camera", "response": "qe.csv", "camera": "Nikon 5100 (NPL)"}, "both camera and response"),
    ({"space": "camera"}, "color.camera .* or color.response"),
    ({"space": "camera", "response": 3}, "CSV file name or a per-channel object"),
    ({"space": "camera", "respnse": "qe.csv"}, "did you mean 'response'"),
])
def test_scene_colour_problems_are_one_line(tmp_path, color, words):
    _one_file(tmp_path)
    p = _write(tmp_path / "scene.json", json.dumps({"sun": SUN, "color": color}))
    with pytest.raises(InputError, match=words) as e:
        load_scene(p)
    assert "\n" not in str(e.value)


def test_the_technion_cameras_datasheet_curves_read(shared_dir):
    q = shared_dir / "data" / "external" / "technion-allsky-image" / "camera_QE"
    resp, files = read_camera_response({c: q / f"UI-1551LE-C_QE-{c}_auto.csv" for c in ("red", "green", "blue")})
    peaks = [w[int(np.argmax(r))] for w, r in zip(resp.wavelengths_nm, resp.response)]
    assert 580 < peaks[0] < 640 and 500 < peaks[1] < 560 and 430 < peaks[2] < 480
    # the datasheet curves reach 1046 nm; the model integrates 360-830 nm and says how much it leaves out
    outside = resp.fraction_outside()
    assert 0.1 < outside[0] < 0.3 and outside[2] < 1e-3
