"""The view-node map: quadrature nodes along view rays and the optical lengths at them.

Nodes are Gauss-Legendre on ``[0, 1]`` mapped twice: exponentially toward the
ground (uniform in the density mass along the ray) and then uniform in the
transmittance-weighted mass, so long, nearly horizontal rays keep their nodes
where the light comes from. At each node :func:`path_lengths` gives the
density factors and the eq. (6) optical lengths (view segment plus sun path:
Chapman, nested quadrature, or exact plane-parallel). Lengths in m.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._constants import ATMOSPHERE_HEIGHT_M, EARTH_RADIUS_M, PLANE_PARALLEL_MU_MIN
from ._fusion import computed_once
from ._geometry import altitude_from_radius, ray_length_to_top
from ._numerics import log_one_minus, safe_sqrt
from ._optical import chapman_from_p, chapman_function, gauss_legendre_unit, optical_length_to_top_quadrature

__all__ = ["ViewNodes", "view_nodes", "view_nodes_node_major", "ViewRayTerms", "view_ray_terms",
           "view_nodes_from_ray_terms", "path_lengths", "sun_lengths_spherical",
           "top_lengths_up", "observer_top_lengths", "view_columns"]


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
    terms = view_ray_terms(mu_view, mu_sun, cluster_height, spherical, cluster_extinction, aerosol_extinction,
                           aerosol_height)
    return view_nodes_from_ray_terms(terms, cos_theta, mu_sun, n_nodes, spherical)


class ViewRayTerms(NamedTuple):
    """The per-ray part of the view-node map (:func:`view_ray_terms`), each ``(1, P)``.

    ``mu`` the view zenith cosine as the map uses it (clipped at 0; plane-parallel at
    ``PLANE_PARALLEL_MU_MIN``), ``length`` the density length ``L`` (m), ``reach`` the ray's length
    to the top of the atmosphere (m), ``b = 1 - exp(-k)``, ``q_scale = a / k`` and
    ``w_scale = a b L / k`` (m), with ``a`` the density mass fraction below the top and ``k`` the
    transmittance exponent of the second map.
    """

    mu: Array
    length: Array
    reach: Array
    b: Array
    q_scale: Array
    w_scale: Array


def view_ray_terms(
    mu_view: Float[Array, " P"],
    mu_sun: Float[ArrayLike, ""],
    cluster_height: Float[ArrayLike, ""],
    spherical: bool,
    cluster_extinction: Float[ArrayLike, ""] = 0.0,
    aerosol_extinction: Float[ArrayLike, ""] = 0.0,
    aerosol_height: Float[ArrayLike, ""] = 1200.0,
) -> ViewRayTerms:
    """The per-ray quantities of :func:`view_nodes`' two maps (arguments as there): computed once per ray,
    so a tiled kernel can compute them over the whole frame and pass them to its tiles."""
    dtype = mu_view.dtype
    H = cluster_height
    R = EARTH_RADIUS_M
    mu = jnp.maximum(mu_view, 0.0)[None, :]
    if spherical:
        S = ray_length_to_top(R, mu, R + ATMOSPHERE_HEIGHT_M)
        L = H * chapman_function(R / H, mu)
        L_m = aerosol_height * chapman_function(R / aerosol_height, mu)
    else:
        mu = jnp.maximum(mu, PLANE_PARALLEL_MU_MIN)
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
    # k_view = cluster_extinction L a + aerosol_extinction L_m
    if spherical:
        mu_sun_c = jnp.maximum(jnp.asarray(mu_sun, dtype), 0.0)
        sun_r = H * chapman_function(R / H, mu_sun_c)
        sun_m = aerosol_height * chapman_function(R / aerosol_height, mu_sun_c)
    else:
        mu_sun_c = jnp.maximum(jnp.asarray(mu_sun, dtype), PLANE_PARALLEL_MU_MIN)
        sun_r, sun_m = H / mu_sun_c, aerosol_height / mu_sun_c
    # k_sun = cluster_extinction sun_r + aerosol_extinction sun_m
    # k is kept >= 1e-6 (where the map is the identity to 1e-6; selects on broadcast
    # operands do not vectorise on CPU, so no branch): a k_sun above k_view does not push
    # nodes up the ray. Measured (benchmarks.bench_forward errors, turbidity 2-6, sun
    # zenith 50/85 deg): 8 nodes 0.17-0.44 % max error (0.19-2.1 % with k = k_view); a
    # negative k helps only marginally and costs the aerosol layer at 4-6 nodes.
    #
    # k_view - k_sun is formed per species, from the differences of the path lengths (as the difference
    # of the two sums it cancelled catastrophically for a view at the sun under an opaque aerosol: sums
    # of 1e5 whose ulp is 0.008), into a buffer of its own (``computed_once``; XLA on CPU drops
    # optimization barriers before fusing): b and q_scale must see the same k (q = -log(1 - x b) a / k
    # < a needs b = 1 - exp(-k)). XLA had computed k in the two consumers' fusions with different
    # contractions, 2e-3 in one and the 1e-6 floor in the other, for a view at the sun: q passed 1 and
    # the second map's log gave NaN (float32, LLVM's optimizations off).
    k = computed_once(lambda k_r, l_r, k_m, l_m: jnp.maximum(k_r * l_r + k_m * l_m, 1e-6),
                      (cluster_extinction, L * a - sun_r, aerosol_extinction, L_m - sun_m),
                      jnp.ravel(mu_sun_c)[0])
    b = -jnp.expm1(-k)
    q_scale = a / k  # per ray; the per-node divisions of the maps are merged (divisions dominate the CPU cost)
    return ViewRayTerms(mu, L, S, b, q_scale, q_scale * b * L)


def view_nodes_from_ray_terms(terms: ViewRayTerms, cos_theta: Float[Array, " P"], mu_sun: Float[ArrayLike, ""],
                              n_nodes: int, spherical: bool) -> ViewNodes:
    """:func:`view_nodes_node_major` from its per-ray terms (:func:`view_ray_terms`): ``(n, P)`` arrays."""
    x, w = gauss_legendre_unit(n_nodes)
    dtype = terms.mu.dtype
    x = jnp.asarray(x, dtype)[:, None]
    w = jnp.asarray(w, dtype)[:, None]
    R = EARTH_RADIUS_M
    mu, L = terms.mu, terms.length
    ct = cos_theta[None, :]

    # the nodes' positions and weights into buffers of their own (``computed_once``): fused into their consumers,
    # the two logs behind ``s`` were recomputed in each consumer's loop (six of the float64 fit residual's node
    # loops held one; its forward 14.2 -> 8.2 ms, the 512 x 512 float32 8-node frame 49.4 -> 43.0 ms, same
    # values; ad hoc, alternating processes, AMD EPYC VM)
    def positions(b, q_scale, w_scale, L):
        xb = x * b
        # log(1 - y) as log_one_minus: the accuracy of log1p(-y) at the cost of a log (XLA's CPU log1p is
        # about twice that)
        q = -log_one_minus(xb) * q_scale
        return -L * log_one_minus(q), w * w_scale / ((1.0 - xb) * (1.0 - q))

    s, ws = computed_once(positions, (terms.b, terms.q_scale, terms.w_scale, L), jnp.ravel(L)[0])
    sun_up = None
    if spherical:
        h = altitude_from_radius(R, mu, s, R)
        inv_r = 1.0 / (R + h)  # one division for both local cosines
        mu_sun_node = (R * mu_sun + s * ct) * inv_r
        mu_view_node = (R * mu + s) * inv_r
        # R mu_sun + s ct is linear in s: >= 0 at both ends of every ray means the sun is above the
        # local horizon at every node. Geometry only (no parameters), so under vmap over parameters
        # (MCMC walkers) the predicate stays unbatched and lax.cond really skips the other branch.
        sun_up = jnp.all(R * mu_sun + terms.reach * jnp.minimum(ct, 0.0) >= 0.0) & jnp.all(jnp.asarray(mu_sun) >= 0.0)
    else:
        h = s * mu
        mu_sun_node = jnp.broadcast_to(jnp.asarray(mu_sun, dtype), s.shape)
        mu_view_node = jnp.broadcast_to(mu, s.shape)
    return ViewNodes(s, ws, h, mu_sun_node, mu_view_node, sun_up)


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


def top_lengths_up(r, mu, rho_r, rho_m, H_r, H_m):
    """Chapman optical lengths to space for ``mu >= 0`` and two scale heights sharing work (m).

    ``l_i = H_i rho_i Ch(r / H_i, mu)`` with ``p_i = sqrt(2 (1 - mu^2) H_i / r)``:
    one square root serves both species (``p ∝ sqrt(H)``).
    """
    tiny = 1e-30 if r.dtype == jnp.float64 else 1e-20
    base = jnp.sqrt(jnp.maximum(2.0 * (1.0 - mu) * (1.0 + mu) / r, tiny))
    l_r = H_r * rho_r * chapman_from_p(base * jnp.sqrt(H_r), mu)
    l_m = H_m * rho_m * chapman_from_p(base * jnp.sqrt(H_m), mu)
    return l_r, l_m


def observer_top_lengths(mu_up, H_r, H_m):
    """Chapman optical lengths (m) from the observer (radius ``R``) to space along views of zenith cosine
    ``mu_up >= 0``, both species (densities 1 at the observer)."""
    one = jnp.ones_like(mu_up)
    return top_lengths_up(jnp.full_like(mu_up, EARTH_RADIUS_M), mu_up, one, one, H_r, H_m)


def view_columns(nodes: ViewNodes, top0_r, top0_m, rho_r, rho_m, H_r, H_m):
    """Optical lengths (m) from the observer to each node along the (upward) view ray, both species:
    ``l(0 -> top) - l(node -> top)`` (Chapman from both ends; ``top0_*`` from :func:`observer_top_lengths`,
    ``rho_i`` the node densities), clipped at 0 against rounding near the observer."""
    tops_r, tops_m = top_lengths_up(EARTH_RADIUS_M + nodes.h, jnp.clip(nodes.mu_view, 0.0, 1.0), rho_r, rho_m,
                                    H_r, H_m)
    return jnp.maximum(top0_r - tops_r, 0.0), jnp.maximum(top0_m - tops_m, 0.0)


def sun_lengths_spherical(r, mu_sun, rho_r, rho_m, H_r, H_m, sun_up):
    """Optical lengths from radius ``r`` toward the sun (local cosine ``mu_sun``, any sign), two species.

    Same values as :func:`optical_length_to_top_spherical` (Chapman, the
    tangent-point reflection for ``mu_sun < 0``, a huge length for rays that meet
    the ground), with the density factors ``rho_i = exp(-h / H_i)`` passed in.
    When ``sun_up`` (the sun above the local horizon at every node, from the
    ray geometry: :attr:`ViewNodes.sun_up`; the usual case for a sun more than
    ~10 deg up) the downward branch is skipped at run time (``lax.cond``; same
    values, about 20 % less work in float64).
    """

    def upward(operands):
        r, mu_sun, rho_r, rho_m = operands
        return top_lengths_up(r, jnp.abs(mu_sun), rho_r, rho_m, H_r, H_m)

    def any_sign(operands):
        r, mu_sun, rho_r, rho_m = operands
        R = EARTH_RADIUS_M
        up_r, up_m = upward(operands)
        r_t = r * safe_sqrt(1.0 - mu_sun * mu_sun)
        h_t = r_t - R
        sq = jnp.sqrt(0.5 * jnp.pi * jnp.maximum(r_t, R))

        def down(H, up):
            return 2.0 * H * jnp.exp(jnp.minimum(-h_t / H, 50.0)) * sq / jnp.sqrt(H) - up

        hits_ground = (mu_sun < 0) & (r_t < R)
        big_r = H_r * jnp.exp(50.0)
        big_m = H_m * jnp.exp(50.0)
        l_r = jnp.where(mu_sun >= 0, up_r, jnp.where(hits_ground, big_r, down(H_r, up_r)))
        l_m = jnp.where(mu_sun >= 0, up_m, jnp.where(hits_ground, big_m, down(H_m, up_m)))
        return l_r, l_m

    operands = (r, mu_sun, rho_r, rho_m)
    return jax.lax.cond(sun_up, upward, any_sign, operands)


def path_lengths(nodes: ViewNodes, mu_view, H_r, H_m, spherical: bool, sun_path: str, n_sun: int):
    """(rho_r, rho_m, l_r, l_m), each ``(n, P)``: node densities and view + sun optical lengths (m).

    ``nodes`` are node-major (:func:`view_nodes_node_major`), except for the
    nested-quadrature reference, which works on :func:`view_nodes` ``(P, n)``
    arrays and is transposed at the end.
    """
    if not spherical:
        # exact plane-parallel: l_view = H (1 - rho) / mu, l_sun = H rho / mu_sun; one expm1 per species
        mu = jnp.maximum(mu_view, PLANE_PARALLEL_MU_MIN)[None, :]
        mu_sun_c = jnp.maximum(nodes.mu_sun, PLANE_PARALLEL_MU_MIN)
        em_r = jnp.expm1(-nodes.h / H_r)
        em_m = jnp.expm1(-nodes.h / H_m)
        rho_r, rho_m = 1.0 + em_r, 1.0 + em_m
        l_r = H_r * (rho_r / mu_sun_c - em_r / mu)
        l_m = H_m * (rho_m / mu_sun_c - em_m / mu)
        return rho_r, rho_m, l_r, l_m
    rho_r = jnp.exp(nodes.h * (-1.0 / H_r))  # scalar reciprocals: multiplies, not per-node divisions
    rho_m = jnp.exp(nodes.h * (-1.0 / H_m))
    if sun_path == "quadrature":
        l_r = _reference_optical_length(nodes, mu_view, H_r, n_sun)
        l_m = _reference_optical_length(nodes, mu_view, H_m, n_sun)
        return rho_r.T, rho_m.T, l_r.T, l_m.T
    # Chapman: l(0 -> s) = l(0 -> top) - l(s -> top) along the (upward) view ray, plus the sun path
    top0_r, top0_m = observer_top_lengths(jnp.maximum(mu_view, 0.0)[None, :], H_r, H_m)
    view_r, view_m = view_columns(nodes, top0_r, top0_m, rho_r, rho_m, H_r, H_m)
    sun_r, sun_m = sun_lengths_spherical(EARTH_RADIUS_M + nodes.h, nodes.mu_sun, rho_r, rho_m, H_r, H_m, nodes.sun_up)
    return rho_r, rho_m, view_r + sun_r, view_m + sun_m
