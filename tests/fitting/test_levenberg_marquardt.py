"""fitting._levenberg_marquardt: optimistix's LM plus a stop at the Jacobian's resolution."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from fitting._levenberg_marquardt import STALL_CHI2, LevenbergMarquardt


def _rosenbrock(y, args):
    return jnp.stack([10.0 * (y[1] - y[0] ** 2), 1.0 - y[0]])


def test_without_the_extra_stop_it_takes_optimistix_steps_exactly():
    """stall_chi2=0: the same damped steps (to rounding), trust region and Cauchy test as optimistix's LM, step
    for step (on Rosenbrock the iterates agree to the last bit)."""
    y0 = jnp.asarray([-1.2, 1.0])
    ref = optx.least_squares(_rosenbrock, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), y0, throw=False)
    ours = optx.least_squares(_rosenbrock, LevenbergMarquardt(rtol=1e-10, atol=1e-10, stall_chi2=0.0), y0, throw=False)
    assert ours.result == optx.RESULTS.successful
    assert int(ours.stats["num_steps"]) == int(ref.stats["num_steps"]) > 5
    np.testing.assert_allclose(np.asarray(ours.value), [1.0, 1.0], atol=1e-8)
    np.testing.assert_array_equal(np.asarray(ours.value), np.asarray(ref.value))


def test_far_from_the_optimum_the_extra_stop_never_fires():
    """Along Rosenbrock's curved valley (rejections, large decrements) the solve goes on; it ends once the
    Gauss-Newton step from the last accepted point would gain < STALL_CHI2, no later than optimistix's."""
    y0 = jnp.asarray([-1.2, 1.0])
    ref = optx.least_squares(_rosenbrock, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), y0, throw=False)
    ours = optx.least_squares(_rosenbrock, LevenbergMarquardt(rtol=1e-10, atol=1e-10), y0, throw=False)
    assert ours.result == optx.RESULTS.successful
    assert 5 < int(ours.stats["num_steps"]) <= int(ref.stats["num_steps"])
    r = _rosenbrock(ours.value, None)
    assert float(r @ r) < STALL_CHI2  # the optimum's chi^2 is 0: the decrement bounds what is left
    np.testing.assert_allclose(np.asarray(ours.value), [1.0, 1.0], atol=1e-3)


def test_an_accepted_step_at_the_optimum_ends_the_solve():
    """Started near the optimum of a whitened linear problem: one accepted step reaches it; the Cauchy test
    would need more, the decrement there (0 to rounding) ends the solve."""
    rng = np.random.default_rng(5)
    a = jnp.asarray(rng.standard_normal((40, 3)))
    b = jnp.asarray(rng.standard_normal(40))
    fn = lambda y, args: a @ y - b  # noqa: E731
    y_best = jnp.linalg.lstsq(a, b)[0]
    y0 = y_best + 0.1
    ref = optx.least_squares(fn, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), y0, throw=False)
    ours = optx.least_squares(fn, LevenbergMarquardt(rtol=1e-10, atol=1e-10), y0, throw=False)
    assert ours.result == optx.RESULTS.successful
    assert int(ours.stats["num_steps"]) < int(ref.stats["num_steps"])
    d = a @ (ours.value - y_best)
    assert float(d @ d) < STALL_CHI2


def _inexact_jacobian_problem(eps):
    rng = np.random.default_rng(3)
    a = jnp.asarray(rng.standard_normal((50, 3)))
    e = jnp.asarray(rng.standard_normal((50, 3)))
    b = a @ jnp.asarray([0.5, -1.0, 2.0]) + jnp.asarray(rng.standard_normal(50))

    @jax.custom_jvp
    def resid(y):
        return a @ y - b

    @resid.defjvp
    def _jvp(primals, tangents):  # a Jacobian off by eps, as frozen quadrature nodes make it
        (y,), (dy,) = primals, tangents
        return resid(y), (a + eps * e) @ dy

    y_best = jnp.linalg.lstsq(a, b)[0]
    return (lambda y, args: resid(y)), y_best, a


def test_an_inexact_jacobian_stops_at_once_where_optimistix_spirals():
    """From the optimum, the inexact Jacobian proposes a step that raises the loss: optimistix rejects and
    shrinks for many steps, ours stops after the first rejection at the same point."""
    fn, y_best, a = _inexact_jacobian_problem(1e-4)
    ref = optx.least_squares(fn, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), y_best, throw=False)
    ours = optx.least_squares(fn, LevenbergMarquardt(rtol=1e-10, atol=1e-10), y_best, throw=False)
    assert ours.result == optx.RESULTS.successful
    assert int(ours.stats["num_steps"]) <= 4 < int(ref.stats["num_steps"])
    # both end at the true optimum to far below a standard error (chi^2 within STALL_CHI2)
    for sol in (ours, ref):
        d = a @ (sol.value - y_best)
        assert float(d @ d) < STALL_CHI2


def test_the_fit_of_a_photo_ends_at_optimistix_optimum_in_no_more_steps():
    """A photo fit (frozen-node Jacobian): the same estimates as optimistix's LM, in no more steps."""
    from fitting._least_squares import make_args, residuals
    from fitting._parameters import DEFAULT_FIXED, FreeParameters

    from ._synthetic import fisheye_observation, fit_model, truth_params

    obs, _ = fisheye_observation(5)
    fp = FreeParameters.from_names("c,v")
    args = make_args(obs, fp, fit_model(), DEFAULT_FIXED)
    th0 = jnp.asarray(fp.theta_from_values({"c": 0.5 * truth_params()["c"], "v": 3.0}))
    ref = optx.least_squares(residuals, optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8), th0, args=args, throw=False)
    ours = optx.least_squares(residuals, LevenbergMarquardt(rtol=1e-8, atol=1e-8), th0, args=args, throw=False)
    assert ours.result == optx.RESULTS.successful
    assert int(ours.stats["num_steps"]) <= int(ref.stats["num_steps"])
    np.testing.assert_allclose(np.asarray(ours.value), np.asarray(ref.value), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(fp.values(ours.value, DEFAULT_FIXED)["v"], truth_params()["v"], atol=0.1)
