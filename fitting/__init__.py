"""fitting: invert atmos-jax sky models - estimate c, v, K, p_n, g, aerosol_ssa from photos and spectra.

The public face: readers (one-line :class:`InputError` on bad input), the fits,
the result objects and the figures. The implementation lives in small private
modules, one concept each; data flow one way: files -> observation ->
residual -> solver -> result -> files. float64 must be enabled by the caller
(``jax.config.update("jax_enable_x64", True)``; the ``atmos-fit`` CLI does it);
this package never changes it on import. Names load lazily (PEP 562), so
``atmos-fit --help`` does not pay for jax.

Example:
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> import fitting
    >>> res = fitting.fit_image("sky.exr", "scene.json")                        # doctest: +SKIP
    >>> print(res.summary())                                                    # doctest: +SKIP
    >>> res = fitting.sample_posterior(res, n_steps=500, chain_path="chain.h5")  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

# defining private module -> public names
_EXPORTS: dict[str, tuple[str, ...]] = {
    "_errors": ("InputError",),
    "_files": ("file_sha256", "write_json"),
    "_fit": ("fit_observation", "require_float64"),
    "_fit_aeronet": ("fit_aeronet",),
    "_fit_image": ("fit_image", "ImageInputs", "load_image_inputs"),
    "_render_sidecar": ("read_render_sidecar", "sidecar_path"),
    "_fit_spectra": ("fit_spectra",),
    "_io_aeronet": ("find_sequence", "load_aeronet_sequences"),
    "_io_direct_sun": ("DirectSunAOD", "find_direct_sun", "read_direct_sun"),
    "_io_image": ("image_shape", "read_image", "read_mask", "validate_image"),
    "_io_raw": ("bin_mosaic", "read_mosaic_array", "read_raw_mosaic", "RawMosaic"),
    "_camera_response": ("read_camera_response",),
    "_sky_frames": ("merge_bracket", "read_sky_frame"),
    "_masks": ("sky_masks", "write_mask_images", "without_masked"),
    "_io_kider": ("DEFAULT_WAVELENGTHS_NM", "kider_to_csv", "read_kider_scan"),
    "_io_spectra": ("read_direct_beam_csv", "read_sky_spectra_csv"),
    "_model_choice": ("auto_model", "model_from_name"),
    "_observation": ("NoiseModel", "Observation", "with_direct_aod"),
    "_parameters": ("BOUNDS", "FreeParameters", "PARAMETER_ORDER", "aod_per_unit_c", "parse_free"),
    "_plots": ("plot_corner", "plot_image_panels", "plot_observed_vs_fitted", "plot_traces"),
    "_radiance_units": ("fractional_day_of_year",),
    "_result": ("FitResult", "ImageFit", "Posterior"),
    "_posterior": ("chain_shape", "ensemble_size", "SamplingInterrupted"),
    "_sampling": ("sample_posterior",),
    "_scene": ("load_scene",),
    "_scene_record": ("Scene",),
    "_solar_position": ("day_of_year", "solar_position"),
    "_ssa": ("apply_ssa",),
    "_batch": ("fit_many",),
    "_manifest": ("ManifestItem", "manifest_items", "read_manifest"),
    "_dask": ("require_dask",),
    "_levenberg_marquardt": ("LevenbergMarquardt",),
    "_dense_jacobian": ("dense_jacobian",),
    "_least_squares": ("residuals",),
    "_solve": ("ms_update_arrays",),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'fitting' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(_WHERE))


if TYPE_CHECKING:  # static analysers and IDEs see the real imports
    from ._errors import InputError  # noqa: F401
    from ._files import file_sha256, write_json  # noqa: F401
    from ._fit import fit_observation, require_float64  # noqa: F401
    from ._fit_aeronet import fit_aeronet  # noqa: F401
    from ._render_sidecar import read_render_sidecar, sidecar_path  # noqa: F401
    from ._fit_image import ImageInputs, fit_image, load_image_inputs  # noqa: F401
    from ._fit_spectra import fit_spectra  # noqa: F401
    from ._io_aeronet import find_sequence, load_aeronet_sequences  # noqa: F401
    from ._io_direct_sun import DirectSunAOD, find_direct_sun, read_direct_sun  # noqa: F401
    from ._io_image import image_shape, read_image, read_mask, validate_image  # noqa: F401
    from ._io_raw import RawMosaic, bin_mosaic, read_mosaic_array, read_raw_mosaic  # noqa: F401
    from ._camera_response import read_camera_response  # noqa: F401
    from ._sky_frames import merge_bracket, read_sky_frame  # noqa: F401
    from ._masks import sky_masks, without_masked, write_mask_images  # noqa: F401
    from ._io_kider import DEFAULT_WAVELENGTHS_NM, kider_to_csv, read_kider_scan  # noqa: F401
    from ._io_spectra import read_direct_beam_csv, read_sky_spectra_csv  # noqa: F401
    from ._model_choice import auto_model, model_from_name  # noqa: F401
    from ._observation import NoiseModel, Observation, with_direct_aod  # noqa: F401
    from ._parameters import BOUNDS, PARAMETER_ORDER, FreeParameters, aod_per_unit_c, parse_free  # noqa: F401
    from ._plots import plot_corner, plot_image_panels, plot_observed_vs_fitted, plot_traces  # noqa: F401
    from ._radiance_units import fractional_day_of_year  # noqa: F401
    from ._result import FitResult, ImageFit, Posterior  # noqa: F401
    from ._posterior import SamplingInterrupted, chain_shape, ensemble_size  # noqa: F401
    from ._sampling import sample_posterior  # noqa: F401
    from ._scene import load_scene  # noqa: F401
    from ._scene_record import Scene  # noqa: F401
    from ._solar_position import day_of_year, solar_position  # noqa: F401
    from ._ssa import apply_ssa  # noqa: F401
    from ._batch import fit_many  # noqa: F401
    from ._manifest import ManifestItem, manifest_items, read_manifest  # noqa: F401
    from ._dask import require_dask  # noqa: F401
    from ._levenberg_marquardt import LevenbergMarquardt  # noqa: F401
    from ._dense_jacobian import dense_jacobian  # noqa: F401
    from ._least_squares import residuals  # noqa: F401
    from ._solve import ms_update_arrays  # noqa: F401
