"""Phase functions (per steradian, normalised to 1 over the sphere): eqs. (1) and (2).

All take ``cos_theta``, the cosine of the scattering angle between the
direction of propagation of the incident sunlight and the scattered light
(``cos_theta = 1`` is forward scattering, looking straight at the sun).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._numerics import safe_div

__all__ = [
    "rayleigh_phase",
    "rayleigh_phase_depolarized",
    "henyey_greenstein_phase",
    "cornette_shanks_phase",
]

_INV_4PI = 1.0 / (4.0 * jnp.pi)


def rayleigh_phase(cos_theta: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Rayleigh phase function, eq. (1): ``3/(16 pi) (1 + cos^2 theta)`` in 1/sr.

    Example:
        >>> round(float(rayleigh_phase(1.0)), 6)  # 3/(8 pi)
        0.119366
    """
    c = jnp.asarray(cos_theta)
    return 3.0 / (16.0 * jnp.pi) * (1.0 + c * c)


def rayleigh_phase_depolarized(cos_theta: Float[ArrayLike, "..."], p_n: Float[ArrayLike, ""]) -> Float[Array, "..."]:
    """Rayleigh phase function with molecular anisotropy (Chandrasekhar 1950), 1/sr.

    ``P = 3 / (4 (1 + 2 gamma)) [(1 + 3 gamma) + (1 - gamma) cos^2 theta] / (4 pi)``
    with ``gamma = p_n / (2 - p_n)``. Reduces to eq. (1) for ``p_n = 0``; for
    ``p_n = 0.035`` it is proportional to ``1 + 0.9324 cos^2 theta``.

    Example:
        >>> round(float(rayleigh_phase_depolarized(0.0, 0.0) / rayleigh_phase(0.0)), 6)
        1.0
    """
    c = jnp.asarray(cos_theta)
    gamma = p_n / (2.0 - p_n)
    return 3.0 / (4.0 * (1.0 + 2.0 * gamma)) * ((1.0 + 3.0 * gamma) + (1.0 - gamma) * c * c) * _INV_4PI


def _hg_denominator(cos_theta, g):
    # 1 - 2 g cos + g^2 written as (1 - g)^2 + 4 g sin^2(theta/2) = (1-g)^2 + 2 g (1 - cos):
    # no cancellation for g -> 1 and theta -> 0.
    return (1.0 - g) ** 2 + 2.0 * g * (1.0 - cos_theta)


def henyey_greenstein_phase(cos_theta: Float[ArrayLike, "..."], g: Float[ArrayLike, ""]) -> Float[Array, "..."]:
    """Henyey-Greenstein phase function, eq. (2), in 1/sr.

    ``f = (1 - g^2) / (4 pi (1 - 2 g cos theta + g^2)^(3/2))``; the denominator is
    evaluated as ``(1 - g)^2 + 2 g (1 - cos theta)`` so it stays accurate for
    ``g -> 1`` at ``theta -> 0``. ``g`` must lie in (-1, 1).

    Example:
        >>> round(float(henyey_greenstein_phase(0.3, 0.0)), 6)  # isotropic
        0.079577
    """
    c = jnp.asarray(cos_theta)
    d = _hg_denominator(c, g)
    return _INV_4PI * safe_div((1.0 - g) * (1.0 + g), d * jnp.sqrt(jnp.maximum(d, 0.0)), fallback=0.0)


def cornette_shanks_phase(cos_theta: Float[ArrayLike, "..."], g: Float[ArrayLike, ""]) -> Float[Array, "..."]:
    """Cornette-Shanks (1992) phase function, in 1/sr.

    ``f = 3 (1 - g^2) (1 + cos^2 theta) / (8 pi (2 + g^2) (1 + g^2 - 2 g cos theta)^(3/2))``;
    a Henyey-Greenstein variant with a Rayleigh-like limit for ``g -> 0``,
    normalised to 1 over the sphere.

    Example:
        >>> round(float(cornette_shanks_phase(0.5, 0.0) / rayleigh_phase(0.5)), 6)
        1.0
    """
    c = jnp.asarray(cos_theta)
    d = _hg_denominator(c, g)
    num = 3.0 * (1.0 - g) * (1.0 + g) * (1.0 + c * c)
    return safe_div(num, 8.0 * jnp.pi * (2.0 + g * g) * d * jnp.sqrt(jnp.maximum(d, 0.0)), fallback=0.0)
