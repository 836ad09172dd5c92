"""Colorimetry: the CIE functions, camera responses, colour weights and absolute channel radiance.

Colour convention (:func:`color_weights`): the model works with spectral
radiance *per unit extraterrestrial irradiance*, ``L(lambda) = I(lambda) /
E_sun(lambda)`` in 1/sr, sampled at wavelengths ``lambda_i``. A colour channel is
the linear map ``channel_k = sum_i w[k, i] * L(lambda_i)``, where ``w`` integrates
``L_interp(lambda) * E_sun(lambda) * s_k(lambda)`` on a 1 nm grid (360-830 nm),
``L_interp`` being the piecewise-linear interpolant of the samples (held constant
beyond the first and last sample), and ``s_k`` the CIE 1931 2 degree
colour-matching functions or a camera's sensitivities. Normalisation: XYZ and
linear sRGB are divided by ``integral(E_sun * ybar)``, so a spectrally flat
``L = 1 /sr`` gives ``Y = 1`` (sRGB = M_XYZ->sRGB @ XYZ, so a D65-shaped ``L``
with ``solar="flat"`` gives R = G = B); camera weights are divided by
``integral(E_sun * green)``, so a flat ``L = 1 /sr`` gives green = 1.

>>> from atmos_jax import band_wavelengths
>>> wl = band_wavelengths(16)
>>> w = color_weights(wl, "linear-srgb", solar="astm-g173")   # (3, 16)
>>> rgb = w @ np.ones(16)                                      # a flat sky
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from jaxtyping import Float

from ._camera_response import CameraResponse
from ._spectral import as_wavelength_tuple, solar_spectrum

__all__ = ["color_weights", "channel_radiance_factor", "available_cameras", "COLOR_OUTPUTS", "xyz_to_srgb_matrix"]

#: Accepted ``output`` values of :func:`color_weights`.
COLOR_OUTPUTS = ("xyz", "linear-srgb", "camera")

_CMFS_NAME = "CIE 1931 2 Degree Standard Observer"
_FINE_LO_NM, _FINE_HI_NM = 360, 830  # the CMF table's range, 1 nm grid


@functools.lru_cache(maxsize=None)
def _fine_grid() -> np.ndarray:
    return np.arange(_FINE_LO_NM, _FINE_HI_NM + 1, dtype=float)


@functools.lru_cache(maxsize=None)
def _cmfs_fine() -> np.ndarray:
    """CIE 1931 2 degree CMFs on the 1 nm grid, shape (3, n_fine)."""
    import colour

    cmfs = colour.MSDS_CMFS[_CMFS_NAME]
    wl = _fine_grid()
    return np.stack([np.interp(wl, cmfs.wavelengths, cmfs.values[:, k], left=0.0, right=0.0) for k in range(3)])


def available_cameras() -> tuple[str, ...]:
    """Names of the camera sensitivity sets colour-science knows (for ``output="camera"``).

    >>> "Nikon 5100 (NPL)" in available_cameras()
    True
    """
    import colour

    return tuple(sorted(colour.MSDS_CAMERA_SENSITIVITIES.keys()))


@functools.lru_cache(maxsize=None)
def _camera_fine(camera) -> np.ndarray:
    """A camera's RGB sensitivities (a colour-science name or a ``CameraResponse``) on the 1 nm grid (0 outside)."""
    if isinstance(camera, CameraResponse):
        return camera.on_grid(_fine_grid())
    import colour

    if camera not in colour.MSDS_CAMERA_SENSITIVITIES:
        raise ValueError(f"unknown camera {camera!r}; known: {', '.join(available_cameras())}")
    msds = colour.MSDS_CAMERA_SENSITIVITIES[camera]
    wl = _fine_grid()
    return np.stack([np.interp(wl, msds.wavelengths, msds.values[:, k], left=0.0, right=0.0) for k in range(3)])


@functools.lru_cache(maxsize=None)
def _xyz_to_srgb() -> np.ndarray:
    import colour

    return np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB, dtype=float)


def xyz_to_srgb_matrix() -> Float[np.ndarray, "3 3"]:
    """The CIE XYZ -> linear sRGB matrix (D65, IEC 61966-2-1) of colour-science, dimensionless.

    ``rgb = M @ xyz``; a fresh float64 copy.

    >>> bool(abs(xyz_to_srgb_matrix()[0, 0] - 3.2406) < 1e-3)
    True
    """
    return _xyz_to_srgb().copy()


def _interpolation_matrix(samples: tuple[float, ...]) -> np.ndarray:
    """(n_fine, n): row j holds the weights of the linear interpolant of the samples at fine[j]."""
    fine = _fine_grid()
    n = len(samples)
    if n == 1:
        return np.ones((fine.size, 1))
    eye = np.eye(n)
    return np.stack([np.interp(fine, samples, eye[i]) for i in range(n)], axis=1)


@functools.lru_cache(maxsize=256)
def _color_weights_cached(wl: tuple[float, ...], output: str, camera: str | None, solar: str) -> np.ndarray:
    if any(b <= a for a, b in zip(wl[:-1], wl[1:])):
        raise ValueError(f"wavelengths must be strictly increasing, got {wl}")
    fine = _fine_grid()
    trap = np.full(fine.size, 1.0)  # 1 nm trapezoid weights
    trap[0] = trap[-1] = 0.5
    e_sun = solar_spectrum(tuple(fine), solar)
    cmfs = _cmfs_fine()
    a = _interpolation_matrix(wl)  # (n_fine, n)
    if output == "camera":
        sens = _camera_fine(camera)
        norm = np.sum(trap * e_sun * sens[1])
    else:
        sens = cmfs
        norm = np.sum(trap * e_sun * cmfs[1])
    w = (sens * (trap * e_sun)[None, :]) @ a / norm  # (3, n)
    if output == "linear-srgb":
        w = _xyz_to_srgb() @ w
    return w


