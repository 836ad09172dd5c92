"""Tests for atmos_jax._spectral: bands, solar spectrum, ozone, colour weights."""

import colour
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from atmos_jax import (
    available_cameras,
    band_edges,
    band_wavelengths,
    color_weights,
    earth_sun_distance_factor,
    ozone_cross_section,
    ozone_optical_depth,
    solar_irradiance_at,
    solar_spectrum,
)

FINE = np.arange(360.0, 831.0, 1.0)
CMFS = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]


def _sky(lam):
    return (np.asarray(lam) / 550.0) ** -4


def _planck(lam):
    lam = np.asarray(lam) * 1e-9
    return colour.colorimetry.planck_law(lam, 5778.0) / colour.colorimetry.planck_law(550e-9, 5778.0)


def _colour_reference_xyz(spectrum, solar):
    """colour-science's own XYZ of L(lambda) under E_sun, scaled so that a flat L gives Y = 1."""
    sd = colour.SpectralDistribution(dict(zip(FINE, spectrum(FINE))))
    if solar == "flat":
        ill = colour.sd_ones(colour.SpectralShape(360, 830, 1))
    else:
        ill = colour.SpectralDistribution(dict(zip(FINE, solar_spectrum(tuple(FINE)))))
    return colour.sd_to_XYZ(sd, CMFS, ill, method="Integration") / 100.0


# ----------------------------------------------------------------------- bands


def test_band_edges_and_centres():
    assert band_edges(4, 400.0, 800.0) == (400.0, 500.0, 600.0, 700.0, 800.0)
    assert band_wavelengths(4, 400.0, 800.0) == (450.0, 550.0, 650.0, 750.0)
    wl = band_wavelengths(41)
    assert isinstance(wl, tuple) and len(wl) == 41 and all(isinstance(w, float) for w in wl)
    assert 380.0 < wl[0] < wl[-1] < 780.0
    with pytest.raises(ValueError):
        band_edges(0)


# ------------------------------------------------------------------ colorimetry

# Measured max relative errors vs colour.sd_to_XYZ (lambda^-4 sky, 5778 K Planckian,
# flat and ASTM illuminant): 41 bands 0.07 %, 16 bands 0.50 %. Tolerances keep a margin.
@pytest.mark.parametrize("n_bands, tol", [(41, 2e-3), (16, 1e-2)])
@pytest.mark.parametrize("solar", ["flat", "astm-g173"])
@pytest.mark.parametrize("spectrum", [_sky, _planck], ids=["sky", "planck"])
def test_xyz_matches_colour_science(n_bands, tol, solar, spectrum):
    wl = band_wavelengths(n_bands)
    ours = color_weights(wl, "xyz", solar=solar) @ spectrum(np.array(wl))
    ref = _colour_reference_xyz(spectrum, solar)
    np.testing.assert_allclose(ours, ref, rtol=tol)


@pytest.mark.parametrize("solar", ["flat", "astm-g173"])
def test_flat_spectrum_gives_unit_y(solar):
    for n in (1, 7, 16, 41):
        w = color_weights(band_wavelengths(n), "xyz", solar=solar)
        assert w.shape == (3, n)
        assert abs(w.sum(axis=1)[1] - 1.0) < 1e-12
    # equal-energy white: X = Y = Z to the CMF table's rounding
    np.testing.assert_allclose(color_weights(band_wavelengths(41), "xyz").sum(axis=1), 1.0, atol=1e-3)


def test_srgb_of_d65_is_neutral():
    d65 = colour.SDS_ILLUMINANTS["D65"]
    wl = band_wavelengths(41)
    rgb = color_weights(wl, "linear-srgb", solar="flat") @ (np.interp(wl, d65.wavelengths, d65.values) / 100.0)
    assert np.all(rgb > 0.9)
    np.testing.assert_allclose(rgb / rgb[1], 1.0, atol=5e-3)


def test_srgb_is_matrix_times_xyz():
    wl = band_wavelengths(16)
    m = colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB
    np.testing.assert_allclose(
        color_weights(wl, "linear-srgb", solar="astm-g173"), m @ color_weights(wl, "xyz", solar="astm-g173")
    )


@pytest.mark.parametrize("camera", ["Nikon 5100 (NPL)", "Sigma SDMerill (NPL)"])
def test_camera_weights(camera):
    assert camera in available_cameras()
    for solar in ("flat", "astm-g173"):
        rgb = color_weights(band_wavelengths(41), "camera", camera=camera, solar=solar).sum(axis=1)
        assert np.all(rgb > 0.2)
        assert abs(rgb[1] - 1.0) < 1e-12


def test_color_weights_errors_and_copy():
    wl = band_wavelengths(8)
    with pytest.raises(ValueError, match="srgb"):
        color_weights(wl, "srgb")
    with pytest.raises(ValueError):
        color_weights(wl, "camera")
    with pytest.raises(ValueError):
        color_weights(wl, "camera", camera="No Such Camera")
    with pytest.raises(ValueError):
        color_weights(wl[::-1], "xyz")
    w = color_weights(wl, "xyz")
    w[:] = 0.0  # callers get a copy; the cache is untouched
    assert color_weights(wl, "xyz").sum() > 0


