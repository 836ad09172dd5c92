"""Directions, rays through a plane-parallel or spherical-shell atmosphere.

Frame: x east, y north, z up at the observer. Zenith angles from straight up,
azimuths clockwise from north. Lengths in metres.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._numerics import safe_sqrt

__all__ = [
    "direction_from_angles",
    "sun_direction",
    "angles_from_direction",
    "scattering_cosine",
    "ray_length_to_top",
    "radius_along_ray",
    "altitude_from_radius",
]


def direction_from_angles(zenith: Float[ArrayLike, "..."], azimuth: Float[ArrayLike, "..."]) -> Float[Array, "... 3"]:
    """Unit vector for a zenith angle and an azimuth (radians; azimuth clockwise from north).

    Example:
        >>> direction_from_angles(0.0, 0.0).tolist()
        [0.0, 0.0, 1.0]
    """
    z = jnp.asarray(zenith)
    a = jnp.asarray(azimuth)
    sz = jnp.sin(z)
    return jnp.stack([sz * jnp.sin(a), sz * jnp.cos(a), jnp.cos(z)], axis=-1)


def sun_direction(zenith_deg: Float[ArrayLike, ""], azimuth_deg: Float[ArrayLike, ""]) -> Float[Array, "3"]:
    """Unit vector toward the sun from its zenith and azimuth in degrees.

    Example:
        >>> [round(float(x), 6) + 0.0 for x in sun_direction(90.0, 90.0)]  # on the eastern horizon
        [1.0, 0.0, 0.0]
    """
    return direction_from_angles(jnp.deg2rad(jnp.asarray(zenith_deg, float)), jnp.deg2rad(jnp.asarray(azimuth_deg, float)))


def angles_from_direction(d: Float[ArrayLike, "... 3"]) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """(zenith, azimuth) in degrees of unit vectors (azimuth in [0, 360))."""
    d = jnp.asarray(d)
    zen = jnp.degrees(jnp.arctan2(jnp.hypot(d[..., 0], d[..., 1]), d[..., 2]))
    az = jnp.degrees(jnp.arctan2(d[..., 0], d[..., 1])) % 360.0
    return zen, az


def scattering_cosine(view_dirs: Float[ArrayLike, "... 3"], sun_dir: Float[ArrayLike, "3"]) -> Float[Array, "..."]:
    """Cosine of the scattering angle between view directions and the sun direction (dimensionless).

    ``1`` when looking straight at the sun (forward scattering).
    """
    return jnp.clip(jnp.sum(jnp.asarray(view_dirs) * jnp.asarray(sun_dir), axis=-1), -1.0, 1.0)


def ray_length_to_top(r0: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."], r_top: float) -> Float[Array, "..."]:
    """Length (m) of the ray from radius ``r0`` with zenith cosine ``mu`` to the sphere ``r_top``.

    ``s = (r_top^2 - r0^2) / (sqrt(r0^2 mu^2 + r_top^2 - r0^2) + r0 mu)``: the
    stable form of ``-r0 mu + sqrt(...)`` for ``mu >= 0`` (upward rays) and for
    ``r0 <= r_top``.
    """
    r0 = jnp.asarray(r0)
    mu = jnp.asarray(mu)
    d_sq = (r_top - r0) * (r_top + r0)
    disc = safe_sqrt((r0 * mu) ** 2 + d_sq)
    up = mu >= 0
    den = jnp.where(up, disc + r0 * mu, 1.0)
    return jnp.where(up, d_sq / den, disc - r0 * mu)


def radius_along_ray(r0: Float[ArrayLike, "..."], mu: Float[ArrayLike, "..."], s: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Distance from the Earth's centre (m) after a length ``s`` along a ray from radius ``r0``."""
    r0 = jnp.asarray(r0)
    return safe_sqrt(r0 * r0 + s * (s + 2.0 * r0 * mu))


def altitude_from_radius(r0: Float[ArrayLike, "..."], mu, s, earth_radius: float) -> Float[Array, "..."]:
    """Altitude (m) after a length ``s`` along a ray from radius ``r0``, without cancellation.

    ``h = (r^2 - R^2) / (r + R)`` with ``r^2 - R^2 = (r0 - R)(r0 + R) + s (s + 2 r0 mu)``;
    keeps metre precision near the ground in float32.
    """
    r0 = jnp.asarray(r0)
    num = (r0 - earth_radius) * (r0 + earth_radius) + s * (s + 2.0 * r0 * mu)
    r = radius_along_ray(r0, mu, s)
    return num / (r + earth_radius)
