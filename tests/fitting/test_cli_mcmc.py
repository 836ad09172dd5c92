"""atmos-fit --mcmc chains that survive interruption: bad settings refused up front, an existing chain never
deleted by --force, --resume / --restart-chain, Ctrl-C saving every completed step with the resume command, and
chain.h5 readable while it is written. A tiny relative-units spectrum (2 free parameters, 8 walkers)."""

import json
import shlex
import threading
import time

import emcee
import h5py
import numpy as np
import pytest

import fitting
import fitting._posterior
import fitting._sampling
from fitting.cli import spectrum

WL = (440.0, 675.0)
FAST = ["--model", "fast", "--multiple-scattering", "none"]


@pytest.fixture(autouse=True)
def _no_persistent_cache(monkeypatch):
    monkeypatch.setenv("ATMOS_JAX_CACHE", "none")


# atmos_jax.sky_radiance (model "fast", spectral, single scattering) for AOD(550) 0.2, v 3.2, sun at zenith 45 /
# azimuth 180, x 7, with 3 % Gaussian noise (seed 3): (view zenith, azimuth) pairs, then the 440 and 675 nm radiance
# of each, precomputed so that the tests compile only the fit
DIRECTIONS = [(z, a) for a in (150.0, 210.0, 300.0, 60.0) for z in (20.0, 45.0, 70.0)]
RADIANCE = [0.397501, 0.252298, 0.802836, 0.646746, 0.49537, 0.419964, 0.351869, 0.271346, 0.77231, 0.723544,
            0.505591, 0.418226, 0.128278, 0.0652451, 0.104531, 0.0497976, 0.122475, 0.0627673, 0.133087, 0.0661804,
            0.108026, 0.0527251, 0.122704, 0.0622616]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """sky.csv (12 directions x 2 wavelengths) and scene.json (relative units: free c, v)."""
    d = tmp_path_factory.mktemp("spectra")
    rows = [f"{w},{z},{a},{RADIANCE[2 * i + j]}" for i, (z, a) in enumerate(DIRECTIONS) for j, w in enumerate(WL)]
    (d / "sky.csv").write_text("wavelength_nm,view_zenith_deg,view_azimuth_deg,radiance\n" + "\n".join(rows) + "\n")
    (d / "scene.json").write_text(json.dumps({"sun": {"zenith_deg": 45.0, "azimuth_deg": 180.0},
                                              "radiance_units": "relative"}))
    return d


def _args(inputs, out, *extra, steps=20, walkers=8):
    return [str(inputs / "sky.csv"), "--scene", str(inputs / "scene.json"), "--out", str(out), *FAST,
            "--mcmc", "--walkers", str(walkers), "--steps", str(steps), *extra]


def _chain(path):
    return emcee.backends.HDFBackend(str(path), name="mcmc", read_only=True).get_chain()


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("atmos-fit: error:") and "; fix: " in err, err
    return err


def test_bad_mcmc_settings_exit_2_before_any_fit(inputs, tmp_path, capsys, monkeypatch):
    def no_fit(*a, **k):
        raise AssertionError("the fit ran")

    monkeypatch.setattr(fitting, "fit_spectra", no_fit)
    out = tmp_path / "never"
    base = [str(inputs / "sky.csv"), "--scene", str(inputs / "scene.json"), "--out", str(out), *FAST]
    for extra, words in ((["--mcmc", "--walkers", "0"], "--walkers 0 is below 1"),
                         (["--mcmc", "--steps", "-5"], "--steps -5 is below 1"),
                         (["--resume"], "--mcmc is not given"), (["--restart-chain"], "--mcmc is not given"),
                         (["--mcmc", "--resume", "--restart-chain"], "not allowed with"),
                         (["--mcmc", "--resume"], "chain.h5 does not exist")):
        assert spectrum.main(base + extra) == 2, extra
        assert words in _one_error_line(capsys)
        assert not out.exists()
    out.mkdir()
    (out / "chain.h5").write_bytes(b"not hdf5")
    assert spectrum.main(base + ["--mcmc", "--resume"]) == 2
    assert "chain.h5 is not a readable emcee chain" in _one_error_line(capsys)
    assert [p.name for p in out.iterdir()] == ["chain.h5"] and (out / "chain.h5").read_bytes() == b"not hdf5"


@pytest.mark.parametrize("command", ["image", "spectrum", "aeronet"])
def test_every_fitting_command_has_the_chain_options(command):
    import importlib

    parser = importlib.import_module(f"fitting.cli.{command}").build_parser()
    extra = ["--scene", "s.json"] if command == "spectrum" else []
    a = parser.parse_args(["x", *extra, "--out", "o", "--mcmc", "--resume", "--steps", "5"])
    assert a.resume and not a.restart_chain and a.steps == 5 and a.walkers is None
    assert parser.parse_args(["x", *extra, "--out", "o", "--restart-chain"]).restart_chain