# ---------------------------------------------------------------- solar spectrum


def test_astm_table_integral():
    from atmos_jax._spectral import _astm_table

    wl, e = _astm_table()
    assert wl[0] == 280.0 and wl[-1] == 4000.0 and np.all(np.diff(wl) == 1.0)
    cell = np.ones_like(wl)
    cell[0] = cell[-1] = 0.5
    total = float(np.sum(e * cell))
    # 280-4000 nm holds 1347.9 W m-2 of the 1366.1 W m-2 solar constant (the rest
    # lies below 280 nm and beyond 4 um): check both.
    assert abs(total - 1347.93) < 0.5
    assert 0.98 < total / 1366.1 < 0.995


def test_astm_table_matches_source(shared_dir):
    raw = np.loadtxt(shared_dir / "data/external/bruneton-clear-sky-inputs/astm-g173.txt")
    from atmos_jax._spectral import _astm_cumulative

    _, cum = _astm_cumulative()
    assert abs(cum[-1] - np.trapezoid(raw[:, 1], raw[:, 0])) < 1e-2
    at = solar_spectrum(tuple(raw[raw[:, 0] % 5 == 0, 0]))
    np.testing.assert_allclose(at, raw[raw[:, 0] % 5 == 0, 1], rtol=0.25)  # 1 nm smoothing of a spiky table


def test_band_averages_match_bruneton_bins():
    # ebruneton/precomputed_atmospheric_scattering demo.cc: ASTM G173 averaged over [l, l+10) nm
    bins = {440: 1.91198, 550: 1.8504, 600: 1.7533, 700: 1.41018, 830: 1.04992}
    got = solar_irradiance_at(tuple(l + 5.0 for l in bins), 10.0)
    np.testing.assert_allclose(got, list(bins.values()), rtol=1e-2)


def test_solar_spectrum_options():
    assert np.all(solar_spectrum((400.0, 500.0), "flat") == 1.0)
    assert 1.8 < solar_spectrum((550.0,))[0] < 1.95
    with pytest.raises(ValueError):
        solar_spectrum((5000.0,))
    with pytest.raises(ValueError):
        solar_spectrum((500.0,), kind="blackbody")


def test_earth_sun_distance_factor():
    assert abs(earth_sun_distance_factor(3) - 1.0343) < 2e-3  # perihelion: (1 / 0.98329)^2
    assert abs(earth_sun_distance_factor(185) - 0.9674) < 2e-3  # aphelion: (1 / 1.01671)^2
    assert isinstance(earth_sun_distance_factor(100.5), float)
    days = np.arange(1.0, 366.0)
    assert abs(np.mean(earth_sun_distance_factor(days)) - 1.0) < 1e-3


# ------------------------------------------------------------------------ ozone


def test_ozone_cross_section_magnitudes():
    s = ozone_cross_section((440.0, 602.0, 320.0, 900.0))
    assert 0.8e-22 < s[0] < 2e-22
    assert 4.5e-21 < s[1] < 5.5e-21
    assert 1e-20 < s[2] < 1e-19
    assert s[3] == 0.0
    with pytest.raises(ValueError):
        ozone_cross_section((290.0,))


def test_ozone_optical_depth():
    tau = ozone_optical_depth((600.0,), 300.0)
    assert 0.03 < float(tau[0]) < 0.04
    # traced column (the ozone column may be a fitted parameter)
    f = jax.jit(lambda c: ozone_optical_depth((500.0, 600.0), c))
    np.testing.assert_allclose(np.asarray(f(jnp.asarray(300.0))), ozone_optical_depth((500.0, 600.0), 300.0), rtol=1e-6)
    g = jax.grad(lambda c: ozone_optical_depth((600.0,), c).sum())(300.0)
    np.testing.assert_allclose(float(g), float(tau[0]) / 300.0, rtol=1e-6)


@pytest.mark.parametrize("output,camera", [("camera", "Nikon 5100 (NPL)"), ("xyz", None)])
def test_channel_radiance_factor_gives_the_response_weighted_mean_radiance(output, camera):
    """F[k] * channel_k equals integral(I s_k) / integral(s_k) for I = L * E_sun, integrated independently
    on the response table's own wavelengths (not the package's 1 nm grid)."""
    from atmos_jax import channel_radiance_factor

    wl = band_wavelengths(41)
    chan = color_weights(wl, output, camera=camera, solar="astm-g173") @ _sky(wl)
    f = channel_radiance_factor(output, camera)
    if output == "camera":
        table = colour.MSDS_CAMERA_SENSITIVITIES[camera]
        lam, sens = table.wavelengths, table.values.T
    else:
        lam, sens = CMFS.wavelengths, CMFS.values.T
    keep = (lam >= 360) & (lam <= 830)
    lam, sens = lam[keep], sens[:, keep]
    radiance = _sky(lam) * solar_spectrum(tuple(lam))  # W m-2 sr-1 nm-1 for L in 1/sr
    direct = np.array([np.trapezoid(radiance * s, lam) / np.trapezoid(s, lam) for s in sens])
    np.testing.assert_allclose(f * chan, direct, rtol=0.01)
    with pytest.raises(ValueError, match="sensor response"):
        channel_radiance_factor("linear-srgb")
