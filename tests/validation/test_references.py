"""Forward model vs the DISORT reference skies (shared data; skipped where it is absent).

Tolerances are measured values plus a small margin (``benchmarks/validate.py`` has the full table):

* SOS alone (Mie moments, true optical depths) against DISORT's multiple-scattered part
  (``radiance - radiance_single_scatter``), as a fraction of the total sky radiance.
* The public ``Model`` path (HG with the true g, c and v fitted to the true AODs,
  plane-parallel) on the retrieval subsample of the dome, SS only and SS + MS.
"""

import sys
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import atmosphere_layers, diffuse_radiance_layered, sos_config

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from benchmarks._references import load_aerosol_optics, load_disort  # noqa: E402
from benchmarks._retrieval import subsample  # noqa: E402
from benchmarks.validate import params_from_truth  # noqa: E402


@pytest.fixture(scope="module")
def ms_solver():
    cfg = sos_config("sos")

    @jax.jit
    def f(tau_r, aod, ssa, chi, mu0, mu_v, cos_raz, albedo, gamma):
        tr, ta, _ = atmosphere_layers(tau_r, aod, 8000.0, 1200.0, cfg.n_layers)
        return diffuse_radiance_layered(tr, ta, ssa, chi, mu0, mu_v, cos_raz, albedo, cfg, gamma)

    return f, cfg


@pytest.mark.parametrize("case, tol_rms, tol_max", [("v3.5_aod0.15_sza50", 0.0042, 0.012), ("v3.5_aod0.4_sza75", 0.0090, 0.028)])
def test_sos_matches_disort_multiple_scattering(shared_dir, ms_solver, case, tol_rms, tol_max):
    f, cfg = ms_solver
    d = load_disort(shared_dir, case)
    opt = load_aerosol_optics(shared_dir)
    idx = [int(np.argmin(abs(opt["wl_nm"] - w))) for w in d["wavelength_nm"]]
    V, R = np.meshgrid(np.deg2rad(d["vza_deg"]), np.deg2rad(d["raz_deg"]), indexing="ij")
    rho = float(d["truth_rayleigh_depolarization"])
    L = f(d["truth_tau_rayleigh"], d["truth_aod"], d["truth_ssa_aerosol"], opt["moments"][idx, : 2 * cfg.n_streams + 1],
          np.cos(np.deg2rad(d["sun_zenith_deg"])), np.cos(V).ravel(), np.cos(R).ravel(), float(d["surface_albedo"]), rho / (2 - rho))
    tot = d["radiance"].transpose(1, 2, 0).reshape(-1, 8)
    ms_ref = tot - d["radiance_single_scatter"].transpose(1, 2, 0).reshape(-1, 8)
    e = (np.asarray(L) - ms_ref) / tot
    assert np.sqrt(np.mean(e**2)) < tol_rms
    assert np.abs(e).max() < tol_max


def test_model_path_single_vs_multiple(shared_dir):
    d = load_disort(shared_dir, "v3.5_aod0.15_sza50")
    dirs, sun, obs = subsample(d)
    p = params_from_truth(d)
    wl = tuple(d["wavelength_nm"])
    f = jax.jit(aj.sky_spectral_radiance, static_argnums=3)
    err = {}
    for ms in ("none", "sos-fast"):
        m = aj.Model(spectral="spectrum", wavelengths_nm=wl, geometry="plane-parallel", multiple_scattering=ms)
        e = np.asarray(f(jnp.asarray(dirs), jnp.asarray(sun), p, m)) / obs - 1
        err[ms] = (np.sqrt(np.mean(e**2)), np.median(e))
    assert err["none"][0] > 0.25 and err["none"][1] < -0.2  # single scattering misses ~30 %
    assert err["sos-fast"][0] < TOL_MODEL_RMS
    assert abs(err["sos-fast"][1]) < TOL_MODEL_MEDIAN


TOL_MODEL_RMS = 0.045  # measured 3.9 % (HG vs the Mie phase dominates)
TOL_MODEL_MEDIAN = 0.016  # measured +1.1 %
