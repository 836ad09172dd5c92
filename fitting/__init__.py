"""fitting: invert atmos-jax sky models - estimate c, v, K, p_n, g from photos and spectra.

Readers (one-line :class:`InputError` on bad input), the fitting API and the
result objects. float64 must be enabled by the caller
(``jax.config.update("jax_enable_x64", True)``; the ``atmos-fit`` CLI does it);
this package never changes it on import.

Example:
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> import fitting
    >>> res = fitting.fit_image("sky.exr", "scene.json")          # doctest: +SKIP
    >>> print(res.summary())                                      # doctest: +SKIP
    >>> fitting.sample_posterior(res, n_steps=500, chain_path="chain.h5")   # doctest: +SKIP
"""

import importlib

# Public names -> defining private module. Imported lazily (PEP 562) so that
# ``atmos-fit --help`` (the fitting.cli package) does not pay for jax.
_EXPORTS = {
    "fit_image": "_api", "fit_spectra": "_api", "fit_aeronet": "_api", "fit_observation": "_api",
    "sample_posterior": "_api", "InputError": "_errors", "find_sequence": "_io_aeronet",
    "load_aeronet_sequences": "_io_aeronet", "read_image": "_io_image", "read_mask": "_io_image",
    "validate_image": "_io_image", "kider_to_csv": "_io_kider", "read_kider_scan": "_io_kider",
    "read_direct_beam_csv": "_io_spectra", "read_sky_spectra_csv": "_io_spectra", "NoiseModel": "_observation",
    "Observation": "_observation", "choose_model": "_observation", "BOUNDS": "_parameters",
    "FreeParameters": "_parameters", "parse_free": "_parameters", "FitResult": "_result", "write_json": "_result",
    "Scene": "_scene", "load_scene": "_scene", "solar_position": "_solar_position",
}


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'fitting' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(_EXPORTS))


__all__ = [
    "fit_image", "fit_spectra", "fit_aeronet", "fit_observation", "sample_posterior",
    "FitResult", "write_json", "NoiseModel", "Observation", "choose_model", "FreeParameters", "parse_free", "BOUNDS",
    "InputError", "load_scene", "Scene", "read_image", "read_mask", "validate_image", "read_sky_spectra_csv",
    "read_direct_beam_csv", "load_aeronet_sequences", "find_sequence", "read_kider_scan", "kider_to_csv",
    "solar_position",
]
