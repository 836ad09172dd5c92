"""Exposure brackets: the merge recovers a known radiance; the scene's frames are checked before any compile."""

import json

import numpy as np
import pytest

from fitting import InputError, load_image_inputs
from fitting._io_raw import BinnedMosaic, cfa_colors
from fitting._sky_frames import UNDEREXPOSED_FRACTION, merge_bracket

SUN = {"zenith_deg": 50.0, "azimuth_deg": 135.0}
FULL_WELL = 5000.0


def _bracket(radiance, factors, seed=0):
    """Binned frames of a radiance (full scale per unit exposure factor) with shot noise, clipped at 1."""
    rng = np.random.default_rng(seed)
    frames = []
    for e in factors:
        electrons = rng.poisson(np.clip(radiance * e, 0, 4.0) * FULL_WELL)
        v = electrons / FULL_WELL
        frames.append(BinnedMosaic(np.minimum(v, 1.0), v >= 1.0, radiance.shape[:2]))
    return frames


def test_merge_recovers_a_known_radiance_over_a_range_no_single_frame_covers():
    # 4 decades: the sun's aureole clips the long exposures, the dark sky is lost in the short one
    h, w = 40, 50
    radiance = np.logspace(-1.5, 2.5, h * w * 3).reshape(h, w, 3)
    factors = [0.01, 0.1, 1.0]
    frames = _bracket(radiance, factors)
    m = merge_bracket(frames, factors, full_well_e=FULL_WELL)
    ok = np.isfinite(m.radiance)
    covered = (radiance * min(factors) < 1.0) & (radiance * max(factors) >= UNDEREXPOSED_FRACTION)
    assert (ok == covered).mean() > 0.995 and covered.mean() > 0.85  # lost: clipped or too dark in every frame
    pull = (m.radiance[ok] - radiance[ok]) / m.sigma[ok]
    assert abs(pull.mean()) < 0.1 and 0.85 < pull.std() < 1.15  # unbiased, and sigma is its noise
    assert np.all(m.n_used[radiance > 1.1 / 0.01] == 0)  # clipped even in the shortest frame (beyond the noise)
    assert m.saturated.any() and not m.saturated[radiance.min(axis=2) < 10].any()
    # the samples dropped: a clipped or underexposed sample never enters the mean
    mid = np.unravel_index(np.argmin(np.abs(radiance[..., 1] - 5.0)), (h, w))
    assert m.n_used[mid][1] == 2  # 5 * 0.01 = 0.05 and 5 * 0.1 = 0.5 used; 5 * 1 = 5 clipped
    lo = np.unravel_index(np.argmin(np.abs(radiance[..., 1] - 0.5 * UNDEREXPOSED_FRACTION / 0.1)), (h, w))
    assert m.n_used[lo][1] == 1  # below 1 % of full scale at 0.1: only the long exposure


def test_gains_weight_the_frames_by_their_noise():
    radiance = np.full((20, 20, 3), 0.3)
    factors = [0.5, 1.0]
    frames = _bracket(radiance, factors, seed=3)
    equal = merge_bracket(frames, factors, full_well_e=FULL_WELL)
    np.testing.assert_allclose(equal.radiance, (frames[0].rgb + frames[1].rgb) / 1.5)  # sum v / sum e
    noisy_second = merge_bracket(frames, factors, gains=[1.0, 1e6], full_well_e=FULL_WELL)
    np.testing.assert_allclose(noisy_second.radiance, frames[0].rgb / 0.5, rtol=1e-5)


def _mosaic_file(d, name, rgb_dn, black=64.0):
    out = np.zeros((2 * rgb_dn.shape[0], 2 * rgb_dn.shape[1]))
    for (a, b), c in np.ndenumerate(cfa_colors("RGGB")):
        out[a::2, b::2] = rgb_dn[..., c] + black
    np.save(d / name, np.round(np.minimum(out, 4095)).astype(np.uint16))
    return name


