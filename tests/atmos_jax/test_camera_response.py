"""CameraResponse: measured QE curves as a static Model field (validation, hashing, colour weights)."""

import json

import numpy as np
import pytest

import atmos_jax as aj

FLAT3 = ((400.0, 700.0),) * 3


def _nikon_response():
    import colour

    msds = colour.MSDS_CAMERA_SENSITIVITIES["Nikon 5100 (NPL)"]
    wl = tuple(float(w) for w in msds.wavelengths)
    return aj.CameraResponse("nikon", (wl,) * 3, tuple(tuple(float(v) for v in msds.values[:, k]) for k in range(3)))


def test_measured_curves_give_the_weights_of_the_same_named_sensitivities():
    # the same curves given as data or by their colour-science name: the same colour weights
    wl = aj.band_wavelengths(16)
    by_name = aj.color_weights(wl, "camera", camera="Nikon 5100 (NPL)", solar="astm-g173")
    by_data = aj.color_weights(wl, "camera", camera=_nikon_response(), solar="astm-g173")
    np.testing.assert_allclose(by_data, by_name, rtol=1e-12, atol=0)


def test_a_flat_sky_gives_green_one_and_the_scale_of_the_curves_does_not_matter():
    resp = aj.CameraResponse("toy", FLAT3, ((0.0, 1.0), (1.0, 1.0), (1.0, 0.0)))
    pct = aj.CameraResponse("toy%", FLAT3, ((0.0, 100.0), (100.0, 100.0), (100.0, 0.0)))
    wl = aj.band_wavelengths(16)
    w = aj.color_weights(wl, "camera", camera=resp)
    assert float((w @ np.ones(16))[1]) == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(aj.color_weights(wl, "camera", camera=pct), w, rtol=1e-12)
    # a red ramp weights long wavelengths: its red weights grow with the wavelength, blue's fall
    assert np.all(np.diff(w[0][2:11]) > 0) and np.all(np.diff(w[2][2:11]) < 0)  # 430-680 nm


def test_model_takes_a_response_hashes_it_by_value_and_describes_it_as_json():
    a = aj.Model(spectral="camera", camera=aj.CameraResponse("x", FLAT3, ((1.0, 2.0),) * 3, sources=("a.csv",)))
    b = aj.Model(spectral="camera", camera=aj.CameraResponse("x", FLAT3, ((1.0, 2.0),) * 3, sources=("b.csv",)))
    c = aj.Model(spectral="camera", camera=aj.CameraResponse("x", FLAT3, ((1.0, 2.5),) * 3))
    assert a == b and hash(a) == hash(b) and repr(a) == repr(b)  # where they came from is no part of the program
    assert a != c and repr(a) != repr(c)  # the persistent compile cache keys on repr: new curves, new program
    assert a.channel_weights().shape == (3, 16)
    json.dumps(a.describe())


@pytest.mark.parametrize("wl, resp, words", [
    (FLAT3[:2], ((1.0, 1.0),) * 2, "3 channels"),
    (((400.0, 400.0),) * 3, ((1.0, 1.0),) * 3, "not strictly increasing"),
    (((500.0, 400.0),) * 3, ((1.0, 1.0),) * 3, "not strictly increasing"),
    (FLAT3, ((1.0, -0.1), (1.0, 1.0), (1.0, 1.0)), "non-negative"),
    (FLAT3, ((1.0, 1.0), (0.0, 0.0), (1.0, 1.0)), "zero everywhere"),
    (FLAT3, ((1.0, float("nan")), (1.0, 1.0), (1.0, 1.0)), "not a finite"),
    (FLAT3, ((1.0,), (1.0, 1.0), (1.0, 1.0)), "2 wavelengths but 1"),
])
def test_bad_curves_are_one_line_value_errors(wl, resp, words):
    with pytest.raises(ValueError, match=words) as e:
        aj.CameraResponse("bad", wl, resp)
    assert "\n" not in str(e.value)


def test_response_beyond_the_integrated_range_is_reported():
    resp = aj.CameraResponse("nir", ((400.0, 830.0, 1030.0),) * 3, ((1.0, 1.0, 1.0),) * 3)
    out = resp.fraction_outside()
    assert out[0] == pytest.approx(200.0 / 630.0, rel=1e-6)
    assert resp.describe()["channels"]["red"]["fraction_outside_360_830nm"] == pytest.approx(out[0])
