"""Extinction, optical mass and optical length: eqs. (3), (5), (6), and Chapman's function.

"Optical length" here is eq. (6): the path integral of density divided by the
sea-level density, ``l = (1/rho_0) int rho dx`` (m of sea-level-equivalent
medium). Multiplying by a sea-level coefficient (1/m) gives an optical depth.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erfcx
from jaxtyping import Array, ArrayLike, Float

from ._geometry import altitude_from_radius, ray_length_to_top
from ._numerics import one_minus_exp_over_x, safe_sqrt

__all__ = [
    "extinction",
    "optical_mass",
    "optical_length",
    "chapman_function",
    "optical_length_exponential_plane_parallel",
    "optical_length_to_top_plane_parallel",
    "optical_length_to_top_spherical",
    "optical_length_to_top_quadrature",
    "gauss_legendre_unit",
    "MAX_OPTICAL_LENGTH_FACTOR",
]

#: Optical lengths are capped at this many scale heights times e^50 to keep exp finite.
MAX_OPTICAL_LENGTH_FACTOR = 1e20
_PP_MU_MIN = 1e-4


def extinction(beta_ex: Float[ArrayLike, "..."], s: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Extinction (transmittance) in a constant medium, eq. (3): ``exp(-beta_ex s)``.

    ``beta_ex`` in 1/m, ``s`` in m; dimensionless result.

    Example:
        >>> round(float(extinction(1e-5, 1e5)), 6)
        0.367879
    """
    return jnp.exp(-jnp.asarray(beta_ex) * jnp.asarray(s))


def gauss_legendre_unit(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1] for a static node count ``n``."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def optical_mass(density: Float[ArrayLike, "... n"], weights: Float[ArrayLike, "... n"]) -> Float[Array, "..."]:
    """Optical mass, eq. (5): ``m = int_0^s rho(x) dx`` from density samples and quadrature weights.

    ``density`` in kg/m^3 (or m^-3), ``weights`` in m (quadrature weights along
    the path, e.g. from :func:`gauss_legendre_unit` scaled by ``s``). Result in
    kg/m^2 (or m^-2).

    Example:
        >>> x, w = gauss_legendre_unit(4)
        >>> float(optical_mass(jnp.full(4, 1.2), w * 10.0))  # constant density, 10 m
        12.0
    """
    return jnp.sum(jnp.asarray(density) * jnp.asarray(weights), axis=-1)


def optical_length(mass: Float[ArrayLike, "..."], rho0: Float[ArrayLike, ""]) -> Float[Array, "..."]:
    """Optical length, eq. (6): optical mass divided by the base density ``rho_0``, in m.

    Example:
        >>> float(optical_length(12.0, 1.2))
        10.0
    """
    return jnp.asarray(mass) / rho0


def optical_length_exponential_plane_parallel(
    s: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."], scale_height: Float[ArrayLike, ""], h0: float = 0.0
) -> Float[Array, "..."]:
    """Eq. (6) in closed form for an exponential profile along a plane-parallel ray (m).

    ``l(s) = e^(-h0/H) s (1 - e^(-s mu / H)) / (s mu / H)``, stable at ``mu -> 0``.
    """
    s = jnp.asarray(s)
    return jnp.exp(-h0 / scale_height) * s * one_minus_exp_over_x(s * jnp.asarray(mu) / scale_height)


