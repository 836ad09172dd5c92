"""atmos_jax: differentiable daylight sky scattering (Wallner 2011 / Preetham 2003 and beyond).

The public face: everything a user needs is re-exported here; the
implementation lives in small private modules, one concept each.

Example:
    >>> import atmos_jax as aj
    >>> L = aj.sky_radiance(aj.direction_from_angles(0.5, 1.0), aj.sun_direction(40.0, 180.0), aj.Params())
"""

from ._coefficients import (
    air_refractive_index_minus_one,
    angular_scattering_coefficient,
    bodhaine_rayleigh_optical_depth,
    concentration_from_turbidity,
    k_curve,
    king_factor,
    mie_coefficient,
    mie_unit_factor,
    rayleigh_angular_coefficient,
    rayleigh_coefficient,
    rayleigh_sea_level_coefficient,
    turbidity_from_concentration,
)
from ._constants import (
    AEROSOL_SCALE_HEIGHT_M,
    ATMOSPHERE_HEIGHT_M,
    EARTH_RADIUS_M,
    K_TABLE_V4,
    PHYSICAL,
    RAYLEIGH_SCALE_HEIGHT_M,
    SEED,
    RayleighConstants,
    rgb_wavelengths,
    wavelength_blue,
    wavelength_green,
    wavelength_red,
)
from ._geometry import angles_from_direction, direction_from_angles, scattering_cosine, sun_direction
from ._integrate import (
    inscattering_constant_density,
    inscattering_plane_parallel_layers,
    inscattering_quadrature,
    radiance_along_ray,
    sky_radiance_from_inscattering,
)
from ._model import Model, sky_radiance, sky_spectral_radiance, transmittance
from ._optical import (
    chapman_function,
    extinction,
    optical_length,
    optical_length_to_top_quadrature,
    optical_length_to_top_spherical,
    optical_mass,
)
from ._params import PARAMETER_NAMES, Params, aerosol_optical_depth, angstrom_exponent, rayleigh_optical_depth, turbidity
from ._phase import cornette_shanks_phase, henyey_greenstein_phase, rayleigh_phase, rayleigh_phase_depolarized
from ._spectral import (
    COLOR_OUTPUTS,
    DOBSON_UNIT,
    available_cameras,
    band_edges,
    band_wavelengths,
    color_weights,
    earth_sun_distance_factor,
    ozone_cross_section,
    ozone_optical_depth,
    solar_irradiance_at,
    solar_spectrum,
)

__version__ = "0.1.0"
