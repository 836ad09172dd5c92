"""The successive orders of scattering through a layered plane-parallel atmosphere: the Fourier modes of
the orders >= 2 radiance that reach the ground (``atmos_jax._sos``'s method: its third item, and the
source-function integration of its fourth; the layers' delta-M optics stay in ``_sos``, the azimuth sum
and the interpolation to views in ``atmos_jax._sos_views``).

:func:`ground_diffuse_modes` integrates order 1 analytically through each layer for the attenuated
beam, then iterates the orders (each one's level sources from the previous one's radiance, linear in
optical depth inside a layer; the layer-to-level transport as dense matrices,
:func:`transport_matrices`; the Lambertian ground's reflection of the previous order's flux in mode
0), closes the series with a geometric tail, and integrates the source function of orders >= 2 onto
the fixed output elevations. Units: radiance per unit normal irradiance (1/sr); optical depths
dimensionless.

Example:
    >>> import jax.numpy as jnp
    >>> D, U, G = transport_matrices(jnp.array([[0.0, 0.1, 0.3]]), jnp.array([0.5, 1.0]))
    >>> D.shape, U.shape, G.shape
    ((1, 2, 3, 2), (1, 2, 3, 2), (1, 2, 3))
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._numerics import one_minus_exp_over_x, safe_div, safe_sqrt
from ._sos_tables import SOSConfig, norm_legendre_jnp, sos_tables
from ._sos_vector import polarized_kernels, polarized_level_sources, polarized_sun_source

__all__ = ["ground_diffuse_modes", "transport_matrices", "exp_divided_difference"]


def exp_divided_difference(a, b):
    """``(exp(-b) - exp(-a)) / (a - b)`` for ``a, b >= 0`` (optical depths), smooth at ``a = b``: there
    (``|a - b| < 1e-2``) its series ``exp(-(a + b) / 2) (1 + (a - b)^2 / 24)``, off by O((a - b)^4) < 1e-9
    relative; the division guarded on both sides of the switch (finite values and gradients)."""
    d = a - b
    small = jnp.abs(d) < 1e-2
    ds = jnp.where(small, 1.0, d)
    far = (jnp.exp(-b) - jnp.exp(-a)) / ds
    near = jnp.exp(-0.5 * (a + b)) * (1.0 + d * d / 24.0)
    return jnp.where(small, near, far)


def transport_matrices(T, mu):
    """Layer-to-level transmissions. T: (B, n+1) cumulative optical depth; mu: (S,) > 0.

    Returns D (B, S, n+1, n): ``exp(-(T_k - T_j)/mu)`` for ``k >= j`` (layer j ends at level j),
    U (B, S, n+1, n): ``exp(-(T_(j-1) - T_k)/mu)`` for ``k <= j - 1``, G (B, S, n+1): to the ground.
    """
    n = T.shape[-1] - 1
    k = np.arange(n + 1)[:, None]
    j = np.arange(1, n + 1)[None, :]
    inv = 1.0 / mu[None, :, None, None]
    dd = T[:, None, :, None] - T[:, None, None, 1:]  # T_k - T_j
    du = T[:, None, None, :-1] - T[:, None, :, None]  # T_(j-1) - T_k
    D = jnp.where(k >= j, jnp.exp(-jnp.maximum(dd, 0.0) * inv), 0.0)
    U = jnp.where(k <= j - 1, jnp.exp(-jnp.maximum(du, 0.0) * inv), 0.0)
    G = jnp.exp(-jnp.maximum(T[:, None, -1:] - T[:, None, :], 0.0) / mu[None, :, None])
    return D, U, G


def ground_diffuse_modes(dtau, Y, slant, mu0, albedo, cfg: SOSConfig, pol=None):
    """Fourier components of the orders >= 2 downward radiance at the ground.

    Args:
        dtau: (B, n) scaled layer optical depths, top to ground.
        Y: (B, n, L) ``omega' (2l+1) chi'_l`` per layer.
        slant: (B, n+1) scaled beam optical depth from TOA to each level.
        mu0: sun zenith cosine (scalar); albedo: Lambertian ground albedo.
        pol: ``None`` (scalar) or (B, n) ``Delta tau_R / dtau`` per layer: then ``Q, U`` of the
            modes < 3 travel as extra channels (``atmos_jax._sos_vector``) and couple to ``I``.

    Returns:
        (B, M, n_out) ``I^m`` on the output elevations, 1/sr per unit normal irradiance.
    """
    t = sos_tables(cfg)
    dtype = dtau.dtype
    N, M = cfg.n_streams, cfg.n_modes
    L = 2 * N
    mu = jnp.asarray(t["mu"], dtype)
    ws = jnp.asarray(t["ws"], dtype)
    lam = jnp.asarray(t["lam_s"], dtype)  # (M, L, 2N)
    lam_o = jnp.asarray(t["lam_out"], dtype)  # (M, L, O)
    mu_o = jnp.asarray(t["mu_out"], dtype)
    mfac = jnp.asarray(t["m_factor"], dtype)
    B, n = dtau.shape
    T = jnp.concatenate([jnp.zeros((B, 1), dtype), jnp.cumsum(dtau, axis=1)], axis=1)
    D, U, G = transport_matrices(T, mu)
    x = dtau[:, None, :] / mu[None, :, None]  # (B, N, n)
    om = one_minus_exp_over_x(x)
    ex = jnp.exp(-x)
    alpha, beta = om - ex, 1.0 - om

    # ---- order 1: exponential beam source integrated exactly through each layer
    lam0 = norm_legendre_jnp(mu0, M, L)  # (M, L)
    Q = jnp.einsum("bjl,mli,ml->bmji", Y, lam, lam0) * (mfac[None, :, None, None] / (4.0 * jnp.pi))
    att = jnp.exp(-slant[:, :-1])  # (B, n) beam at each layer top
    bb = (slant[:, 1:] - slant[:, :-1])[:, None, :]  # (B, 1, n)
    if pol is not None:
        kern = polarized_kernels(cfg)
        sun_qu = polarized_sun_source(mu0, cfg, dtype)  # (Mp, 2, 2N)
        sun_qu = jnp.concatenate([sun_qu[:, 0], sun_qu[:, 1]], axis=0)  # (2 Mp, 2N): Q modes, then U modes
        Q = jnp.concatenate([Q, pol[:, None, :, None] * sun_qu[None, :, None, :]], axis=1)
    C = Q.shape[1]  # Stokes channels: I modes (then Q, U modes)
    cd = Q[..., :N] * (att[:, None, :, None] * jnp.swapaxes(x * exp_divided_difference(x, bb), 1, 2)[:, None])
    cu = Q[..., N:] * (att[:, None, :, None] * jnp.swapaxes(x * one_minus_exp_over_x(x + bb), 1, 2)[:, None])
    flux0 = jnp.maximum(mu0, 0.0) * jnp.exp(-slant[:, -1])  # direct irradiance on the ground
    mode0 = (np.arange(C) == 0).astype(np.float64)

    def transport(cd, cu, ground):
        # cd, cu: (B, M, n, N) layer contributions; ground: (B, M) upward ground radiance
        down = jnp.einsum("bikj,bmji->bmki", D, cd)
        up = jnp.einsum("bikj,bmji->bmki", U, cu) + ground[:, :, None, None] * jnp.swapaxes(G, 1, 2)[:, None]
        return jnp.concatenate([down, up], axis=-1)  # (B, M, n+1, 2N)

    I1 = transport(cd, cu, (albedo / jnp.pi) * flux0[:, None] * mode0[None, :])

    def sources(field, lam_dirs, kernel=None):
        c = jnp.einsum("i,mli,bmki->bmkl", ws, lam, field[:, :M])  # Legendre moments of I at levels
        top = 0.5 * jnp.einsum("bjl,mlo,bmjl->bmjo", Y, lam_dirs, c[:, :, :-1])
        bot = 0.5 * jnp.einsum("bjl,mlo,bmjl->bmjo", Y, lam_dirs, c[:, :, 1:])
        if pol is None:
            return top, bot
        lev = polarized_level_sources(field, kernel, M)  # (B, C, n+1, D)
        pad = jnp.zeros((B, C - M) + top.shape[2:], dtype)
        top = jnp.concatenate([top, pad], axis=1) + pol[:, None, :, None] * lev[:, :, :-1]
        bot = jnp.concatenate([bot, pad], axis=1) + pol[:, None, :, None] * lev[:, :, 1:]
        return top, bot

    a_t, b_t = jnp.swapaxes(alpha, 1, 2)[:, None], jnp.swapaxes(beta, 1, 2)[:, None]  # (B,1,n,N)
    wmu = jnp.asarray(t["w"] * t["mu"], dtype)

    def step(carry, _):
        total, prev, norm_prev = carry
        top, bot = sources(prev, lam, kern["streams"] if pol is not None else None)
        cd = a_t * top[..., :N] + b_t * bot[..., :N]
        cu = b_t * top[..., N:] + a_t * bot[..., N:]
        flux = 2.0 * jnp.einsum("i,bi->b", wmu, prev[:, 0, -1, :N])  # (A/pi) 2 pi sum w mu I
        new = transport(cd, cu, albedo * flux[:, None] * mode0[None, :])
        norm = safe_sqrt(jnp.sum(new * new, axis=(2, 3)))
        return (total + new, new, norm), safe_div(norm, norm_prev, 0.0)

    norm1 = safe_sqrt(jnp.sum(I1 * I1, axis=(2, 3)))
    (total, last, _), ratios = jax.lax.scan(step, (I1, I1, norm1), None, length=cfg.n_orders - 1)
    if cfg.n_orders > 1:
        r = jnp.clip(ratios[-1], 0.0, 0.95)
        total = total + last * (r / (1.0 - r))[:, :, None, None]

    # ---- source-function integration of orders >= 2 onto the output elevations (ground level)
    top, bot = sources(total, lam_o, kern["out"] if pol is not None else None)
    top, bot = top[:, :M], bot[:, :M]  # (B, M, n, O): only I leaves the kernel
    xo = dtau[:, None, :] / mu_o[None, :, None]  # (B, O, n)
    omo = one_minus_exp_over_x(xo)
    ao, bo = omo - jnp.exp(-xo), 1.0 - omo
    trans = jnp.exp(-jnp.maximum(T[:, None, -1:] - T[:, None, 1:], 0.0) / mu_o[None, :, None])  # (B, O, n)
    wt_t = jnp.swapaxes(trans * ao, 1, 2)[:, None]
    wt_b = jnp.swapaxes(trans * bo, 1, 2)[:, None]
    return jnp.sum(wt_t * top + wt_b * bot, axis=2)  # (B, M, O)
