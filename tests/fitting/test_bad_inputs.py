"""Bad input found before anything is compiled: one line naming the problem and the fix, exit 2,
nothing written. Data that cannot constrain a fit (too few values, all zero, negative beyond noise,
duplicates) are refused; misspelt scene keys, incomplete sun flags and impossible outputs too."""

import json
import os
import stat

import numpy as np
import pytest

from atmos_jax import write_exr
from fitting import InputError, load_aeronet_sequences
from fitting.cli import main

from ._synthetic import CAMERAS, SUN, noisy_sky

FIXTURES = os.path.join(os.path.dirname(__file__), "fixtures")


@pytest.fixture(autouse=True)
def _no_persistent_cache(monkeypatch):
    monkeypatch.setenv("ATMOS_JAX_CACHE", "none")


@pytest.fixture(scope="module")
def sky_exr(tmp_path_factory):
    d = tmp_path_factory.mktemp("sky")
    img = d / "sky.exr"
    write_exr(img, noisy_sky("fisheye", 41).pixels)
    sc = d / "scene.json"
    sc.write_text(json.dumps({"sun": SUN, "camera": CAMERAS["fisheye"]}))
    return d, img, sc


def _refused(args, capsys, out) -> str:
    rc = main(args + ["--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("atmos-fit: error:") and "fix:" in err, err
    assert "Traceback" not in err and "internal error" not in err
    assert not out.exists()
    return err


@pytest.mark.parametrize("flags, words", [
    (["--max-pixels", "0"], "--max-pixels: '0' is outside the allowed range (>= 1)"),
    (["--max-pixels", "-3"], "outside the allowed range"),
    (["--max-pixels", "many"], "is not a whole number"),
    (["--rel-noise", "-1"], "--rel-noise: '-1' is outside the allowed range (> 0)"),
    (["--rel-noise", "nan"], "not a finite number"),
    (["--sun-cone", "-2"], "--sun-cone"),
    (["--multistart", "-1"], "--multistart"),
    (["--time", "2013-05-27T15:45:00Z"], "--time needs the place too (missing --lat)"),
    (["--time", "2013-05-27T15:45:00Z", "--lat", "42"], "missing --lon"),
    (["--lat", "42", "--lon", "7"], "no --time"),
    (["--time", "2013-05-27T15:45:00Z", "--lat", "4", "--lon", "7", "--sun-zenith", "40", "--sun-azimuth", "9"],
     "both give the sun"),
    (["--sun-zenith", "40"], "--sun-azimuth is missing"),
])
def test_bad_flags_are_refused_up_front(sky_exr, capsys, flags, words):
    d, img, sc = sky_exr
    assert words in _refused(["image", str(img), "--scene", str(sc), *flags], capsys, d / "never")


def test_an_output_folder_that_cannot_be_made_is_refused_before_the_fit(sky_exr, capsys):
    d, img, sc = sky_exr
    blocker = d / "a_file"
    blocker.write_text("x")
    err = _refused(["image", str(img), "--scene", str(sc)], capsys, blocker / "out")
    assert "is a file, so the folder cannot be created" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_a_read_only_parent_is_refused(sky_exr, capsys, tmp_path):
    d, img, sc = sky_exr
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        assert "cannot write the output folder" in _refused(["image", str(img), "--scene", str(sc)], capsys,
                                                            ro / "out")
    finally:
        ro.chmod(stat.S_IRWXU)


@pytest.mark.parametrize("scene, words", [
    ({"masks": "m.png"}, "unknown key 'masks'; fix: did you mean 'mask'?"),
    ({"colour": {"space": "srgb"}}, "did you mean 'color'?"),
    ({"camera": {**CAMERAS["fisheye"], "nort_deg": 90}}, "camera.nort_deg: unknown field"),
    ({"camera": {"model": "pinhole", "width": 32, "height": 32, "hfov_deg": 20, "pitch_deg": -80}},
     "pixels remain after masking"),
])
def test_scene_problems_are_one_line(sky_exr, capsys, scene, words):
    d, img, _ = sky_exr
    sc = d / "bad_scene.json"
    sc.write_text(json.dumps({"sun": SUN, "camera": CAMERAS["fisheye"], **scene}))
    assert words in _refused(["image", str(img), "--scene", str(sc)], capsys, d / "never")


def test_transparent_pixels_are_not_sky(sky_exr, capsys):
    """The alpha channel joins the mask: an all-transparent image is refused, a half-transparent one
    loses those pixels."""
    from fitting import load_image_inputs

    d, img, sc = sky_exr
    rgb = noisy_sky("fisheye", 41).pixels
    rgba = np.concatenate([rgb, np.zeros(rgb.shape[:2] + (1,))], axis=2)
    clear = d / "transparent.exr"
    write_exr(clear, rgba)
    assert "alpha channel marks every pixel" in _refused(["image", str(clear), "--scene", str(sc)], capsys,
                                                         d / "never")
    rgba[: rgb.shape[0] // 2, :, 3] = 1.0
    half = d / "half.exr"
    write_exr(half, rgba)
    usable = load_image_inputs(half, sc).usable
    assert usable[: rgb.shape[0] // 2].any() and not usable[rgb.shape[0] // 2:].any()


def _spectrum(d, rows, name="spectra.csv"):
    path = d / name
    lines = ["wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance"]
    lines += [",".join(f"{v:g}" for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    scene = d / "spectra_scene.json"
    scene.write_text(json.dumps({"sun": {"zenith_deg": 40, "azimuth_deg": 180},
                                 "radiance_units": "W m-2 sr-1 nm-1"}))
    return path, scene


def _sky_rows(n=12):
    rng = np.random.default_rng(3)
    rows = []
    for wl in (450.0, 550.0, 650.0):
        for k in range(n):
            rows.append((wl, 20.0 + 5 * k, 30.0 * k % 360, 0.05 * (1 + 0.1 * rng.standard_normal())))
    return rows


@pytest.mark.parametrize("change, words", [
    (lambda rows: [(w, z, a, 0.0) for w, z, a, _ in rows], "every usable radiance value is zero"),
    (lambda rows: [(w, z, a, -r) for w, z, a, r in rows], "are negative beyond 3 sigma"),
    (lambda rows: [(w, z, a, -r if i % 5 == 0 else r) for i, (w, z, a, r) in enumerate(rows)],
     "are negative beyond 3 sigma"),
    (lambda rows: rows[:1], "only 1 usable radiance value for 3 free parameters"),
    (lambda rows: rows + rows[3:4], "1 sample(s) repeat a direction and wavelength"),
])
def test_spectra_that_cannot_constrain_a_fit_are_refused(tmp_path, capsys, change, words):
    path, scene = _spectrum(tmp_path, change(_sky_rows()))
    assert words in _refused(["spectrum", str(path), "--scene", str(scene)], capsys, tmp_path / "never")


def test_a_damaged_aeronet_row_spoils_only_its_own_sequence(tmp_path):
    lines = open(os.path.join(FIXTURES, "synthetic_site.alm")).read().splitlines()
    seqs = load_aeronet_sequences(os.path.join(FIXTURES, "synthetic_site.alm"))
    assert len(seqs) >= 2 and not any(q.damaged_lines for q in seqs)
    # cut a row of the second sequence in half (a truncated download)
    victim = seqs[1].scans[1].line
    lines[victim - 1] = lines[victim - 1][: len(lines[victim - 1]) // 2]
    (tmp_path / "cut.alm").write_text("\n".join(lines) + "\n")
    cut = load_aeronet_sequences(tmp_path / "cut.alm")
    assert [bool(q.damaged_lines) for q in cut] == [i == 1 for i in range(len(cut))]
    assert cut[1].damaged_lines[0][0] == victim
    from fitting import fit_aeronet

    with pytest.raises(InputError, match="has a damaged row"):
        fit_aeronet(cut[1])


def test_outputs_are_readable_by_others(tmp_path):
    from fitting import write_json

    path = write_json(tmp_path / "result.json", {"a": 1})
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_deliberate_repeats_are_averaged_when_asked():
    """AERONET repeats its 6 deg almucantar points: averaged (given sigmas combined), not one dropped."""
    from fitting._observation import spectra_observation

    views = np.array([[0.0, 0.6, 0.8], [0.0, 0.6, 0.8], [0.6, 0.0, 0.8]])
    suns = np.broadcast_to([0.0, 0.0, 1.0], views.shape)
    obs, info = spectra_observation([500.0] * 3, views, suns, [1.0, 3.0, 5.0], sigma=[0.3, 0.4, 0.1],
                                    duplicates="average")
    values = sorted(np.asarray(obs.observed)[:, 0].tolist())
    assert values == pytest.approx([2.0, 5.0]) and info.n_rows_used == 2
    sig = np.asarray(obs.sigma)[np.argsort(np.asarray(obs.observed)[:, 0]), 0]
    assert sig == pytest.approx([0.25, 0.1])
    assert any("1 repeated measurements" in n for n in info.notes)
    with pytest.raises(InputError, match="repeat a direction and wavelength"):
        spectra_observation([500.0] * 3, views, suns, [1.0, 3.0, 5.0])


def test_a_fixed_g_the_model_does_not_support_is_an_input_error():
    from fitting import fit_observation
    from fitting._observation import spectra_observation

    views = np.asarray([[0.0, np.sin(t), np.cos(t)] for t in np.radians([10, 20, 30, 40, 50])])
    obs, info = spectra_observation([500.0] * 5, views, np.broadcast_to([0.0, 0.0, 1.0], views.shape),
                                    [1.0, 1.1, 1.2, 1.3, 1.4], exposure="global")
    with pytest.raises(InputError, match=r"fixed g = 0.99 is outside the supported range"):
        fit_observation(obs, info, free=("c",), fixed={"g": 0.99})
