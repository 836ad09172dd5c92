"""The polarized Rayleigh term of the SOS kernel: Fourier kernels of the (I, Q, U) Rayleigh phase matrix.

The scalar kernel (``atmos_jax._sos``) carries the Stokes ``I`` of every
Fourier mode with the full (depolarized Rayleigh + aerosol) phase function.
With ``polarization="rayleigh"`` it also carries ``Q`` and ``U`` of the modes
``m = 0, 1, 2`` (the Rayleigh phase matrix has no others; Chandrasekhar 1950,
ch. X; de Haan, Bosma & Hovenier 1987) and adds to every source the terms of
the phase matrix that a scalar model drops: ``I <- (Q, U)``, ``(Q, U) <- I``
and ``(Q, U) <- (Q, U)``. This module holds those terms; ``_sos`` transports
the extra Stokes channels with the same layer matrices, linear-in-depth
sources, order series and source-function integration as ``I``.

Conventions (the same for every direction, so ``I`` does not depend on them):

* A direction travelling with signed zenith cosine ``mu`` (> 0 downward) and
  azimuth ``phi`` (from the sun's) has the propagation vector
  ``n = (s cos phi, s sin phi, -mu)``, ``s = sqrt(1 - mu^2)``, and the Stokes
  reference frame ``e1 = (-mu cos phi, -mu sin phi, -s)`` (in the meridian
  plane), ``e2 = (-sin phi, cos phi, 0)``; ``Q = |E1|^2 - |E2|^2``, ``U = 2 Re E1 E2*``.
* Classical Rayleigh (dipole) scattering maps the field with the real Jones
  matrix ``A_ab = e_a(out) . e_b(in)`` (the projection ``1 - n n^T``), so the
  phase matrix is ``Z = (3/2) T(A)`` with ``T`` the Jones-to-Mueller map of a
  real matrix (Hovenier, van der Mee & Domke 2004, eq. 1.88); no rotation
  angles, no sign conventions to get wrong. ``Z_11 = (3/4)(1 + cos^2 Theta)``.
* With depolarization ``rho`` the phase matrix is ``Delta Z + (1 - Delta) E_11``
  (Hansen & Travis 1974, eq. 2.15), ``Delta = (1 - rho) / (1 + rho / 2)
  = (1 - gamma) / (1 + 2 gamma)``; the ``E_11`` part is scalar (in ``_sos``'s
  Legendre series), so only ``Delta`` times the polarized blocks is added here.
* Fourier series: ``I = sum_m I^m cos(m phi)``, ``Q = sum_m Q^m cos(m phi)``,
  ``U = sum_m U^m sin(m phi)`` (the sun in the plane ``phi = 0``). The mode-m
  kernel ``K^m_ab(mu, mu')`` (``J^m_a(mu) = omega int K^m_ab I^m_b dmu'``) is
  the exact azimuth projection of ``Z`` on a 16-point uniform grid (``Z`` is a
  trigonometric polynomial of degree 2 in each azimuth, so the grid is exact).

Aerosol: its phase function enters ``I`` only (P11, delta-M, as in the scalar
kernel); it neither polarizes nor carries ``Q, U`` (a depolarizing phase matrix
``diag(P11, 0, 0)``). The Lambertian ground reflects ``I`` only.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from ._numerics import safe_sqrt
from ._sos_tables import SOSConfig, sos_tables

__all__ = ["rayleigh_depolarization_ratio", "polarized_kernels", "polarized_sun_source", "polarized_level_sources",
           "N_POLARIZED_MODES"]

#: Fourier modes of the Rayleigh phase matrix (m = 0, 1, 2).
N_POLARIZED_MODES = 3
_N_AZIMUTH = 16


def rayleigh_depolarization_ratio(gamma):
    """``Delta = (1 - gamma) / (1 + 2 gamma)`` (Hansen & Travis 1974), the polarized share of the Rayleigh phase matrix.

    ``gamma = rho / (2 - rho)``; ``Delta = 1`` for classical Rayleigh (``rho = 0``), 0 for ``rho = 1``.
    """
    return (1.0 - gamma) / (1.0 + 2.0 * gamma)


def _mueller(mu_o, s_o, mu_i, s_i, c, s):
    """Classical Rayleigh phase matrix (I, Q, U) from direction (mu_i, 0) to (mu_o, phi): (..., 3, 3).

    ``c, s = cos phi, sin phi``. Pure arithmetic (works on NumPy and JAX arrays); ``Z_11 = (3/4)(1 + cos^2 Theta)``.
    """
    a11 = mu_o * mu_i * c + s_o * s_i
    a12 = -mu_o * s
    a21 = mu_i * s
    a22 = c
    # C' = A C A^T for the coherency C of each unit Stokes input; rows I' = C11 + C22, Q' = C11 - C22, U' = 2 C12
    p = 0.75  # (3/2) x the 1/2 of the coherency
    i_i = p * (a11 * a11 + a12 * a12 + a21 * a21 + a22 * a22)
    q_i = p * (a11 * a11 + a12 * a12 - a21 * a21 - a22 * a22)
    u_i = 2.0 * p * (a11 * a21 + a12 * a22)
    i_q = p * (a11 * a11 - a12 * a12 + a21 * a21 - a22 * a22)
    q_q = p * (a11 * a11 - a12 * a12 - a21 * a21 + a22 * a22)
    u_q = 2.0 * p * (a11 * a21 - a12 * a22)
    i_u = 2.0 * p * (a11 * a12 + a21 * a22)
    q_u = 2.0 * p * (a11 * a12 - a21 * a22)
    u_u = 2.0 * p * (a11 * a22 + a12 * a21)
    return [[i_i, i_q, i_u], [q_i, q_q, q_u], [u_i, u_q, u_u]]


def _basis(m: int, phi: np.ndarray) -> np.ndarray:
    """(3, A) azimuth basis of the Stokes components of mode m: cos, cos, sin."""
    return np.stack([np.cos(m * phi), np.cos(m * phi), np.sin(m * phi)])


def _norms(m: int) -> np.ndarray:
    """``int basis^2 dphi`` per component (U of mode 0 has none: 1 to avoid 0/0, its basis is 0)."""
    return np.array([2.0 * np.pi, 2.0 * np.pi, 1.0]) if m == 0 else np.full(3, np.pi)


def _fourier_kernel_np(mu_out: np.ndarray, mu_in: np.ndarray, m: int) -> np.ndarray:
    """``K^m_ab(mu_out, mu_in)`` (3, 3, D, S) of classical Rayleigh (signed cosines), exact azimuth projection."""
    phi = 2.0 * np.pi * np.arange(_N_AZIMUTH) / _N_AZIMUTH
    dphi = phi[:, None] - phi[None, :]  # (A, A'): phi_out - phi_in
    mo, mi = mu_out[:, None, None, None], mu_in[None, :, None, None]
    so, si = np.sqrt(np.maximum(1 - mo * mo, 0)), np.sqrt(np.maximum(1 - mi * mi, 0))
    Z = _mueller(mo, so, mi, si, np.cos(dphi), np.sin(dphi))
    b = _basis(m, phi)
    w = (2.0 * np.pi / _N_AZIMUTH) ** 2
    out = np.zeros((3, 3, mu_out.size, mu_in.size))
    for a in range(3):
        for c in range(3):
            z = np.broadcast_to(Z[a][c], (mu_out.size, mu_in.size, _N_AZIMUTH, _N_AZIMUTH))
            out[a, c] = w * np.einsum("dsxy,x,y->ds", z, b[a], b[c]) / (4.0 * np.pi * _norms(m)[a])
    return out


@functools.lru_cache(maxsize=32)
def polarized_kernels(cfg: SOSConfig) -> dict:
    """Static (NumPy) polarized blocks of the classical Rayleigh Fourier kernels, with the stream weights.

    Returns ``streams`` (Mp, 3, 3, 2N, 2N) and ``out`` (Mp, 3, 3, O, 2N): ``K^m_ab(mu_o, mu_i) w_i``
    (``J^m_a(mu_o) = omega Delta sum_b sum_i K I^m_b(mu_i)``) with the ``I <- I`` block set to 0 (the scalar
    Legendre series carries it), ``Mp = min(3, n_modes)``. ``full_streams`` keeps the ``I <- I`` block (tests).
    """
    t = sos_tables(cfg)
    mus = np.concatenate([t["mu"], -t["mu"]])
    mp = min(N_POLARIZED_MODES, cfg.n_modes)
    ks = np.stack([_fourier_kernel_np(mus, mus, m) for m in range(mp)]) * t["ws"]
    ko = np.stack([_fourier_kernel_np(t["mu_out"], mus, m) for m in range(mp)]) * t["ws"]
    full = ks.copy()
    ks[:, 0, 0] = 0.0
    ko[:, 0, 0] = 0.0
    return dict(streams=ks, out=ko, full_streams=full)


def polarized_sun_source(mu0, cfg: SOSConfig, dtype):
    """(Mp, 2, 2N) ``Q^m, U^m`` source of singly scattered unpolarized sunlight per unit ``omega Delta``, 1/sr.

    ``(1 / 4 pi) Z_(Q,U),I(mu_i, mu0, phi)`` projected on the mode basis (``mu0``: sun zenith cosine, traced;
    the beam travels downward at ``phi = 0``). ``sqrt(1 - mu0^2)`` is guarded at the zenith.
    """
    t = sos_tables(cfg)
    mus = np.concatenate([t["mu"], -t["mu"]])
    mp = min(N_POLARIZED_MODES, cfg.n_modes)
    phi = 2.0 * np.pi * np.arange(_N_AZIMUTH) / _N_AZIMUTH
    mo = jnp.asarray(mus[:, None], dtype)
    so = jnp.asarray(np.sqrt(1 - mus * mus)[:, None], dtype)
    s0 = safe_sqrt(1.0 - mu0 * mu0)
    Z = _mueller(mo, so, mu0, s0, jnp.asarray(np.cos(phi), dtype), jnp.asarray(np.sin(phi), dtype))
    zq, zu = Z[1][0], Z[2][0]  # (2N, A)
    rows = []
    for m in range(mp):
        b = _basis(m, phi) * (2.0 * np.pi / _N_AZIMUTH) / (4.0 * np.pi * _norms(m))[:, None]
        rows.append(jnp.stack([zq @ jnp.asarray(b[1], dtype), zu @ jnp.asarray(b[2], dtype)]))
    return jnp.stack(rows)


def polarized_level_sources(field, kernel, n_modes: int):
    """The polarized part of the sources at the levels, per unit layer ``omega Delta``: (B, C, n+1, D).

    Args:
        field: (B, C, n+1, 2N) Stokes channels at the levels, ``C = n_modes + 2 Mp``:
            ``I^0 .. I^(M-1), Q^0 .. Q^(Mp-1), U^0 .. U^(Mp-1)``.
        kernel: (Mp, 3, 3, D, 2N) from :func:`polarized_kernels` (``streams`` or ``out``).
        n_modes: ``M``, the number of ``I`` modes.

    Returns:
        The same channel layout; the ``I`` channels of modes >= Mp are 0.
    """
    mp = kernel.shape[0]
    v = jnp.stack([field[:, :mp], field[:, n_modes:n_modes + mp], field[:, n_modes + mp:]], axis=2)  # (B, Mp, 3, n+1, 2N)
    c = jnp.einsum("macdi,bmcki->bmakd", jnp.asarray(kernel, field.dtype), v)  # (B, Mp, 3, n+1, D)
    B, _, _, k1, d = c.shape
    pad = jnp.zeros((B, n_modes - mp, k1, d), field.dtype)
    return jnp.concatenate([c[:, :, 0], pad, c[:, :, 1], c[:, :, 2]], axis=1)
