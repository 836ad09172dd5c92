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

from ._constants import EARTH_RADIUS_M, HORIZON_TOLERANCE, PLANE_PARALLEL_MU_MIN
from ._node_sums import band_sums, band_sums_buffered
from ._numerics import one_minus_exp_over_x, sum_leading
from ._sun_path_fit import FIT_MU_MIN, evaluate_sun_path_fit, local_sun_cosine_bounds, sun_path_fit
from ._view_nodes import (
    observer_top_lengths,
    path_lengths,
    sun_lengths_spherical,
    view_columns,
    view_nodes,
    view_nodes_from_ray_terms,
    view_nodes_node_major,
    view_ray_terms,
)

__all__ = [
    "radiance_along_ray",
    "sky_radiance_from_inscattering",
    "inscattering_constant_density",
    "inscattering_plane_parallel_layers",
    "inscattering_quadrature",
    "inscattering_spherical",
    "TILE_PIXELS",
    "HORIZON_TOLERANCE",
]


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
    mu = jnp.maximum(mu_view, PLANE_PARALLEL_MU_MIN)[None, :]
    mu_sun_c = jnp.maximum(jnp.asarray(mu_sun), PLANE_PARALLEL_MU_MIN)
    mu_sun_c = mu_sun_c.T if mu_sun_c.ndim == 2 else mu_sun_c  # a per-direction (P, 1) sun -> (1, P)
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
        sun = (ext_r * above(z, height_r) + ext_m * above(z, height_m)) / mu_sun_c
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


