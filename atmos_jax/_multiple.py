"""Multiple scattering: successive orders of scattering (SOS) in a plane-parallel layered atmosphere.

The single-scattered sky stays the exact view-ray quadrature of ``_integrate``
(sharp aureole, spherical view paths). This module adds everything else that
reaches a ground observer: orders >= 2 of atmospheric scattering and all
light reflected once or more by a Lambertian ground.

Method (scalar radiative transfer, Chandrasekhar 1950; Lenoble 1985, ch. 6):

* ``n_layers`` homogeneous layers between fixed altitudes (levels equally
  spaced in ``u = (f_R + f_A) / 2``, the mean of the column fractions of an
  8 km Rayleigh and a 1.2 km aerosol exponential profile), each with
  Rayleigh + aerosol optical depth from ``Params`` (``tau_R = beta_R H_R``,
  ``tau_A = beta_M H_M / ssa``).
* Double-Gauss quadrature, ``n_streams`` per hemisphere; Fourier azimuth modes
  ``m < n_modes``; phase functions as Legendre series of ``L = 2 n_streams``
  terms (Rayleigh with depolarization exactly; aerosol Henyey-Greenstein
  ``chi_l = g^l`` or Cornette-Shanks moments), with delta-M truncation of the
  aerosol forward peak (Wiscombe 1977: ``f = chi_L``). As in DISORT's
  Nakajima-Tanaka (1988) correction only orders >= 2 of the scaled problem are
  used (the exact single scattering comes from the view-ray quadrature).
* Order 1 is integrated analytically through each layer for the
  exponentially attenuated beam (pseudo-spherical: Chapman air mass of the
  beam for ``geometry="spherical"``, ``1/mu0`` for plane-parallel); orders >= 2
  assume the source linear in optical depth inside a layer (layer transport
  as dense ``(levels x layers)`` matrices; Lambertian ground reflection of the
  previous order's flux in mode 0). The series is closed by a geometric tail
  ``I_n r / (1 - r)`` with ``r = |I_n| / |I_(n-1)|`` per band and mode.
* The ground-level diffuse radiance of orders >= 2 is obtained by
  source-function integration on ``n_out`` fixed view elevations
  (uniform in elevation, horizon to zenith), then linearly interpolated to each
  requested view elevation and summed over ``cos(m phi)``.

Assumptions / limits: scalar (no polarization: the Coulson tables include it,
costing up to ~1-2 % for Rayleigh at tau 0.25); plane-parallel diffuse field
(the view-ray path curvature is ignored for orders >= 2; the sun beam is
pseudo-spherical); the level altitudes assume the nominal 8 km / 1.2 km scale
heights (other heights are integrated correctly but less finely);
``density="constant"`` is treated as the exponential profile of equal column;
ozone multiplies the result by the sun-path ozone transmittance. The sun below
the horizon fades the term linearly to 0 at ``mu0 = -0.02``.

Cost per band: ``O(K M N n (n + L))`` for the field (``K`` orders, ``M`` modes, ``N``
streams, ``n`` layers) plus ``O(M)`` per pixel; timings in ``benchmarks/results/validation.md``.

Example:
    >>> import jax.numpy as jnp
    >>> ss, ms = diffuse_radiance_homogeneous(0.1, 0.6, jnp.array([1.0]), jnp.array([0.0]))
    >>> bool(ms[0] > 0)
    True
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._numerics import one_minus_exp_over_x, safe_div, safe_sqrt

__all__ = [
    "SOSConfig",
    "MS_CONFIGS",
    "sos_config",
    "multiple_scattering_radiance",
    "diffuse_radiance_layered",
    "diffuse_radiance_homogeneous",
    "layer_altitudes",
]


@dataclasses.dataclass(frozen=True)
class SOSConfig:
    """Static sizes of the SOS solve.

    Attributes:
        n_streams: Gauss nodes per hemisphere (Legendre terms ``L = 2 n_streams``).
        n_layers: homogeneous layers.
        n_modes: Fourier azimuth modes (``<= 2 n_streams``).
        n_orders: explicit orders of scattering (then a geometric tail).
        n_out: view elevations (0 ... 90 deg) of the output table.
    """

    n_streams: int = 8
    n_layers: int = 16
    n_modes: int = 8
    n_orders: int = 16
    n_out: int = 46

    def __post_init__(self):
        bad = [f.name for f in dataclasses.fields(self) if not isinstance(getattr(self, f.name), int) or getattr(self, f.name) < 1]
        if bad or self.n_modes > 2 * self.n_streams or self.n_out < 2:
            raise ValueError(f"SOSConfig needs positive ints, n_modes <= 2 n_streams, n_out >= 2: {self}")


#: Named configurations of ``Model.multiple_scattering``.
MS_CONFIGS = {
    "sos": SOSConfig(n_streams=8, n_layers=16, n_modes=8, n_orders=16, n_out=46),
    "sos-fast": SOSConfig(n_streams=4, n_layers=8, n_modes=4, n_orders=8, n_out=31),
}


def sos_config(name: str) -> SOSConfig:
    """The ``SOSConfig`` of a ``Model.multiple_scattering`` string.

    ``"sos"`` (accurate), ``"sos-fast"`` (cheap), or explicit
    ``"sos:N,L,M,K"`` / ``"sos:N,L,M,K,O"`` (streams per hemisphere, layers,
    modes, orders, output elevations).

    Example:
        >>> sos_config("sos:6,12,6,10").n_layers
        12
    """
    if name in MS_CONFIGS:
        return MS_CONFIGS[name]
    if name.startswith("sos:"):
        try:
            vals = [int(x) for x in name[4:].split(",")]
        except ValueError as e:
            raise ValueError(f"bad multiple_scattering spec {name!r}") from e
        if len(vals) not in (4, 5):
            raise ValueError(f"multiple_scattering 'sos:N,L,M,K[,O]' needs 4 or 5 ints, got {name!r}")
        return SOSConfig(*vals)
    raise ValueError(f"Model.multiple_scattering must be 'none', one of {tuple(MS_CONFIGS)} or 'sos:N,L,M,K[,O]', got {name!r}")


# ----------------------------------------------------------------------------- static tables


def _norm_legendre_np(mu: np.ndarray, n_modes: int, n_terms: int) -> np.ndarray:
    """Normalised associated Legendre ``Lambda_l^m = sqrt((l-m)!/(l+m)!) P_l^m``: (M, L, len(mu))."""
    mu = np.asarray(mu, np.float64)
    s = np.sqrt(np.maximum(1.0 - mu * mu, 0.0))
    out = np.zeros((n_modes, n_terms, mu.size))
    for m in range(n_modes):
        pmm = np.ones_like(mu)
        for k in range(1, m + 1):
            pmm = pmm * np.sqrt((2 * k - 1) / (2 * k)) * s
        if m < n_terms:
            out[m, m] = pmm
        if m + 1 < n_terms:
            out[m, m + 1] = np.sqrt(2 * m + 1) * mu * pmm
        for l in range(m + 2, n_terms):
            out[m, l] = ((2 * l - 1) * mu * out[m, l - 1] - np.sqrt((l - 1) ** 2 - m * m) * out[m, l - 2]) / np.sqrt(l * l - m * m)
    return out


def _norm_legendre_jnp(mu, n_modes: int, n_terms: int):
    """The same recursion in JAX for a traced scalar ``mu``: (M, L)."""
    s = safe_sqrt(1.0 - mu * mu)
    rows = []
    for m in range(n_modes):
        pmm = jnp.ones_like(mu)
        for k in range(1, m + 1):
            pmm = pmm * np.sqrt((2 * k - 1) / (2 * k)) * s
        row = [jnp.zeros_like(mu)] * n_terms
        if m < n_terms:
            row[m] = pmm
        if m + 1 < n_terms:
            row[m + 1] = np.sqrt(2 * m + 1) * mu * pmm
        for l in range(m + 2, n_terms):
            row[l] = ((2 * l - 1) * mu * row[l - 1] - np.sqrt((l - 1) ** 2 - m * m) * row[l - 2]) / np.sqrt(l * l - m * m)
        rows.append(jnp.stack(row))
    return jnp.stack(rows)


@functools.lru_cache(maxsize=32)
def _tables(cfg: SOSConfig):
    n, L, M = cfg.n_streams, 2 * cfg.n_streams, cfg.n_modes
    x, w = np.polynomial.legendre.leggauss(n)
    mu = 0.5 * (x + 1.0)
    w = 0.5 * w
    mus = np.concatenate([mu, -mu])  # signed: > 0 travels downward
    ws = np.concatenate([w, w])
    elev = np.linspace(0.0, 0.5 * np.pi, cfg.n_out)
    mu_out = np.maximum(np.sin(elev), 1e-4)
    return dict(
        mu=mu,
        w=w,
        ws=ws,
        lam_s=_norm_legendre_np(mus, M, L),
        lam_out=_norm_legendre_np(mu_out, M, L),
        mu_out=mu_out,
        d_elev=elev[1] - elev[0],
        m_factor=np.where(np.arange(M) == 0, 1.0, 2.0),
    )


@functools.lru_cache(maxsize=32)
def layer_altitudes(n_layers: int, h_rayleigh: float = 8000.0, h_aerosol: float = 1200.0) -> np.ndarray:
    """Level altitudes (m), top (200 km) to ground, equally spaced in the mean column fraction.

    ``u(z) = 1 - (exp(-z/H_R) + exp(-z/H_A)) / 2``; levels at ``u = 1 - k / n_layers``.

    Example:
        >>> z = layer_altitudes(4)
        >>> float(z[-1]), bool(z[0] > z[1] > z[2])
        (0.0, True)
    """
    out = [200_000.0]
    for k in range(1, n_layers):
        target = k / n_layers  # fraction of the column above the level
        lo, hi = 0.0, 200_000.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            above = 0.5 * (np.exp(-mid / h_rayleigh) + np.exp(-mid / h_aerosol))
            lo, hi = (mid, hi) if above > target else (lo, mid)
        out.append(0.5 * (lo + hi))
    out.append(0.0)
    return np.asarray(out)


# ----------------------------------------------------------------------------- the solver


def _h_exp(a, b):
    """``(exp(-b) - exp(-a)) / (a - b)`` for ``a, b >= 0``, smooth at ``a = b``."""
    d = a - b
    small = jnp.abs(d) < 1e-2
    ds = jnp.where(small, 1.0, d)
    far = (jnp.exp(-b) - jnp.exp(-a)) / ds
    near = jnp.exp(-0.5 * (a + b)) * (1.0 + d * d / 24.0)
    return jnp.where(small, near, far)


def _transport_matrices(T, mu):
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


def _sos_ground(dtau, Y, slant, mu0, albedo, cfg: SOSConfig):
    """Fourier components of the orders >= 2 downward radiance at the ground.

    Args:
        dtau: (B, n) scaled layer optical depths, top to ground.
        Y: (B, n, L) ``omega' (2l+1) chi'_l`` per layer.
        slant: (B, n+1) scaled beam optical depth from TOA to each level.
        mu0: sun zenith cosine (scalar); albedo: Lambertian ground albedo.

    Returns:
        (B, M, n_out) ``I^m`` on the output elevations, 1/sr per unit normal irradiance.
    """
    t = _tables(cfg)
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
    D, U, G = _transport_matrices(T, mu)
    x = dtau[:, None, :] / mu[None, :, None]  # (B, N, n)
    om = one_minus_exp_over_x(x)
    ex = jnp.exp(-x)
    alpha, beta = om - ex, 1.0 - om

    # ---- order 1: exponential beam source integrated exactly through each layer
    lam0 = _norm_legendre_jnp(mu0, M, L)  # (M, L)
    Q = jnp.einsum("bjl,mli,ml->bmji", Y, lam, lam0) * (mfac[None, :, None, None] / (4.0 * jnp.pi))
    att = jnp.exp(-slant[:, :-1])  # (B, n) beam at each layer top
    bb = (slant[:, 1:] - slant[:, :-1])[:, None, :]  # (B, 1, n)
    cd = Q[..., :N] * (att[:, None, :, None] * jnp.swapaxes(x * _h_exp(x, bb), 1, 2)[:, None])
    cu = Q[..., N:] * (att[:, None, :, None] * jnp.swapaxes(x * one_minus_exp_over_x(x + bb), 1, 2)[:, None])
    flux0 = jnp.maximum(mu0, 0.0) * jnp.exp(-slant[:, -1])  # direct irradiance on the ground
    mode0 = (np.arange(M) == 0).astype(np.float64)

    def transport(cd, cu, ground):
        # cd, cu: (B, M, n, N) layer contributions; ground: (B, M) upward ground radiance
        down = jnp.einsum("bikj,bmji->bmki", D, cd)
        up = jnp.einsum("bikj,bmji->bmki", U, cu) + ground[:, :, None, None] * jnp.swapaxes(G, 1, 2)[:, None]
        return jnp.concatenate([down, up], axis=-1)  # (B, M, n+1, 2N)

    I1 = transport(cd, cu, (albedo / jnp.pi) * flux0[:, None] * mode0[None, :])

    def sources(field, lam_dirs):
        c = jnp.einsum("i,mli,bmki->bmkl", ws, lam, field)  # Legendre moments at levels
        top = 0.5 * jnp.einsum("bjl,mlo,bmjl->bmjo", Y, lam_dirs, c[:, :, :-1])
        bot = 0.5 * jnp.einsum("bjl,mlo,bmjl->bmjo", Y, lam_dirs, c[:, :, 1:])
        return top, bot

    a_t, b_t = jnp.swapaxes(alpha, 1, 2)[:, None], jnp.swapaxes(beta, 1, 2)[:, None]  # (B,1,n,N)
    wmu = jnp.asarray(t["w"] * t["mu"], dtype)

    def step(carry, _):
        total, prev, norm_prev = carry
        top, bot = sources(prev, lam)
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
    top, bot = sources(total, lam_o)  # (B, M, n, O)
    xo = dtau[:, None, :] / mu_o[None, :, None]  # (B, O, n)
    omo = one_minus_exp_over_x(xo)
    ao, bo = omo - jnp.exp(-xo), 1.0 - omo
    trans = jnp.exp(-jnp.maximum(T[:, None, -1:] - T[:, None, 1:], 0.0) / mu_o[None, :, None])  # (B, O, n)
    wt_t = jnp.swapaxes(trans * ao, 1, 2)[:, None]
    wt_b = jnp.swapaxes(trans * bo, 1, 2)[:, None]
    return jnp.sum(wt_t * top + wt_b * bot, axis=2)  # (B, M, O)


def _to_directions(Im, mu_v, cos_raz, cfg: SOSConfig):
    """Interpolate (B, M, O) to views: linear in elevation, ``sum_m I^m cos(m phi)`` -> (P, B)."""
    t = _tables(cfg)
    e = jnp.arcsin(jnp.clip(mu_v, 0.0, 1.0))
    s = e / t["d_elev"]
    i0 = jnp.clip(jnp.floor(s), 0, cfg.n_out - 2).astype(jnp.int32)
    fr = jnp.clip(s - i0, 0.0, 1.0)
    vals = Im[:, :, i0] * (1.0 - fr) + Im[:, :, i0 + 1] * fr  # (B, M, P)
    cheb = [jnp.ones_like(cos_raz), cos_raz]
    for _ in range(2, cfg.n_modes):
        cheb.append(2.0 * cos_raz * cheb[-1] - cheb[-2])
    cm = jnp.stack(cheb[: cfg.n_modes])  # (M, P)
    return jnp.einsum("bmp,mp->pb", vals, cm)


def _layer_optics(tau_r, tau_a, ssa_a, chi_a, gamma, cfg: SOSConfig):
    """Delta-M scaled layer optics. tau_r, tau_a: (B, n) extinction; chi_a: (B, L+1) aerosol moments."""
    L = 2 * cfg.n_streams
    dtype = tau_r.dtype
    chi_r = jnp.zeros((L,), dtype).at[0].set(1.0)
    if L > 2:
        chi_r = chi_r.at[2].set((1.0 - gamma) / (10.0 * (1.0 + 2.0 * gamma)))
    f = chi_a[:, L][:, None]  # (B, 1)
    s_a = tau_a * ssa_a
    dtau = tau_r + tau_a - f * s_a
    s_scaled = tau_r[..., None] * chi_r + s_a[..., None] * (chi_a[:, None, :L] - f[..., None])  # (B, n, L)
    Y = safe_div(s_scaled, dtau[..., None], 0.0) * (2.0 * np.arange(L) + 1.0)
    a_scaled = tau_a * (1.0 - f)  # aerosol extinction left after truncation, for the slant path
    return dtau, Y, a_scaled


def diffuse_radiance_layered(
    tau_r: Float[ArrayLike, "B n"],
    tau_a: Float[ArrayLike, "B n"],
    ssa_a: Float[ArrayLike, "B"],
    chi_a: Float[ArrayLike, "B L1"],
    mu0: Float[ArrayLike, ""],
    mu_v: Float[ArrayLike, " P"],
    cos_raz: Float[ArrayLike, " P"],
    albedo: Float[ArrayLike, ""] = 0.0,
    config: SOSConfig = MS_CONFIGS["sos"],
    rayleigh_gamma: Float[ArrayLike, ""] = 0.0,
    airmass_r: Float[ArrayLike, "B n1"] | None = None,
    airmass_a: Float[ArrayLike, "B n1"] | None = None,
) -> Float[Array, "P B"]:
    """Orders >= 2 (and all ground-reflected) downward diffuse radiance at the ground, 1/sr per unit normal irradiance.

    Args:
        tau_r, tau_a: Rayleigh and aerosol extinction optical depth per layer (top first).
        ssa_a: aerosol single-scattering albedo per band. chi_a: aerosol Legendre moments
            ``chi_0 .. chi_L`` (``chi_0 = 1``, ``L = 2 n_streams``; ``chi_L`` is the delta-M fraction).
        mu0: sun zenith cosine; mu_v: view zenith cosines (looking up); cos_raz: cosine of
            view minus sun azimuth (0 looks toward the sun).
        rayleigh_gamma: ``rho / (2 - rho)`` (0: classical Rayleigh).
        airmass_r, airmass_a: beam air mass of the optical depth above each level (B, n+1);
            ``None`` means plane-parallel ``1 / mu0``.

    Example:
        >>> import jax.numpy as jnp
        >>> tr = jnp.full((1, 16), 0.1 / 16); ta = jnp.zeros((1, 16)); chi = jnp.zeros((1, 17)).at[:, 0].set(1.0)
        >>> L = diffuse_radiance_layered(tr, ta, jnp.ones(1), chi, 0.5, jnp.array([1.0]), jnp.array([1.0]))
        >>> L.shape
        (1, 1)
    """
    tau_r = jnp.asarray(tau_r)
    dtype = jnp.result_type(tau_r.dtype, float)
    tau_r = tau_r.astype(dtype)
    tau_a = jnp.asarray(tau_a, dtype)
    ssa_a = jnp.broadcast_to(jnp.asarray(ssa_a, dtype), tau_r.shape[:1])[:, None]
    chi_a = jnp.asarray(chi_a, dtype)
    mu0 = jnp.asarray(mu0, dtype)
    dtau, Y, a_scaled = _layer_optics(tau_r, tau_a, ssa_a, chi_a, jnp.asarray(rayleigh_gamma, dtype), config)
    zero = jnp.zeros((tau_r.shape[0], 1), dtype)
    cum_r = jnp.concatenate([zero, jnp.cumsum(tau_r, axis=1)], axis=1)
    cum_a = jnp.concatenate([zero, jnp.cumsum(a_scaled, axis=1)], axis=1)
    if airmass_r is None:
        m = 1.0 / jnp.maximum(mu0, 1e-6)
        slant = (cum_r + cum_a) * m
    else:
        slant = cum_r * airmass_r + cum_a * airmass_a
    slant = jnp.minimum(slant, 200.0)
    Im = _sos_ground(dtau, Y, slant, jnp.clip(mu0, -1.0, 1.0), jnp.asarray(albedo, dtype), config)
    mu_v = jnp.asarray(mu_v, dtype)
    out = _to_directions(Im, mu_v, jnp.clip(jnp.asarray(cos_raz, dtype), -1.0, 1.0), config)
    return jnp.where((mu_v >= -1e-6)[:, None], out, 0.0)


def diffuse_radiance_homogeneous(
    tau: Float[ArrayLike, ""],
    mu0: Float[ArrayLike, ""],
    mu_v: Float[ArrayLike, " P"],
    phi: Float[ArrayLike, " P"],
    albedo: Float[ArrayLike, ""] = 0.0,
    ssa: Float[ArrayLike, ""] = 1.0,
    config: SOSConfig = MS_CONFIGS["sos"],
    rayleigh_gamma: Float[ArrayLike, ""] = 0.0,
) -> tuple[Float[Array, " P"], Float[Array, " P"]]:
    """Sky radiance under one homogeneous plane-parallel Rayleigh layer (Coulson et al. 1960 setting).

    Args:
        tau: layer optical depth; mu0: sun zenith cosine (> 0); mu_v: view zenith cosines;
        phi: relative azimuth (rad; 0 looks toward the sun); albedo: Lambertian; ssa: single-scattering albedo.

    Returns:
        ``(single, multiple)``, each (P,) in 1/sr per unit normal irradiance (Coulson's
        ``I`` is ``pi`` times their sum). ``single`` is exact:
        ``omega p(Theta) / (4 pi) * (tau/mu) h(tau/mu, tau/mu0)``.

    Example:
        >>> ss, ms = diffuse_radiance_homogeneous(0.25, 0.6, jnp.array([1.0]), jnp.array([0.0]))
        >>> round(float(jnp.pi * (ss + ms)[0]), 3)  # Coulson/Natraj: 0.06246
        0.062
    """
    dtype = jnp.result_type(jnp.asarray(tau).dtype, float)
    n = config.n_layers
    tau = jnp.asarray(tau, dtype)
    mu0 = jnp.asarray(mu0, dtype)
    mu_v = jnp.asarray(mu_v, dtype)
    phi = jnp.asarray(phi, dtype)
    tr = jnp.full((1, n), 1.0, dtype) * (tau / n)
    chi = jnp.zeros((1, 2 * config.n_streams + 1), dtype).at[:, 0].set(1.0)
    ms = diffuse_radiance_layered(
        tr * ssa, tr * (1.0 - ssa), jnp.zeros((1,), dtype), chi, mu0, mu_v, jnp.cos(phi), albedo, config, rayleigh_gamma
    )[:, 0]
    # exact single scattering at the bottom of the layer
    sv = safe_sqrt(1.0 - mu_v * mu_v)
    s0 = safe_sqrt(1.0 - mu0 * mu0)
    ct = mu_v * mu0 + sv * s0 * jnp.cos(phi)
    g = rayleigh_gamma
    p = 0.75 / (1.0 + 2.0 * g) * ((1.0 + 3.0 * g) + (1.0 - g) * ct * ct)
    a = tau / jnp.maximum(mu_v, 1e-6)
    ss = ssa * p / (4.0 * jnp.pi) * a * _h_exp(a, tau / mu0)
    return ss, ms


# ----------------------------------------------------------------------------- the Model hook


def _aerosol_moments(params, model, n_terms: int, dtype):
    """Aerosol Legendre moments ``chi_0 .. chi_L`` (L + 1,): HG ``g^l``; Cornette-Shanks by quadrature."""
    g = jnp.asarray(params.g, dtype)
    if model.aerosol_phase == "hg":
        ell = jnp.arange(n_terms + 1, dtype=dtype)
        gs = jnp.clip(g, -0.999, 0.999)
        return jnp.where(ell == 0, 1.0, jnp.sign(gs) ** ell * jnp.exp(ell * jnp.log(jnp.maximum(jnp.abs(gs), 1e-30))))
    from ._phase import cornette_shanks_phase

    x, w = np.polynomial.legendre.leggauss(256)
    p = cornette_shanks_phase(jnp.asarray(x, dtype), g) * (4.0 * jnp.pi)
    leg = np.polynomial.legendre.legvander(x, n_terms).T  # (L+1, 256)
    return 0.5 * jnp.asarray(leg * w, dtype) @ p


def atmosphere_layers(tau_r, tau_a, h_r, h_a, n_layers: int):
    """Split column optical depths (B,) into exponential-profile layers (B, n), top first."""
    z = jnp.asarray(layer_altitudes(n_layers), jnp.result_type(tau_r))
    fr = jnp.exp(-z / h_r)
    fa = jnp.exp(-z / h_a)
    return tau_r[:, None] * (fr[1:] - fr[:-1])[None], tau_a[:, None] * (fa[1:] - fa[:-1])[None], z


def _beam_airmass(mu0, z, h, geometry: str):
    """Air mass of the optical depth above each level along the sun: Chapman (spherical) or 1/mu0."""
    if geometry == "plane-parallel":
        return jnp.broadcast_to(1.0 / jnp.maximum(mu0, 1e-6), z.shape)
    from ._constants import EARTH_RADIUS_M
    from ._optical import chapman_function

    return chapman_function((EARTH_RADIUS_M + z) / h, jnp.maximum(mu0, 0.0))


def multiple_scattering_radiance(
    mu_v: Float[Array, " P"],
    cos_t: Float[Array, " P"],
    mu_s: Float[Array, ""],
    params,
    model,
    wl: Float[Array, " B"],
) -> Float[Array, "P B"]:
    """Multiple-scattered (orders >= 2, plus ground-reflected) sky radiance for ``Model.multiple_scattering``.

    Args:
        mu_v: view zenith cosines; cos_t: scattering cosines (``view . sun``); mu_s: sun zenith cosine;
        params: ``Params`` (c, v, K, p_n, g, scale heights, aerosol_ssa, ground_albedo, ozone_du);
        model: the ``Model``; wl: wavelengths in m.

    Returns:
        (P, B) in 1/sr per unit extraterrestrial normal irradiance (as the single-scattering part).

    Example:
        >>> from atmos_jax import Model, Params, sky_radiance, sun_direction
        >>> L = sky_radiance(jnp.array([0.0, 0.0, 1.0]), sun_direction(40.0, 180.0), Params(), Model(multiple_scattering="sos-fast"))
        >>> L.shape
        (3,)
    """
    from ._model import _coefficients, _ozone_airmass, _ozone_tau

    cfg = sos_config(model.multiple_scattering)
    dtype = jnp.result_type(mu_v.dtype, float)
    sca_r, sca_m, ext_r, ext_m = _coefficients(params, model, wl)
    h_r, h_a = params.rayleigh_scale_height, params.aerosol_scale_height
    tr, ta, z = atmosphere_layers(ext_r * h_r, ext_m * h_a, h_r, h_a, cfg.n_layers)
    L = 2 * cfg.n_streams
    chi = jnp.broadcast_to(_aerosol_moments(params, model, L, dtype), (wl.shape[0], L + 1))
    if model.rayleigh_phase == "seed":
        gamma = jnp.asarray(0.0, dtype)
    else:
        gamma = params.p_n / (2.0 - params.p_n)
    mu0 = jnp.clip(mu_s, -1.0, 1.0)
    am_r = _beam_airmass(mu0, z, h_r, model.geometry)[None]
    am_a = _beam_airmass(mu0, z, h_a, model.geometry)[None]
    sv = safe_sqrt(1.0 - mu_v * mu_v)
    s0 = safe_sqrt(1.0 - mu0 * mu0)
    cos_raz = jnp.clip(safe_div(cos_t - mu_v * mu0, sv * s0, 1.0), -1.0, 1.0)
    out = diffuse_radiance_layered(
        tr, ta, params.aerosol_ssa, chi, jnp.maximum(mu0, 0.0), mu_v, cos_raz, params.ground_albedo, cfg, gamma, am_r, am_a
    )
    fade = jnp.clip(1.0 + mu0 / 0.02, 0.0, 1.0)  # sun below the horizon: fade to 0 at mu0 = -0.02
    if model.geometry == "plane-parallel":
        fade = jnp.where(mu0 > 0.0, 1.0, 0.0)
    tau_o3 = _ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        out = out * jnp.exp(-tau_o3 * _ozone_airmass(mu0, model.geometry))
    return out * fade
