"""The polarized Rayleigh term of the SOS (``atmos_jax._sos_vector``, ``Model(polarization="rayleigh")``).

Coulson/Natraj (exact vector solutions, rho = 0; skipped without ../shared), measured with ``"sos"``
(``benchmarks/results/validation.md``): 0.18 % RMS at tau 0.1, 0.19 % at tau 0.25, 0.08 % at
tau 0.25 and 0.19 % at tau 0.02 with ground albedo 0.8 (the scalar kernel: 2.76 %, 4.85 %, 2.85 %, 0.50 %). The always-run checks:
the static Fourier kernels against the scalar Legendre series and energy conservation per scattering,
the sun source against the stream kernels (two independent projections), the ``Delta = 0`` limit
(``rho = 1``: no polarization) equal to the scalar kernel, float32 against float64, and gradients
against central finite differences in float64.
"""

import sys
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import diffuse_radiance_homogeneous, diffuse_radiance_layered, multiple_scattering_radiance, sos_config
from atmos_jax._sos_tables import sos_tables
from atmos_jax._sos_vector import polarized_kernels, polarized_sun_source

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from benchmarks._references import load_coulson  # noqa: E402

TINY = sos_config("sos:2,3,3,4,4")  # 2 streams, 3 layers, the 3 polarized modes, 4 orders


@pytest.fixture(scope="module")
def coulson_sos():
    """The ``"sos"`` polarized homogeneous-layer sky on the Coulson grid: one compile for every tau and albedo."""
    cfg = sos_config("sos")
    cache = {}

    def run(shared, tau, albedo_index):
        t = load_coulson(shared, tau)
        MU, PHI = np.meshgrid(t["mu"], np.deg2rad(t["phi_deg"]), indexing="ij")
        if "f" not in cache:
            cache["f"] = jax.jit(jax.vmap(lambda tau, m0, a: diffuse_radiance_homogeneous(
                tau, m0, MU.ravel(), PHI.ravel(), a, config=cfg, polarization="rayleigh"), in_axes=(None, 0, None)))
        ss, ms = cache["f"](tau, jnp.asarray(t["mu0"]), t["albedo"][albedo_index])
        ref = t["I"][albedo_index].reshape(7, -1) / np.pi
        return (np.asarray(ss + ms) - ref) / ref, (np.asarray(ss) - ref) / ref, np.asarray(ms)

    return run


@pytest.mark.parametrize("tau, albedo_index, tol_rms, tol_max", [
    (0.1, 0, 0.0022, 0.012),  # measured 0.18 % rms, 1.09 % max (horizon views, low sun)
    (0.25, 0, 0.0022, 0.010),  # measured 0.19 %, 0.91 %
    (0.25, 2, 0.0010, 0.005),  # albedo 0.8: measured 0.08 %, 0.42 %
    (0.02, 2, 0.0023, 0.011),  # thin, bright ground (the horizon interpolation): measured 0.19 %, 0.93 %
])
def test_coulson_natraj_intensity_with_polarization(shared_dir, coulson_sos, tau, albedo_index, tol_rms, tol_max):
    err, err_ss, ms = coulson_sos(shared_dir, tau, albedo_index)
    assert np.sqrt(np.mean(err**2)) <= tol_rms
    assert np.abs(err).max() <= tol_max
    assert np.all(ms >= 0.0)
    assert np.sqrt(np.mean(err_ss**2)) > 20 * tol_rms  # can fail: single scattering alone is far off


def test_fourier_kernels_are_the_rayleigh_phase_matrix():
    cfg = TINY
    t = sos_tables(cfg)
    k = polarized_kernels(cfg)["full_streams"] / t["ws"]  # (3, 3, 3, 2N, 2N) without the weights
    mus = np.concatenate([t["mu"], -t["mu"]])  # signed: > 0 travels downward
    # I <- I equals (1/2) p^m of the scalar Legendre series (classical Rayleigh: chi_2 = 1/10)
    lam_s = t["lam_s"][:3, :3]  # (M, L, 2N), L = 3 terms are enough for Rayleigh
    coef = np.array([1.0, 0.0, 5 * 0.1])
    p_m = np.einsum("l,mli,mlj->mij", coef, lam_s, lam_s)
    np.testing.assert_allclose(k[:, 0, 0], 0.5 * p_m, atol=1e-12)
    # energy per scattering (mode 0): the scattered power is omega x incident, whatever the polarization
    w = t["ws"]
    np.testing.assert_allclose(np.einsum("o,oi->i", w, k[0, 0, 0]), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("o,oi->i", w, k[0, 0, 1]), 0.0, atol=1e-12)
    assert np.abs(k[0, 1, 0]).max() > 0.05  # unpolarized light is polarized by scattering
    assert np.all(k[0, 2] == 0.0) and np.all(k[0, :, 2] == 0.0)  # no U in mode 0
    # the sun source (JAX, one azimuth projection) equals the stream kernel's I column at mu0 = a stream
    j = 1
    src = np.asarray(polarized_sun_source(jnp.asarray(mus[j]), cfg, jnp.float64))  # (3, 2, 2N)
    coef_delta = np.array([1 / (2 * np.pi), 1 / np.pi, 1 / np.pi])  # Fourier coefficients of delta(phi)
    np.testing.assert_allclose(src[:, 0], k[:, 1, 0, :, j] * coef_delta[:, None], atol=1e-12)
    np.testing.assert_allclose(src[:, 1], k[:, 2, 0, :, j] * coef_delta[:, None], atol=1e-12)


