"""emcee sampling: a known Gaussian posterior, HDF5 resume, and a fit's posterior summary."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fitting._posterior import run_emcee

MEAN = np.array([1.0, -2.0])
COV = np.array([[0.25, 0.12], [0.12, 0.16]])
PREC = np.linalg.inv(COV)


@jax.jit
def _gauss(thetas):
    d = thetas - jnp.asarray(MEAN)
    return -0.5 * jnp.einsum("wi,ij,wj->w", d, jnp.asarray(PREC), d)


def gaussian_log_prob(thetas):
    return np.asarray(_gauss(jnp.asarray(thetas)), dtype=np.float64)


def test_known_gaussian_posterior_moments():
    summary, sampler = run_emcee(gaussian_log_prob, MEAN + 0.1, n_walkers=32, n_steps=1500, ball_scale=0.1,
                                 seed=7, progress=False, names=["a", "b"])
    flat = sampler.get_chain(discard=300, flat=True)
    np.testing.assert_allclose(flat.mean(axis=0), MEAN, atol=0.05)
    np.testing.assert_allclose(np.cov(flat.T), COV, rtol=0.12, atol=0.01)
    a = summary["parameters"]["a"]
    assert a["median"] == pytest.approx(1.0, abs=0.05)
    assert a["q84"] - a["q16"] == pytest.approx(2 * 0.5, rel=0.1)
    assert 0.2 < summary["acceptance_fraction"] < 0.8
    assert all(np.isfinite(summary["autocorr_time"]))


def test_hdf5_resume_adds_steps(tmp_path):
    path = tmp_path / "chain.h5"
    s1, _ = run_emcee(gaussian_log_prob, MEAN, n_walkers=8, n_steps=40, ball_scale=0.1, chain_path=path,
                      progress=False)
    assert not s1["resumed"] and s1["n_steps"] == 40
    s2, sampler = run_emcee(gaussian_log_prob, MEAN, n_walkers=8, n_steps=25, ball_scale=0.1, chain_path=path,
                            progress=False)
    assert s2["resumed"] and s2["n_steps"] == 65
    assert sampler.get_chain().shape == (65, 8, 2)
    assert s2["chain_file"] == "chain.h5"
    assert any("autocorrelation" in w for w in s2["warnings"])  # 65 steps is far too short


def test_fit_posterior_summary_matches_least_squares(tmp_path):
    from fitting._api import fit_image, sample_posterior
    from fitting._observation import NoiseModel

    from ._synthetic import BUDGET, fit_model, noisy_sky, scene

    res = fit_image(noisy_sky("fisheye", 21), scene("fisheye"), model=fit_model(), max_pixels=BUDGET,
                    noise=NoiseModel(rel=0.02, floor_fraction=1e-6))
    post = sample_posterior(res, n_walkers=8, n_steps=150, chain_path=tmp_path / "c.h5", progress=False)
    v = post["parameters"]["v"]
    assert v["median"] == pytest.approx(res.diagnostics.values["v"], abs=3 * res.diagnostics.std["v"])
    assert 0.3 < (v["q84"] - v["q16"]) / (2 * res.diagnostics.std["v"]) < 3.0
    assert res.to_dict()["posterior"]["chain_file"] == "c.h5"
