"""Multiple scattering (``atmos_jax._multiple``): Coulson tables, energy limits, finite gradients.

Tolerances are measured values plus a small margin (see ``benchmarks/results/validation.md``):
the scalar SOS kernel (``polarization="none"``) meets the (polarized, exact) Coulson/Natraj tables to
2.76 % RMS at tau 0.1 and 4.85 % at tau 0.25, 2.85 % at tau 0.25 with ground albedo 0.8 (the residual is
the polarization a scalar model cannot carry: with ``polarization="rayleigh"`` the same solve gives 0.18 %,
0.19 % and 0.08 %, ``tests/atmos_jax/test_polarization.py``); single scattering alone misses by 16 % and 31 %.
"""

import sys
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import MS_CONFIGS, diffuse_radiance_homogeneous, multiple_scattering_radiance, sos_config

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from benchmarks._references import load_coulson  # noqa: E402


def _coulson_errors(shared, tau, albedo_index=0, config="sos"):
    t = load_coulson(shared, tau)
    MU, PHI = np.meshgrid(t["mu"], np.deg2rad(t["phi_deg"]), indexing="ij")
    cfg = sos_config(config)
    f = jax.jit(jax.vmap(lambda m0: diffuse_radiance_homogeneous(tau, m0, MU.ravel(), PHI.ravel(), t["albedo"][albedo_index],
                                                                 config=cfg, polarization="none")))
    ss, ms = f(jnp.asarray(t["mu0"]))
    ref = t["I"][albedo_index].reshape(7, -1) / np.pi
    return (np.asarray(ss + ms) - ref) / ref, (np.asarray(ss) - ref) / ref, MU.ravel()


@pytest.mark.parametrize("tau, tol_rms, tol_max", [(0.1, 0.0285, 0.053), (0.25, 0.050, 0.109)])
def test_coulson_rayleigh_with_multiple_scattering(shared_dir, tau, tol_rms, tol_max):
    err, err_ss, _ = _coulson_errors(shared_dir, tau)
    rms = np.sqrt(np.mean(err**2))
    assert rms < tol_rms
    assert np.abs(err).max() < tol_max  # measured 5.12 % and 10.63 % (polarization, low sun)
    # the test can fail: single scattering alone is far outside the tolerance
    assert np.sqrt(np.mean(err_ss**2)) > 3 * tol_rms


def test_coulson_with_ground_albedo(shared_dir):
    err, err_ss, _ = _coulson_errors(shared_dir, 0.25, albedo_index=2)
    assert np.sqrt(np.mean(err**2)) < 0.0295  # measured 2.85 %
    assert np.sqrt(np.mean(err_ss**2)) > 0.5


def test_multiple_scattering_vanishes_for_thin_layers():
    mu_v = jnp.array([1.0, 0.5, 0.1])
    phi = jnp.array([0.0, 1.0, 3.0])
    f = jax.jit(lambda tau: diffuse_radiance_homogeneous(tau, 0.6, mu_v, phi, config=sos_config("sos:4,4,4,6")))
    ss, ms = f(1e-4)
    assert np.all(np.asarray(ms) >= 0)
    assert np.all(np.asarray(ms) < 1e-3 * np.asarray(ss))
    _, ms2 = f(2e-4)
    np.testing.assert_allclose(np.asarray(ms2 / ms), 4.0, rtol=0.01)  # second order ~ tau^2


def test_configs_and_errors():
    assert sos_config("sos") is MS_CONFIGS["sos"]
    assert sos_config("sos:4,6,3,5").n_modes == 3
    with pytest.raises(ValueError):
        sos_config("sos:4,6")
    with pytest.raises(ValueError):
        sos_config("isotropic")


def _views():
    el = np.deg2rad([90.0, 45.0, 5.0, 0.0, -3.0])
    az = np.deg2rad([0.0, 30.0, 180.0, 90.0, 10.0])
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], -1)


@pytest.mark.parametrize("dtype, geometry", [(jnp.float32, "spherical"), (jnp.float64, "plane-parallel")])
def test_finite_values_and_gradients_at_hard_cases(dtype, geometry):
    model = aj.Model(multiple_scattering="sos:3,4,3,4,8", geometry=geometry, nodes=4)
    views = jnp.asarray(_views(), dtype)

    wl = jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9, dtype)

    def ms_only(p, sun):
        cos_t = jnp.clip(views @ sun, -1.0, 1.0)
        return jnp.sum(multiple_scattering_radiance(views[:, 2], cos_t, sun[2], p, model, wl))

    grad = jax.jit(jax.value_and_grad(ms_only))
    for sun_elev in (90.0, 30.0, 0.0, -1.0):
        sun = jnp.asarray(aj.sun_direction(90.0 - sun_elev, 180.0), dtype)
        for p in (aj.Params(), aj.Params(c=0.0), aj.Params(g=0.95), aj.Params(ground_albedo=0.8, aerosol_ssa=0.8)):
            p = p.astype(dtype)
            val, g = grad(p, sun)
            assert np.isfinite(float(val)), (sun_elev, p)
            for leaf in jax.tree_util.tree_leaves(g):
                assert np.isfinite(float(leaf)), (sun_elev, p, g)


def test_multiple_scattering_adds_light_and_is_zero_below_horizon():
    model = aj.Model(multiple_scattering="sos-fast")
    views = jnp.asarray(_views())
    sun = aj.sun_direction(50.0, 180.0)
    f = jax.jit(aj.sky_spectral_radiance, static_argnums=3)
    ss = f(views, sun, aj.Params(), model.replace(multiple_scattering="none"))
    full = f(views, sun, aj.Params(), model)
    ms = np.asarray(full - ss)
    assert np.all(ms[:4] > 0.05 * np.asarray(ss[:4]))
    assert np.all(ms[4] == 0.0)
    assert ms[:4, 2].mean() > ms[:4, 0].mean()  # more multiple scattering in the blue (400 nm is channel 2)
