"""atmos-fit end to end on tiny inputs, every bad input (one line, exit 2, nothing written), --help speed."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from atmos_jax import write_exr, write_png_srgb
from fitting.cli import main

from ._synthetic import CAMERAS, SUN, noisy_sky

FAST = ["--model", "fast", "--max-pixels", "384"]


@pytest.fixture(autouse=True)
def _no_persistent_cache(monkeypatch):
    monkeypatch.setenv("ATMOS_JAX_CACHE", "none")


@pytest.fixture()
def tiny(tmp_path):
    img = tmp_path / "sky.exr"
    write_exr(img, noisy_sky("fisheye", 41).pixels)
    sc = tmp_path / "scene.json"
    sc.write_text(json.dumps({"sun": SUN, "camera": CAMERAS["fisheye"]}))
    return tmp_path, img, sc


def test_image_end_to_end(tiny, capsys):
    d, img, sc = tiny
    out = d / "out"
    assert main(["image", str(img), "--scene", str(sc), "--out", str(out), *FAST]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"result.json", "fitted.exr", "residual.exr", "residual.png", "observed_vs_fitted.png"} <= names
    r = json.loads((out / "result.json").read_text())
    assert r["status"] == "converged" and r["observation"]["max_pixels"] == 384
    assert str(img) in r["provenance"]["inputs"]
    # existing output folder is kept without --force ...
    assert main(["image", str(img), "--scene", str(sc), "--out", str(out), *FAST]) == 2
    assert "not empty" in capsys.readouterr().err
    # ... and overwritten with it; flags override the scene (sun given on the command line)
    assert main(["image", str(img), "--scene", str(sc), "--out", str(out), "--force", "--sun-zenith", "50",
                 "--sun-azimuth", "135", *FAST]) == 0


def test_image_sky_masks_fits_twice_and_writes_the_masks(tiny):
    d, img, sc = tiny
    out = d / "masked"
    assert main(["image", str(img), "--scene", str(sc), "--out", str(out), "--sky-masks", *FAST]) == 0
    assert {"mask_cloud.png", "mask_occluder.png", "mask_used.png", "result.json"} <= {p.name for p in out.iterdir()}
    r = json.loads((out / "result.json").read_text())
    assert r["status"] == "converged"
    assert any("sky masks from a first fit" in n for n in r["diagnostics"]["notes"])


def _bad(args, capsys, out):
    rc = main(args + ["--out", str(out), *FAST])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("atmos-fit: error:") and "fix:" in err, err
    assert "Traceback" not in err
    assert not out.exists()
    return err


def test_bad_inputs(tiny, capsys):
    d, img, sc = tiny
    out = d / "never"
    assert "does not exist" in _bad(["image", str(d / "nope.exr"), "--scene", str(sc)], capsys, out)
    corrupt = d / "corrupt.exr"
    corrupt.write_bytes(b"not an exr at all")
    _bad(["image", str(corrupt), "--scene", str(sc)], capsys, out)
    odd = d / "sky.bmpx"
    odd.write_bytes(b"x")
    assert "unsupported" in _bad(["image", str(odd), "--scene", str(sc)], capsys, out)
    small = d / "small_mask.png"
    write_png_srgb(small, np.ones((8, 8, 3)))
    assert "mask" in _bad(["image", str(img), "--scene", str(sc), "--mask", str(small)], capsys, out)
    empty = d / "empty_mask.png"
    write_png_srgb(empty, np.zeros((32, 32, 3)))
    assert "no pixel" in _bad(["image", str(img), "--scene", str(sc), "--mask", str(empty)], capsys, out)
    sat = d / "saturated.png"
    write_png_srgb(sat, np.ones((32, 32, 3)) * 2.0)
    assert "saturated" in _bad(["image", str(sat), "--scene", str(sc)], capsys, out)
    nan = d / "nan.exr"
    write_exr(nan, np.full((32, 32, 3), np.nan))
    assert "finite" in _bad(["image", str(nan), "--scene", str(sc)], capsys, out)
    below = d / "below.json"
    below.write_text(json.dumps({"sun": {"zenith_deg": 95, "azimuth_deg": 10}, "camera": CAMERAS["fisheye"]}))
    assert "below the horizon" in _bad(["image", str(img), "--scene", str(below)], capsys, out)
    nocam = d / "nocam.json"
    nocam.write_text(json.dumps({"sun": SUN}))
    assert "camera" in _bad(["image", str(img), "--scene", str(nocam)], capsys, out)
    assert "sun" in _bad(["image", str(img), "--camera", "fisheye-equidistant"], capsys, out)
    assert "unknown parameter" in _bad(["image", str(img), "--scene", str(sc), "--free", "c,tau"], capsys, out)
    assert "unknown command" in _bad(["imaeg", str(img)], capsys, out)
    assert _bad(["image", str(img), "--scene", str(sc), "--solver", "newton"], capsys, out)


@pytest.mark.parametrize("command", [[], ["image"], ["spectrum"], ["aeronet"], ["demo"]])
def test_help_is_quick(command):
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "fitting.cli", *command, "--help"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 0, p.stderr
    assert "usage" in p.stdout.lower()
    assert time.perf_counter() - t < 5.0


def test_render_then_fit_round_trip(tmp_path):
    """atmos-fit image on an atmos-render output (render.json beside it, no --scene) fits with the
    render's sun, camera and model, and recovers the render's parameters."""
    import atmos_jax
    from atmos_jax.cli_render import main as render_main

    rdir, out = tmp_path / "render", tmp_path / "fit"
    assert render_main(["sky", "--out", str(rdir), "--camera", "fisheye-equidistant", "--width", "40",
                        "--height", "40", "--sun-zenith", "45", "--sun-azimuth", "120", "--turbidity", "2.5",
                        "--v", "3.4"]) == 0
    assert main(["image", str(rdir / "sky.exr"), "--out", str(out), "--free", "c,v", "--max-pixels", "500"]) == 0
    r = json.loads((out / "result.json").read_text())
    truth = atmos_jax.Params.from_turbidity(2.5, v=3.4)
    assert r["status"] == "converged"
    assert r["model"] == atmos_jax.Model().describe()  # the render's model (atmos-render's default)
    assert r["estimates"]["v"]["value"] == pytest.approx(3.4, abs=2e-3)
    aod = float(atmos_jax.aerosol_optical_depth(truth, 550e-9))
    assert r["derived"]["aod"]["550"]["value"] == pytest.approx(aod, rel=2e-3)
