"""The sky-view table: single-scattered radiance precomputed on a (view zenith, relative azimuth) grid.

For a fixed sun and parameters the in-scattered radiance factors as

``L_c(v) = P_R(theta) A_R,c(mu_v, phi) + P_M(theta) A_M,c(mu_v, phi)``,

with ``theta`` the scattering angle, ``phi`` the azimuth relative to the sun
and ``A_i`` the phase-free path integrals (band sums already weighted into the
output channels; the phase functions do not depend on wavelength). The ``A``
are smooth even functions of ``phi``, so they are tabulated on a grid uniform
in ``u = sqrt(mu_v)`` (nodes crowd the horizon, where the path integrals turn
fastest) and in ``c = cos(phi)``, and interpolated bilinearly; the phase
functions, which carry the aerosol forward peak around the sun, are evaluated
exactly per pixel. Building the table is one forward-model call on
``n_zenith x 3`` directions (at ``table_nodes`` view nodes, more than a direct
render would afford: each row at 3 Chebyshev points of ``cos(phi)``, its columns
the quadratic through them); a lookup costs a few multiply-adds and two gathers
of neighbouring entries per pixel.

With multiple scattering (``model.multiple_scattering``, the default for photos) the SOS field
is solved once with the table (:func:`atmos_jax.solve_multiple_scattering`) and added at every
looked-up direction (:func:`atmos_jax.multiple_scattering_at`: its own (elevation, azimuth) table,
``atmos_jax._sos_views``), exactly as ``sky_radiance`` adds it; :func:`render_rows` does the same.
Limitations: phase functions evaluated with the table's parameters (rebuild the table when
``params`` change; the table build is differentiable); ``integration="quadrature"``.

Example:
    >>> import jax.numpy as jnp
    >>> from atmos_jax import Model, Params, sun_direction
    >>> table = build_skyview(sun_direction(60.0, 180.0), Params(), Model())
    >>> skyview_radiance(table, jnp.array([[0.0, 0.0, 1.0]])).shape
    (1, 3)
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._band_optics import band_coefficients, band_wavelengths_m, ozone_air_mass, ozone_tau, phase_values, solar_factor
from ._bilinear import bilinear_lookup
from ._constants import HORIZON_TOLERANCE
from ._fusion import computed_once
from ._node_sums import band_sums
from ._numerics import dot3, float_array, safe_sqrt
from ._sky import multiple_scattering_at, solve_multiple_scattering
from ._view_nodes import path_lengths, view_nodes_node_major

__all__ = ["SkyViewTable", "build_skyview", "skyview_radiance", "render_skyview", "render_rows", "ROW_POINTS"]


#: Chebyshev points in ``cos(phi)`` (equivalently ``q = view . sun``) per row of :func:`render_rows` and of the
#: sky-view table's build.
ROW_POINTS = 3


class SkyViewTable(eqx.Module):
    """Tabulated phase-free path integrals for one sun and one parameter set.

    Attributes:
        a_r, a_m: ``(n_zenith, n_azimuth, C)`` Rayleigh and aerosol factors (per channel).
        sun_dir: (3,) unit vector toward the sun.
        params: the ``Params`` used (the phase functions need ``p_n``, ``g``).
        model: the static ``Model`` (phase function choices, channels).
        ms_field: the multiple-scattering field (``MultipleScatteringField``) added at every lookup, or
            None when ``model.multiple_scattering`` is ``"none"``.
    """

    a_r: Float[Array, "nz na C"]
    a_m: Float[Array, "nz na C"]
    sun_dir: Float[Array, "3"]
    params: object
    model: object = eqx.field(static=True)
    ms_field: object = None


def _grid(n_zenith: int, n_azimuth: int, dtype):
    u = jnp.linspace(0.0, 1.0, n_zenith, dtype=dtype)  # u = sqrt(mu)
    c = jnp.linspace(-1.0, 1.0, n_azimuth, dtype=dtype)  # cos(relative azimuth)
    return u, c


def _sun_frame(sun_dir):
    """Horizontal unit vector toward the sun's azimuth (x east, y north) and its perpendicular."""
    sh = sun_dir[:2]
    n = jnp.sqrt(jnp.sum(sh * sh))
    ok = n > 1e-9
    e = jnp.where(ok, sh / jnp.where(ok, n, 1.0), jnp.array([0.0, 1.0], sun_dir.dtype))
    return e, jnp.stack([-e[1], e[0]])


