"""A calibrated photo's channel scale: the model's channel colour -> the photo's pixel values.

A photo is *calibrated* when its scene says ``"calibrated": true`` or gives a
``radiometric_factor`` (pixel value x factor = radiance in ``radiance_units``,
one number or one per channel). No exposure is then fitted: the radiance level
itself is data, so the aerosol optical depth and the single-scattering albedo
gain the information an uncalibrated photo spends on its exposure.

The model's channels (``Model(solar="astm-g173")``, ``atmos_jax.color_weights``)
are radiance per unit extraterrestrial irradiance weighted by the channel's
response and normalised by ``integral(E_sun s_norm)``. The photo's values are
compared with ``scale[k] * channel_k``:

* ``"W m-2 sr-1 nm-1"``: a pixel value x factor is the spectral radiance averaged
  with the channel's own response as weight, ``integral(I s_k) / integral(s_k)``
  (what an absolute calibration of a sensor channel measures), so
  ``scale[k] = F[k] * d / factor[k]`` with ``F = atmos_jax.channel_radiance_factor``
  (the response of ``color.space`` ``"camera"`` (its QE curves or colour-science
  set, as given) or ``"xyz"``; linear sRGB has no sensor response and is refused)
  and ``d`` the Earth-Sun distance factor of the scene's date (1 without a date,
  with a note);
* ``"per_toa_irradiance"``: the model's own channel units, ``scale[k] = 1 / factor[k]``.

Example:
    >>> scale, notes = photo_channel_scale(scene, 3)     # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from ._errors import InputError
from ._radiance_units import ABSOLUTE_UNITS, distance_factor, fractional_day_of_year

__all__ = ["photo_channel_scale"]

_RESPONSE_OUTPUT = {"camera": "camera", "xyz": "xyz"}


def photo_channel_scale(scene, n_channels: int) -> tuple[np.ndarray, list]:
    """(scale (C,), notes) for a photo's scene: ones for an uncalibrated photo (its exposure is fitted).

    Raises:
        InputError: an absolute (``W m-2 sr-1 nm-1``) photo whose colour space has no sensor response,
            or a per-channel factor for an image that does not have three channels.
    """
    if not scene.calibrated:
        return np.ones(n_channels), []
    factor = np.ones(n_channels) if scene.radiometric_factor is None else np.asarray(scene.radiometric_factor)
    if factor.size != n_channels:
        raise InputError(f"the scene's radiometric_factor has {factor.size} values for a {n_channels}-channel image",
                         "give one number, or one per channel")
    given = "x the scene's radiometric factor " + ", ".join(f"{f:.6g}" for f in factor) \
        if scene.radiometric_factor is not None else "as they are"
    if scene.radiance_units != ABSOLUTE_UNITS:
        return 1.0 / factor, [f"calibrated photo: pixel values {given} are the model's channel radiance per unit "
                              "extraterrestrial irradiance (1/sr); no exposure fitted"]
    output = _RESPONSE_OUTPUT.get(scene.color_space)
    if output is None:
        raise InputError(f"an absolutely calibrated photo (radiance_units {ABSOLUTE_UNITS!r}) in colour space "
                         f"{scene.color_space!r} has no sensor response to weight the radiance with",
                         'give the sensor\'s curves ("color": {"space": "camera", "response": "qe.csv"}) or '
                         '"space": "xyz", or fit it uncalibrated (drop "calibrated" and "radiometric_factor")')
    from atmos_jax import channel_radiance_factor

    date_notes = []
    dist = distance_factor(fractional_day_of_year(scene.time_utc), date_notes)
    notes = [f"calibrated photo: pixel values {given} are the response-weighted mean spectral radiance "
             f"({ABSOLUTE_UNITS}); the model is scaled by the ASTM G173 irradiance weighted by each channel's "
             f"response x Earth-Sun factor {dist:.4f}; no exposure fitted"] + date_notes
    return np.asarray(channel_radiance_factor(output, scene.color_camera)) * dist / factor, notes
