"""Levenberg-Marquardt that stops at the resolution of its Jacobian.

``optimistix.LevenbergMarquardt`` terminates on the Cauchy test between two ACCEPTED
steps (the change of theta and of every residual within ``atol + rtol |.|``). The fits'
Jacobians are not the exact derivative of their residuals: the model's view nodes are
frozen under differentiation (``Model.differentiate_nodes=False``, about 6x cheaper,
within the quadrature error). At the point where the approximate Jacobian's normal
equations are solved, the true gradient is not exactly zero, so the next tiny step may
raise the loss by a few 1e-12 of itself; it is rejected, the damping grows 4x, the
proposal does not change (the damping is negligible against ``J^T J``), and optimistix
goes on rejecting for 15-25 steps until the damping finally shrinks the step below the
Cauchy tolerance. Measured on the batch benchmark's photos (4096 pixels, ``fast``
model): 20-33 steps where the optimum was reached in 4-5, each step a residual and a
Jacobian. And after an accepted step close to the optimum, the Cauchy test still needs
two more steps whose changes are all below its tolerance: steps that move the estimates by
1e-7 of a standard error, each a residual and a Jacobian (on ``benchmarks.bench_fitting``'s
photo, 2 of 6 steps).

:class:`LevenbergMarquardt` is optimistix's solver (the same damped steps, from one
factorisation of the Jacobian per accepted point instead of one per step; the same trust
region and Cauchy test) with one more way to stop: after any step, once a point has been accepted, when the
Gauss-Newton decrement at the last accepted point is below ``stall_chi2``, the solve ends
there with ``RESULTS.successful``. The decrement is the chi^2 (= 2 x loss) the UNDAMPED Gauss-Newton
step would gain to first order, ``|J delta|^2`` with ``delta`` the least-squares solution
of ``J delta = -r`` (equivalently ``g^T (J^T J)^-1 g``, ``g = J^T r``): no step of any
length gains more in the linear model. Below 1e-6 the point is stationary to 1e-3
standard errors (the decrement is the squared Mahalanobis length of the step), whatever
the parameters' coordinates, and the loss can no longer tell further steps from
rounding. The undamped step is used, not the damped proposal, so that steps shortened by
a grown damping (a curved valley, far from the optimum) never stop the solve. The decrement
is ``|Q^T r|^2`` from the QR factorisation of the accepted point's Jacobian that the descent
(:class:`~fitting._damped_descent.QRDampedNewtonDescent`) makes once per accepted point
anyway: the test costs nothing more. ``stall_chi2`` is in chi^2, so the residuals must be whitened (as
``fitting``'s are); ``stall_chi2=0`` gives optimistix's own stopping rule.

Example:
    >>> solver = LevenbergMarquardt(rtol=1e-8, atol=1e-8)                      # doctest: +SKIP
    >>> optx.least_squares(residuals, solver, theta0, args=args, throw=False)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable

import optimistix as optx

from ._damped_descent import QRDampedNewtonDescent

__all__ = ["LevenbergMarquardt", "STALL_CHI2"]

#: after any step (once a point was accepted), a Gauss-Newton decrement (chi^2) below this ends the solve
STALL_CHI2 = 1e-6


class LevenbergMarquardt(optx.AbstractGaussNewton):
    """``optimistix.LevenbergMarquardt`` that also stops when the undamped Gauss-Newton step from the last accepted
    point would gain less than ``stall_chi2`` in chi^2 (first order); see the module docstring. Its descent,
    :class:`~fitting._damped_descent.QRDampedNewtonDescent`, is optimistix's damped Newton step from one QR of
    the Jacobian per accepted point."""

    rtol: float
    atol: float
    norm: Callable
    descent: QRDampedNewtonDescent
    search: optx.ClassicalTrustRegion
    verbose: Callable
    stall_chi2: float

    def __init__(self, rtol: float, atol: float, stall_chi2: float = STALL_CHI2, verbose: bool = False):
        reference = optx.LevenbergMarquardt(rtol=rtol, atol=atol, verbose=verbose)
        self.rtol = rtol
        self.atol = atol
        self.norm = reference.norm
        self.descent = QRDampedNewtonDescent()
        self.search = reference.search
        self.verbose = reference.verbose
        self.stall_chi2 = float(stall_chi2)

    def terminate(self, fn, y, args, options, state, tags):
        done, result = super().terminate(fn, y, args, options, state, tags)
        # the undamped Gauss-Newton step at the last accepted point and the chi^2 it would gain there (first
        # order): |J delta|^2 = |Q^T r|^2, from the descent's factorisation of that point's Jacobian
        gain = QRDampedNewtonDescent.decrement(state.descent_state)
        check = state.num_accepted_steps > 0  # a point to test: after any later step, accepted or rejected
        return done | (check & (gain < self.stall_chi2)), result
