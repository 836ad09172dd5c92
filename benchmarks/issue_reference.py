"""The per-pixel reference kernel issue 13 describes, rebuilt from its description, for same-process comparisons.

Issue 13 measured the default model against "a per-pixel reference implementation" and listed its
design (not its code): a fixed node map ``t = L (e^{a x} - 1) / (e^a - 1)`` (``a = 4``) of
Gauss-Legendre points ``x`` along each view ray, the view columns from a fixed Gauss-Legendre
integration matrix (one small dot), the sun-path columns from a 2 x 3 Chebyshev fit in (altitude,
cos sun zenith) built inside the jitted function over the local sun cosines the rays can reach, the
channel-independent node quantities behind ``jax.lax.optimization_barrier``, every channel in one
pass of ``exp``, pixels in tiles of 4096 (``lax.map``); per node 2 ``exp`` for the densities, 3 for
the transmittance, a square root, two divisions and a reciprocal square root.

:func:`reference_radiance_fn` is that design, written here with the package's public functions only
(the same coefficients and phase functions as ``Model()``: RGB, depolarized Rayleigh,
Henyey-Greenstein aerosol, no ozone, single scattering). ``L`` is the ray's length to ``top_m``
(default 60 km: the air above holds 6e-4 of the molecular column). ``benchmarks.bench_floor`` times
it next to the default model, in the same process, and measures its error against the same
converged reference, so the two are compared at equal error.
"""

from __future__ import annotations

import numpy as np

TILE = 4096
FIT_MU_MIN = 0.2
TOP_M = 60e3


def cumulative_matrix(n: int) -> np.ndarray:
    """``A`` with ``(A @ (g w))_k = int_0^{x_k} g(x) dx`` for samples of ``g`` at the ``n`` Gauss-Legendre points
    ``x_j`` of [0, 1] with weights ``w_j`` (the integral of the interpolating polynomial)."""
    leg = np.polynomial.legendre
    t, w = leg.leggauss(n)
    basis = np.linalg.inv(leg.legvander(t, n - 1))  # column j: Legendre coefficients of the j-th Lagrange polynomial
    m = np.stack([0.5 * leg.legval(t, leg.legint(basis[:, j], lbnd=-1)) for j in range(n)], axis=1)
    return m / (0.5 * w)[None, :]


def _sum_nodes(x):
    """Sum over the leading axis by halving (a short leading-axis reduction is slow on XLA CPU)."""
    while x.shape[0] > 1:
        half = x.shape[0] // 2
        rest = x[2 * half:]
        x = x[:half] + x[half:2 * half]
        if rest.shape[0]:
            x = x.at[0].add(rest[0])
    return x[0]


