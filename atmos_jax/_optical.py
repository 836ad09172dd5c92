"""Extinction, optical mass and optical length: eqs. (3), (5), (6), and Chapman's function.

"Optical length" here is eq. (6): the path integral of density divided by the
sea-level density, ``l = (1/rho_0) int rho dx`` (m of sea-level-equivalent
medium). Multiplying by a sea-level coefficient (1/m) gives an optical depth.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import erfcx as _jax_erfcx
from jaxtyping import Array, ArrayLike, Float

from ._constants import PLANE_PARALLEL_MU_MIN
from ._geometry import altitude_from_radius, ray_length_to_top
from ._numerics import one_minus_exp_over_x, safe_sqrt

__all__ = [
    "extinction",
    "optical_mass",
    "optical_length",
    "chapman_function",
    "chapman_from_p",
    "erfcx",
    "optical_length_exponential_plane_parallel",
    "optical_length_to_top_plane_parallel",
    "optical_length_to_top_spherical",
    "optical_length_to_top_quadrature",
    "gauss_legendre_unit",
    "MAX_OPTICAL_LENGTH_FACTOR",
]

#: Optical lengths are capped at this many scale heights times e^50 to keep exp finite.
MAX_OPTICAL_LENGTH_FACTOR = 1e20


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


def erfcx(x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Scaled complementary error function ``exp(x^2) erfc(x)`` for ``x >= 0``.

    ``jax.scipy.special.erfcx`` (jax 0.10) returns 0 for x in about [9.2, 9.4]
    in float32 and float64; above x = 8 this uses the asymptotic series
    ``(1 - 1/(2x^2) + 3/(4x^4) - 15/(8x^6) + 105/(16x^8)) / (x sqrt(pi))``
    (truncation error < 3e-8 there) and ``jax.scipy.special.erfcx`` below.
    """
    x = jnp.asarray(x)
    big = x > 8.0
    xb = jnp.where(big, x, 8.0)
    i2 = 1.0 / (xb * xb)
    series = (1.0 + i2 * (-0.5 + i2 * (0.75 + i2 * (-1.875 + i2 * 6.5625)))) / (xb * jnp.sqrt(jnp.pi))
    return jnp.where(big, series, _jax_erfcx(jnp.where(big, 0.0, x)))


#: Shepherd & Laframboise (1981) form of erfcx on [0, inf): with ``Y = (y - k) / (y + k)``,
#: ``(1 + 2 y) erfcx(y)`` is a smooth function of ``Y`` on [-1, 1]. Monomial coefficients
#: of a least-squares fit (k = 2, degree 10), shifted so ``Y = -1`` and ``Y = 1`` are exact (1 and
#: 2/sqrt(pi)); relative error < 1.3e-7 in float32 and float64. Float64 uses it too: the Chapman
#: expansion it serves is itself 2e-4 from quadrature, and a degree-18 fit (1.2e-12) cost about
#: 15 % of the float64 forward (the fit residual of ``benchmarks.bench_fitting``, ad hoc, alternating
#: processes, AMD EPYC VM) to change its radiance by < 5e-7.
_ERFCX_K = 2.0
_ERFCX_POLY = (
    1.2769783814338864, -0.09276302450484816, -0.16603109582356063, 0.16403583952827525,
    -0.05421195688340811, -0.007942721366912774, 0.008689154502867686, 0.001043144075488855,
    -0.0013957003178542613, -0.00018365418424685405, 0.00016080063582505404,
)


def _erfcx_series(Y):
    """``(1 + 2 y) erfcx(y)`` as a polynomial in ``Y = (y - 2) / (y + 2)`` (Horner)."""
    acc = jnp.full_like(Y, _ERFCX_POLY[-1])
    for a in _ERFCX_POLY[-2::-1]:
        acc = acc * Y + a
    return acc


def chapman_from_p(p: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """:func:`chapman_function` from ``p = sqrt(2 (1 - mu^2) / x)`` and ``mu`` in [0, 1].

    ``Ch = sqrt(pi) L(Y) / (p + 2 mu)``, ``Y = (mu - 2 p) / (mu + 2 p)``: two
    divisions and a polynomial, no branch, no ``exp``/``erfc``. Callers that
    evaluate Ch for several scale heights at the same radius share ``p``
    (``p ∝ sqrt(H)``).
    """
    p = jnp.asarray(p)
    mu = jnp.asarray(mu)
    Y = (mu - _ERFCX_K * p) / (mu + _ERFCX_K * p)
    return float(np.sqrt(np.pi)) * _erfcx_series(Y) / (p + 2.0 * mu)


def chapman_function(x: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Chapman grazing-incidence function ``Ch(x, mu)`` for ``mu >= 0`` (dimensionless).

    Second-order expansion of the ray's radius, ``r(s) ~ r + mu s + (1 - mu^2) s^2 / (2 r)``,
    integrated exactly: ``Ch = sqrt(pi x / (2 z)) erfcx(mu sqrt(x / (2 z)))`` with
    ``z = 1 - mu^2`` and ``x = r / H``; exact at the zenith (``Ch = 1/mu``) and
    equal to ``sqrt(pi x / 2)`` at the horizon (true value ``(1 + 1/(8x))`` times
    that). ``benchmarks``/tests measure it against quadrature: < 2e-4 for air.

    ``erfcx`` is evaluated with a polynomial in ``Y = (y - 2) / (y + 2)``
    (Shepherd & Laframboise 1981; relative error < 1.3e-7, float32 and float64),
    written in ``p = 1 / q = sqrt(2 z / x)`` so that the zenith (``z = 0``) needs
    no asymptotic branch: ``Ch = sqrt(pi) L(Y) / (p + 2 mu)``.
    About 10x cheaper than ``exp(y^2) erfc(y)``; gradients are finite everywhere.

    Example:
        >>> round(float(chapman_function(800.0, 1.0)), 6)
        1.0
    """
    x = jnp.asarray(x)
    mu = jnp.maximum(jnp.asarray(mu), 0.0)
    tiny = 1e-30 if jnp.result_type(x, mu) == jnp.float64 else 1e-20
    p = jnp.sqrt(jnp.maximum(2.0 * (1.0 - mu) * (1.0 + mu) / x, tiny))
    return chapman_from_p(p, mu)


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
    down = mu < 0
    # double where: the downward branch only ever sees mu < 0 (finite gradients for mu >= 0)
    mu_d = jnp.where(down, mu, -0.5)
    r_t = r * jnp.sqrt(1.0 - mu_d * mu_d)
    h_t = r_t - earth_radius
    # density at the tangent point, capped so exp stays finite below ground
    expo = jnp.minimum(-h_t / H, 50.0)
    l_t = H * jnp.exp(expo) * jnp.sqrt(0.5 * jnp.pi * r_t / H)
    l_down = 2.0 * l_t - l_abs
    hits_ground = down & (r_t < earth_radius)
    return jnp.where(down, jnp.where(hits_ground, H * jnp.exp(50.0), l_down), l_abs)


def optical_length_to_top_plane_parallel(
    h: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."], scale_height: Float[ArrayLike, ""]
) -> Float[Array, "..."]:
    """Eq. (6) from altitude ``h`` to space in a plane-parallel exponential atmosphere (m).

    ``l = H e^(-h/H) / mu``; ``mu`` is clamped at 1e-4 (a sun at or below the
    horizon then gives an effectively opaque path; plane-parallel geometry has
    no light there).
    """
    mu_c = jnp.maximum(jnp.asarray(mu), PLANE_PARALLEL_MU_MIN)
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


