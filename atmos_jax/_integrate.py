"""In-scattering along the view ray: eqs. (13)-(15), closed forms and quadrature.

Single scattering of sunlight by molecules (Rayleigh) and aerosol (Mie) into
the view ray of a ground observer,

``L(lambda) = E int_0^S sum_i beta_i(lambda) rho_i(h(s)) f_i(theta) T_view(s) T_sun(s) ds``,

with ``T = exp(-sum_i beta_ext,i * l_i)`` and ``l_i`` the optical lengths of
eq. (6). Radiance is per unit extraterrestrial irradiance ``E`` (1/sr).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._constants import ATMOSPHERE_HEIGHT_M, EARTH_RADIUS_M
from ._geometry import altitude_from_radius, ray_length_to_top
from ._numerics import one_minus_exp_over_x
from ._optical import (
    chapman_function,
    gauss_legendre_unit,
    optical_length_exponential_plane_parallel,
    optical_length_to_top_plane_parallel,
    optical_length_to_top_quadrature,
    optical_length_to_top_spherical,
)

__all__ = [
    "radiance_along_ray",
    "sky_radiance_from_inscattering",
    "inscattering_constant_density",
    "inscattering_plane_parallel_layers",
    "inscattering_quadrature",
    "ViewNodes",
    "view_nodes",
]

_PP_MU_MIN = 1e-4
#: Directions with a zenith cosine above -HORIZON_TOLERANCE count as sky (float32 cos(pi/2) < 0).
HORIZON_TOLERANCE = 1e-6


def radiance_along_ray(
    extinction_factor: Float[ArrayLike, "..."], l0: Float[ArrayLike, "..."], l_in: Float[ArrayLike, "..."]
) -> Float[Array, "..."]:
    """Radiance at the observer, eq. (13): ``L_s = F_ex L_0 + L_in`` (units of ``L_0``).

    Example:
        >>> float(radiance_along_ray(0.5, 2.0, 0.25))
        1.25
    """
    return jnp.asarray(extinction_factor) * l0 + l_in


def sky_radiance_from_inscattering(l_in: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Sky light, eq. (14): with nothing behind the sky (``L_0 = 0``) ``L_s = L_in``."""
    return jnp.asarray(l_in)


def inscattering_constant_density(
    irradiance: Float[ArrayLike, "..."],
    beta_angular: Float[ArrayLike, "..."],
    beta: Float[ArrayLike, "..."],
    s: Float[ArrayLike, "..."],
) -> Float[Array, "..."]:
    """Single in-scattering in a constant-density medium, eq. (15).

    ``L_in = E beta(omega, omega_s) / beta (1 - exp(-beta s))``, evaluated as
    ``E beta(omega) s (1 - e^(-beta s)) / (beta s)`` so it is exact and smooth as
    ``beta -> 0`` (limit ``E beta(omega) s``). Units: ``E`` in W/m^2 (or 1),
    ``beta_angular`` in 1/(m sr), ``beta`` in 1/m, ``s`` in m; result W/(m^2 sr).
    As in the seed, the sunlight reaching each point is not attenuated.

    Example:
        >>> float(inscattering_constant_density(1.0, 1e-6, 0.0, 1000.0))
        0.001
    """
    s = jnp.asarray(s)
    return jnp.asarray(irradiance) * jnp.asarray(beta_angular) * s * one_minus_exp_over_x(jnp.asarray(beta) * s)


def inscattering_plane_parallel_layers(
    mu_view: Float[Array, " P"],
    mu_sun: Float[ArrayLike, ""],
    scatter_r: Float[Array, "P B"],
    scatter_m: Float[Array, "P B"],
    ext_r: Float[Array, " B"],
    ext_m: Float[Array, " B"],
    height_r: Float[ArrayLike, ""],
    height_m: Float[ArrayLike, ""],
) -> Float[Array, "P B"]:
    """Exact single scattering for constant-density layers in plane-parallel geometry (1/sr).

    The generalisation of eq. (15) that keeps the sun-path attenuation: the
    molecules fill ``[0, height_r]`` and the aerosol ``[0, height_m]`` at
    constant (sea-level) density, so the columns equal those of exponential
    profiles with these scale heights. On each layer segment the exponent is
    linear in path length and the integral is closed-form.
    ``scatter_*`` are angular coefficients ``beta_i f_i(theta)`` (1/(m sr)),
    ``ext_*`` extinction coefficients (1/m).
    """
    mu = jnp.maximum(mu_view, _PP_MU_MIN)[:, None]
    mu0 = jnp.maximum(jnp.asarray(mu_sun), _PP_MU_MIN)
    z_lo = jnp.minimum(height_r, height_m)
    z_hi = jnp.maximum(height_r, height_m)

    def column(z, height):  # medium between altitude 0 and z
        return jnp.minimum(z, height)

    def above(z, height):  # medium above altitude z
        return jnp.maximum(height - z, 0.0)

    def tau(z):  # total optical depth (view + sun) at altitude z, per band
        view = (ext_r * column(z, height_r) + ext_m * column(z, height_m)) / mu
        sun = (ext_r * above(z, height_r) + ext_m * above(z, height_m)) / mu0
        return view + sun

    total = 0.0
    for z0, z1 in ((0.0, z_lo), (z_lo, z_hi)):
        mid = 0.5 * (z0 + z1)
        sca = scatter_r * (mid < height_r) + scatter_m * (mid < height_m)
        t0, t1 = tau(z0), tau(z1)
        ds = (z1 - z0) / mu
        # int_0^ds exp(-(t0 + (t1 - t0) u / ds)) du, stable for any sign of t1 - t0
        seg = ds * jnp.exp(-jnp.minimum(t0, t1)) * one_minus_exp_over_x(jnp.abs(t1 - t0))
        total = total + sca * seg
    return total


