"""emcee sampling: a known Gaussian posterior, HDF5 resume, the ArviZ NetCDF export, seeding, a fit's posterior
summary, and chains that survive interruption (snapshots readable mid-run, every completed step saved)."""

import json
import subprocess
import sys
import textwrap

import emcee
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fitting import InputError
from fitting._posterior import SamplingInterrupted, chain_shape, ensemble_size, run_emcee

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
    from fitting import NoiseModel, fit_image, sample_posterior

    from ._synthetic import BUDGET, fit_model, noisy_sky, scene

    res = fit_image(noisy_sky("fisheye", 21), scene("fisheye"), model=fit_model(), max_pixels=BUDGET,
                    noise=NoiseModel(rel=0.02, floor_fraction=1e-6))
    sampled = sample_posterior(res, n_walkers=8, n_steps=150, chain_path=tmp_path / "c.h5", progress=False)
    post = sampled.posterior.summary
    v = post["parameters"]["v"]
    assert v["median"] == pytest.approx(res.diagnostics.values["v"], abs=3 * res.diagnostics.std["v"])
    assert 0.3 < (v["q84"] - v["q16"]) / (2 * res.diagnostics.std["v"]) < 3.0
    assert sampled.to_dict()["posterior"]["chain_file"] == "c.h5"
    assert post["netcdf_file"] == "c_posterior.nc"
    _, data = _read_posterior(tmp_path / "c_posterior.nc")
    names = list(sampled.fit_args.free.names)
    assert list(data["posterior"].data_vars) == names
    # the NetCDF holds the physical values the summary (and result.posterior.samples) describe
    flat = np.stack([data["posterior"][n].transpose("draw", "chain").values.ravel() for n in names], axis=1)
    np.testing.assert_allclose(np.sort(flat, axis=0), np.sort(sampled.posterior.samples, axis=0), rtol=1e-12)


