"""In-scattering along the view ray: eqs. (13)-(15), closed forms and quadrature.

Single scattering of sunlight by molecules (Rayleigh) and aerosol (Mie) into
the view ray of a ground observer,

``L(lambda) = E int_0^S sum_i beta_i(lambda) rho_i(h(s)) f_i(theta) T_view(s) T_sun(s) ds``,

with ``T = exp(-sum_i beta_ext,i * l_i)`` and ``l_i`` the optical lengths of
eq. (6). Radiance is per unit extraterrestrial irradiance ``E`` (1/sr).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._constants import ATMOSPHERE_HEIGHT_M, EARTH_RADIUS_M
from ._geometry import altitude_from_radius, ray_length_to_top
from ._numerics import one_minus_exp_over_x, safe_sqrt
from ._optical import (
    chapman_from_p,
    chapman_function,
    gauss_legendre_unit,
    optical_length_to_top_quadrature,
)

__all__ = [
    "radiance_along_ray",
    "sky_radiance_from_inscattering",
    "inscattering_constant_density",
    "inscattering_plane_parallel_layers",
    "inscattering_quadrature",
    "ViewNodes",
    "view_nodes",
    "view_nodes_node_major",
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
        >>> round(float(inscattering_constant_density(1.0, 1e-6, 0.0, 1000.0)), 9)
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
    # computed band-major, (B, P), and transposed at the end (renders transpose back per chunk,
    # so the pixel axis stays innermost; see atmos_jax._render)
    mu = jnp.maximum(mu_view, _PP_MU_MIN)[None, :]
    mu0 = jnp.maximum(jnp.asarray(mu_sun), _PP_MU_MIN)
    mu0 = mu0.T if mu0.ndim == 2 else mu0  # a per-direction (P, 1) sun -> (1, P)
    scatter_r, scatter_m = scatter_r.T, scatter_m.T
    ext_r, ext_m = ext_r[:, None], ext_m[:, None]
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
    return total.T


class ViewNodes:
    """Quadrature nodes along view rays (a plain container of arrays).

    Attributes (shapes ``(P, n)``): ``s`` path length (m), ``w`` weights (m),
    ``h`` altitude (m), ``mu_sun`` local sun zenith cosine, ``mu_view`` local
    view zenith cosine at each node; ``sun_up`` (scalar bool or None): the sun
    is above the local horizon everywhere along every ray, from geometry alone.
    """

    def __init__(self, s, w, h, mu_sun, mu_view, sun_up=None):
        self.s, self.w, self.h, self.mu_sun, self.mu_view = s, w, h, mu_sun, mu_view
        self.sun_up = sun_up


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

    Returns arrays of shape ``(P, n)``; the forward model uses the node-major
    ``(n, P)`` form of :func:`view_nodes_node_major` (pixels innermost, which XLA
    on CPU vectorises about 7x better).
    """
    nodes = view_nodes_node_major(
        mu_view, cos_theta, mu_sun, cluster_height, n_nodes, spherical, cluster_extinction, aerosol_extinction,
        aerosol_height,
    )
    return ViewNodes(nodes.s.T, nodes.w.T, nodes.h.T, nodes.mu_sun.T, nodes.mu_view.T, nodes.sun_up)


