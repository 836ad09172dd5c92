"""Constant sets, the K(lambda) table, Earth and atmosphere sizes.

Two Rayleigh constant sets are provided:

* ``SEED``: the seed document's constants (Wallner 2011 after Preetham 2003):
  refractive index ``n = 1.0003``, molecular number density ``N = 2.545e25 m^-3``
  and depolarization ``p_n = 0.035``. The seed prints ``p_n = 0.0035``; that is a
  typo of an early draft (Preetham and almost every implementation use 0.035,
  King factor 1.0608). With these constants eq. (7) gives
  ``beta_R(550 nm) = 1.356e-5 1/m``, about 17 % above the physical value.
* ``PHYSICAL``: Bodhaine et al. (1999): Peck & Reeder (1972) refractive index of
  air with a 360 ppm CO2 correction, ``N_s = 2.546899e25 m^-3`` (288.15 K,
  1013.25 hPa) and ``p_n = 0.0279`` (King factor 1.048). The sea-level
  coefficient is scaled so that the column of an exponential 8 km atmosphere
  holds the Bodhaine optical depth (0.0971 at 550 nm): the real column equals
  8.435 km of sea-level air.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = [
    "RayleighConstants",
    "SEED",
    "PHYSICAL",
    "EARTH_RADIUS_M",
    "ATMOSPHERE_HEIGHT_M",
    "RAYLEIGH_SCALE_HEIGHT_M",
    "AEROSOL_SCALE_HEIGHT_M",
    "K_TABLE_V4",
    "K_REFERENCE_WAVELENGTH_M",
    "DOBSON_UNIT",
    "HORIZON_TOLERANCE",
    "PLANE_PARALLEL_MU_MIN",
    "rgb_wavelengths",
    "wavelength_blue",
    "wavelength_green",
    "wavelength_red",
]

#: Mean Earth radius (m).
EARTH_RADIUS_M = 6_371_000.0
#: Top of the model atmosphere above the ground (m).
ATMOSPHERE_HEIGHT_M = 100_000.0
#: Default Rayleigh (molecular) density scale height (m).
RAYLEIGH_SCALE_HEIGHT_M = 8_000.0
#: Default aerosol density scale height (m).
AEROSOL_SCALE_HEIGHT_M = 1_200.0
#: Column of the standard atmosphere expressed as metres of sea-level air (m);
#: P / (m_air g N_s) for 1013.25 hPa, 45 deg latitude (Bodhaine et al. 1999).
BODHAINE_COLUMN_LENGTH_M = 8_435.0
#: One Dobson unit, molecules per m^2: 0.01 mm of pure ozone at 273.15 K, 1 atm
#: (1e-5 m times the Loschmidt number 2.6867e25 m^-3).
DOBSON_UNIT = 2.6867e20
#: Directions with a zenith cosine above -HORIZON_TOLERANCE count as sky (float32 cos(pi/2) < 0).
HORIZON_TOLERANCE = 1e-6
#: Smallest zenith cosine of a plane-parallel path (dimensionless): a grazing or
#: below-horizon ray is clamped here (effectively opaque; no light in that geometry).
PLANE_PARALLEL_MU_MIN = 1e-4


@dataclasses.dataclass(frozen=True)
class RayleighConstants:
    """A named set of Rayleigh constants (hashable; used as static config).

    Attributes:
        name: ``"seed"`` or ``"physical"``.
        n_minus_1: refractive index of air minus one at the reference state;
            ``None`` means wavelength dependent (Peck & Reeder 1972).
        number_density: molecules per m^3 at the reference state (m^-3).
        p_n: depolarization factor (dimensionless) recommended with this set.
        column_length_m: length of sea-level air equal to the real column (m),
            or ``None`` to use the density profile's own scale height.
    """

    name: str
    n_minus_1: float | None
    number_density: float
    p_n: float
    column_length_m: float | None


#: The seed's constants (eq. 7 text), with p_n = 0.035 (the seed's 0.0035 is a typo).
SEED = RayleighConstants("seed", 3.0e-4, 2.545e25, 0.035, None)
#: Bodhaine et al. (1999) constants: Peck & Reeder n(lambda), N_s, p_n = 0.0279.
PHYSICAL = RayleighConstants("physical", None, 2.546899e25, 0.0279, BODHAINE_COLUMN_LENGTH_M)

#: K(lambda) for Junge exponent v = 4 as tabulated by Preetham (1999) / Smits;
#: wavelength in nm. Interpolated linearly, held constant outside the table.
K_TABLE_V4 = (
    np.array([400.0, 450.0, 530.0, 550.0, 680.0, 700.0, 800.0]),
    np.array([0.6564, 0.6660, 0.6756, 0.6777, 0.6863, 0.6871, 0.6902]),
)
#: The wavelength at which the fitted scalar ``K`` equals the table (m).
K_REFERENCE_WAVELENGTH_M = 550e-9


def wavelength_blue() -> float:
    """Blue wavelength of the seed's RGB sampling, eq. (9): 400e-9 m."""
    return 400e-9


def wavelength_green() -> float:
    """Green wavelength of the seed's RGB sampling, eq. (10): 530e-9 m."""
    return 530e-9


def wavelength_red() -> float:
    """Red wavelength of the seed's RGB sampling, eq. (11): 700e-9 m."""
    return 700e-9


def rgb_wavelengths() -> tuple[float, float, float]:
    """The seed's RGB wavelengths, eqs. (9)-(11), in metres, ordered (R, G, B).

    Example:
        >>> rgb_wavelengths()
        (7e-07, 5.3e-07, 4e-07)
    """
    return (wavelength_red(), wavelength_green(), wavelength_blue())
