"""Per-band optics of a ``Model``: coefficients, phase values, ozone and the solar factor.

The quantities every radiance path (view-ray quadrature, closed form,
multiple scattering, the sky-view table) takes per band of
``model.band_wavelengths_nm``, computed in one place. Wavelengths here are in
metres (``wavelength_m``); the model's band list is in nanometres.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._coefficients import mie_coefficient, rayleigh_sea_level_coefficient
from ._mie import mie_phase, representative_wavelength_nm
from ._constants import DOBSON_UNIT, EARTH_RADIUS_M
from ._params import pressure_factor
from ._phase import cornette_shanks_phase, henyey_greenstein_phase, rayleigh_phase, rayleigh_phase_depolarized
from ._spectral import ozone_cross_section, solar_spectrum

__all__ = [
    "band_wavelengths_m",
    "band_coefficients",
    "phase_values",
    "ozone_tau",
    "ozone_air_mass",
    "solar_factor",
    "OZONE_LAYER_ALTITUDE_M",
]

#: Altitude of the thin ozone layer of :func:`ozone_air_mass` (m).
OZONE_LAYER_ALTITUDE_M = 22_000.0


def band_wavelengths_m(model, dtype) -> Float[Array, " B"]:
    """The model's band wavelengths in metres, as a ``dtype`` array (``B = len(model.band_wavelengths_nm)``)."""
    return jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9, dtype)


def band_coefficients(params, model, wavelength_m: Float[Array, " B"]):
    """Coefficients at the observer per band, 1/m: ``(sca_r, sca_m, ext_r, ext_m)``.

    Rayleigh scattering (eqs. 7-8 with ``model.constants``, times ``pressure_hpa / 1013.25``
    (:func:`~atmos_jax._params.pressure_factor`): the molecular density at an observer above sea
    level; molecules do not absorb, so ``ext_r = sca_r``), Mie scattering (eq. 12: ``c`` is the
    aerosol at the observer) and Mie extinction ``sca_m / aerosol_ssa``. ``wavelength_m`` in m.
    Every radiance path (quadrature, closed form, multiple scattering, sky-view table) takes its
    columns from here, so the observer's pressure reaches all of them.
    """
    sca_r = rayleigh_sea_level_coefficient(wavelength_m, params.p_n, params.rayleigh_scale_height, model.constants)
    sca_r = sca_r * pressure_factor(params)
    sca_m = mie_coefficient(wavelength_m, params.c, params.v, params.K)
    ext_m = sca_m / params.aerosol_ssa
    return sca_r, sca_m, sca_r, ext_m


def phase_values(cos_theta: Float[ArrayLike, "..."], params, model, per_band: bool = False):
    """(Rayleigh, aerosol) phase function values at scattering cosines ``cos_theta``, 1/sr.

    Rayleigh: eq. (1) (``rayleigh_phase="seed"``) or depolarized with ``p_n``;
    aerosol: Henyey-Greenstein, eq. (2), or Cornette-Shanks with ``g``, or (``"mie"``) the Junge
    aerosol's Mie phase function at ``v`` (``atmos_jax._mie.mie_phase``): with ``per_band`` at each
    of ``model.band_wavelengths_nm`` (shape ``cos_theta.shape + (B,)``, for callers working in bands),
    otherwise at their geometric mean (one value per direction, for callers working in channels).
    """
    if model.rayleigh_phase == "seed":
        pr = rayleigh_phase(cos_theta)
    else:
        pr = rayleigh_phase_depolarized(cos_theta, params.p_n)
    if model.aerosol_phase == "hg":
        pm = henyey_greenstein_phase(cos_theta, params.g)
    elif model.aerosol_phase == "mie":
        bands = tuple(model.band_wavelengths_nm)
        pm = mie_phase(cos_theta, params.v, bands if per_band else representative_wavelength_nm(bands))
    else:
        pm = cornette_shanks_phase(cos_theta, params.g)
    return pr, pm


def ozone_tau(params, model, dtype) -> Float[Array, " B"] | None:
    """Vertical ozone optical depth per band (dimensionless), or None when ``model.ozone`` is off.

    ``sigma (cm^2 -> m^2) * ozone_du * DOBSON_UNIT`` (molecules/m^2 per DU).
    """
    if not model.ozone:
        return None
    sigma = jnp.asarray(ozone_cross_section(model.band_wavelengths_nm), dtype)  # cm^2
    return sigma * 1e-4 * params.ozone_du * DOBSON_UNIT


def ozone_air_mass(mu_sun: Float[ArrayLike, "..."], geometry: str, altitude_m=0.0) -> Float[Array, "..."]:
    """Air mass (dimensionless) of a thin ozone layer at 22 km toward a sun of zenith cosine ``mu_sun``.

    Spherical shell: ``(1 + x) / sqrt(mu_sun^2 + 2 x + x^2)`` with ``x = (22 km - a) / (R + a)``, the
    layer's height above an observer at altitude ``altitude_m`` = a (m) over the observer's radius;
    plane-parallel: ``1 / mu_sun`` (``mu_sun`` clamped at 1e-4).
    """
    if geometry == "plane-parallel":
        return 1.0 / jnp.maximum(mu_sun, 1e-4)
    x = (OZONE_LAYER_ALTITUDE_M - altitude_m) / (EARTH_RADIUS_M + altitude_m)
    return (1.0 + x) / jnp.sqrt(jnp.maximum(mu_sun * mu_sun + 2.0 * x + x * x, 1e-12))


def solar_factor(model, dtype) -> Float[Array, " B"] | None:
    """ASTM G173 solar irradiance per band (W m-2 nm-1 at 1 AU) for absolute spectra, else None.

    Only ``spectral="spectrum", solar="astm-g173"`` multiplies the band spectra
    here; colour outputs carry the solar spectrum in ``Model.channel_weights``.
    """
    if model.spectral == "spectrum" and model.solar == "astm-g173":
        return jnp.asarray(solar_spectrum(model.band_wavelengths_nm), dtype)
    return None