def inscattering_quadrature(
    mu_view: Float[Array, " P"],
    cos_theta: Float[Array, " P"],
    mu_sun: Float[ArrayLike, ""],
    phase_r: Float[Array, " P"],
    phase_m: Float[Array, "P ..."],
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
    (1/m); ``phase_*`` phase function values per direction (1/sr; ``phase_m`` may be (P, B), one value
    per band, as the Mie table's). ``sun_path``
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
    nested = spherical and sun_path == "quadrature"
    if nested and mu_view.shape[0] > 2 * NESTED_TILE_PIXELS:
        # the nested rule's (P, n, n_sun) intermediates, tile by tile (each pixel's integral is its own)
        per_pixel = (mu_view, cos_theta, phase_r, phase_m, jnp.broadcast_to(mu_sun, mu_view.shape), extra_sun_tau)

        def tile(args):
            mv, ct, pr, pm, ms, extra = args
            return inscattering_quadrature(mv, ct, ms, pr, pm, sca_r, sca_m, ext_r, ext_m, height_r, height_m,
                                           n_nodes=n_nodes, spherical=spherical, sun_path=sun_path, n_sun=n_sun,
                                           extra_sun_tau=extra, differentiate_nodes=differentiate_nodes)

        return _map_pixel_tiles(tile, per_pixel, NESTED_TILE_PIXELS)
    make_nodes = view_nodes if nested else view_nodes_node_major
    placement = (height_r, jnp.min(ext_r), jnp.min(ext_m), height_m)
    if not differentiate_nodes:
        placement = jax.lax.stop_gradient(placement)
    h_c, k_r, k_m, h_m = placement
    nodes = make_nodes(mu_view, cos_theta, mu_sun, h_c, n_nodes, spherical, k_r, k_m, h_m)
    rho_r, rho_m, l_r, l_m = path_lengths(nodes, mu_view, height_r, height_m, spherical, sun_path, n_sun)
    w = nodes.w if make_nodes is view_nodes_node_major else nodes.w.T
    wr = rho_r * w
    wm = rho_m * w
    if extra_sun_tau is None:
        sum_r, sum_m = band_sums(ext_r, ext_m, wr, wm, l_r, l_m)  # (B, P)
    else:
        tau = ext_r[:, None, None] * l_r + ext_m[:, None, None] * l_m + jnp.transpose(extra_sun_tau, (2, 1, 0))
        trans = jnp.moveaxis(jnp.exp(-jnp.minimum(tau, 80.0)), 1, 0)  # (n, B, P)
        sum_r = sum_leading(wr[:, None, :] * trans)  # (B, P)
        sum_m = sum_leading(wm[:, None, :] * trans)
    phase_m = phase_m.T if phase_m.ndim == 2 else phase_m  # (P, B) per band -> (B, P)
    out = (sum_r * sca_r[:, None] * phase_r + sum_m * sca_m[:, None] * phase_m).T
    return jnp.where((mu_view >= -HORIZON_TOLERANCE)[:, None], out, 0.0)


#: Pixels per ``lax.map`` tile of :func:`inscattering_spherical` (the tile's per-node arrays stay in cache).
TILE_PIXELS = 4096
#: Pixels per ``lax.map`` tile of :func:`inscattering_quadrature`'s nested sun-path rule (its (P, n, n_sun)
#: intermediates: 8 x 256 x 128 float64 is 2 MB).
NESTED_TILE_PIXELS = 8


def _map_pixel_tiles(fn, per_pixel, tile_pixels: int, axis: int = 0):
    """``fn`` (``lax.map``) over tiles of ``tile_pixels`` pixels; the pixel axis is ``axis`` (0 or -1) of every
    array in the pytree ``per_pixel`` (None entries stay None) and of ``fn``'s result.

    Pads with the last pixel and drops the padding from the result.
    """
    n = jax.tree.leaves(per_pixel)[0].shape[axis]
    n_tiles = -(-n // tile_pixels)
    pad = n_tiles * tile_pixels - n
    tile_axis = axis if axis < 0 else axis + 1  # the pixel axis of a stacked (n_tiles, ...) array

    def tiles(x):  # pixels last, padded, split into (n_tiles, ..., tile), the pixel axis put back at ``axis``
        x = jnp.moveaxis(x, axis, -1)
        x = jnp.concatenate([x, jnp.repeat(x[..., -1:], pad, axis=-1)], axis=-1) if pad else x
        x = jnp.moveaxis(x.reshape(x.shape[:-1] + (n_tiles, tile_pixels)), -2, 0)
        return jnp.moveaxis(x, -1, tile_axis)

    out = jnp.moveaxis(jax.lax.map(fn, jax.tree.map(tiles, tuple(per_pixel))), tile_axis, -1)  # (n_tiles, ..., tile)
    out = jnp.moveaxis(out, 0, -2)
    out = out.reshape(out.shape[:-2] + (n_tiles * tile_pixels,))[..., :n]
    return jnp.moveaxis(out, -1, axis)


def _spherical_tile(cos_theta, phase_r, phase_m, ray, top0_r, top0_m, mu_sun, sca_r, sca_m, ext_r, ext_m, H_r, H_m,
                    sun_fit, n_nodes):
    """:func:`inscattering_spherical` on one tile: (B, P) radiance, channel-major.

    ``ray``: the tile's :class:`ViewRayTerms`; ``top0_*`` (1, P): the Chapman columns from the observer
    to space along the view; ``sun_fit``: the frame's sun-path fit (:func:`sun_path_fit`), or None for
    the exact Chapman sun path.
    """
    R = EARTH_RADIUS_M
    nodes = view_nodes_from_ray_terms(ray, cos_theta, mu_sun, n_nodes, True)
    rho_r = jnp.exp(nodes.h * (-1.0 / H_r))
    rho_m = jnp.exp(nodes.h * (-1.0 / H_m))
    # view columns from the observer to each node: Chapman to the top from both ends (as inscattering_quadrature;
    # the Gauss-Legendre integration matrix of the nodes' own densities is cheaper but, measured against the
    # converged reference, less accurate for the steep aerosol profile: 6 nodes 0.58 -> 3.1 %, turbidity 6)
    view_r, view_m = view_columns(nodes, top0_r, top0_m, rho_r, rho_m, H_r, H_m)
    if sun_fit is None:
        sun_r, sun_m = sun_lengths_spherical(R + nodes.h, nodes.mu_sun, rho_r, rho_m, H_r, H_m, nodes.sun_up)
    else:  # the local sun cosines lie in the fit's range (local_sun_cosine_bounds); the clip guards rounding
        inv_mu = 1.0 / jnp.maximum(nodes.mu_sun, sun_fit.mu_lo)
        sun_r, sun_m = evaluate_sun_path_fit(sun_fit, nodes.h, inv_mu, rho_r, rho_m, H_r, H_m)
    # the channel-independent per-node quantities behind a barrier (on CPU XLA drops it before fusion; copying
    # them into buffers through a conditional was slower in an ad-hoc A/B, so it stays a barrier)
    wr, wm, tau_r, tau_m = jax.lax.optimization_barrier((rho_r * nodes.w, rho_m * nodes.w, view_r + sun_r,
                                                         view_m + sun_m))
    sum_r, sum_m = band_sums_buffered(ext_r, ext_m, wr, wm, tau_r, tau_m, mu_sun)  # (B, P)
    return sum_r * sca_r[:, None] * phase_r + sum_m * sca_m[:, None] * phase_m


def inscattering_spherical(
    mu_view: Float[Array, " P"],
    cos_theta: Float[Array, " P"],
    mu_sun: Float[ArrayLike, ""],
    phase_r: Float[Array, " P"],
    phase_m: Float[Array, "P ..."],
    sca_r: Float[Array, " B"],
    sca_m: Float[Array, " B"],
    ext_r: Float[Array, " B"],
    ext_m: Float[Array, " B"],
    height_r: Float[ArrayLike, ""],
    height_m: Float[ArrayLike, ""],
    *,
    n_nodes: int,
    differentiate_nodes: bool = True,
    tile_pixels: int = TILE_PIXELS,
) -> Float[Array, "P B"]:
    """Spherical single in-scattering with the Chapman sun path (eqs. 13-14, exponential density), 1/sr: fast.

    The default model's kernel: the physics, arguments and view nodes of :func:`inscattering_quadrature`
    (spherical, ``sun_path="chapman"``, one sun ``mu_sun``; the same values to the sun-path fit's
    1e-5), computed with

    * the sun-path columns from a 2 x 3 Chebyshev fit of the Chapman function (``sun_path_fit``), built
      once per call over every local sun zenith cosine a ray from the ground can meet below the top of
      the atmosphere (``local_sun_cosine_bounds``: the sun's zenith angle +- 10.1 deg); the exact
      Chapman form when that range reaches below ``FIT_MU_MIN`` (a sun lower than 68.4 deg);
    * the per-ray terms of the node map (``view_ray_terms``) and the columns from the observer to space
      computed in each tile (over the whole frame they were a pass over memory that the render's parts,
      called from one thread per core, shared);
    * the channel-independent node quantities computed once per node, then every band in one pass of
      ``exp`` over (nodes, bands, pixels), into a buffer of its own (``band_sums_buffered``);
    * pixels in tiles of ``tile_pixels`` (``lax.map``) when there are more than twice that; a tile with no
      view above the horizon is 0 without computing (``render`` packs a frame's dark pixels into such tiles).

    Directions below the horizon (``mu_view < 0``) return 0.
    """
    dtype = mu_view.dtype
    n = mu_view.shape[0]
    phase_m = phase_m.T if phase_m.ndim == 2 else phase_m[None, :]  # (B or 1, P)
    placement = (height_r, jnp.min(ext_r), jnp.min(ext_m), height_m)
    if not differentiate_nodes:
        placement = jax.lax.stop_gradient(placement)
    h_c, k_r, k_m, h_m = placement
    mu_sun = jnp.asarray(mu_sun, dtype)
    # the per-ray terms in each tile: over the whole frame (before the tiles) they cost the same in one call, but
    # were passes over memory that the parts of a render called from several threads shared (ad hoc, 512 x 512
    # RGB, 8 nodes, parts from 2 threads: 21.0-25.1 -> 19.4-19.7 ms; one call 26.9-28.8 -> 27.0-30.0 ms)
    consts = (mu_sun, sca_r, sca_m, ext_r, ext_m, height_r, height_m)

    def with_rays(cos_theta, phase_r, phase_m, mu_view):
        ray = view_ray_terms(mu_view, mu_sun, h_c, True, k_r, k_m, h_m)
        top0_r, top0_m = observer_top_lengths(ray.mu, height_r, height_m)
        return cos_theta, phase_r, phase_m, ray, top0_r, top0_m

    per_pixel = (cos_theta, phase_r, phase_m, mu_view)
    # the sun-path fit, once per frame, over every local sun cosine the frame's rays can reach (geometry only: under
    # vmap over parameters the choice stays a real branch)
    mu_lo, mu_hi = local_sun_cosine_bounds(jax.lax.stop_gradient(mu_sun))

    def frame(sun_fit):
        if n <= 2 * tile_pixels:
            return _spherical_tile(*with_rays(*per_pixel), *consts, sun_fit, n_nodes)

        def tile(a):  # a tile with no view above the horizon is 0 without computing (``render`` packs them last)
            _, _, _, tile_mu_view = a  # as per_pixel
            return jax.lax.cond(jnp.any(tile_mu_view >= -HORIZON_TOLERANCE),
                                lambda a: _spherical_tile(*with_rays(*a), *consts, sun_fit, n_nodes),
                                lambda a: jnp.zeros((sca_r.shape[0], tile_mu_view.shape[0]), dtype), a)

        # (..., P) arrays, (B, P) result
        return _map_pixel_tiles(tile, per_pixel, tile_pixels, axis=-1)

    def fitted(operands):
        lo = jnp.maximum(mu_lo, FIT_MU_MIN)
        return frame(sun_path_fit(height_r, height_m, lo, jnp.maximum(mu_hi, lo + 1e-3), dtype))

    out = jax.lax.cond(mu_lo >= FIT_MU_MIN, fitted, lambda operands: frame(None), None)
    out = out.T.astype(dtype)
    return jnp.where((mu_view >= -HORIZON_TOLERANCE)[:, None], out, 0.0)
