"""Scattering coefficients: eqs. (4), (7), (8) and (12), plus the King factor and n(lambda).

Units: wavelengths in metres, coefficients in 1/m, angular coefficients in 1/(m sr).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._constants import K_REFERENCE_WAVELENGTH_M, K_TABLE_V4, PHYSICAL, RayleighConstants
from ._numerics import safe_pow

__all__ = [
    "angular_scattering_coefficient",
    "king_factor",
    "air_refractive_index_minus_one",
    "rayleigh_coefficient",
    "rayleigh_angular_coefficient",
    "rayleigh_sea_level_coefficient",
    "bodhaine_rayleigh_optical_depth",
    "k_curve",
    "mie_coefficient",
    "mie_unit_factor",
    "concentration_from_turbidity",
    "turbidity_from_concentration",
]

#: Largest depolarization factor accepted before the King factor's pole at 6/7.
P_N_MAX = 0.5


def angular_scattering_coefficient(beta: Float[ArrayLike, "..."], phase: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Angular scattering coefficient, eq. (4): ``beta(theta) = beta * f(theta)``, 1/(m sr).

    Example:
        >>> float(angular_scattering_coefficient(2.0, 0.5))
        1.0
    """
    return jnp.asarray(beta) * jnp.asarray(phase)


def king_factor(p_n: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """King correction factor ``(6 + 3 p_n) / (6 - 7 p_n)`` of eqs. (7)-(8), dimensionless.

    ``p_n`` is clipped to ``[0, 0.5]`` (the pole is at 6/7; air is near 0.03).

    Example:
        >>> round(float(king_factor(0.035)), 4)
        1.0608
    """
    p = jnp.clip(jnp.asarray(p_n), 0.0, P_N_MAX)
    return (6.0 + 3.0 * p) / (6.0 - 7.0 * p)


def air_refractive_index_minus_one(wavelength: Float[ArrayLike, "..."], co2_ppm: float = 360.0) -> Float[Array, "..."]:
    """Refractive index of dry air minus one at 288.15 K, 1013.25 hPa (Peck & Reeder 1972).

    With the CO2 correction of Bodhaine et al. (1999), eq. (19). ``wavelength`` in m.

    Example:
        >>> round(float(air_refractive_index_minus_one(550e-9)) * 1e4, 3)
        2.778
    """
    sigma2 = (1e-6 / jnp.asarray(wavelength)) ** 2  # 1/um^2
    n300 = (8060.51 + 2480990.0 / (132.274 - sigma2) + 17455.7 / (39.32957 - sigma2)) * 1e-8
    return n300 * (1.0 + 0.54 * (co2_ppm * 1e-6 - 0.0003))


def _polarizability_term(wavelength, n_minus_1, number_density):
    """``(n^2 - 1)^2 / (N lambda^4)`` with ``n^2 - 1 = (n - 1)(n + 1)`` (float32-safe), units m^-1 (m^3 / m^4)."""
    lam = jnp.asarray(wavelength)
    nm1 = jnp.asarray(n_minus_1)
    n2m1 = nm1 * (nm1 + 2.0)
    return n2m1**2 / (number_density * lam**4)


def rayleigh_coefficient(
    wavelength: Float[ArrayLike, "..."],
    n_minus_1: Float[ArrayLike, "..."],
    number_density: Float[ArrayLike, ""],
    p_n: Float[ArrayLike, ""],
) -> Float[Array, "..."]:
    """Total Rayleigh scattering coefficient, eq. (7), in 1/m.

    ``beta = 8 pi^3 (n^2 - 1)^2 / (3 N lambda^4) * (6 + 3 p_n) / (6 - 7 p_n)``,
    with ``n^2 - 1`` computed as ``(n - 1)(n + 1)`` from ``n_minus_1`` so float32
    keeps its precision. ``wavelength`` in m, ``number_density`` in m^-3.

    Example:
        >>> round(float(rayleigh_coefficient(550e-9, 3e-4, 2.545e25, 0.035)) * 1e5, 3)
        1.356
    """
    return 8.0 * jnp.pi**3 / 3.0 * _polarizability_term(wavelength, n_minus_1, number_density) * king_factor(p_n)


def rayleigh_angular_coefficient(
    wavelength: Float[ArrayLike, "..."],
    cos_theta: Float[ArrayLike, "..."],
    n_minus_1: Float[ArrayLike, "..."],
    number_density: Float[ArrayLike, ""],
    p_n: Float[ArrayLike, ""],
) -> Float[Array, "..."]:
    """Angular Rayleigh scattering coefficient, eq. (8), in 1/(m sr).

    ``beta(theta) = pi^2 (n^2 - 1)^2 / (2 N lambda^4) * King(p_n) * (1 + cos^2 theta)``.
    (The seed prints ``pi^3``; integrating over the sphere shows the consistent
    factor with eq. (7) is ``pi^2``: ``beta(theta) = beta * 3/(16 pi) (1 + cos^2)``.)

    Example:
        >>> b = rayleigh_coefficient(550e-9, 3e-4, 2.545e25, 0.035)
        >>> ba = rayleigh_angular_coefficient(550e-9, 0.0, 3e-4, 2.545e25, 0.035)
        >>> round(float(ba / b * 16 * 3.141592653589793 / 3), 6)
        1.0
    """
    c = jnp.asarray(cos_theta)
    term = _polarizability_term(wavelength, n_minus_1, number_density)
    return jnp.pi**2 / 2.0 * term * king_factor(p_n) * (1.0 + c * c)


def rayleigh_sea_level_coefficient(
    wavelength: Float[ArrayLike, "..."],
    p_n: Float[ArrayLike, ""],
    scale_height: Float[ArrayLike, ""],
    constants: RayleighConstants = PHYSICAL,
) -> Float[Array, "..."]:
    """Sea-level Rayleigh coefficient (1/m) of a constant set, eq. (7) underneath.

    ``SEED``: eq. (7) with n - 1 = 3e-4 and N = 2.545e25. ``PHYSICAL``: eq. (7)
    with Peck & Reeder n(lambda) and N_s, scaled by ``column_length / scale_height``
    so that the column optical depth equals Bodhaine et al. (1999) whatever the
    density profile's scale height (0.0971 at 550 nm for p_n = 0.0279).
    """
    if constants.n_minus_1 is None:
        nm1 = air_refractive_index_minus_one(wavelength)
    else:
        nm1 = constants.n_minus_1
    beta = rayleigh_coefficient(wavelength, nm1, constants.number_density, p_n)
    if constants.column_length_m is not None:
        beta = beta * constants.column_length_m / scale_height
    return beta


def bodhaine_rayleigh_optical_depth(wavelength: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Sea-level Rayleigh optical depth fit of Bodhaine et al. (1999), eq. (30), dimensionless.

    For 1013.25 hPa, 45 deg latitude, 360 ppm CO2. ``wavelength`` in m.

    Example:
        >>> round(float(bodhaine_rayleigh_optical_depth(550e-9)), 4)
        0.0971
    """
    lam = jnp.asarray(wavelength) * 1e6
    l2 = lam * lam
    return 0.0021520 * (1.0455996 - 341.29061 / l2 - 0.90230850 * l2) / (1.0 + 0.0027059889 / l2 - 85.968563 * l2)


def k_curve(wavelength: Float[ArrayLike, "..."], K: Float[ArrayLike, ""]) -> Float[Array, "..."]:
    """The wavelength-dependent Mie factor K(lambda) of eq. (12), dimensionless.

    Preetham's tabulated curve for v = 4, scaled so that ``K(550 nm) = K``
    (``K = 0.6777`` reproduces the table). Linear interpolation, constant
    outside 400-800 nm. ``wavelength`` in m.

    Example:
        >>> round(float(k_curve(400e-9, 0.6777)), 4)
        0.6564
    """
    lam_nm = jnp.asarray(wavelength) * 1e9
    dtype = lam_nm.dtype if jnp.issubdtype(lam_nm.dtype, jnp.floating) else jnp.result_type(float)
    table_nm, table_k = K_TABLE_V4
    k_ref = float(np.interp(K_REFERENCE_WAVELENGTH_M * 1e9, table_nm, table_k))
    # the interpolant as a sum of clipped ramps, one per table interval (np.interp's values, constant
    # outside the table): elementwise, where jnp.interp's search and gathers cost XLA a dozen kernels
    slopes = np.diff(table_k / k_ref) / np.diff(table_nm)
    shape = jnp.full_like(lam_nm, table_k[0] / k_ref, dtype=dtype)
    for lo, hi, slope in zip(table_nm[:-1].tolist(), table_nm[1:].tolist(), slopes.tolist()):  # Python floats: weak
        shape = shape + slope * (jnp.clip(lam_nm, lo, hi) - lo)
    return K * shape


def mie_unit_factor(v: Float[ArrayLike, ""]) -> Float[Array, ""]:
    """Unit correction ``0.01^(v - 3)`` that makes eq. (12) give 1/m with lambda in m.

    Preetham's c is in centimetre-based units (Smits 1999's "unit correction for
    c"); the SI concentration is ``c_SI = c * 0.01^(v - 3)``.
    """
    return jnp.exp((jnp.asarray(v) - 3.0) * jnp.log(0.01))


def mie_coefficient(
    wavelength: Float[ArrayLike, "..."],
    c: Float[ArrayLike, ""],
    v: Float[ArrayLike, ""],
    K: Float[ArrayLike, ""],
) -> Float[Array, "..."]:
    """Mie (aerosol) scattering coefficient at sea level, eq. (12), in 1/m.

    ``beta_M = 0.434 c pi (2 pi / lambda)^(v - 2) K(lambda) * 0.01^(v - 3)``.

    Units: ``wavelength`` in m; ``c`` in the seed's / Preetham's convention
    (range 6e-17 ... 25e-17, i.e. turbidity 1.9 ... 4.8); the factor
    ``0.01^(v - 3)`` is the unit correction of Smits' Preetham code. Read
    literally in SI (without it) turbidity 2 would give an aerosol optical depth
    near 9. SI equivalent: ``0.434 pi c_SI (2 pi / lambda)^(v - 2) K`` with
    ``c_SI = c * 0.01^(v - 3)``. ``K`` is the value of K(lambda) at 550 nm
    (see :func:`k_curve`).

    Example:
        >>> c = concentration_from_turbidity(2.0)
        >>> round(float(mie_coefficient(550e-9, c, 4.0, 0.6777)) * 1e5, 2)  # 1/m
        7.93
    """
    lam = jnp.asarray(wavelength)
    return 0.434 * jnp.pi * c * safe_pow(2.0 * jnp.pi / lam, v - 2.0) * k_curve(lam, K) * mie_unit_factor(v)


def concentration_from_turbidity(turbidity: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Preetham's relation ``c = (0.6544 T - 0.6510) 1e-16`` (seed convention for c).

    Example:
        >>> round(float(concentration_from_turbidity(3.0)) * 1e17, 3)
        13.122
    """
    return (0.6544 * jnp.asarray(turbidity) - 0.6510) * 1e-16


def turbidity_from_concentration(c: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Inverse of :func:`concentration_from_turbidity`: ``T = (c 1e16 + 0.6510) / 0.6544``."""
    return (jnp.asarray(c) * 1e16 + 0.6510) / 0.6544


