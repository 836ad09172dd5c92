"""The sun-path columns of the spherical kernel from a Chebyshev fit of the Chapman function.

A 2 x ``n_mu`` fit in (altitude, 1 / local sun zenith cosine), built once per call over the local
sun cosines the frame's rays can reach (:func:`local_sun_cosine_bounds`), evaluated per view node
instead of two Chapman functions per node. Lengths in m.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._constants import ATMOSPHERE_HEIGHT_M, EARTH_RADIUS_M
from ._numerics import safe_arccos
from ._optical import chapman_function

__all__ = ["fitted_sun_lengths", "SunPathFit", "sun_path_fit", "evaluate_sun_path_fit", "local_sun_cosine_bounds",
           "FIT_MU_MIN"]


def fitted_sun_lengths(h, inv_mu_sun_node, rho_r, rho_m, H_r, H_m, mu_lo, mu_hi, n_mu: int = 3):
    """Chapman sun-path optical lengths (m) from a Chebyshev fit in (altitude, 1 / local sun zenith cosine).

    ``l_i = H_i rho_i F_i(h, u) u`` with ``u = 1 / mu`` and ``F_i = Ch((R + h) / H_i, mu) / u`` (near 1
    and nearly a quadratic in ``u``, ``F ~ 1 - (u^2 - 1) / (2 x)``; eq. 6 with
    :func:`atmos_jax.chapman_function`) interpolated at 2 x ``n_mu`` Chebyshev points of
    ``h in [0, ATMOSPHERE_HEIGHT_M]`` and ``u in [1 / mu_hi, 1 / mu_lo]`` (the local sun zenith
    cosines the nodes cover, ``mu_lo > 0``): 4 ``n_mu`` Chapman evaluations per call instead of two per
    node. Relative error of the lengths below 1.5e-4 for ``mu_lo >= FIT_MU_MIN`` (1e-5 for a 0.3-wide range) below 20 km
    (tests/atmos_jax/test_spherical_kernel.py). ``rho_i`` are the node densities ``exp(-h / H_i)``.
    The fit is :func:`sun_path_fit`, its evaluation :func:`evaluate_sun_path_fit`.
    """
    fit = sun_path_fit(H_r, H_m, mu_lo, mu_hi, h.dtype, n_mu)
    return evaluate_sun_path_fit(fit, h, inv_mu_sun_node, rho_r, rho_m, H_r, H_m)


class SunPathFit(NamedTuple):
    """:func:`sun_path_fit`'s result (a pytree): ``coef_i[k, l]`` multiplies ``yh^k ym^l`` (``yh``, ``ym`` the
    altitude and ``1 / mu`` mapped to [-1, 1]); ``mid_u``, ``half_u`` the centre and half-width of
    ``u = 1 / mu`` over the fitted range."""

    coef_r: Array
    coef_m: Array
    mid_u: Array
    half_u: Array

    @property
    def mu_lo(self):
        """The lowest local sun zenith cosine of the fitted range, ``1 / (mid_u + half_u)``."""
        return 1.0 / (self.mid_u + self.half_u)


def sun_path_fit(H_r, H_m, mu_lo, mu_hi, dtype, n_mu: int = 3) -> SunPathFit:
    """The Chebyshev fit of :func:`fitted_sun_lengths` for both species over ``u = 1 / mu`` in
    ``[1 / mu_hi, 1 / mu_lo]``.

    Scale heights ``H_i`` in m. Computed once per frame (4 ``n_mu`` Chapman evaluations), evaluated
    per node by :func:`evaluate_sun_path_fit`.
    """
    yh = np.cos(np.pi * (np.arange(2) + 0.5) / 2)  # Chebyshev points of [-1, 1]
    ym = np.cos(np.pi * (np.arange(n_mu) + 0.5) / n_mu)
    inv_h = jnp.asarray(np.linalg.inv(np.vander(yh, 2, increasing=True)), dtype)
    inv_m = jnp.asarray(np.linalg.inv(np.vander(ym, n_mu, increasing=True)), dtype)
    u_lo, u_hi = 1.0 / mu_hi, 1.0 / mu_lo
    mid_u, half_u = 0.5 * (u_hi + u_lo), 0.5 * (u_hi - u_lo)
    h_pts = jnp.asarray(0.5 * ATMOSPHERE_HEIGHT_M * (1.0 + yh), dtype)[:, None]
    u_pts = (mid_u + half_u * jnp.asarray(ym, dtype))[None, :]
    coef = [inv_h @ (chapman_function((EARTH_RADIUS_M + h_pts) / H, 1.0 / u_pts) / u_pts) @ inv_m.T  # (2, n_mu)
            for H in (H_r, H_m)]
    return SunPathFit(coef[0], coef[1], mid_u, half_u)


def evaluate_sun_path_fit(fit: SunPathFit, h, inv_mu_sun_node, rho_r, rho_m, H_r, H_m):
    """The sun-path optical lengths (m) of both species at the nodes from :func:`sun_path_fit`'s ``fit``.

    ``h`` altitudes (m), ``inv_mu_sun_node`` 1 / local sun zenith cosine (inside the fit's range),
    ``rho_i = exp(-h / H_i)``: ``l_i = H_i rho_i F_i(h, u) u`` (see :func:`fitted_sun_lengths`).
    """
    coef_r, coef_m, mid_u, half_u = fit
    n_mu = coef_r.shape[1]
    half_h = 0.5 * ATMOSPHERE_HEIGHT_M
    yh_node = (h - half_h) * (1.0 / half_h)
    ym_node = (inv_mu_sun_node - mid_u) * (1.0 / half_u)
    out = []
    for H, rho, coef in ((H_r, rho_r, coef_r), (H_m, rho_m, coef_m)):
        f = coef[0, n_mu - 1] + coef[1, n_mu - 1] * yh_node
        for j in range(n_mu - 2, -1, -1):  # Horner in ym
            f = f * ym_node + (coef[0, j] + coef[1, j] * yh_node)
        out.append(H * rho * f * inv_mu_sun_node)
    return tuple(out)


def local_sun_cosine_bounds(mu_sun):
    """Bounds ``(lo, hi)`` on the local sun zenith cosine at any point below ``ATMOSPHERE_HEIGHT_M`` on an
    upward view ray from the ground, for the sun's zenith cosine ``mu_sun`` at the observer.

    A point at altitude ``h`` on such a ray is at most ``gamma = arccos(R / (R + h))`` away from the
    observer in central angle, so its sun zenith angle is within ``gamma`` of the observer's: the
    bounds are the cosines of ``theta_sun +- gamma_max`` (clipped to [0, pi]), ``gamma_max`` at the
    top of the atmosphere (10.1 deg).
    """
    gamma = float(np.arccos(EARTH_RADIUS_M / (EARTH_RADIUS_M + ATMOSPHERE_HEIGHT_M)))
    theta = safe_arccos(mu_sun)
    lo = jnp.cos(jnp.minimum(theta + gamma, np.pi))
    hi = jnp.cos(jnp.maximum(theta - gamma, 0.0))
    return lo, hi


#: The lowest local sun zenith cosine :func:`fitted_sun_lengths` is used for (below it, the exact Chapman).
FIT_MU_MIN = 0.2
