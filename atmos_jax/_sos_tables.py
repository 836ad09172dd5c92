"""Static set-up of the SOS multiple-scattering solve: sizes, quadrature tables, layer levels.

Everything here is fixed at trace time: the ``SOSConfig`` sizes and their named
presets, the double-Gauss streams and normalised associated Legendre
functions (``sos_tables``), and the layer levels equally spaced in the mean
column fraction of an 8 km Rayleigh and a 1.2 km aerosol profile
(``layer_altitudes``, ``atmosphere_layers``). The solver itself is
``atmos_jax._sos``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._numerics import safe_sqrt

__all__ = [
    "SOSConfig",
    "MS_CONFIGS",
    "sos_config",
    "sos_tables",
    "norm_legendre_jnp",
    "layer_altitudes",
    "atmosphere_layers",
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


@functools.lru_cache(maxsize=None)
def _legendre_recurrence(n_modes: int, n_terms: int):
    """Per-degree coefficients of :func:`norm_legendre_jnp`'s recurrence, vectors over the order ``m``.

    ``Lambda_l = a_l mu Lambda_{l-1} - b_l Lambda_{l-2} + d_l Lambda_m^m`` for every ``m`` at once:
    ``d_l = [l == m]``; ``a_l = sqrt(2m + 1)`` at ``l = m + 1``, ``(2l - 1) / sqrt(l^2 - m^2)`` and
    ``b_l = sqrt((l - 1)^2 - m^2) / sqrt(l^2 - m^2)`` for ``l >= m + 2``; zero for ``l < m``.
    Also ``c_m = prod_{k<=m} sqrt((2k - 1) / 2k)`` (``Lambda_m^m = c_m s^m``). NumPy, (L, M) and (M,).
    """
    m = np.arange(n_modes, dtype=np.float64)
    a = np.zeros((n_terms, n_modes))
    b = np.zeros((n_terms, n_modes))
    d = np.zeros((n_terms, n_modes))
    for l in range(n_terms):
        d[l] = l == m
        a[l] = np.where(l == m + 1, np.sqrt(2 * m + 1), 0.0)
        deep = l >= m + 2
        root = np.sqrt(np.where(deep, l * l - m * m, 1.0))
        a[l] = np.where(deep, (2 * l - 1) / root, a[l])
        b[l] = np.where(deep, np.sqrt(np.where(deep, (l - 1) ** 2 - m * m, 0.0)) / root, 0.0)
    c = np.cumprod(np.concatenate([[1.0], np.sqrt((2 * m[1:] - 1) / (2 * m[1:]))]))
    return a, b, d, c


def norm_legendre_jnp(mu, n_modes: int, n_terms: int):
    """Normalised associated Legendre functions (as ``_norm_legendre_np``) in JAX for a traced scalar ``mu``: (M, L).

    The degree recurrence runs over ``l`` on vectors of every order ``m`` at once (coefficients from
    ``_legendre_recurrence``): about ``5 L`` small operations rather than ``5 M L`` scalar ones,
    which XLA would compile into a hundred-odd scalar kernels per program.
    """
    a, b, d, c = _legendre_recurrence(int(n_modes), int(n_terms))
    dtype = jnp.result_type(mu, jnp.float32)
    s = safe_sqrt(1.0 - mu * mu)
    # s^m as a running product (a scan: exact at s = 0, and cheaper to compile than jnp.cumprod)
    _, powers = jax.lax.scan(lambda acc, _: (acc * s, acc), jnp.ones_like(s), None, length=n_modes)
    pmm = jnp.asarray(c, dtype) * jnp.moveaxis(powers, 0, -1)  # (..., M): Lambda_m^m = c_m s^m
    mu_v = jnp.asarray(mu, dtype)[..., None]

    def degree(carry, coef):  # Lambda_l from Lambda_{l-1}, Lambda_{l-2}
        prev2, prev1 = carry
        a_l, b_l, d_l = coef
        row = a_l * mu_v * prev1 - b_l * prev2 + d_l * pmm
        return (prev1, row), row

    zero = jnp.zeros_like(pmm)
    _, rows = jax.lax.scan(degree, (zero, zero), tuple(jnp.asarray(x, dtype) for x in (a, b, d)))
    return jnp.moveaxis(rows, 0, -1)  # (..., M, L)


@functools.lru_cache(maxsize=32)
def sos_tables(cfg: SOSConfig) -> dict:
    """Static (NumPy) tables of an SOS solve: Gauss streams ``mu``/``w``/``ws``, normalised Legendre
    functions at the streams (``lam_s``) and the output elevations (``lam_out``), ``mu_out``,
    ``d_elev`` (rad) and the Fourier factors ``m_factor`` (1 for m = 0, else 2)."""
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


def atmosphere_layers(tau_r, tau_a, h_r, h_a, n_layers: int):
    """Split column optical depths (B,) into exponential-profile layers (B, n), top first.

    ``tau_r``, ``tau_a``: vertical Rayleigh / aerosol optical depths per band
    (dimensionless); ``h_r``, ``h_a``: their scale heights (m). Returns the
    per-layer optical depths between the :func:`layer_altitudes` levels and the
    level altitudes ``z`` (m, top first).

    Example:
        >>> import jax.numpy as jnp
        >>> tr, ta, z = atmosphere_layers(jnp.array([0.1]), jnp.array([0.2]), 8000.0, 1200.0, 4)
        >>> tr.shape, round(float(tr.sum()), 6)
        ((1, 4), 0.1)
    """
    z = jnp.asarray(layer_altitudes(n_layers), jnp.result_type(tau_r))
    fr = jnp.exp(-z / h_r)
    fa = jnp.exp(-z / h_a)
    return tau_r[:, None] * (fr[1:] - fr[:-1])[None], tau_a[:, None] * (fa[1:] - fa[:-1])[None], z