class ViewNodes:
    """Quadrature nodes along view rays (a plain container of arrays).

    Attributes (shapes ``(P, n)``): ``s`` path length (m), ``w`` weights (m),
    ``h`` altitude (m), ``mu_sun`` local sun zenith cosine, ``mu_view`` local
    view zenith cosine at each node.
    """

    def __init__(self, s, w, h, mu_sun, mu_view):
        self.s, self.w, self.h, self.mu_sun, self.mu_view = s, w, h, mu_sun, mu_view


def view_nodes(
    mu_view: Float[Array, " P"],
    cos_theta: Float[Array, " P"],
    mu_sun: Float[ArrayLike, ""],
    cluster_height: Float[ArrayLike, ""],
    n_nodes: int,
    spherical: bool,
    cluster_extinction: Float[ArrayLike, ""] = 0.0,
    aerosol_extinction: Float[ArrayLike, ""] = 0.0,
    aerosol_height: Float[ArrayLike, ""] = 1200.0,
) -> ViewNodes:
    """Gauss-Legendre nodes along each view ray, clustered exponentially toward the ground.

    Nodes are uniform in ``1 - exp(-s / L)``, with ``L`` the length over which
    the density of scale height ``cluster_height`` falls by e along the ray
    (``H Ch(R/H, mu)`` spherical, ``H / mu`` plane-parallel). With
    ``cluster_height`` the Rayleigh scale height the molecular integrand is
    constant in the mapped variable and the aerosol one a smooth power.
    A second map makes the nodes uniform in the view-transmittance-weighted
    mass, ``T = exp(-k q)`` with ``q`` the molecular mass fraction and ``k`` the
    ray's optical depth for the least extinguished band (``cluster_extinction``
    for molecules and ``aerosol_extinction`` for aerosol, 1/m), so long, nearly
    horizontal rays keep their nodes where the light comes from; taking the
    least extinguished band keeps the mapped integrand bounded for all bands.
    """
    x, w = gauss_legendre_unit(n_nodes)
    dtype = mu_view.dtype
    x = jnp.asarray(x, dtype)[None, :]
    w = jnp.asarray(w, dtype)[None, :]
    H = cluster_height
    R = EARTH_RADIUS_M
    mu = jnp.maximum(mu_view, 0.0)[:, None]
    ct = cos_theta[:, None]
    if spherical:
        S = ray_length_to_top(R, mu, R + ATMOSPHERE_HEIGHT_M)
        L = H * chapman_function(R / H, mu)
        L_m = aerosol_height * chapman_function(R / aerosol_height, mu)
    else:
        mu = jnp.maximum(mu, _PP_MU_MIN)
        S = ATMOSPHERE_HEIGHT_M / mu
        L = H / mu
        L_m = aerosol_height / mu
    a = -jnp.expm1(-S / L)  # density mass fraction of the ray below its end
    # Second map: uniform in the transmittance-weighted mass, for a ray of
    # optical depth k = kappa L a (exact for T = exp(-k q), q the mass fraction).
    k = cluster_extinction * L * a + aerosol_extinction * L_m
    use = k > 1e-6
    ks = jnp.where(use, k, 1.0)
    b = -jnp.expm1(-ks)
    y = jnp.where(use, -jnp.log1p(-x * b) / ks, x)
    dy = jnp.where(use, b / (ks * (1.0 - x * b)), 1.0)
    q = a * y
    s = -L * jnp.log1p(-q)
    ws = w * dy * a * L / (1.0 - q)
    if spherical:
        h = altitude_from_radius(R, mu, s, R)
        r = R + h
        mu_s = (R * mu_sun + s * ct) / r
        mu_v = (R * mu + s) / r
    else:
        h = s * mu
        mu_s = jnp.broadcast_to(jnp.asarray(mu_sun, dtype), s.shape)
        mu_v = jnp.broadcast_to(mu, s.shape)
    return ViewNodes(s, ws, h, mu_s, mu_v)