def test_resume_adds_steps_restart_starts_over_and_force_never_deletes(inputs, tmp_path, capsys):
    out = tmp_path / "fit"
    assert spectrum.main(_args(inputs, out)) == 0
    first = _chain(out / "chain.h5")
    assert first.shape == (20, 8, 2)
    capsys.readouterr()
    for extra in ([], ["--force"]):             # an existing chain: refused up front, naming both fixes, kept
        assert spectrum.main(_args(inputs, out, *extra)) == 2
        err = _one_error_line(capsys)
        assert "already holds an MCMC chain (20 steps, 8 walkers x 2 parameters)" in err
        assert "--resume" in err and "--restart-chain" in err
    assert spectrum.main(_args(inputs, out, "--resume", walkers=12)) == 2
    assert "holds 8 walkers x 2 parameters, not 12 x 2" in _one_error_line(capsys)
    np.testing.assert_array_equal(_chain(out / "chain.h5"), first)

    assert spectrum.main(_args(inputs, out, "--resume", steps=15)) == 0     # --steps: steps added
    grown = _chain(out / "chain.h5")
    assert grown.shape == (35, 8, 2)
    np.testing.assert_array_equal(grown[:20], first)
    post = json.loads((out / "result.json").read_text())["posterior"]
    assert post["n_steps"] == 35 and post["resumed"]                       # posterior.nc: the whole chain too
    with h5py.File(out / "posterior.nc", "r") as f:
        assert f["posterior"]["draw"].shape == (35 - post["discard"],)

    assert spectrum.main(_args(inputs, out, "--restart-chain", steps=10)) == 0
    assert _chain(out / "chain.h5").shape == (10, 8, 2)
    assert not json.loads((out / "result.json").read_text())["posterior"]["resumed"]


def _interrupt_after(steps: int, monkeypatch):
    """Ctrl-C inside the log-probability, in the middle of step ``steps + 1`` (one initial call, then two
    half-ensemble calls per step)."""
    real = fitting._sampling.batched_log_probability

    def patched(*a, **k):
        f, calls = real(*a, **k), [0]

        def g(thetas):
            calls[0] += 1
            if calls[0] == 2 * steps + 2:
                raise KeyboardInterrupt
            return f(thetas)

        return g

    monkeypatch.setattr(fitting._sampling, "batched_log_probability", patched)


def test_interrupted_run_saves_every_step_and_resume_finishes_it(inputs, tmp_path, capsys, monkeypatch):
    out = tmp_path / "fit"
    with monkeypatch.context() as m:
        _interrupt_after(7, m)
        assert spectrum.main(_args(inputs, out)) == 130
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if x.startswith("atmos-fit: interrupted")]
    assert len(line) == 1 and "Traceback" not in err, err
    assert f"7 MCMC steps saved in {out / 'chain.h5'} (7 of 20" in line[0]
    assert _chain(out / "chain.h5").shape == (7, 8, 2)
    assert not (out / "result.json").exists()
    command = shlex.split(line[0].split("to finish: ")[1])
    assert command[:2] == ["atmos-fit", "spectrum"] and command[-3:] == ["--steps", "13", "--resume"]
    assert spectrum.main(command[2:]) == 0
    resumed = _chain(out / "chain.h5")
    assert resumed.shape == (20, 8, 2) and (out / "posterior.nc").exists() and (out / "traces.png").exists()
    # the same chain as one uninterrupted run: nothing lost, nothing repeated
    assert spectrum.main(_args(inputs, tmp_path / "whole")) == 0
    np.testing.assert_array_equal(resumed, _chain(tmp_path / "whole" / "chain.h5"))


def test_chain_h5_reads_while_the_cli_samples(inputs, tmp_path, monkeypatch):
    """A plotting script's h5py read-only open (and emcee's read-only backend) mid-run: the run completes."""
    out = tmp_path / "fit"
    real = fitting._sampling.batched_log_probability

    def slow(*a, **k):
        f = real(*a, **k)

        def g(thetas):
            time.sleep(0.03)
            return f(thetas)

        return g

    monkeypatch.setattr(fitting._sampling, "batched_log_probability", slow)
    monkeypatch.setattr(fitting._posterior, "SNAPSHOT_SECONDS", 0.0)       # a snapshot after every step
    rc = []
    run = threading.Thread(target=lambda: rc.append(spectrum.main(_args(inputs, out))))
    run.start()
    seen, t0 = [], time.monotonic()
    while run.is_alive() and time.monotonic() - t0 < 300:
        path = out / "chain.h5"
        if not path.exists():
            time.sleep(0.01)
            continue
        with h5py.File(path, "r") as f:
            it = int(f["mcmc"].attrs["iteration"])
            assert f["mcmc"]["chain"].shape == (it, 8, 2)
            time.sleep(0.02)                       # held open across the writer's next snapshot
        if it:
            assert _chain(path).shape[0] >= it
        seen.append(it)
    run.join()
    assert rc == [0]
    assert _chain(out / "chain.h5").shape == (20, 8, 2)
    assert len({s for s in seen if 0 < s < 20}) >= 2, seen