def _scene(d, frames, **color):
    cam = {"model": "fisheye-equidistant", "width": 48, "height": 32, "cx": 24, "cy": 16, "radius_px": 16}
    p = d / "scene.json"
    p.write_text(json.dumps({"sun": SUN, "camera": cam, "frames": frames,
                             "color": {"cfa": "RGGB", "black_level": 64, "white_level": 4095, **color}}))
    return p


def test_a_bracket_in_the_scene_is_merged_with_its_exposure_factors(tmp_path):
    yy = np.mgrid[0:32, 0:48][0][..., None]
    radiance_dn = (200 + 100 * yy) * np.array([0.6, 0.8, 1.0])  # DN at 1 ms
    files = [_mosaic_file(tmp_path, f"f{i}.npy", radiance_dn * t) for i, t in enumerate((0.5, 2.0, 8.0))]
    frames = [{"file": f, "exposure_s": t * 1e-3, "iso": 100 * g} for f, t, g in zip(files, (0.5, 1.0, 2.0), (1, 2, 4))]
    inputs = load_image_inputs(tmp_path / files[1], _scene(tmp_path, frames))
    want = radiance_dn / 1e-3 / (4095 - 64)  # full scale per unit exposure factor (s)
    ok = ~inputs.image.nonfinite
    assert ok.all()  # every pixel has some usable frame
    np.testing.assert_allclose(inputs.image.pixels, want, rtol=0.02)
    sensor = inputs.scene.sensor
    assert [f["exposure_factor"] for f in sensor["frames"]] == pytest.approx([0.5e-3, 2e-3, 8e-3])
    assert sensor["frames"][2]["saturated_fraction"] > 0.3 and sensor["pixels_without_usable_frame"] == 0
    assert all(str(tmp_path / f) in inputs.inputs for f in files)
    assert not inputs.image.saturated.any()  # clipped in the long frame, but used from the short ones


@pytest.mark.parametrize("frames, words", [
    ([{"file": "f0.npy", "exposure_s": 1e-3}], "at least two exposures"),
    ([{"file": "f0.npy", "exposure_s": 1e-3}, {"file": "f0.npy", "exposure_s": 2e-3}], "a file twice"),
    ([{"file": "f0.npy", "exposure_s": 1e-3}, {"file": "f1.npy", "exposure_s": -1}], "not a positive number"),
    ([{"file": "f0.npy", "exposure_s": 1e-3}, {"file": "f1.npy"}], "no exposure_s"),
    ([{"file": "f0.npy", "exposure_s": 1e-3, "f_number": 4}, {"file": "f1.npy", "exposure_s": 1e-3}], "some frames"),
    ([{"file": "f0.npy", "exposure_s": 1e-3, "iso": 100, "gain": 1}, {"file": "f1.npy", "exposure_s": 1e-3}],
     "both gain and iso"),
    ([{"file": "f0.npy", "exposure_s": 1e-3}, {"file": "small.npy", "exposure_s": 2e-3}], "frames\\[1\\] small.npy is 8x8"),
    ([{"file": "f1.npy", "exposure_s": 1e-3}, {"file": "f2.npy", "exposure_s": 2e-3}], "not one of the scene's frames"),
    ([{"file": "f0.npy", "exposure_s": 1e-3}, {"file": "f1.npy", "exposure": 2e-3}], "did you mean 'exposure_s'"),
])
def test_bad_brackets_are_one_line(tmp_path, frames, words):
    base = np.full((32, 48, 3), 300.0)
    for i in range(3):
        _mosaic_file(tmp_path, f"f{i}.npy", base * (i + 1))
    _mosaic_file(tmp_path, "small.npy", np.full((4, 4, 3), 300.0))
    with pytest.raises(InputError, match=words) as e:
        load_image_inputs(tmp_path / "f0.npy", _scene(tmp_path, frames))
    assert "\n" not in str(e.value)
