"""The solver's first-order expansion of the multiple-scattered part (``fitting._solve``).

With multiple scattering on, ``solve`` iterates on problems whose multiple-scattered part is its
expansion about the last estimates (``MSLinearization``). At the expansion point the values and
the Jacobian must be the whole model's, and the optimum it returns must be the whole model's.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import atmos_jax as aj
import fitting._least_squares as lsq
import fitting._solve as solver
from fitting._fit import fit_observation
from fitting._observation import spectra_observation
from fitting._parameters import DEFAULT_FIXED, DEFAULT_START, FreeParameters

WAVELENGTHS = (440.0, 550.0, 675.0, 870.0)
MODEL = aj.Model(spectral="spectrum", wavelengths_nm=WAVELENGTHS, nodes=4, geometry="plane-parallel",
                 multiple_scattering="sos:2,4,2,4")


def _observation(aod550=0.3, v=3.4, g=0.7, seed=3):
    zen, az = np.meshgrid(np.radians([10.0, 35.0, 60.0, 75.0]), np.radians([0.0, 60.0, 120.0, 180.0, 240.0]))
    views = np.stack([np.sin(zen) * np.cos(az), np.sin(zen) * np.sin(az), np.cos(zen)], -1).reshape(-1, 3)
    sun = np.asarray(aj.sun_direction(50.0, 90.0))
    c = aod550 / float(aj.aerosol_optical_depth(aj.Params(c=1.0, v=v), 550e-9))
    truth = aj.Params(c=c, v=v, g=g)
    rad = np.asarray(eqx.filter_jit(aj.sky_radiance)(jnp.asarray(views), jnp.asarray(sun), truth, MODEL))  # (P, B)
    rng = np.random.default_rng(seed)
    noisy = rad * (1.0 + 0.01 * rng.standard_normal(rad.shape))
    n = views.shape[0]
    wl = np.tile(WAVELENGTHS, n)
    obs, info = spectra_observation(wl, np.repeat(views, len(WAVELENGTHS), 0), np.broadcast_to(sun, (wl.size, 3)),
                                    noisy.reshape(-1), sigma=0.01 * rad.reshape(-1))
    return obs, info, {"c": c, "v": v, "g": g}


_residuals = eqx.filter_jit(lsq.residuals)


@pytest.fixture(scope="module")
def problem():
    obs, info, truth = _observation()
    free = FreeParameters.from_names(("c", "v", "g"))
    args = lsq.make_args(obs, free, MODEL, dict(DEFAULT_FIXED))
    theta0 = free.theta_from_values(dict(DEFAULT_START, g=0.76))
    return obs, info, truth, args, jnp.asarray(theta0)


def test_expansion_is_exact_at_its_point(problem):
    _, _, _, args, theta0 = problem
    theta = theta0 + jnp.asarray([0.3, -0.2, 0.1])
    lin, cost, _ = solver.ms_linearization(theta, args)
    expanded = args.with_ms_linear(lin)
    value_and_jacobian = eqx.filter_jit(lambda t, a: (lsq.predicted_radiance(t, a),
                                                       jax.jacfwd(lsq.predicted_radiance)(t, a)))
    whole, j_whole = value_and_jacobian(theta, args)
    value_exp, j_exp = value_and_jacobian(theta, expanded)
    np.testing.assert_allclose(value_exp, whole, rtol=1e-12)
    np.testing.assert_allclose(j_exp, j_whole, rtol=1e-9, atol=1e-12 * float(jnp.abs(j_whole).max()))
    r = _residuals(theta, args)
    assert cost == pytest.approx(0.5 * float(jnp.sum(r * r)), rel=1e-12)
    # away from the point it is an approximation (the multiple-scattered part is not linear in theta)
    far = theta + 0.5
    assert not np.allclose(value_and_jacobian(far, expanded)[0], value_and_jacobian(far, args)[0], rtol=1e-9)


def test_solve_reaches_the_whole_models_optimum(problem):
    _, _, _, args, theta0 = problem
    sol = solver.solve(args, np.asarray(theta0))
    assert sol.success, sol.status
    ref = eqx.filter_jit(lambda t, a: optx.least_squares(lsq.residuals, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10),
                                                         t, args=a, max_steps=200, throw=False))(theta0, args)
    r = _residuals(ref.value, args)
    assert sol.cost == pytest.approx(0.5 * float(jnp.sum(r * r)), rel=1e-6)
    np.testing.assert_allclose(sol.theta, np.asarray(ref.value), rtol=1e-5, atol=1e-6)
    # the returned args carry the expansion at the returned estimates
    np.testing.assert_array_equal(np.asarray(sol.fit_args.ms_linear.theta), sol.theta)


@pytest.fixture(scope="module")
def fitted(problem):
    obs, info, _, _, _ = problem
    return fit_observation(obs, info, free=("c", "v", "g"), model=MODEL, start={"g": 0.76})


def test_fit_recovers_truth(problem, fitted):
    _, _, truth, _, _ = problem
    res = fitted
    assert res.status == "converged"
    for name in ("c", "v", "g"):
        v, s = res.diagnostics.values[name], res.diagnostics.std[name]
        assert abs(v - truth[name]) < 4.0 * s, (name, v, s, truth[name])
    assert res.fit_args.ms_linear is not None


def test_mie_phase_fits_without_g(problem):
    obs, info, _, _, _ = problem
    model = aj.Model(spectral="spectrum", wavelengths_nm=WAVELENGTHS, nodes=4, geometry="plane-parallel",
                     aerosol_phase="mie")
    res = fit_observation(obs, info, free=("c", "v", "g"), model=model)
    assert res.free == ("c", "v")  # the Mie phase function follows from v: g is not a parameter of it
    assert any("aerosol_phase='mie'" in n for n in res.notes)


def test_posterior_walks_the_expansion_and_the_whole_model_confirms_it(fitted):
    """sample_posterior of a multiple-scattering fit: the walkers use the fit's expansion; the check on
    posterior draws passes there, and fails (with a warning) where the expansion is pushed far off its point."""
    from fitting import sample_posterior
    from fitting._sampling import EXPANSION_CHECK_SAMPLES, expansion_check

    res = fitted
    sampled = sample_posterior(res, n_walkers=8, n_steps=200, progress=False, seed=1)
    post = sampled.posterior.summary
    check = post["multiple_scattering_expansion"]
    assert check["ok"] and check["ess_fraction"] >= 0.9 and check["n_samples"] == EXPANSION_CHECK_SAMPLES, check
    assert not any("expansion" in w for w in post["warnings"])
    for name in ("v", "g"):
        q = post["parameters"][name]
        s = res.diagnostics.std[name]
        assert q["median"] == pytest.approx(res.diagnostics.values[name], abs=3 * s)
        assert 0.3 < (q["q84"] - q["q16"]) / (2 * s) < 3.0, (name, q, s)

    class Draws:  # theta draws far outside the posterior (0.3 in each solver coordinate)
        def get_chain(self, discard=0, flat=False):
            return np.asarray(res.theta) + 0.3 * np.random.default_rng(0).standard_normal((40, len(res.theta)))

    far = expansion_check(Draws(), 0, res.fit_args, res.fit_args.with_ms_linear(None), 1.0)
    assert not far["ok"] and far["ess_fraction"] < 0.9 and "approximate" in far["message"], far
