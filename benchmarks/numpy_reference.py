"""NumPy/SciPy implementation of the same single-scattering sky model (for the scipy comparison).

A line-by-line port of ``atmos_jax.sky_radiance`` for ``Model(spectral="rgb")``
with physical Rayleigh constants, depolarized Rayleigh and Henyey-Greenstein
phases, spherical or plane-parallel exponential atmosphere, clustered
Gauss-Legendre view nodes and the Chapman sun path (``scipy.special.erfcx``).
It is what one would write without JAX; ``bench_fitting`` fits it with
``scipy.optimize.least_squares`` and finite-difference Jacobians.
"""

from __future__ import annotations

import numpy as np
from scipy.special import erfcx

R_EARTH = 6_371_000.0
TOP = 100_000.0
K_NM = np.array([400.0, 450.0, 530.0, 550.0, 680.0, 700.0, 800.0])
K_V4 = np.array([0.6564, 0.6660, 0.6756, 0.6777, 0.6863, 0.6871, 0.6902])
RGB_M = np.array([700e-9, 530e-9, 400e-9])
N_S = 2.546899e25
COLUMN = 8_435.0


def _n_minus_1(lam):
    s2 = (1e-6 / lam) ** 2
    n300 = (8060.51 + 2480990.0 / (132.274 - s2) + 17455.7 / (39.32957 - s2)) * 1e-8
    return n300 * (1.0 + 0.54 * (360e-6 - 0.0003))


def coefficients(lam, c, v, K, p_n, h_r):
    """Sea-level Rayleigh and Mie scattering coefficients (1/m) per wavelength (m)."""
    nm1 = _n_minus_1(lam)
    n2m1 = nm1 * (nm1 + 2.0)
    p = np.clip(p_n, 0.0, 0.5)
    king = (6.0 + 3.0 * p) / (6.0 - 7.0 * p)
    beta_r = 8.0 * np.pi**3 * n2m1**2 / (3.0 * N_S * lam**4) * king * COLUMN / h_r
    k = K * np.interp(lam * 1e9, K_NM, K_V4 / np.interp(550.0, K_NM, K_V4))
    beta_m = 0.434 * np.pi * c * (2.0 * np.pi / lam) ** (v - 2.0) * k * 0.01 ** (v - 3.0)
    return beta_r, beta_m


def chapman(x, mu):
    mu = np.maximum(mu, 0.0)
    z = np.maximum(1.0 - mu * mu, 1e-30)
    q = np.sqrt(0.5 * x / z)
    return np.sqrt(np.pi) * q * erfcx(mu * q)


def _top_length(r, mu, H):
    """Optical length to space from radius r (any mu sign; ground-hitting rays opaque)."""
    amu = np.abs(mu)
    up = H * np.exp(-(r - R_EARTH) / H) * chapman(r / H, amu)
    r_t = r * np.sqrt(np.maximum(1.0 - mu * mu, 0.0))
    lt = H * np.exp(np.minimum(-(r_t - R_EARTH) / H, 50.0)) * np.sqrt(0.5 * np.pi * r_t / H)
    down = np.where(r_t < R_EARTH, H * np.exp(50.0), 2.0 * lt - up)
    return np.where(mu >= 0, up, down)


def sky_radiance(view_dirs, sun_dir, c, v, K, p_n, g, nodes=8, spherical=True, h_r=8000.0, h_m=1200.0):
    """(P, 3) RGB radiance per unit extraterrestrial irradiance (1/sr), same model as atmos_jax."""
    view = np.asarray(view_dirs, float).reshape(-1, 3)
    sun = np.asarray(sun_dir, float)
    beta_r, beta_m = coefficients(RGB_M, c, v, K, p_n, h_r)
    mu_v = view[:, 2]
    ct = np.clip(view @ sun, -1.0, 1.0)
    gam = p_n / (2.0 - p_n)
    pr = 3.0 / (4.0 * (1 + 2 * gam)) * ((1 + 3 * gam) + (1 - gam) * ct * ct) / (4 * np.pi)
    d = (1.0 - g) ** 2 + 2.0 * g * (1.0 - ct)
    pm = (1.0 - g) * (1.0 + g) / (4 * np.pi * d * np.sqrt(d))
    x, w = np.polynomial.legendre.leggauss(nodes)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    mu = np.maximum(mu_v, 0.0)[:, None]
    if spherical:
        S = np.sqrt((R_EARTH * mu) ** 2 + (2 * R_EARTH + TOP) * TOP) - R_EARTH * mu
        L = h_r * chapman(R_EARTH / h_r, mu)
        L_m = h_m * chapman(R_EARTH / h_m, mu)
    else:
        mu = np.maximum(mu, 1e-4)
        S, L, L_m = TOP / mu, h_r / mu, h_m / mu
    a = -np.expm1(-S / L)
    if spherical:  # the sun's optical lengths at the observer (the node map uses k_view - k_sun)
        mu_sun0 = max(sun[2], 0.0)
        sun_r, sun_m = h_r * chapman(R_EARTH / h_r, mu_sun0), h_m * chapman(R_EARTH / h_m, mu_sun0)
    else:
        mu_sun0 = max(sun[2], 1e-4)
        sun_r, sun_m = h_r / mu_sun0, h_m / mu_sun0
    k_view = beta_r.min() * L * a + beta_m.min() * L_m
    k = np.maximum(k_view - (beta_r.min() * sun_r + beta_m.min() * sun_m), 1e-6)
    b = -np.expm1(-k)
    y = -np.log1p(-x * b) / k
    dy = b / (k * (1.0 - x * b))
    q = a * y
    s = -L * np.log1p(-q)
    ws = w * dy * a * L / (1.0 - q)
    if spherical:
        r = np.sqrt(R_EARTH**2 + s * (s + 2 * R_EARTH * mu))
        h = r - R_EARTH
        mu_s = (R_EARTH * sun[2] + s * ct[:, None]) / r
        mu_n = (R_EARTH * mu + s) / r
        l_r = np.maximum(_top_length(R_EARTH, mu, h_r) - _top_length(r, mu_n, h_r), 0) + _top_length(r, mu_s, h_r)
        l_m = np.maximum(_top_length(R_EARTH, mu, h_m) - _top_length(r, mu_n, h_m), 0) + _top_length(r, mu_s, h_m)
    else:
        h = s * mu
        mu0 = max(sun[2], 1e-4)
        l_r = h_r * (1 - np.exp(-h / h_r)) / mu + h_r * np.exp(-h / h_r) / mu0
        l_m = h_m * (1 - np.exp(-h / h_m)) / mu + h_m * np.exp(-h / h_m) / mu0
    rho_r, rho_m = np.exp(-h / h_r), np.exp(-h / h_m)
    tau = l_r[..., None] * beta_r + l_m[..., None] * beta_m
    tr = np.exp(-np.minimum(tau, 80.0))
    out = (np.sum((rho_r * ws)[..., None] * tr, 1) * beta_r * pr[:, None]
           + np.sum((rho_m * ws)[..., None] * tr, 1) * beta_m * pm[:, None])
    return np.where((mu_v >= -1e-6)[:, None], out, 0.0)