def chapman_function(x: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Chapman grazing-incidence function ``Ch(x, mu)`` for ``mu >= 0`` (dimensionless).

    Second-order expansion of the ray's radius, ``r(s) ~ r + mu s + (1 - mu^2) s^2 / (2 r)``,
    integrated exactly: ``Ch = sqrt(pi x / (2 z)) erfcx(mu sqrt(x / (2 z)))`` with
    ``z = 1 - mu^2`` and ``x = r / H``; exact at the zenith (``Ch = 1/mu`` as
    ``z -> 0``, where an asymptotic series of ``erfcx`` takes over) and equal
    to ``sqrt(pi x / 2)`` at the horizon (true value ``(1 + 1/(8x))`` times that).
    ``benchmarks``/tests measure it against quadrature: < 2e-4 for air.

    Example:
        >>> round(float(chapman_function(800.0, 1.0)), 6)
        1.0
    """
    x = jnp.asarray(x)
    mu = jnp.maximum(jnp.asarray(mu), 0.0)
    z = jnp.maximum(1.0 - mu * mu, 0.0)
    # y^2 = mu^2 x / (2 z); use the series where y > 30 (or z == 0)
    big = mu * mu * x > 1800.0 * z
    zs = jnp.where(big, 1.0, z)
    q = jnp.sqrt(0.5 * x / zs)
    direct = jnp.sqrt(jnp.pi) * q * erfcx(mu * q)
    mus = jnp.where(big, mu, 1.0)
    inv2y2 = z / (x * mus * mus)  # 1 / (2 y^2)
    series = (1.0 - inv2y2 + 3.0 * inv2y2**2 - 15.0 * inv2y2**3) / mus
    return jnp.where(big, series, direct)


def optical_length_to_top_spherical(
    r: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."], scale_height: Float[ArrayLike, ""], earth_radius: float
) -> Float[Array, "..."]:
    """Eq. (6) from radius ``r`` to space along zenith cosine ``mu``, exponential profile (m).

    Analytic via :func:`chapman_function`. For ``mu < 0`` (a ray first going
    down), ``l(r, mu) = 2 l(r_t, 0) - l(r, -mu)`` with the tangent radius
    ``r_t = r sqrt(1 - mu^2)``; a ray that meets the ground gets a huge length
    (its transmittance underflows to zero) with finite gradients.
    """
    r = jnp.asarray(r)
    mu = jnp.asarray(mu)
    H = scale_height
    amu = jnp.abs(mu)
    h = r - earth_radius
    l_abs = H * jnp.exp(-h / H) * chapman_function(r / H, amu)
    r_t = r * safe_sqrt(1.0 - mu * mu)
    h_t = r_t - earth_radius
    # density at the tangent point, capped so exp stays finite below ground
    expo = jnp.minimum(-h_t / H, 50.0)
    l_t = H * jnp.exp(expo) * jnp.sqrt(0.5 * jnp.pi * r_t / H)
    down = 2.0 * l_t - l_abs
    hits_ground = (mu < 0) & (r_t < earth_radius)
    return jnp.where(mu >= 0, l_abs, jnp.where(hits_ground, H * jnp.exp(50.0), down))


def optical_length_to_top_plane_parallel(
    h: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."], scale_height: Float[ArrayLike, ""]
) -> Float[Array, "..."]:
    """Eq. (6) from altitude ``h`` to space in a plane-parallel exponential atmosphere (m).

    ``l = H e^(-h/H) / mu``; ``mu`` is clamped at 1e-4 (a sun at or below the
    horizon then gives an effectively opaque path; plane-parallel geometry has
    no light there).
    """
    mu_c = jnp.maximum(jnp.asarray(mu), _PP_MU_MIN)
    return scale_height * jnp.exp(-jnp.asarray(h) / scale_height) / mu_c


def optical_length_to_top_quadrature(
    r: Float[ArrayLike, "..."],
    mu: Float[ArrayLike, "..."],
    scale_height: Float[ArrayLike, ""],
    earth_radius: float,
    r_top: float,
    n_nodes: int,
) -> Float[Array, "..."]:
    """Eq. (6) from radius ``r`` to ``r_top`` by Gauss-Legendre quadrature (m), spherical shell.

    The reference for :func:`optical_length_to_top_spherical`. Nodes are placed
    uniformly in ``1 - exp(-s / L)`` with ``L`` the local density decay length
    along the ray (exact for a plane-parallel exponential profile). Rays that
    first go down (``mu < 0``) are split at the tangent point; rays that meet
    the ground return a huge length.
    """
    r = jnp.asarray(r)[..., None]
    mu = jnp.asarray(mu)[..., None]
    H = scale_height
    x, w = gauss_legendre_unit(n_nodes)
    x = jnp.asarray(x, r.dtype)
    w = jnp.asarray(w, r.dtype)
    down = mu < 0
    s_t = jnp.where(down, -r * mu, 0.0)  # distance to the tangent point
    r_t = r * safe_sqrt(1.0 - mu * mu)
    r_start = jnp.where(down, r_t, r)
    mu_start = jnp.where(down, 0.0, mu)
    # segment A: r -> tangent point (only for downward rays), plain Gauss-Legendre
    sa = s_t * x
    ha = altitude_from_radius(r, mu, sa, earth_radius)
    la = jnp.sum(jnp.exp(jnp.minimum(-ha / H, 50.0)) * w * s_t, axis=-1)
    # segment B: from r_start upward to the top, exponentially mapped nodes
    S = ray_length_to_top(r_start, mu_start, r_top)
    L = H / safe_sqrt(mu_start * mu_start + 2.0 * H / r_start)
    a = -jnp.expm1(-S / L)
    sb = -L * jnp.log1p(-x * a)
    wb = w * L * a / (1.0 - x * a)
    hb = altitude_from_radius(r_start, mu_start, sb, earth_radius)
    lb = jnp.sum(jnp.exp(jnp.minimum(-hb / H, 50.0)) * wb, axis=-1)
    hits_ground = down[..., 0] & (r_t[..., 0] < earth_radius)
    big = H * jnp.exp(50.0)
    return jnp.where(hits_ground, big, la + lb)