def _read_posterior(path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz as az
    return az, az.from_netcdf(str(path))


def test_arviz_netcdf_beside_chain_reads_back_and_summarizes(tmp_path):
    chain = tmp_path / "chain.h5"
    summary, sampler = run_emcee(gaussian_log_prob, MEAN, n_walkers=8, n_steps=120, ball_scale=0.1,
                                 chain_path=chain, seed=3, progress=False, names=["a", "b"], discard=20)
    assert summary["netcdf_file"] == "posterior.nc"
    az, data = _read_posterior(tmp_path / "posterior.nc")
    post = data["posterior"]
    assert set(post.data_vars) == {"a", "b"}
    assert dict(post.sizes) == {"chain": 8, "draw": 100}
    assert int(post["draw"][0]) == 20 and post.attrs["burn_in"] == 20
    flat = sampler.get_chain(discard=20, flat=True)                      # (draw * walker, n)
    for i, n in enumerate(["a", "b"]):
        np.testing.assert_allclose(np.sort(post[n].values.ravel()), np.sort(flat[:, i]), rtol=0, atol=0)
    table = az.summary(data)
    assert list(table.index) == ["a", "b"]
    for i, n in enumerate(["a", "b"]):
        assert table.loc[n, "mean"] == pytest.approx(flat[:, i].mean(), abs=2e-3)   # the table rounds
        assert table.loc[n, "sd"] == pytest.approx(flat[:, i].std(), rel=0.02, abs=2e-3)
        assert table.loc[n, "mean"] == pytest.approx(summary["parameters"][n]["mean"], abs=2e-3)
    rhat = az.rhat(data)
    ess = az.ess(data)
    for n in ["a", "b"]:
        assert np.isfinite(float(rhat[n])) and float(rhat[n]) > 0.9
        assert np.isfinite(float(ess[n])) and float(ess[n]) > 1


def test_netcdf_holds_transformed_values_and_can_be_moved_or_skipped(tmp_path):
    def to_values(thetas):
        return np.exp(np.asarray(thetas))

    nc = tmp_path / "sub" / "post.nc"
    summary, sampler = run_emcee(gaussian_log_prob, MEAN, n_walkers=6, n_steps=40, ball_scale=0.1,
                                 chain_path=tmp_path / "c.h5", seed=1, progress=False, names=["a", "b"],
                                 transform=to_values, netcdf_path=nc)
    assert summary["netcdf_file"] == "post.nc" and not (tmp_path / "c_posterior.nc").exists()
    _, data = _read_posterior(nc)
    post = data["posterior"]
    assert post.attrs["parameter_space"] == "physical values" and post.attrs["burn_in"] == summary["discard"] == 10
    raw = sampler.get_chain(discard=10)                                   # (draw, walker, n)
    np.testing.assert_allclose(post["b"].transpose("draw", "chain").values, np.exp(raw[:, :, 1]))
    assert post["a"].values.mean() == pytest.approx(summary["parameters"]["a"]["mean"], rel=1e-12)
    s2, _ = run_emcee(gaussian_log_prob, MEAN, n_walkers=6, n_steps=10, ball_scale=0.1, chain_path=tmp_path / "d.h5",
                      progress=False, netcdf_path=False)
    assert s2["netcdf_file"] is None and not (tmp_path / "d_posterior.nc").exists()
    s3, _ = run_emcee(gaussian_log_prob, MEAN, n_walkers=6, n_steps=10, ball_scale=0.1, progress=False)
    assert s3["netcdf_file"] is None                                     # in memory: nothing written


def test_seed_makes_moves_reproducible():
    a = run_emcee(gaussian_log_prob, MEAN, n_walkers=6, n_steps=30, ball_scale=0.1, seed=5, progress=False)[1]
    b = run_emcee(gaussian_log_prob, MEAN, n_walkers=6, n_steps=30, ball_scale=0.1, seed=5, progress=False)[1]
    c = run_emcee(gaussian_log_prob, MEAN, n_walkers=6, n_steps=30, ball_scale=0.1, seed=6, progress=False)[1]
    np.testing.assert_array_equal(a.get_chain(), b.get_chain())
    assert not np.array_equal(a.get_chain(), c.get_chain())


def _interrupting(after_steps: int):
    """The Gaussian log-prob, raising KeyboardInterrupt in the middle of step ``after_steps + 1``
    (emcee's stretch move evaluates two halves of the ensemble per step, after one initial call)."""
    calls = [0]

    def f(thetas):
        calls[0] += 1
        if calls[0] == 1 + 2 * after_steps + 1:
            raise KeyboardInterrupt
        return gaussian_log_prob(thetas)

    return f


def test_interrupt_saves_every_step_and_resume_gives_the_uninterrupted_chain(tmp_path):
    path = tmp_path / "chain.h5"
    kw = dict(n_walkers=8, ball_scale=0.1, seed=11, progress=False, netcdf_path=False)
    with pytest.raises(SamplingInterrupted) as info:     # the default snapshot period (10 s) is never reached
        run_emcee(_interrupting(17), MEAN, n_steps=40, chain_path=path, **kw)
    e = info.value
    assert isinstance(e, KeyboardInterrupt) and (e.n_saved, e.n_done, e.n_requested) == (17, 17, 40)
    assert "17 of 40 steps" in str(e) and str(path) in str(e)
    assert chain_shape(path) == (8, 2, 17)
    assert emcee.backends.HDFBackend(str(path), name="mcmc", read_only=True).get_chain().shape == (17, 8, 2)
    summary, resumed = run_emcee(gaussian_log_prob, MEAN, n_steps=23, chain_path=path, **kw)
    assert summary["resumed"] and summary["n_steps"] == 40
    whole = run_emcee(gaussian_log_prob, MEAN, n_steps=40, **kw)[1]
    np.testing.assert_array_equal(resumed.get_chain(), whole.get_chain())     # same random state at the cut
    np.testing.assert_array_equal(resumed.acceptance_fraction, whole.acceptance_fraction)
    on_disk = emcee.backends.HDFBackend(str(path), name="mcmc", read_only=True)
    np.testing.assert_array_equal(on_disk.get_chain(), whole.get_chain())
    # emcee's own HDFBackend can still continue the file in place
    sampler = emcee.EnsembleSampler(8, 2, gaussian_log_prob, vectorize=True,
                                    backend=emcee.backends.HDFBackend(str(path), name="mcmc"))
    sampler.run_mcmc(None, 3, progress=False)
    assert chain_shape(path) == (8, 2, 43)


def test_mismatched_or_unreadable_chain_is_a_one_line_input_error(tmp_path):
    path = tmp_path / "chain.h5"
    run_emcee(gaussian_log_prob, MEAN, n_walkers=8, n_steps=5, ball_scale=0.1, chain_path=path, progress=False,
              netcdf_path=False)
    with pytest.raises(InputError, match=r"holds 8 walkers x 2 parameters, not 12 x 2; fix: "):
        run_emcee(gaussian_log_prob, MEAN, n_walkers=12, n_steps=5, chain_path=path, progress=False)
    assert ensemble_size(3, 2) == 6 and ensemble_size(7, 2) == 8
    s, _ = run_emcee(gaussian_log_prob, MEAN, n_walkers=12, n_steps=5, ball_scale=0.1, chain_path=path,
                     progress=False, resume=False, netcdf_path=False)    # a new chain replaces the old one
    assert not s["resumed"] and chain_shape(path) == (12, 2, 5)
    path.write_bytes(b"not hdf5")
    with pytest.raises(InputError, match="not a readable emcee chain"):
        run_emcee(gaussian_log_prob, MEAN, n_walkers=8, n_steps=5, chain_path=path, progress=False)
    with pytest.raises(ValueError, match="must be >= 1"):
        run_emcee(gaussian_log_prob, MEAN, n_steps=0, progress=False)


READER = textwrap.dedent("""
    import json, sys, time
    import emcee, h5py
    path, final = sys.argv[1], int(sys.argv[2])
    print("ready", flush=True)
    seen, t0 = [], time.monotonic()
    while time.monotonic() - t0 < 60:
        try:
            with h5py.File(path, "r") as f:          # a plotting script's read, held open a while
                g = f["mcmc"]
                it = int(g.attrs["iteration"])
                assert g["chain"].shape[0] == it and g["log_prob"].shape[0] == it
                time.sleep(0.02)
        except FileNotFoundError:
            continue
        if it:
            assert emcee.backends.HDFBackend(path, name="mcmc", read_only=True).get_chain().shape[0] >= it
        seen.append(it)
        if it >= final:
            break
    print(json.dumps(seen))
""")


def test_chain_file_reads_while_the_sampler_writes_it(tmp_path):
    import time

    path = tmp_path / "chain.h5"
    reader = subprocess.Popen([sys.executable, "-c", READER, str(path), "40"], stdout=subprocess.PIPE, text=True)
    try:
        assert reader.stdout.readline().strip() == "ready"

        def slow(thetas):
            time.sleep(0.01)
            return gaussian_log_prob(thetas)

        summary, _ = run_emcee(slow, MEAN, n_walkers=8, n_steps=40, ball_scale=0.1, chain_path=path,
                               progress=False, netcdf_path=False, snapshot_seconds=0)
        out, _ = reader.communicate(timeout=60)
    finally:
        reader.kill()
    assert reader.returncode == 0
    seen = json.loads(out)
    assert summary["n_steps"] == 40 and seen[-1] == 40
    assert len({s for s in seen if 0 < s < 40}) >= 2, seen      # it did read mid-run, more than once (a loaded machine reads less often)
