"""The atmos-render CLI: help, a small render to EXR + PNG + sidecar, overwrite refusal, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from atmos_jax import cli_render

FAST_MODEL = '{"geometry": "plane-parallel", "nodes": 2}'
SMALL = ["--camera", "fisheye-equidistant", "--width", "12", "--height", "10", "--model-json", FAST_MODEL]


def test_help_subprocess_and_main(capsys):
    done = subprocess.run([sys.executable, "-m", "atmos_jax.cli_render", "--help"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "demo" in done.stdout and "sky" in done.stdout
    assert cli_render.main(["--help"]) == 0
    assert "usage: atmos-render" in capsys.readouterr().out
    assert cli_render.main(["sky", "--help"]) == 0
    assert "--sun-zenith" in capsys.readouterr().out


def test_help_does_not_import_jax_in_cli_module():
    code = ("import sys, atmos_jax.cli_render as m; m.build_parser(); "
            "print('jax' in sys.modules, 'OpenImageIO' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["False", "False"]


def test_small_render_writes_exr_png_and_sidecar(tmp_path, capsys):
    oiio = pytest.importorskip("OpenImageIO")
    out = tmp_path / "render"
    argv = ["sky", "--out", str(out), *SMALL, "--sun-zenith", "40", "--sun-azimuth", "200", "--turbidity", "2.5",
            "--g", "0.7"]
    assert cli_render.main(argv) == 0
    assert "wrote" in capsys.readouterr().out
    exr = oiio.ImageBuf(str(out / "sky.exr"))
    spec = exr.spec()
    assert (spec.width, spec.height, spec.nchannels) == (12, 10, 3) and spec.format == oiio.FLOAT
    assert json.loads(spec.getattribute("atmos:params"))["g"] == pytest.approx(0.7)
    assert "--turbidity 2.5" in spec.getattribute("atmos:command")
    pixels = exr.get_pixels(oiio.FLOAT)
    assert np.isfinite(pixels).all() and pixels.max() > 0
    png = oiio.ImageBuf(str(out / "sky.png")).spec()
    assert (png.width, png.height, png.format) == (12, 10, oiio.UINT8)
    sidecar = json.loads((out / "render.json").read_text())
    assert sidecar["sun"] == {"zenith_deg": 40.0, "azimuth_deg": 200.0}
    assert sidecar["model"]["nodes"] == 2 and sidecar["camera"]["model"] == "fisheye-equidistant"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]          # no temp files left

    # Refuses to overwrite without --force; the old file is untouched.
    before = (out / "sky.exr").stat().st_mtime_ns
    assert cli_render.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "exists" in err and "--force" in err
    assert (out / "sky.exr").stat().st_mtime_ns == before
    assert cli_render.main(argv + ["--force"]) == 0


def test_scene_file_and_flag_override(tmp_path):
    scene = {"sun": {"zenith_deg": 60.0, "azimuth_deg": 90.0},
             "camera": {"model": "pinhole", "width": 8, "height": 6, "hfov_deg": 50.0, "yaw_deg": 90.0,
                        "pitch_deg": 10.0, "roll_deg": 0.0}}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene))
    out = tmp_path / "o"
    argv = ["sky", "--out", str(out), "--scene", str(path), "--sun-zenith", "30", "--width", "10",
            "--model-json", FAST_MODEL]
    assert cli_render.main(argv) == 0
    sidecar = json.loads((out / "render.json").read_text())
    assert sidecar["sun"] == {"zenith_deg": 30.0, "azimuth_deg": 90.0}
    assert sidecar["camera"]["width"] == 10 and sidecar["camera"]["hfov_deg"] == 50.0


@pytest.mark.parametrize("argv, word", [
    (["sky", "--out", "X", "--camera", "pinhole", "--hfov", "200"], "hfov_deg"),
    (["sky", "--out", "X", "--sun-zenith", "120"], "zenith"),
    (["sky", "--out", "X", "--model-json", '{"nodez": 3}'], "nodez"),
    (["sky", "--out", "X", "--model-json", "{bad json"], "JSON"),
    (["sky", "--out", "X", "--turbidity", "3", "--c", "1e-16"], "not allowed"),
    (["sky", "--out", "X", "--scene", "missing.json"], "missing.json"),
    (["sky"], "--out"),
    (["paint"], "invalid choice"),
])
def test_bad_arguments_one_line(argv, word, tmp_path, capsys):
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    assert cli_render.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("atmos-render: error:") and "fix:" in err and "\n" not in err and word in err
    assert "Traceback" not in err


def test_demo(tmp_path, capsys):
    assert cli_render.main(["demo", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "sky.exr" in printed and "sky.png" in printed and " s" in printed
    assert json.loads((tmp_path / "render.json").read_text())["camera"]["width"] == 256


def test_image_writers_atomic_and_srgb(tmp_path):
    from atmos_jax import OutputExistsError, encode_srgb, write_exr, write_png_srgb

    np.testing.assert_allclose(encode_srgb([0.0, 0.0031308, 0.18, 1.0, 2.0]),
                               [0.0, 0.0404499, 0.4613561, 1.0, 1.0], atol=1e-6)
    path = write_exr(tmp_path / "a.exr", np.ones((2, 3, 3)), {"atmos:test": "x"})
    with pytest.raises(OutputExistsError):
        write_exr(path, np.zeros((2, 3, 3)))
    write_png_srgb(tmp_path / "a.png", np.full((2, 3, 5), 0.5))     # 5 channels -> grey
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "a.png"]
