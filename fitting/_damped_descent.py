"""The Levenberg-Marquardt descent from one QR factorisation per accepted point.

``optimistix.DampedNewtonDescent`` (with ``lineax.QR``) solves the damped least squares

    min |J d + r|^2 + lambda |d|^2

afresh at every step, accepted or rejected: it materialises the stacked (M + n, n) matrix
``[J; sqrt(lambda) I]`` and factorises it, a few passes over the (M, n) Jacobian each time
(M residuals, n parameters; M is 10^4-10^5 for a photo, n a handful). Only ``lambda``
changes between the steps taken from one accepted point, and ``J`` and ``r`` enter the
solution only through the triangular factor ``R`` of ``J = Q R`` and ``z = Q^T r``
(the classical MINPACK arrangement):

    (R^T R + lambda I) d = -R^T z,   d = -V diag(s / (s^2 + lambda)) U^T z,   R = U diag(s) V^T.

:class:`QRDampedNewtonDescent` factorises ``[J | r]`` once when a point is accepted
(``jnp.linalg.qr(..., mode="r")``: one Householder QR, no Q formed), takes the SVD
of the (n, n) ``R`` (tiny) and keeps it with ``U^T z``: each step's damped system is then a
few multiplications. The same step as optimistix's to rounding where ``J`` has full rank; where it has
not (singular values of ``R`` within rounding of zero, numpy's ``lstsq`` rule), the step
has no component along the null directions: the minimum-norm (pseudo-inverse) step at
vanishing damping, instead of a division by a rounding error.
``|z|^2`` is the chi^2 (with whitened residuals) that the undamped Gauss-Newton step
gains in the linear model, the decrement :class:`fitting.LevenbergMarquardt`'s stall
test reads (:meth:`QRDampedNewtonDescent.decrement`).

Example:
    >>> descent = QRDampedNewtonDescent()   # doctest: +SKIP
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float

__all__ = ["QRDampedNewtonDescent", "DampedFactorState"]


class DampedFactorState(eqx.Module):
    """The last accepted point's ``J = Q R`` as the SVD ``R = U diag(s) V^T``: ``singular_values`` s (n,),
    ``right_vectors`` V^T (n, n) and ``projected_residual`` U^T Q^T r (n,); ``y_like``: zeros in the structure of
    the parameters (the steps are returned in it)."""

    singular_values: Float[Array, " n"]
    right_vectors: Float[Array, "n n"]
    projected_residual: Float[Array, " n"]
    y_like: object


def _lm_parameter(step_size):
    """optimistix's damping of a step size: ``1 / step_size``, the largest float for a step size under eps
    (a step of nearly zero length)."""
    positive = step_size > jnp.finfo(step_size.dtype).eps
    return jnp.where(positive, 1 / jnp.where(positive, step_size, 1), jnp.finfo(step_size.dtype).max)


class QRDampedNewtonDescent(optx.AbstractDescent):
    """The damped Newton (Levenberg-Marquardt) descent of ``optimistix.DampedNewtonDescent`` for least
    squares, with the Jacobian factorised once per accepted point (see the module docstring)."""

    def init(self, y, f_info_struct) -> DampedFactorState:
        del f_info_struct
        flat = ravel_pytree(y)[0]
        n = flat.size
        return DampedFactorState(jnp.zeros((n,), flat.dtype), jnp.zeros((n, n), flat.dtype), jnp.zeros((n,), flat.dtype),
                                 jax.tree_util.tree_map(jnp.zeros_like, y))

    def query(self, y, f_info, state) -> DampedFactorState:
        del y
        jac = f_info.jac.as_matrix()  # (M, n): the operator's flattened output against flattened y
        residual = ravel_pytree(f_info.residual)[0]
        m, n = jac.shape
        augmented = jnp.concatenate([jac, residual[:, None].astype(jac.dtype)], axis=1)
        if m < n + 1:  # fewer residuals than n + 1: zero rows change no least squares
            augmented = jnp.concatenate([augmented, jnp.zeros((n + 1 - m, n + 1), jac.dtype)])
        r_aug = jnp.linalg.qr(augmented, mode="r")[: n + 1]  # [[R, z], [0, |r - Q z|]], z = Q^T r
        u, s, vt = jnp.linalg.svd(r_aug[:n, :n])
        # singular values within rounding of zero (numpy lstsq's rule, eps max(M, n) s_max): no step along them
        s = jnp.where(s > jnp.finfo(jac.dtype).eps * max(m, n) * jnp.max(s), s, 0)
        return DampedFactorState(s, vt, u.T @ r_aug[:n, n], state.y_like)

    def step(self, step_size, state: DampedFactorState):
        # in the parameters' dtype (the trust region's step size may be wider: float64 under x64 for float32 y)
        lm_param = _lm_parameter(step_size).astype(state.singular_values.dtype)
        s = state.singular_values
        kept = s > 0
        safe = jnp.where(kept, s, 1)
        coefficient = jnp.where(kept, 1 / (safe + lm_param / safe), 0)  # s / (s^2 + lambda), without s^2
        delta = -(state.right_vectors.T @ (coefficient * state.projected_residual))
        # as optimistix's (lineax's QR reports success): a non-finite Jacobian gives a non-finite step, whose
        # loss the trust region rejects
        return ravel_pytree(state.y_like)[1](delta), optx.RESULTS.successful

    @staticmethod
    def decrement(state: DampedFactorState):
        """The chi^2 the undamped Gauss-Newton step from the state's point gains in the linear model:
        ``|J d|^2 = |z|^2 = |U^T z|^2`` (in the residuals' units squared)."""
        return jnp.sum(state.projected_residual**2)