def reference_radiance_fn(n_nodes: int, a: float = 4.0, top_m: float = TOP_M):
    """A ``radiance_fn`` for :func:`atmos_jax.render_directions` (``(view_dirs, sun_dir, params, model)`` ->
    (P, 3) single-scattered RGB radiance, 1/sr per unit extraterrestrial irradiance, as ``Model()``)."""
    import jax
    import jax.numpy as jnp

    import atmos_jax as aj

    R = aj.EARTH_RADIUS_M
    x, w = np.polynomial.legendre.leggauss(n_nodes)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    place = np.expm1(a * x) / np.expm1(a)  # t / L
    weight = a * np.exp(a * x) / np.expm1(a) * w  # dt / L
    cumulative = cumulative_matrix(n_nodes)
    gamma = float(np.arccos(R / (R + aj.ATMOSPHERE_HEIGHT_M)))  # the rays' largest central angle
    yh = np.cos(np.pi * (np.arange(2) + 0.5) / 2)
    ym = np.cos(np.pi * (np.arange(3) + 0.5) / 3)
    inv_h, inv_m = np.linalg.inv(np.vander(yh, 2, increasing=True)), np.linalg.inv(np.vander(ym, 3, increasing=True))

    def fn(view_dirs, sun_dir, params, model):
        dtype = view_dirs.dtype
        c = lambda v: jnp.asarray(v, dtype)  # noqa: E731
        wl = jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9, dtype)
        H_r, H_m = params.rayleigh_scale_height, params.aerosol_scale_height
        sca_r = aj.rayleigh_sea_level_coefficient(wl, params.p_n, H_r, model.constants) * aj.pressure_factor(params)
        sca_m = aj.mie_coefficient(wl, params.c, params.v, params.K)
        ext_m = sca_m / params.aerosol_ssa
        mu_sun = sun_dir[2]
        cos_t = jnp.clip(view_dirs @ sun_dir, -1.0, 1.0)
        phase_r = aj.rayleigh_phase_depolarized(cos_t, params.p_n)
        phase_m = aj.henyey_greenstein_phase(cos_t, params.g)
        # the sun-path fit: F_i = Ch((R + h) / H_i, mu) mu at 2 x 3 Chebyshev points of (h in [0, top], mu)
        theta = jnp.arccos(jnp.clip(mu_sun, -1.0, 1.0))
        mu_lo = jnp.cos(jnp.minimum(theta + gamma, np.pi))
        mu_hi = jnp.cos(jnp.maximum(theta - gamma, 0.0))
        fitted = mu_lo >= FIT_MU_MIN
        lo = jnp.maximum(mu_lo, FIT_MU_MIN)
        hi = jnp.maximum(mu_hi, lo + 1e-3)
        mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        h_pts = c(0.5 * top_m * (1.0 + yh))[:, None]
        mu_pts = (mid + half * c(ym))[None, :]
        coef = [c(inv_h) @ (aj.chapman_function((R + h_pts) / H, mu_pts) * mu_pts) @ c(inv_m).T for H in (H_r, H_m)]

        def tile(args):
            v, ct, pr, pm = args
            mu = jnp.maximum(v[:, 2], 0.0)[None, :]
            L = (top_m * (2.0 * R + top_m)) / (jnp.sqrt((R * mu) ** 2 + top_m * (2.0 * R + top_m)) + R * mu)
            t = L * c(place)[:, None]
            num = t * (t + 2.0 * R * mu)
            inv_r = jax.lax.rsqrt(R * R + num)
            h = num / ((R * R + num) * inv_r + R)
            mu_s = (R * mu_sun + t * ct[None, :]) * inv_r
            rho_r, rho_m = jnp.exp(h * (-1.0 / H_r)), jnp.exp(h * (-1.0 / H_m))
            wr, wm = rho_r * (L * c(weight)[:, None]), rho_m * (L * c(weight)[:, None])
            view_r, view_m = c(cumulative) @ wr, c(cumulative) @ wm

            def sun_fit(_):
                yh_n = (h - 0.5 * top_m) * (2.0 / top_m)
                ym_n = (jnp.clip(mu_s, lo, hi) - mid) / half
                inv_mu = 1.0 / jnp.maximum(mu_s, lo)
                out = []
                for H, rho, k in ((H_r, rho_r, coef[0]), (H_m, rho_m, coef[1])):
                    f = (k[0, 2] + k[1, 2] * yh_n) * ym_n + (k[0, 1] + k[1, 1] * yh_n)
                    out.append(H * rho * (f * ym_n + (k[0, 0] + k[1, 0] * yh_n)) * inv_mu)
                return tuple(out)

            def sun_exact(_):
                r = R + h
                return (aj.optical_length_to_top_spherical(r, mu_s, H_r, R),
                        aj.optical_length_to_top_spherical(r, mu_s, H_m, R))

            sun_r, sun_m = jax.lax.cond(fitted, sun_fit, sun_exact, None)
            wr, wm, tau_r, tau_m = jax.lax.optimization_barrier((wr, wm, view_r + sun_r, view_m + sun_m))
            trans = jnp.exp(-jnp.minimum(sca_r[None, :, None] * tau_r[:, None, :]
                                         + ext_m[None, :, None] * tau_m[:, None, :], 80.0))  # (n, B, P)
            sum_r = _sum_nodes(wr[:, None, :] * trans)
            sum_m = _sum_nodes(wm[:, None, :] * trans)
            out = sum_r * sca_r[:, None] * pr[None, :] + sum_m * sca_m[:, None] * pm[None, :]
            return jnp.where((v[:, 2] >= 0.0)[None, :], out, 0.0)  # (B, P)

        n = view_dirs.shape[0]
        n_tiles = -(-n // TILE)
        pad = n_tiles * TILE - n

        def tiles(arr):
            arr = jnp.concatenate([arr, jnp.repeat(arr[-1:], pad, axis=0)], axis=0) if pad else arr
            return arr.reshape((n_tiles, TILE) + arr.shape[1:])

        out = jax.lax.map(tile, (tiles(view_dirs), tiles(cos_t), tiles(phase_r), tiles(phase_m)))  # (T, B, TILE)
        return jnp.moveaxis(out, 1, -1).reshape(n_tiles * TILE, -1)[:n]

    return fn