def _phase_free(view_dirs, sun_dir, params, model):
    """(A_R, A_M) per direction and channel: the sums of ``inscattering_quadrature`` without phases."""
    dtype = view_dirs.dtype
    wavelength_m = band_wavelengths_m(model, dtype)
    sca_r, sca_m, ext_r, ext_m = band_coefficients(params, model, wavelength_m)
    mu_v = view_dirs[:, 2]
    cos_t = jnp.clip(dot3(view_dirs, sun_dir), -1.0, 1.0)
    hr, hm = params.rayleigh_scale_height, params.aerosol_scale_height
    spherical = model.geometry == "spherical"
    nodes = view_nodes_node_major(mu_v, cos_t, sun_dir[2], hr, model.nodes, spherical, jnp.min(ext_r),
                                  jnp.min(ext_m), hm)
    rho_r, rho_m, l_r, l_m = path_lengths(nodes, mu_v, hr, hm, spherical, "chapman", model.sun_nodes)
    sum_r, sum_m = band_sums(ext_r, ext_m, rho_r * nodes.w, rho_m * nodes.w, l_r, l_m)  # (B, P)
    a_r, a_m = (sum_r * sca_r[:, None]).T, (sum_m * sca_m[:, None]).T  # (P, B)
    band = jnp.ones_like(wavelength_m)
    tau_o3 = ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        band = band * jnp.exp(-tau_o3 * ozone_air_mass(sun_dir[2], model.geometry))
    solar = solar_factor(model, dtype)
    if solar is not None:
        band = band * solar
    weights = model.channel_weights()
    above = (mu_v >= -HORIZON_TOLERANCE)[:, None]
    a_r, a_m = jnp.where(above, a_r * band, 0.0), jnp.where(above, a_m * band, 0.0)
    if weights is not None:
        w = jnp.asarray(weights.T, dtype)
        a_r, a_m = a_r @ w, a_m @ w
    return a_r, a_m


def _row_coefficients(mu_v, sun_dir, params, model, n_points: int):
    """(Z, n_points, 2C) coefficients ``c_k`` of ``A(cos phi) = sum_k c_k cos(phi)^k`` along rows of view zenith
    cosine ``mu_v`` (Z,): ``A_R`` then ``A_M`` per channel, from ``n_points`` Chebyshev points of ``cos(phi)``."""
    dtype = mu_v.dtype
    n_rows = mu_v.shape[0]
    sin_v = safe_sqrt(1.0 - mu_v * mu_v)
    y = np.cos(np.pi * (np.arange(n_points) + 0.5) / n_points)  # Chebyshev points = cos(phi) of the samples
    e, f = _sun_frame(sun_dir)
    horiz = jnp.asarray(y, dtype)[:, None] * e + jnp.asarray(np.sqrt(1.0 - y * y), dtype)[:, None] * f  # (n, 2)
    samples = jnp.concatenate([sin_v[:, None, None] * horiz[None], jnp.broadcast_to(mu_v[:, None, None],
                                                                                    (n_rows, n_points, 1))], -1)
    a_r, a_m = _phase_free(samples.reshape(-1, 3), sun_dir, params, model)  # (Z n, C)
    both = jnp.concatenate([a_r, a_m], -1).reshape(n_rows, n_points, -1)
    # the (k, l) inverse Vandermonde applied as n_points^2 scaled sums, elementwise (as a dot XLA on CPU hands
    # this small product to a library call), into a buffer of its own: fused, the sums (and the row model
    # behind them) went into every pixel's polynomial and were recomputed per pixel
    inv = np.linalg.inv(np.vander(y, n_points, increasing=True)).tolist()

    def combine(both):
        return jnp.stack([sum(inv[k][l] * both[:, l] for l in range(n_points)) for k in range(n_points)], axis=1)

    return computed_once(combine, (both,), sun_dir[2])