def _view_optical_length(nodes: ViewNodes, mu_view, H, spherical: bool, sun_path: str, n_sun: int):
    """Optical length (eq. 6) from the observer to each node, node by node (m)."""
    R = EARTH_RADIUS_M
    if not spherical:
        return optical_length_exponential_plane_parallel(nodes.s, jnp.maximum(mu_view, _PP_MU_MIN)[:, None], H)
    mu = jnp.maximum(mu_view, 0.0)[:, None]
    if sun_path == "quadrature":
        # nested Gauss-Legendre from the observer to each node (reference quality)
        xq, wq = gauss_legendre_unit(n_sun)
        sq = nodes.s[..., None] * jnp.asarray(xq, nodes.s.dtype)
        hq = altitude_from_radius(R, mu[..., None], sq, R)
        return jnp.sum(jnp.exp(-hq / H) * jnp.asarray(wq, nodes.s.dtype), axis=-1) * nodes.s
    # upward rays: l(0 -> s) = l(0 -> top) - l(s -> top), both analytic (Chapman)
    top0 = optical_length_to_top_spherical(R, mu, H, R)
    tops = optical_length_to_top_spherical(R + nodes.h, nodes.mu_view, H, R)
    return jnp.maximum(top0 - tops, 0.0)


def _sun_optical_length(nodes: ViewNodes, H, spherical: bool, sun_path: str, n_sun: int):
    """Optical length (eq. 6) from each node toward the sun, to space (m)."""
    R = EARTH_RADIUS_M
    if not spherical:
        return optical_length_to_top_plane_parallel(nodes.h, nodes.mu_sun, H)
    if sun_path == "quadrature":
        return optical_length_to_top_quadrature(R + nodes.h, nodes.mu_sun, H, R, R + ATMOSPHERE_HEIGHT_M, n_sun)
    return optical_length_to_top_spherical(R + nodes.h, nodes.mu_sun, H, R)


def inscattering_quadrature(
    mu_view: Float[Array, " P"],
    cos_theta: Float[Array, " P"],
    mu_sun: Float[ArrayLike, ""],
    phase_r: Float[Array, " P"],
    phase_m: Float[Array, " P"],
    sca_r: Float[Array, " B"],
    sca_m: Float[Array, " B"],
    ext_r: Float[Array, " B"],
    ext_m: Float[Array, " B"],
    height_r: Float[ArrayLike, ""],
    height_m: Float[ArrayLike, ""],
    *,
    n_nodes: int,
    spherical: bool,
    sun_path: str,
    n_sun: int,
    extra_sun_tau: Float[Array, "P n B"] | None = None,
) -> Float[Array, "P B"]:
    """Single in-scattering (eqs. 13-14 with exponential density) by quadrature, in 1/sr.

    ``sca_*``/``ext_*`` are sea-level scattering/extinction coefficients per band
    (1/m); ``phase_*`` phase function values per direction (1/sr). ``sun_path``
    is ``"chapman"`` (analytic, spherical), ``"quadrature"`` (nested, the
    reference) or ignored for plane-parallel (exact analytic). Directions below
    the horizon (``mu_view < 0``) return 0.
    """
    nodes = view_nodes(
        mu_view, cos_theta, mu_sun, height_r, n_nodes, spherical, jnp.min(ext_r), jnp.min(ext_m), height_m
    )
    rho_r = jnp.exp(-nodes.h / height_r)
    rho_m = jnp.exp(-nodes.h / height_m)
    l_r = _view_optical_length(nodes, mu_view, height_r, spherical, sun_path, n_sun) + _sun_optical_length(
        nodes, height_r, spherical, sun_path, n_sun
    )
    l_m = _view_optical_length(nodes, mu_view, height_m, spherical, sun_path, n_sun) + _sun_optical_length(
        nodes, height_m, spherical, sun_path, n_sun
    )
    tau = l_r[..., None] * ext_r + l_m[..., None] * ext_m  # (P, n, B)
    if extra_sun_tau is not None:
        tau = tau + extra_sun_tau
    trans = jnp.exp(-jnp.minimum(tau, 80.0))
    src_r = (rho_r * nodes.w)[..., None] * trans
    src_m = (rho_m * nodes.w)[..., None] * trans
    out = jnp.sum(src_r, axis=1) * sca_r * phase_r[:, None] + jnp.sum(src_m, axis=1) * sca_m * phase_m[:, None]
    return jnp.where((mu_view >= -HORIZON_TOLERANCE)[:, None], out, 0.0)
