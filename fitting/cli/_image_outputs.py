"""A photo fit's image outputs, written from the result alone.

``fitted.exr`` (the fitted model over the whole photo times the fitted exposure,
linear), ``residual.exr`` ((observed - fitted) / sigma per channel; NaN where no
sky), ``residual.png`` (its mean, red = data brighter, blue = darker) and
``panels.png`` (observed | fitted | residual).

Example:
    >>> write_image_outputs(result, out, force=True)     # doctest: +SKIP
"""

from __future__ import annotations

import warnings

import numpy as np


def write_image_outputs(result, out, *, force: bool) -> list:
    """Write the four image outputs of ``result`` (a photo fit: ``result.image`` set) into ``out``."""
    import atmos_jax

    import fitting

    image = result.image
    fitted = result.fitted_image()
    observed = image.pixels
    n_channels = observed.shape[2]
    sky = image.sky
    sigma = result.noise.sigma(observed.reshape(-1, n_channels), sky.reshape(-1, 1).repeat(n_channels, 1))
    resid = (observed - fitted) / sigma.reshape(observed.shape)
    resid = np.where(sky[..., None], resid, np.nan)
    paths = [atmos_jax.write_exr(out / "fitted.exr", fitted, {"atmos:what": "fitted model radiance x exposure"},
                                 overwrite=force),
             atmos_jax.write_exr(out / "residual.exr", resid, {"atmos:what": "(observed - fitted) / sigma"},
                                 overwrite=force)]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(resid, axis=2)
    rgb = np.stack([np.clip(mean / 4, 0, 1), np.zeros_like(mean), np.clip(-mean / 4, 0, 1)], axis=2)
    paths.append(atmos_jax.write_png_srgb(out / "residual.png", np.nan_to_num(rgb), overwrite=force))
    paths.append(fitting.plot_image_panels(observed, fitted, mean, out / "panels.png",
                                           used_mask=result.observation_info.mask))
    return paths
