"""atmos_jax: differentiable daylight sky scattering (Wallner 2011 / Preetham 2003 and beyond).

The public face: everything a user needs is re-exported here; the
implementation lives in small private modules, one concept each. Names load
lazily on first use, so ``import atmos_jax`` (and ``atmos-render --help``)
does not pay for importing JAX until something is computed.

Example:
    >>> import atmos_jax as aj
    >>> L = aj.sky_radiance(aj.direction_from_angles(0.5, 1.0), aj.sun_direction(40.0, 180.0), aj.Params())
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_EXPORTS: dict[str, tuple[str, ...]] = {
    "_auto": ("candidate_models", "choose_model", "MAX_FACTOR", "MS_LADDER", "MS_REFERENCE", "POLARIZATION_REFERENCE", "reference_model", "relative_cost", "scene_sample",),
    "_export_cache": ("export_cache_dir", "forget_loaded_programs", "persistent_call", "source_fingerprint",),
    "_image_io": ("auto_exposure", "encode_srgb", "new_file_mode", "OutputExistsError", "write_atomic", "write_exr",
                  "write_png_srgb", "write_text_atomic",),
    "_multiple": ("multiple_scattering_radiance",),
    "_mie": ("load_mie_table", "MieTable", "mie_legendre_moments", "mie_optics", "mie_phase", "MIE_TABLE_PATH", "representative_wavelength_nm",),
    "_mie_build": ("build_mie_table", "chebyshev_lobatto_nodes", "DEFAULT_RADIUS_RANGE_UM", "DEFAULT_REFRACTIVE_INDEX",
                   "DEFAULT_TABLE_WAVELENGTHS_NM", "DEFAULT_THETA_DEG", "DEFAULT_V_RANGE", "junge_mie_optics",),
    "_sos": ("diffuse_radiance_homogeneous", "diffuse_radiance_layered",),
    "_sos_tables": ("atmosphere_layers", "layer_altitudes", "MS_CONFIGS", "SOSConfig", "sos_config",),
    "_skyview": ("build_skyview", "render_rows", "render_skyview", "ROW_POINTS", "skyview_radiance", "SkyViewTable",),
    "_camera": ("camera_from_dict", "CAMERA_FIELDS", "CAMERA_MODELS", "fisheye_defaults",),
    "_camera_frame": ("rotation_from_yaw_pitch_roll",),
    "_camera_response": ("CameraResponse",),
    "_camera_models": ("EquirectangularCamera", "FisheyeEquidistantCamera", "KannalaBrandtCamera", "PinholeCamera",),
    "_coefficients": ("air_refractive_index_minus_one", "angular_scattering_coefficient", "bodhaine_rayleigh_optical_depth", "concentration_from_turbidity", "k_curve", "king_factor", "mie_coefficient", "mie_unit_factor", "rayleigh_angular_coefficient", "rayleigh_coefficient", "rayleigh_sea_level_coefficient", "turbidity_from_concentration",),
    "_constants": ("AEROSOL_SCALE_HEIGHT_M", "ATMOSPHERE_HEIGHT_M", "DOBSON_UNIT", "EARTH_RADIUS_M", "K_TABLE_V4", "PHYSICAL", "RAYLEIGH_SCALE_HEIGHT_M", "RayleighConstants", "rgb_wavelengths", "SEED", "wavelength_blue", "wavelength_green", "wavelength_red",),
    "_geometry": ("angles_from_direction", "direction_from_angles", "scattering_cosine", "sun_direction",),
    "_integrate": ("inscattering_constant_density", "inscattering_plane_parallel_layers", "inscattering_quadrature", "inscattering_spherical", "radiance_along_ray", "sky_radiance_from_inscattering",),
    "_view_nodes": ("view_nodes", "ViewNodes",),
    "_model": ("Model",),
    "_sky": ("multiple_scattering_scans", "sky_radiance", "sky_radiance_scans", "sky_spectral_radiance", "transmittance",
             "solve_multiple_scattering", "multiple_scattering_at"),
    "_optical": ("chapman_function", "erfcx", "extinction", "optical_length", "optical_length_to_top_quadrature", "optical_length_to_top_spherical", "optical_mass",),
    "_params": ("aerosol_optical_depth", "angstrom_exponent", "check_asymmetry", "G_MAX", "G_MIN", "PARAMETER_NAMES",
                "Params", "rayleigh_optical_depth", "turbidity", "junge_angstrom_exponent", "standard_pressure_hpa", "pressure_factor",
                "STANDARD_PRESSURE_HPA", "ALTITUDE_RANGE_M",),
    "_phase": ("cornette_shanks_phase", "henyey_greenstein_phase", "rayleigh_phase", "rayleigh_phase_depolarized",),
    "_render": ("render", "render_directions",),
    "_colorimetry": ("available_cameras", "channel_radiance_factor", "COLOR_OUTPUTS", "color_weights", "xyz_to_srgb_matrix",),
    "_spectral": ("band_edges", "band_wavelengths", "earth_sun_distance_factor", "ozone_cross_section", "ozone_optical_depth", "solar_irradiance_at", "solar_spectrum",),
    "_usage": ("UsageError", "load_json_argument",),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE) + ["__version__"]


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'atmos_jax' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__


if TYPE_CHECKING:  # static analysers and IDEs see the real imports
    from ._auto import candidate_models, choose_model, MAX_FACTOR, MS_LADDER, MS_REFERENCE, POLARIZATION_REFERENCE, reference_model, relative_cost, scene_sample  # noqa: F401
    from ._export_cache import export_cache_dir, forget_loaded_programs, persistent_call, source_fingerprint  # noqa: F401
    from ._image_io import (auto_exposure, encode_srgb, new_file_mode, OutputExistsError, write_atomic,  # noqa: F401
                            write_exr, write_png_srgb, write_text_atomic)
    from ._multiple import multiple_scattering_radiance  # noqa: F401
    from ._mie import load_mie_table, MieTable, mie_legendre_moments, mie_optics, mie_phase, MIE_TABLE_PATH, representative_wavelength_nm  # noqa: F401
    from ._mie_build import (build_mie_table, chebyshev_lobatto_nodes, DEFAULT_RADIUS_RANGE_UM,  # noqa: F401
                             DEFAULT_REFRACTIVE_INDEX, DEFAULT_TABLE_WAVELENGTHS_NM, DEFAULT_THETA_DEG,
                             DEFAULT_V_RANGE, junge_mie_optics)
    from ._sos import diffuse_radiance_homogeneous, diffuse_radiance_layered  # noqa: F401
    from ._sos_tables import atmosphere_layers, layer_altitudes, MS_CONFIGS, SOSConfig, sos_config  # noqa: F401
    from ._skyview import build_skyview, render_rows, render_skyview, ROW_POINTS, skyview_radiance, SkyViewTable  # noqa: F401
    from ._camera import camera_from_dict, CAMERA_FIELDS, CAMERA_MODELS, fisheye_defaults  # noqa: F401
    from ._camera_frame import rotation_from_yaw_pitch_roll  # noqa: F401
    from ._camera_response import CameraResponse  # noqa: F401
    from ._camera_models import EquirectangularCamera, FisheyeEquidistantCamera, KannalaBrandtCamera, PinholeCamera  # noqa: F401
    from ._coefficients import air_refractive_index_minus_one, angular_scattering_coefficient, bodhaine_rayleigh_optical_depth, concentration_from_turbidity, k_curve, king_factor, mie_coefficient, mie_unit_factor, rayleigh_angular_coefficient, rayleigh_coefficient, rayleigh_sea_level_coefficient, turbidity_from_concentration  # noqa: F401
    from ._constants import AEROSOL_SCALE_HEIGHT_M, ATMOSPHERE_HEIGHT_M, DOBSON_UNIT, EARTH_RADIUS_M, K_TABLE_V4, PHYSICAL, RAYLEIGH_SCALE_HEIGHT_M, RayleighConstants, rgb_wavelengths, SEED, wavelength_blue, wavelength_green, wavelength_red  # noqa: F401
    from ._geometry import angles_from_direction, direction_from_angles, scattering_cosine, sun_direction  # noqa: F401
    from ._integrate import inscattering_constant_density, inscattering_plane_parallel_layers, inscattering_quadrature, inscattering_spherical, radiance_along_ray, sky_radiance_from_inscattering  # noqa: F401
    from ._view_nodes import view_nodes, ViewNodes  # noqa: F401
    from ._model import Model  # noqa: F401
    from ._sky import multiple_scattering_scans, sky_radiance, sky_radiance_scans, sky_spectral_radiance, transmittance  # noqa: F401
    from ._sky import multiple_scattering_at, solve_multiple_scattering  # noqa: F401
    from ._optical import chapman_function, erfcx, extinction, optical_length, optical_length_to_top_quadrature, optical_length_to_top_spherical, optical_mass  # noqa: F401
    from ._params import (aerosol_optical_depth, angstrom_exponent, check_asymmetry, G_MAX, G_MIN,  # noqa: F401
                          PARAMETER_NAMES, Params, rayleigh_optical_depth, turbidity, junge_angstrom_exponent, standard_pressure_hpa,
                          pressure_factor, STANDARD_PRESSURE_HPA, ALTITUDE_RANGE_M)
    from ._phase import cornette_shanks_phase, henyey_greenstein_phase, rayleigh_phase, rayleigh_phase_depolarized  # noqa: F401
    from ._render import render, render_directions  # noqa: F401
    from ._colorimetry import available_cameras, channel_radiance_factor, COLOR_OUTPUTS, color_weights, xyz_to_srgb_matrix  # noqa: F401
    from ._spectral import band_edges, band_wavelengths, earth_sun_distance_factor, ozone_cross_section, ozone_optical_depth, solar_irradiance_at, solar_spectrum  # noqa: F401
    from ._usage import UsageError, load_json_argument  # noqa: F401
