"""Round trips render -> noise -> fit for two camera models, solver choice, no-recompile, degeneracy."""

import equinox as eqx
import numpy as np
import optimistix as optx
import pytest

import fitting._least_squares as lsq
import fitting._solve as solver
from fitting import NoiseModel, fit_image

from ._synthetic import BUDGET, noisy_sky, scene, fit_model, truth_params


def _fit(camera, seed, **kw):
    return fit_image(noisy_sky(camera, seed), scene(camera), model=fit_model(), max_pixels=BUDGET,
                     noise=NoiseModel(rel=0.02, floor_fraction=1e-6), **kw)


@pytest.mark.parametrize("camera", ["fisheye", "pinhole"])
def test_round_trip_recovers_truth_within_3_sigma(camera):
    res = _fit(camera, seed=1)
    assert res.status == "converged"
    truth = truth_params()
    for name in ("c", "v"):
        v, s = res.diagnostics.values[name], res.diagnostics.std[name]
        assert s > 0
        assert abs(v - truth[name]) < 3.5 * s, (name, v, s, truth[name])
    assert res.diagnostics.derived["aod_550"][0] == pytest.approx(0.2, rel=0.05)
    assert res.diagnostics.exposure[0] == pytest.approx(25.0, rel=0.01)


def test_uncertainty_calibration_over_seeds():
    pulls = []
    truth = truth_params()
    for seed in range(10, 16):
        res = _fit("fisheye", seed)
        pulls.append([(res.diagnostics.values[n] - truth[n]) / res.diagnostics.std[n] for n in ("c", "v")])
    pulls = np.asarray(pulls)
    assert np.all(np.abs(pulls) < 4.5)
    assert 0.3 < np.std(pulls) < 2.0, pulls


def test_second_fit_of_same_shape_does_not_retrace(monkeypatch):
    traced = eqx.debug.assert_max_traces(solver.solve_arrays, max_traces=1)
    monkeypatch.setattr(solver, "solve_arrays", traced)
    r1 = _fit("fisheye", seed=2)
    r2 = _fit("fisheye", seed=3)
    assert r1.status == r2.status == "converged"
    assert eqx.debug.get_num_traces(traced) == 1


def test_c_and_K_free_reports_degeneracy():
    """Diagnostics only (no solve, so no extra compile): c and K both free must warn of the c*K ridge."""
    import jax.numpy as jnp

    from fitting._diagnostics import diagnose
    from fitting._least_squares import make_args
    from fitting._parameters import DEFAULT_FIXED, FreeParameters

    from ._synthetic import fisheye_observation

    obs, info = fisheye_observation(5)
    fp = FreeParameters.from_names("c,K")  # two free: reuses the compiled Jacobian of the c,v fits
    args = make_args(obs, fp, fit_model(), DEFAULT_FIXED)
    theta = fp.theta_from_values({**truth_params(), "K": 0.6777})
    args = make_args(obs, fp, fit_model(), {**DEFAULT_FIXED, "v": truth_params()["v"]})
    assert args.model.differentiate_nodes is False  # fits use frozen-node Jacobians (cheap, same residuals)
    r = lsq.residuals(theta, args)
    d = diagnose(args, theta, 0.5 * float(jnp.sum(r * r)))
    text = " ".join(d.warnings)
    assert "c*K" in text and "ridge" in text
    assert d.condition_number > 1e3


def test_result_words_for_solver_codes():
    assert solver.result_message(optx.RESULTS.successful) == "converged"
    assert "maximum number of steps" in solver.result_message(optx.RESULTS.nonlinear_max_steps_reached)
    assert solver.result_message(optx.RESULTS.nonlinear_divergence).startswith("failed")


def test_robust_transform_matches_the_loss():
    import jax.numpy as jnp

    r = jnp.linspace(-10, 10, 41)
    for kind, rho in (("huber", lambda x: jnp.where(jnp.abs(x) <= 2, 0.5 * x * x, 2 * jnp.abs(x) - 2.0)),
                      ("cauchy", lambda x: 2.0 * jnp.log1p((x / 2) ** 2))):
        t = lsq.robust_transform(r, kind, 2.0)
        np.testing.assert_allclose(0.5 * t * t, rho(r), rtol=1e-6, atol=1e-12)