def _layered(dtype, polarization, gamma, tau_scale=1.0, mu0=0.6, g=0.7):
    n = TINY.n_layers
    tr = jnp.full((2, n), 0.1 / n, dtype) * jnp.asarray([1.0, 2.5], dtype)[:, None] * tau_scale
    ta = jnp.full((2, n), 0.08 / n, dtype)
    chi = jnp.cumprod(jnp.concatenate([jnp.ones((1,), dtype), jnp.full((2 * TINY.n_streams,), g, dtype)]))  # HG g^l
    chi = jnp.broadcast_to(chi, (2, chi.shape[0]))
    mu_v = jnp.asarray([1.0, 0.7, 0.2, 0.0], dtype)
    cos_raz = jnp.asarray([1.0, 0.3, -0.5, -1.0], dtype)
    return diffuse_radiance_layered(tr, ta, jnp.asarray(0.9, dtype), chi, jnp.asarray(mu0, dtype), mu_v, cos_raz,
                                    jnp.asarray(0.3, dtype), TINY, jnp.asarray(gamma, dtype), polarization=polarization)


_layered_jit = jax.jit(_layered, static_argnums=(0, 1))


def test_no_polarization_limit_is_the_scalar_kernel_and_dtypes_agree():
    scalar = np.asarray(_layered_jit(jnp.float64, "none", 1.0))
    vector = np.asarray(_layered_jit(jnp.float64, "rayleigh", 1.0))  # rho = 1: Delta = 0
    np.testing.assert_allclose(vector, scalar, rtol=1e-12, atol=0)
    v64 = np.asarray(_layered_jit(jnp.float64, "rayleigh", 0.0))
    s64 = np.asarray(_layered_jit(jnp.float64, "none", 0.0))
    rel = np.abs(v64 / s64 - 1)
    assert 1e-3 < rel.max() < 0.2  # polarization matters, but it is a correction
    with jax.enable_x64(False):  # the float32 user path (under x64, result_type(float32, float) is float64)
        v32 = np.asarray(_layered_jit(jnp.float32, "rayleigh", 0.0))
    assert v32.dtype == np.float32 and np.all(v32 >= 0) and np.all(v64 >= 0)
    np.testing.assert_allclose(v32, v64, rtol=2e-5, atol=1e-8)


def test_gradients_match_finite_differences():
    def total(x):
        tau_scale, mu0, gamma, g = x
        return jnp.sum(_layered(jnp.float64, "rayleigh", gamma, tau_scale, mu0, g))

    f = jax.jit(jax.value_and_grad(total))
    x0 = jnp.asarray([1.0, 0.55, 0.02, 0.6])
    _, grad = f(x0)
    h = 1e-6
    fd = [(f(x0.at[i].add(h))[0] - f(x0.at[i].add(-h))[0]) / (2 * h) for i in range(4)]
    np.testing.assert_allclose(np.asarray(grad), np.asarray(fd), rtol=1e-6, atol=1e-12)
    # edges: sun at the zenith and at the horizon, classical Rayleigh, thin atmosphere: finite
    for edge in ([1.0, 1.0, 0.0, 0.0], [1e-4, 1e-6, 0.0, 0.95], [1.0, 0.0, 1.0, -0.5]):
        val, grad = f(jnp.asarray(edge))
        assert np.isfinite(float(val)) and np.all(np.isfinite(np.asarray(grad))), edge


def test_model_option():
    with pytest.raises(ValueError, match="polarization"):
        aj.Model(polarization="vector")
    model = aj.Model(geometry="plane-parallel", multiple_scattering="sos:2,3,3,4,4", polarization="rayleigh")
    views = jnp.asarray([[0.0, 0.0, 1.0], [0.0, 0.8, 0.6], [0.9, 0.0, 0.1]])
    sun = jnp.asarray(aj.sun_direction(50.0, 180.0))
    wl = jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9)
    f = jax.jit(lambda p, m: multiple_scattering_radiance(views[:, 2], views @ sun, sun[2], p, m, wl), static_argnums=1)
    pol = np.asarray(f(aj.Params(), model))
    scalar = np.asarray(f(aj.Params(), model.replace(polarization="none")))
    assert np.all(np.isfinite(pol)) and np.all(pol > 0)
    assert 1e-4 < np.abs(pol / scalar - 1).max() < 0.1