@functools.partial(jax.jit, static_argnames=("model", "n_zenith", "n_azimuth", "table_nodes", "n_points"))
def build_skyview(sun_dir, params, model, *, n_zenith: int = 256, n_azimuth: int = 64,
                  table_nodes: int | None = 16, n_points: int = ROW_POINTS) -> SkyViewTable:
    """Tabulate ``A_R``, ``A_M`` for ``sun_dir`` and ``params`` (compiled, ``jax.jit`` with the model and the
    sizes static; differentiable).

    Each of the ``n_zenith`` rows is computed at ``n_points`` Chebyshev points of ``cos(phi)`` (as
    :func:`render_rows`: the ``A`` are smooth in ``cos(phi)``) and its ``n_azimuth`` columns are the
    polynomial through them, so the build costs ``n_zenith x n_points`` directions of the model, not
    ``n_zenith x n_azimuth``. Against the converged reference (512 x 512 RGB, turbidity 3, sun zenith
    50 / 85 deg) the 256 x 64 default misses by at most 0.084 / 0.30 %; 128 rows by 0.096 / 0.78 %
    (the linear interpolation in ``sqrt(mu)`` near the horizon).

    Args:
        sun_dir: (3,) unit vector toward the sun; its dtype sets the table's.
        params, model: as for ``sky_radiance`` (``model.nodes`` is replaced by
            ``table_nodes`` unless that is None; ``integration`` must be quadrature).
        n_zenith: grid points in ``sqrt(mu_view)`` over [0, 1].
        n_azimuth: grid points in ``cos(phi)`` over [-1, 1].
        n_points: Chebyshev points in ``cos(phi)`` per row (:data:`ROW_POINTS`).
    """
    if model.integration != "quadrature":
        raise NotImplementedError("the sky-view table needs integration='quadrature'")
    if table_nodes is not None:
        model = model.replace(nodes=int(table_nodes))
    sun_dir = float_array(sun_dir)
    dtype = sun_dir.dtype
    params = params.astype(dtype)
    ms_field = None if model.multiple_scattering == "none" else solve_multiple_scattering(sun_dir, params, model)
    u, c = _grid(n_zenith, n_azimuth, dtype)
    coef = _row_coefficients(u * u, sun_dir, params, model, n_points)  # (nz, k, 2C)
    # the columns' polynomial as a product with their powers (na, k): a dot's result is a buffer, which the
    # lookup's gathers then read (an elementwise table was fused into them and recomputed per gathered
    # element: the 512 x 512 build + lookup 6.2 -> 9.3 ms, ad hoc)
    powers = jnp.stack([c**k for k in range(n_points)], axis=-1)
    acc = jnp.einsum("zkc,ak->zac", coef, powers)  # (nz, na, 2C)
    C = acc.shape[-1] // 2
    return SkyViewTable(acc[..., :C], acc[..., C:], sun_dir, params, model, ms_field)


@jax.jit
def skyview_radiance(table: SkyViewTable, view_dirs: Float[Array, "... 3"]) -> Float[Array, "... C"]:
    """Radiance from the table: bilinear ``A`` in (sqrt(mu), cos(phi)), exact phase functions (compiled,
    ``jax.jit``; the table's model is a static field).

    The per-pixel indices, weights and phase values, and the table's rows, are each computed into buffers of
    their own (``_fusion.computed_once``) before the gathers (two, of two neighbouring entries each): fused
    into them, XLA on CPU recomputed them per gathered element (with the build: 4.29 against 8.42 ms for
    512 x 512 RGB, ad hoc, alternating in one process); copied into buffers through a conditional after they
    were computed, they cost a copy each besides (6 of 0.1-0.3 ms in the profile; the build + lookup 4.5 ->
    3.8 ms computed in place, ad hoc, alternating in one process).
    """
    view_dirs = jnp.asarray(view_dirs, table.a_r.dtype)
    batch = view_dirs.shape[:-1]
    v = view_dirs.reshape(-1, 3)
    nz, na, C = table.a_r.shape
    k, tu, tc, pr, pm = computed_once(functools.partial(_lookup_terms, model=table.model, nz=nz, na=na),
                                      (v, table.sun_dir, table.params), table.sun_dir[2])
    # the table too: built by elementwise ops (the quadratic in cos(phi)), it was fused into the gathers and
    # recomputed per gathered element
    both = computed_once(lambda a_r, a_m: jnp.concatenate([a_r, a_m], axis=-1).reshape(nz * na, 2 * C),
                         (table.a_r, table.a_m), table.sun_dir[2])
    a = bilinear_lookup(both, k, na, tu[:, None], tc[:, None])
    out = pr[:, None] * a[:, :C] + pm[:, None] * a[:, C:]
    if table.ms_field is not None:
        out = out + multiple_scattering_at(v, table.sun_dir, table.ms_field, table.model)
    return out.reshape(batch + (C,))


