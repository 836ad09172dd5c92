"""Coefficients (eqs. 4, 7, 8, 12) against values computed by hand."""

import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj


def test_rayleigh_eq7_seed_550nm_by_hand():
    lam, n, N, p = 550e-9, 1.0003, 2.545e25, 0.035
    by_hand = 8 * np.pi**3 * (n * n - 1) ** 2 / (3 * N * lam**4) * (6 + 3 * p) / (6 - 7 * p)
    assert by_hand == pytest.approx(1.356e-5, rel=1e-3)  # physics notes
    assert float(aj.rayleigh_coefficient(lam, 3e-4, N, p)) == pytest.approx(by_hand, rel=1e-9)


def test_rayleigh_eq8_integrates_to_eq7():
    x, w = np.polynomial.legendre.leggauss(64)
    ang = aj.rayleigh_angular_coefficient(500e-9, jnp.asarray(x), 3e-4, 2.545e25, 0.035)
    total = 2 * np.pi * np.sum(w * np.asarray(ang))
    assert total == pytest.approx(float(aj.rayleigh_coefficient(500e-9, 3e-4, 2.545e25, 0.035)), rel=1e-10)


def test_eq4_angular_coefficient():
    beta = aj.rayleigh_coefficient(440e-9, 3e-4, 2.545e25, 0.0)
    a = aj.angular_scattering_coefficient(beta, aj.rayleigh_phase(0.3))
    b = aj.rayleigh_angular_coefficient(440e-9, 0.3, 3e-4, 2.545e25, 0.0)
    assert float(a) == pytest.approx(float(b), rel=1e-10)


def test_king_factor_values():
    assert float(aj.king_factor(0.035)) == pytest.approx(1.0608, abs=1e-4)
    assert float(aj.king_factor(0.0279)) == pytest.approx(1.048, abs=1e-3)
    assert float(aj.king_factor(0.0)) == 1.0


def test_physical_rayleigh_optical_depth_matches_bodhaine():
    p = aj.Params()
    for lam, tau in [(400e-9, 0.35912), (550e-9, 0.0970), (870e-9, 0.015142)]:  # DISORT README values
        assert float(aj.rayleigh_optical_depth(p, lam)) == pytest.approx(tau, rel=4e-3)
    assert float(aj.bodhaine_rayleigh_optical_depth(550e-9)) == pytest.approx(0.0971, abs=1e-4)
    # independent of the scale height (the column is fixed)
    assert float(aj.rayleigh_optical_depth(p.replace(rayleigh_scale_height=8400.0), 550e-9)) == pytest.approx(
        float(aj.rayleigh_optical_depth(p, 550e-9)), rel=1e-12
    )


def test_seed_rayleigh_is_17_percent_high():
    seed = aj.rayleigh_sea_level_coefficient(550e-9, 0.035, 8000.0, aj.SEED)
    assert float(seed) == pytest.approx(1.356e-5, rel=1e-3)
    phys = aj.rayleigh_coefficient(550e-9, aj.air_refractive_index_minus_one(550e-9), aj.PHYSICAL.number_density, 0.0279)
    assert float(seed / phys) == pytest.approx(1.17, abs=0.02)


def test_mie_eq12_by_hand_and_turbidity_aod():
    T = 2.0
    c = (0.6544 * T - 0.6510) * 1e-16
    lam, v, K = 550e-9, 4.0, 0.6777
    by_hand = 0.434 * c * np.pi * (2 * np.pi / lam) ** (v - 2) * K * 0.01 ** (v - 3)
    assert float(aj.mie_coefficient(lam, c, v, K)) == pytest.approx(by_hand, rel=1e-6)
    # literal SI reading would be 100x too thick
    assert by_hand / 0.01 == pytest.approx(7.9e-3, rel=0.01)
    # AOD(550) for T = 2 / 3 / 4 with 1.2 km: about 0.095 / 0.19 / 0.285 (physics notes)
    for T, aod in [(2.0, 0.095), (3.0, 0.19), (4.0, 0.285)]:
        p = aj.Params.from_turbidity(T)
        assert float(aj.aerosol_optical_depth(p, 550e-9)) == pytest.approx(aod, rel=0.01)


def test_k_curve_table_and_scale():
    assert float(aj.k_curve(400e-9, 0.6777)) == pytest.approx(0.6564, abs=1e-4)
    assert float(aj.k_curve(700e-9, 0.6777)) == pytest.approx(0.6871, abs=1e-4)
    assert float(aj.k_curve(550e-9, 0.67)) == pytest.approx(0.67, abs=1e-12)


def test_angstrom_and_turbidity_derived():
    p = aj.Params.from_turbidity(3.0, v=3.3)
    assert float(aj.junge_angstrom_exponent(p)) == pytest.approx(1.3)
    # the Angstrom exponent is alpha(440/870) of the AODs (the photometer's), not v - 2
    tau = [float(aj.aerosol_optical_depth(p, w)) for w in (440e-9, 870e-9)]
    assert float(aj.angstrom_exponent(p)) == pytest.approx(-np.log(tau[0] / tau[1]) / np.log(440 / 870), rel=1e-6)
    assert float(aj.turbidity(p)) == pytest.approx(3.0)
    # AOD spectral slope follows v - 2 up to the K(lambda) curve
    r = float(aj.aerosol_optical_depth(p, 440e-9) / aj.aerosol_optical_depth(p, 870e-9))
    k = float(aj.k_curve(440e-9, 1.0) / aj.k_curve(870e-9, 1.0))
    assert np.log(r / k) / np.log(870 / 440) == pytest.approx(1.3, rel=1e-6)


def test_rgb_wavelengths_eq9_11():
    assert aj.rgb_wavelengths() == (700e-9, 530e-9, 400e-9)
    assert aj.wavelength_blue() == 400e-9 and aj.wavelength_green() == 530e-9 and aj.wavelength_red() == 700e-9


def test_rayleigh_float32_precision_uses_n_minus_1():
    b32 = aj.rayleigh_coefficient(jnp.float32(550e-9), jnp.float32(3e-4), 2.545e25, jnp.float32(0.035))
    b64 = aj.rayleigh_coefficient(550e-9, 3e-4, 2.545e25, 0.035)
    assert float(b32) == pytest.approx(float(b64), rel=1e-5)


def test_turbidity_is_the_v4_turbidity_with_the_same_aod():
    p = aj.Params(c=4.8e-13, v=3.3)
    t = float(aj.turbidity(p))
    same = aj.Params.from_turbidity(t)
    assert float(aj.aerosol_optical_depth(same, 550e-9)) == pytest.approx(float(aj.aerosol_optical_depth(p, 550e-9)), rel=1e-9)
    assert 2.0 < t < 4.0