def view_nodes_node_major(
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
    """:func:`view_nodes` with arrays of shape ``(n, P)`` (node axis first, pixels contiguous)."""
    x, w = gauss_legendre_unit(n_nodes)
    dtype = mu_view.dtype
    x = jnp.asarray(x, dtype)[:, None]
    w = jnp.asarray(w, dtype)[:, None]
    H = cluster_height
    R = EARTH_RADIUS_M
    mu = jnp.maximum(mu_view, 0.0)[None, :]
    ct = cos_theta[None, :]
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
    # Second map: uniform in the transmittance-weighted mass. Along the ray the
    # view transmittance falls as exp(-k_view q) (q the mass fraction) while the
    # sun's rises as the node climbs out of the air: plane-parallel, the column
    # above a node is (1 - q) of the observer's, so T_sun = exp(-k_sun (1 - q))
    # and the product is exp(-k_sun) exp(-(k_view - k_sun) q): the map is exact
    # for T = exp(-k q) with k = k_view - k_sun (k_* for the least extinguished
    # band; with a low sun the far part of a ray is brighter than k_view alone says).
    k_view = cluster_extinction * L * a + aerosol_extinction * L_m
    if spherical:
        mu0 = jnp.maximum(jnp.asarray(mu_sun, dtype), 0.0)
        sun_r = H * chapman_function(R / H, mu0)
        sun_m = aerosol_height * chapman_function(R / aerosol_height, mu0)
    else:
        mu0 = jnp.maximum(jnp.asarray(mu_sun, dtype), _PP_MU_MIN)
        sun_r, sun_m = H / mu0, aerosol_height / mu0
    k_sun = cluster_extinction * sun_r + aerosol_extinction * sun_m
    # k is kept >= 1e-6 (where the map is the identity to 1e-6; selects on broadcast
    # operands do not vectorise on CPU, so no branch): a k_sun above k_view does not push
    # nodes up the ray. Measured (benchmarks.bench_forward errors, turbidity 2-6, sun
    # zenith 50/85 deg): 8 nodes 0.17-0.44 % max error (0.19-2.1 % with k = k_view); a
    # negative k helps only marginally and costs the aerosol layer at 4-6 nodes.
    k = jnp.maximum(k_view - k_sun, 1e-6)
    b = -jnp.expm1(-k)
    inv_k = 1.0 / k  # per pixel; the per-node divisions below are merged (divisions dominate the CPU cost)
    xb = x * b
    q = a * (-jnp.log1p(-xb) * inv_k)
    s = -L * jnp.log1p(-q)
    ws = w * (b * inv_k) * a * L / ((1.0 - xb) * (1.0 - q))
    sun_up = None
    if spherical:
        h = altitude_from_radius(R, mu, s, R)
        r = R + h
        mu_s = (R * mu_sun + s * ct) / r
        mu_v = (R * mu + s) / r
        # R mu_sun + s ct is linear in s: >= 0 at both ends of every ray means the sun is above the
        # local horizon at every node. Geometry only (no parameters), so under vmap over parameters
        # (MCMC walkers) the predicate stays unbatched and lax.cond really skips the other branch.
        sun_up = jnp.all(R * mu_sun + S * jnp.minimum(ct, 0.0) >= 0.0) & jnp.all(jnp.asarray(mu_sun) >= 0.0)
    else:
        h = s * mu
        mu_s = jnp.broadcast_to(jnp.asarray(mu_sun, dtype), s.shape)
        mu_v = jnp.broadcast_to(mu, s.shape)
    return ViewNodes(s, ws, h, mu_s, mu_v, sun_up)


def _reference_optical_length(nodes: ViewNodes, mu_view, H, n_sun: int):
    """Reference optical lengths (eq. 6), spherical shell, nested Gauss-Legendre (m).

    From the observer to each node (integrated node by node) plus from each node
    toward the sun to space; ``nodes`` are ``(P, n)`` (:func:`view_nodes`).
    """
    R = EARTH_RADIUS_M
    mu = jnp.maximum(mu_view, 0.0)[:, None]
    xq, wq = gauss_legendre_unit(n_sun)
    sq = nodes.s[..., None] * jnp.asarray(xq, nodes.s.dtype)
    hq = altitude_from_radius(R, mu[..., None], sq, R)
    view = jnp.sum(jnp.exp(-hq / H) * jnp.asarray(wq, nodes.s.dtype), axis=-1) * nodes.s
    sun = optical_length_to_top_quadrature(R + nodes.h, nodes.mu_sun, H, R, R + ATMOSPHERE_HEIGHT_M, n_sun)
    return view + sun


def _sum_leading(x):
    """Sum over the leading axis by pairwise halving (elementwise adds).

    XLA's CPU reduction of a short middle/leading axis (``jnp.sum(x, axis=1)``
    of a ``(B, n, P)`` array) runs about 50x slower than the same sum written
    as ``log2(n)`` elementwise additions of contiguous halves, which fuse with
    the producer and vectorise over the pixels.
    """
    while x.shape[0] > 1:
        m = x.shape[0]
        h = m // 2
        y = x[:h] + x[h : 2 * h]
        x = y if m % 2 == 0 else jnp.concatenate([y, x[2 * h :]], axis=0)
    return x[0]


def _top_lengths_up(r, mu, rho_r, rho_m, H_r, H_m):
    """Chapman optical lengths to space for ``mu >= 0`` and two scale heights sharing work (m).

    ``l_i = H_i rho_i Ch(r / H_i, mu)`` with ``p_i = sqrt(2 (1 - mu^2) H_i / r)``:
    one square root serves both species (``p ∝ sqrt(H)``).
    """
    tiny = 1e-30 if r.dtype == jnp.float64 else 1e-20
    base = jnp.sqrt(jnp.maximum(2.0 * (1.0 - mu) * (1.0 + mu) / r, tiny))
    l_r = H_r * rho_r * chapman_from_p(base * jnp.sqrt(H_r), mu)
    l_m = H_m * rho_m * chapman_from_p(base * jnp.sqrt(H_m), mu)
    return l_r, l_m


def _sun_lengths_spherical(r, mu_s, rho_r, rho_m, H_r, H_m, sun_up):
    """Optical lengths from radius ``r`` toward the sun (local cosine ``mu_s``, any sign), two species.

    Same values as :func:`optical_length_to_top_spherical` (Chapman, the
    tangent-point reflection for ``mu_s < 0``, a huge length for rays that meet
    the ground), with the density factors ``rho_i = exp(-h / H_i)`` passed in.
    When ``sun_up`` (the sun above the local horizon at every node, from the
    ray geometry: :attr:`ViewNodes.sun_up`; the usual case for a sun more than
    ~10 deg up) the downward branch is skipped at run time (``lax.cond``; same
    values, about 20 % less work in float64).
    """

    def upward(operands):
        r, mu_s, rho_r, rho_m = operands
        return _top_lengths_up(r, jnp.abs(mu_s), rho_r, rho_m, H_r, H_m)

    def any_sign(operands):
        r, mu_s, rho_r, rho_m = operands
        R = EARTH_RADIUS_M
        up_r, up_m = upward(operands)
        r_t = r * safe_sqrt(1.0 - mu_s * mu_s)
        h_t = r_t - R
        sq = jnp.sqrt(0.5 * jnp.pi * jnp.maximum(r_t, R))

        def down(H, up):
            return 2.0 * H * jnp.exp(jnp.minimum(-h_t / H, 50.0)) * sq / jnp.sqrt(H) - up

        hits_ground = (mu_s < 0) & (r_t < R)
        big_r = H_r * jnp.exp(50.0)
        big_m = H_m * jnp.exp(50.0)
        l_r = jnp.where(mu_s >= 0, up_r, jnp.where(hits_ground, big_r, down(H_r, up_r)))
        l_m = jnp.where(mu_s >= 0, up_m, jnp.where(hits_ground, big_m, down(H_m, up_m)))
        return l_r, l_m

    operands = (r, mu_s, rho_r, rho_m)
    return jax.lax.cond(sun_up, upward, any_sign, operands)


def _path_lengths(nodes: ViewNodes, mu_view, H_r, H_m, spherical: bool, sun_path: str, n_sun: int):
    """(rho_r, rho_m, l_r, l_m), each ``(n, P)``: node densities and view + sun optical lengths (m).

    ``nodes`` are node-major (:func:`view_nodes_node_major`), except for the
    nested-quadrature reference, which works on :func:`view_nodes` ``(P, n)``
    arrays and is transposed at the end.
    """
    if not spherical:
        # exact plane-parallel: l_view = H (1 - rho) / mu, l_sun = H rho / mu_sun; one expm1 per species
        mu = jnp.maximum(mu_view, _PP_MU_MIN)[None, :]
        mu0 = jnp.maximum(nodes.mu_sun, _PP_MU_MIN)
        em_r = jnp.expm1(-nodes.h / H_r)
        em_m = jnp.expm1(-nodes.h / H_m)
        rho_r, rho_m = 1.0 + em_r, 1.0 + em_m
        l_r = H_r * (rho_r / mu0 - em_r / mu)
        l_m = H_m * (rho_m / mu0 - em_m / mu)
        return rho_r, rho_m, l_r, l_m
    rho_r = jnp.exp(nodes.h * (-1.0 / H_r))  # scalar reciprocals: multiplies, not per-node divisions
    rho_m = jnp.exp(nodes.h * (-1.0 / H_m))
    if sun_path == "quadrature":
        l_r = _reference_optical_length(nodes, mu_view, H_r, n_sun)
        l_m = _reference_optical_length(nodes, mu_view, H_m, n_sun)
        return rho_r.T, rho_m.T, l_r.T, l_m.T
    # Chapman: l(0 -> s) = l(0 -> top) - l(s -> top) along the (upward) view ray, plus the sun path
    R = EARTH_RADIUS_M
    r = R + nodes.h
    mu0 = jnp.maximum(mu_view, 0.0)[None, :]
    one = jnp.ones_like(mu0)
    top0_r, top0_m = _top_lengths_up(jnp.full_like(mu0, R), mu0, one, one, H_r, H_m)
    tops_r, tops_m = _top_lengths_up(r, jnp.clip(nodes.mu_view, 0.0, 1.0), rho_r, rho_m, H_r, H_m)
    sun_r, sun_m = _sun_lengths_spherical(r, nodes.mu_sun, rho_r, rho_m, H_r, H_m, nodes.sun_up)
    l_r = jnp.maximum(top0_r - tops_r, 0.0) + sun_r
    l_m = jnp.maximum(top0_m - tops_m, 0.0) + sun_m
    return rho_r, rho_m, l_r, l_m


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
    differentiate_nodes: bool = True,
) -> Float[Array, "P B"]:
    """Single in-scattering (eqs. 13-14 with exponential density) by quadrature, in 1/sr.

    ``sca_*``/``ext_*`` are sea-level scattering/extinction coefficients per band
    (1/m); ``phase_*`` phase function values per direction (1/sr). ``sun_path``
    is ``"chapman"`` (analytic, spherical), ``"quadrature"`` (nested, the
    reference) or ignored for plane-parallel (exact analytic). Directions below
    the horizon (``mu_view < 0``) return 0.

    With ``differentiate_nodes=False`` the node placement (which depends on the
    extinction through the transmittance-weighted map) is held fixed under
    differentiation: values are unchanged, and derivatives are those of the
    quadrature rule with frozen nodes, i.e. the same quadrature applied to the
    integrand's derivative. They differ from the exact derivative of the
    computed value by the order of the quadrature error, and cost about 6x less
    (the tangent no longer flows through every node's geometry); the fitting
    package uses this for its Jacobians.

    The node loop is written with the pixel axis innermost
    (``(B, n, P)`` -> sum over ``n``) so XLA vectorises over pixels, not over
    the 3 bands.
    """
    make_nodes = view_nodes if (spherical and sun_path == "quadrature") else view_nodes_node_major
    placement = (height_r, jnp.min(ext_r), jnp.min(ext_m), height_m)
    if not differentiate_nodes:
        placement = jax.lax.stop_gradient(placement)
    h_c, k_r, k_m, h_m = placement
    nodes = make_nodes(mu_view, cos_theta, mu_sun, h_c, n_nodes, spherical, k_r, k_m, h_m)
    rho_r, rho_m, l_r, l_m = _path_lengths(nodes, mu_view, height_r, height_m, spherical, sun_path, n_sun)
    w = nodes.w if make_nodes is view_nodes_node_major else nodes.w.T
    wr = rho_r * w
    wm = rho_m * w
    tau = ext_r[:, None, None] * l_r + ext_m[:, None, None] * l_m  # (B, n, P)
    if extra_sun_tau is not None:
        tau = tau + jnp.transpose(extra_sun_tau, (2, 1, 0))
    trans = jnp.moveaxis(jnp.exp(-jnp.minimum(tau, 80.0)), 1, 0)  # (n, B, P)
    sum_r = _sum_leading(wr[:, None, :] * trans)  # (B, P)
    sum_m = _sum_leading(wm[:, None, :] * trans)
    out = (sum_r * sca_r[:, None] * phase_r + sum_m * sca_m[:, None] * phase_m).T
    return jnp.where((mu_view >= -HORIZON_TOLERANCE)[:, None], out, 0.0)