def _lookup_terms(v, sun_dir, params, *, model, nz: int, na: int):
    """Per view of ``v`` (P, 3): the flat table index of its lower corner, its two bilinear weights (in
    ``sqrt(mu)`` and ``cos(phi)``) and its two phase values (0 below the horizon)."""
    e, _ = _sun_frame(sun_dir)
    hx, hy, mu = v[:, 0], v[:, 1], v[:, 2]
    hn2 = hx * hx + hy * hy
    ok = hn2 > 1e-18
    cphi = jnp.where(ok, (hx * e[0] + hy * e[1]) * jax.lax.rsqrt(jnp.where(ok, hn2, 1.0)), 1.0)
    fu = jnp.sqrt(jnp.clip(mu, 0.0, 1.0)) * (nz - 1)
    fc = (jnp.clip(cphi, -1.0, 1.0) + 1.0) * (0.5 * (na - 1))
    iu = jnp.clip(jnp.floor(fu), 0, nz - 2)
    ic = jnp.clip(jnp.floor(fc), 0, na - 2)
    k = (iu * na + ic).astype(jnp.int32)
    cos_t = jnp.clip(dot3(v, sun_dir), -1.0, 1.0)
    pr, pm = phase_values(cos_t, params, model)
    above = mu >= -HORIZON_TOLERANCE
    return k, fu - iu, fc - ic, jnp.where(above, pr, 0.0), jnp.where(above, pm, 0.0)


@functools.partial(jax.jit, static_argnames=("model", "n_zenith", "n_azimuth", "table_nodes"))
def render_skyview(view_dirs, sun_dir, params, model, n_zenith: int = 256, n_azimuth: int = 64,
                   table_nodes: int | None = 16):
    """Build the table and look every direction up, in one jitted call (the cost a frame pays).

    ``jax.jit`` with the model and sizes static, as :func:`render_rows` (``eqx.filter_jit`` cost it 0.8 ms more
    per 512 x 512 frame). Sizes as :func:`build_skyview`."""
    table = build_skyview(sun_dir, params, model, n_zenith=n_zenith, n_azimuth=n_azimuth, table_nodes=table_nodes)
    return skyview_radiance(table, view_dirs)



#: Up to this many output channels :func:`render_rows` evaluates each channel on its own (Z, A) plane.
UNROLLED_CHANNELS = 8


# jax.jit, the model static: eqx.filter_jit cost 0.8 ms more per call (1.98 against 1.17 ms, 512 x 512 RGB,
# ad hoc, alternating in one process)
@functools.partial(jax.jit, static_argnames=("model", "n_points", "row_nodes"))
def render_rows(view_dirs: Float[Array, "Z A 3"], sun_dir: Float[Array, "3"], params, model, *,
                n_points: int = ROW_POINTS, row_nodes: int | None = None) -> Float[Array, "Z A C"]:
    """Sky radiance on a grid whose rows share a view zenith (equirectangular panoramas, sky-view grids).

    Along a row of view zenith cosine ``mu_v`` the direction enters the single-scattering integrals
    only through ``q = view . sun = mu_v mu_s + sin_v sin_s cos(phi)`` (``phi`` the azimuth from the
    sun's): with the phase functions factored out (``L_c = P_R(q) A_R,c + P_M(q) A_M,c``, as in
    :func:`build_skyview`) the ``A`` are smooth in ``cos(phi)``, so each row evaluates them at
    ``n_points`` Chebyshev points of ``q`` over the row's range (``row_nodes`` view nodes; ``None``:
    ``model.nodes``) and every pixel needs a polynomial in ``q`` and the two exact phase functions.
    ``view_dirs[i, j]`` are unit vectors (x east, y north, z up); row ``i``'s zenith is read from
    ``view_dirs[i, 0, 2]`` (every pixel of a row must share it). With ``model.multiple_scattering``
    the SOS field is solved once per call and added at every pixel (as the sky-view table); units of
    :func:`sky_radiance`; below the horizon 0. Differentiable in ``params``.

    The quadratic in ``q`` adds almost nothing to the quadrature's own error: against the converged
    reference (512 x 512 RGB, turbidity 3, sun zenith 50 / 85 deg) the max error is 0.35 / 0.45 % at
    ``Model()``'s 8 nodes (``render_directions``: 0.35 / 0.44 %), 0.14 / 0.19 % at 12, 0.08 / 0.15 % at 16.

    Example:
        >>> from atmos_jax import Model, Params, sun_direction, direction_from_angles
        >>> z, a = jnp.meshgrid(jnp.linspace(0.1, 1.5, 4), jnp.linspace(0.0, 6.0, 8), indexing="ij")
        >>> render_rows(direction_from_angles(z, a), sun_direction(50.0, 120.0), Params(), Model()).shape
        (4, 8, 3)
    """
    if model.integration != "quadrature":
        raise NotImplementedError("render_rows needs integration='quadrature'")
    if row_nodes is not None:
        model = model.replace(nodes=int(row_nodes))
    view_dirs = float_array(view_dirs)
    dtype = view_dirs.dtype
    sun_dir = jnp.asarray(sun_dir, dtype)
    params = params.astype(dtype)
    if model.multiple_scattering != "none":
        field = solve_multiple_scattering(sun_dir, params, model)
        ms = multiple_scattering_at(view_dirs.reshape(-1, 3), sun_dir, field, model).reshape(view_dirs.shape[:-1] + (-1,))
        return _single_scattering_rows(view_dirs, sun_dir, params, model, n_points) + ms
    return _single_scattering_rows(view_dirs, sun_dir, params, model, n_points)


