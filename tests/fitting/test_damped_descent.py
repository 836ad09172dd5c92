"""fitting._damped_descent: optimistix's damped Newton step from one QR of the Jacobian per accepted point."""

import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
import pytest

from fitting._damped_descent import QRDampedNewtonDescent
from fitting._levenberg_marquardt import STALL_CHI2, LevenbergMarquardt


def _info(jac, residual):
    return optx.FunctionInfo.ResidualJac(residual, lx.MatrixLinearOperator(jac))


def _steps(jac, residual, step_sizes):
    """(ours, optimistix's DampedNewtonDescent with QR) for each step size, from the same point."""
    info = _info(jac, residual)
    y = jnp.zeros(jac.shape[1], jac.dtype)
    ours, ref = QRDampedNewtonDescent(), optx.DampedNewtonDescent(linear_solver=lx.QR())
    s_ours = ours.query(y, info, ours.init(y, info))
    s_ref = ref.query(y, info, ref.init(y, info))
    out = []
    for h in step_sizes:
        a, result = ours.step(jnp.asarray(h, jac.dtype), s_ours)
        assert result == optx.RESULTS.successful
        out.append((np.asarray(a), np.asarray(ref.step(jnp.asarray(h, jac.dtype), s_ref)[0])))
    return out, s_ours


@pytest.mark.parametrize("shape", [(200, 3), (5, 4), (2, 3)])
def test_the_damped_step_is_optimistix_s(shape):
    """Tall, nearly square and wide (fewer residuals than n + 1: padded with zero rows) Jacobians; damping from
    negligible to dominant."""
    rng = np.random.default_rng(sum(shape))
    jac = jnp.asarray(rng.standard_normal(shape) * np.array([1.0, 1e3, 1e-2, 7.0][: shape[1]]))
    residual = jnp.asarray(rng.standard_normal(shape[0]))
    steps, _ = _steps(jac, residual, [1e8, 1.0, 1e-3, 1e-12])
    for ours, ref in steps:
        np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_the_decrement_is_the_gauss_newton_gain():
    """|z|^2 = |J delta|^2 with delta the least-squares solution of J delta = -r."""
    rng = np.random.default_rng(2)
    jac = jnp.asarray(rng.standard_normal((300, 4)))
    residual = jnp.asarray(rng.standard_normal(300))
    _, state = _steps(jac, residual, [1.0])
    delta = np.linalg.lstsq(np.asarray(jac), -np.asarray(residual), rcond=None)[0]
    expected = float(np.sum((np.asarray(jac) @ delta) ** 2))
    np.testing.assert_allclose(float(QRDampedNewtonDescent.decrement(state)), expected, rtol=1e-12)


def test_a_singular_jacobian_gives_the_minimum_norm_step():
    """Two equal columns and (almost) no damping: the pseudo-inverse step, finite, not a division by zero."""
    rng = np.random.default_rng(4)
    col = rng.standard_normal((50, 1))
    jac = jnp.asarray(np.hstack([col, col, rng.standard_normal((50, 1))]))
    residual = jnp.asarray(rng.standard_normal(50))
    (ours, _), = _steps(jac, residual, [1e30])[0]
    expected = -np.linalg.pinv(np.asarray(jac)) @ np.asarray(residual)
    assert np.all(np.isfinite(ours))
    np.testing.assert_allclose(ours, expected, rtol=1e-6, atol=1e-9)


def test_a_pytree_of_parameters():
    """Parameters as a dict of arrays: the solve returns that structure, at the least-squares optimum (within the
    stall test's chi^2)."""
    rng = np.random.default_rng(6)
    a = jnp.asarray(rng.standard_normal((60, 3)))
    b = jnp.asarray(rng.standard_normal(60))

    def fn(y, args):
        return {"r": a @ jnp.concatenate([y["p"], y["q"][None]]) - b}

    y0 = {"p": jnp.zeros(2), "q": jnp.asarray(1.0)}
    sol = optx.least_squares(fn, LevenbergMarquardt(rtol=1e-10, atol=1e-10), y0, throw=False)
    assert sol.result == optx.RESULTS.successful
    assert jax.tree_util.tree_structure(sol.value) == jax.tree_util.tree_structure(y0)
    best = np.linalg.lstsq(np.asarray(a), np.asarray(b), rcond=None)[0]
    d = np.asarray(a) @ (np.concatenate([sol.value["p"], sol.value["q"][None]]) - best)
    assert float(d @ d) < STALL_CHI2


def test_float32_parameters_under_x64():
    """float32 parameters and residuals while x64 is on (the trust region's step size is then float64): the
    steps stay float32 and the solve reaches the optimum."""
    rng = np.random.default_rng(7)
    a = jnp.asarray(rng.standard_normal((80, 3)), jnp.float32)
    b = jnp.asarray(rng.standard_normal(80), jnp.float32)
    y0 = jnp.zeros(3, jnp.float32)
    sol = optx.least_squares(lambda y, args: a @ y - b, LevenbergMarquardt(rtol=1e-5, atol=1e-5), y0, throw=False)
    assert sol.result == optx.RESULTS.successful
    assert sol.value.dtype == jnp.float32
    best = np.linalg.lstsq(np.asarray(a, np.float64), np.asarray(b, np.float64), rcond=None)[0]
    np.testing.assert_allclose(np.asarray(sol.value), best, rtol=1e-4, atol=1e-5)


def test_pytrees_of_several_leaves_take_optimistix_s_steps():
    """Parameters and residuals each a pytree of several leaves of different sizes: the flattened Jacobian and
    residual line up (the same steps as optimistix's descent, leaf by leaf)."""
    rng = np.random.default_rng(8)
    a = jnp.asarray(rng.standard_normal((30, 4)))
    b = jnp.asarray(rng.standard_normal((30, 4)))

    def fn(y):
        x = jnp.concatenate([y["p"], y["q"].reshape(-1)])
        return {"first": a[:12] @ x - 1.0, "second": jnp.sin(b[12:] @ x)}

    y = {"p": jnp.asarray([0.1, -0.2]), "q": jnp.asarray([[0.3], [0.05]])}
    residual, lin = jax.linearize(fn, y)
    info = optx.FunctionInfo.ResidualJac(residual, lx.FunctionLinearOperator(lin, jax.eval_shape(lambda: y)))
    ours, ref = QRDampedNewtonDescent(), optx.DampedNewtonDescent(linear_solver=lx.QR())
    s_ours, s_ref = ours.query(y, info, ours.init(y, info)), ref.query(y, info, ref.init(y, info))
    for h in (1e6, 0.5):
        step, _ = ours.step(jnp.asarray(h), s_ours)
        expected, _ = ref.step(jnp.asarray(h), s_ref)
        for leaf, leaf_ref in zip(jax.tree_util.tree_leaves(step), jax.tree_util.tree_leaves(expected)):
            assert leaf.shape == leaf_ref.shape
            np.testing.assert_allclose(np.asarray(leaf), np.asarray(leaf_ref), rtol=1e-9, atol=1e-13)