def color_weights(
    wavelengths_nm: Sequence[float],
    output: str,
    camera: str | None = None,
    solar: str = "flat",
) -> Float[np.ndarray, "3 n"]:
    """Linear map from spectral samples to a 3-channel colour, shape (3, n).

    ``channel_k = sum_i w[k, i] * L(lambda_i)`` for ``L`` the spectral radiance
    per unit extraterrestrial irradiance (1/sr) at ``wavelengths_nm``. The
    weights are those of the piecewise-linear interpolant of the samples (held
    constant beyond the end samples) integrated against
    ``E_sun(lambda) * s_k(lambda)`` with the trapezoid rule on a 1 nm grid over
    360-830 nm, so a smooth spectrum is integrated accurately (a lambda^-4 sky
    or a 5778 K Planckian matches ``colour.sd_to_XYZ`` to 0.07 % with 41 bands,
    0.5 % with 16 bands over 380-780 nm; see the tests).

    Args:
        wavelengths_nm: strictly increasing sample wavelengths, nm (a static
            tuple such as :func:`band_wavelengths`).
        output: ``"xyz"`` (CIE 1931 2 degree), ``"linear-srgb"`` (sRGB primaries,
            D65 white, ``M_XYZ->sRGB @ XYZ``, no transfer function; values may be
            negative for saturated colours), or ``"camera"`` (raw R, G, B of the
            sensitivity set named by ``camera``, see :func:`available_cameras`).
        camera: colour-science camera name, e.g. ``"Nikon 5100 (NPL)"``, or a
            :class:`~atmos_jax.CameraResponse` (measured QE curves), required for
            ``output="camera"``; zero sensitivity outside its table.
        solar: the illuminant ``E_sun``: ``"flat"`` (equal-energy; colours are
            then those of ``L`` itself) or ``"astm-g173"`` (the AM0 spectrum, so
            colours are those of the absolute radiance ``L * E_sun``, up to a
            constant).

    Normalisation: XYZ (and sRGB) divide by ``integral(E_sun * ybar)``, so a flat
    ``L = 1 /sr`` gives ``Y = 1``; camera weights divide by
    ``integral(E_sun * green)``, so a flat ``L`` gives green = 1. Multiply by
    the exposure / absolute irradiance in the observation model.

    Returns:
        A fresh float64 ``(3, n)`` NumPy array (cached internally).

    >>> from atmos_jax import band_wavelengths
    >>> wl = band_wavelengths(41)
    >>> w = color_weights(wl, "xyz")
    >>> float((w @ np.ones(41))[1])       # flat spectrum: Y = 1
    1.0
    >>> w_cam = color_weights(wl, "camera", camera="Nikon 5100 (NPL)", solar="astm-g173")
    """
    if output not in COLOR_OUTPUTS:
        hint = " (decode encoded 'srgb' values to 'linear-srgb' first)" if output == "srgb" else ""
        raise ValueError(f"output must be one of {COLOR_OUTPUTS}, got {output!r}{hint}")
    if output == "camera":
        if camera is None:
            raise ValueError("output='camera' needs camera=<a colour-science camera name>")
    else:
        camera = None
    if solar not in ("flat", "astm-g173"):
        raise ValueError(f"solar must be 'flat' or 'astm-g173', got {solar!r}")
    wl = as_wavelength_tuple(wavelengths_nm)
    return _color_weights_cached(wl, output, camera, solar).copy()


def channel_radiance_factor(output: str, camera=None) -> Float[np.ndarray, " 3"]:
    """Per-channel factor from a model colour to the response-weighted mean spectral radiance, W m-2 nm-1.

    For the channels of :func:`color_weights` with ``solar="astm-g173"`` (radiance
    per unit extraterrestrial irradiance, 1/sr, normalised by ``integral(E_sun s_n)``),
    ``F[k] * channel_k = integral(I s_k) / integral(s_k)``, the spectral radiance
    ``I = L E_sun`` (W m-2 sr-1 nm-1, at 1 AU) averaged with the channel's own
    response ``s_k`` as weight, so ``F[k] = integral(E_sun s_n) / integral(s_k)``
    (trapezoid rule, 1 nm grid, 360-830 nm; ``s_n`` = green for cameras, ybar for
    XYZ). This is what an absolute radiometric calibration of a sensor channel
    measures. Multiply by the Earth-Sun distance factor of the date.

    Args:
        output: ``"camera"`` (``camera``: a colour-science name or a
            :class:`~atmos_jax.CameraResponse`) or ``"xyz"``. Linear sRGB has no
            sensor response (its primaries' matching functions have negative lobes)
            and is refused.

    >>> f = channel_radiance_factor("xyz")     # W m-2 nm-1
    >>> bool(abs(f[1] - 1.82) < 0.02)          # Y: E_sun averaged over ybar
    True
    """
    if output not in ("camera", "xyz"):
        raise ValueError(f"an absolute channel radiance needs a sensor response: output 'camera' or 'xyz', "
                         f"not {output!r}")
    if output == "camera" and camera is None:
        raise ValueError("output='camera' needs camera=<a colour-science camera name or a CameraResponse>")
    fine = _fine_grid()
    trap = np.full(fine.size, 1.0)
    trap[0] = trap[-1] = 0.5
    e_sun = solar_spectrum(tuple(fine), "astm-g173")
    sens = _camera_fine(camera) if output == "camera" else _cmfs_fine()
    norm = np.sum(trap * e_sun * sens[1])
    area = np.sum(trap[None, :] * sens, axis=1)
    if np.any(area <= 0):
        raise ValueError("a channel's response integrates to zero over 360-830 nm")
    return norm / area