def _single_scattering_rows(view_dirs, sun_dir, params, model, n_points: int):
    """:func:`render_rows`' single-scattered part (its arguments already cast and checked)."""
    mu_v = jnp.clip(view_dirs[:, 0, 2], -1.0, 1.0)  # (Z,)
    sin_v = safe_sqrt(1.0 - mu_v * mu_v)
    mu_s = jnp.clip(sun_dir[2], -1.0, 1.0)
    sin_s = safe_sqrt(1.0 - mu_s * mu_s)
    coef = _row_coefficients(mu_v, sun_dir, params, model, n_points)  # (Z, k, 2C): A = sum_k coef_k cos(phi)^k
    C = coef.shape[-1] // 2
    mid = mu_v * mu_s  # q = mid + half cos(phi)
    inv_half = 1.0 / jnp.maximum(sin_v * sin_s, 1e-6)
    # per pixel: elementwise products rather than a (Z, A, 3) @ (3,) dot, and every channel's Horner chain
    # on (Z, A) planes (a channel-minor (Z, A, 2C) accumulator vectorises about 2x worse on CPU)
    q = jnp.clip(view_dirs[..., 0] * sun_dir[0] + view_dirs[..., 1] * sun_dir[1] + view_dirs[..., 2] * sun_dir[2],
                 -1.0, 1.0)  # (Z, A)
    cphi = jnp.clip((q - mid[:, None]) * inv_half[:, None], -1.0, 1.0)
    pr, pm = phase_values(q.reshape(-1), params, model)
    pr, pm = pr.reshape(q.shape), pm.reshape(q.shape)
    above = view_dirs[..., 2] >= -HORIZON_TOLERANCE

    def horner(c, x):  # sum_k c[:, k] x^k for row coefficients c (Z, k, ...) broadcasting against x
        acc = c[:, n_points - 1]
        for k in range(n_points - 2, -1, -1):
            acc = acc * x + c[:, k]
        return acc

    if C <= UNROLLED_CHANNELS:  # series j on its own (Z, A) plane; the planes stacked first, then moved last
        # behind a barrier (a stack on the last axis became one CPU loop over (Z, A, C) that vectorised badly:
        # the whole 512 x 512 RGB call in jax.jit took 3.6-4.3 ms that way, 2.4-2.8 ms this way)
        planes = jnp.stack([jnp.where(above, pr * horner(coef[:, :, j, None], cphi)
                                      + pm * horner(coef[:, :, C + j, None], cphi), 0.0) for j in range(C)], axis=0)
        return jnp.moveaxis(jax.lax.optimization_barrier(planes), 0, -1)
    acc = horner(coef[:, :, None], cphi[..., None])  # (Z, A, 2C): many channels, one vectorised chain
    out = pr[..., None] * acc[..., :C] + pm[..., None] * acc[..., C:]
    return jnp.where(above[..., None], out, 0.0)
