"""Sky masks a real frame needs, judged against the clear-sky model's own prediction: clouds and occluders.

After a first fit, the fitted clear sky (``FitResult.fitted_image()``: the model times the fitted
exposure) is what the photo would show without clouds or obstructions; :func:`sky_masks` compares
the photo with it, pixel by pixel:

* **clouds**: the red/blue ratio against the clear-sky model's red/blue ratio at the same geometry, as
  sky-imager practice does (the clear-sky-library method, Ghonima et al. 2012, Atmos. Meas. Tech. 5,
  2881: a cloud is whiter, so its R/B ratio exceeds the clear sky's).
  ``d = ln(R/B)_photo - ln(R/B)_model`` (the photo averaged over 5x5 pixels first), less its median over the used pixels (a colour-balance
  offset is no cloud); cloud where ``d > cloud_threshold`` (default 0.12, ~13 % redder).
* **occluders** (the sun-shade arm, trees, buildings, the lens rim): darker than ``dark_fraction`` of
  the model's luminance after the median photo/model ratio is divided out, grown by ``grow_px``.

:func:`write_mask_images` writes each mask as a PNG (255 = flagged) and ``mask_used.png`` in the
format of a user mask (255 = use), which a user can edit and give back as ``--mask``: a user's mask
always wins (these masks only ever remove pixels from it). :func:`without_masked` returns the fit's
inputs with the flagged pixels removed, for a second fit.

Example:
    >>> res = fit_image(inputs)                                       # doctest: +SKIP
    >>> masks = sky_masks(res, inputs.usable)                         # doctest: +SKIP
    >>> res2 = fit_image(without_masked(inputs, masks))               # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

__all__ = ["cloud_mask", "occluder_mask", "sky_masks", "write_mask_images", "without_masked",
           "CLOUD_THRESHOLD", "DARK_FRACTION"]

#: ln(R/B) excess over the clear-sky model (after its median offset) above which a pixel is cloud
CLOUD_THRESHOLD = 0.12
#: a pixel darker than this fraction of the (exposure-matched) clear-sky model is an occluder
DARK_FRACTION = 0.5


def _grow(mask: np.ndarray, n: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(int(n)):
        g = out.copy()
        g[1:] |= out[:-1]
        g[:-1] |= out[1:]
        g[:, 1:] |= out[:, :-1]
        g[:, :-1] |= out[:, 1:]
        out = g
    return out


def _positive(*arrays) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.all([np.all(np.isfinite(a) & (a > 0), axis=-1) for a in arrays], axis=0)


def _box_mean(values: np.ndarray, weight: np.ndarray, r: int) -> np.ndarray:
    """Mean of ``values`` (H, W, C) over the (2r+1)^2 box around each pixel, counting only ``weight`` pixels."""
    if r <= 0:
        return values

    def box(a):
        c = np.cumsum(np.cumsum(np.pad(a, ((r + 1, r), (r + 1, r)) + ((0, 0),) * (a.ndim - 2)), 0), 1)
        return c[2 * r + 1:, 2 * r + 1:] - c[:-2 * r - 1, 2 * r + 1:] - c[2 * r + 1:, :-2 * r - 1] + c[:-2 * r - 1, :-2 * r - 1]

    w = weight.astype(float)
    num = box(np.where(weight[..., None], values, 0.0) * 1.0)
    den = box(w)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def cloud_mask(observed, predicted, used, threshold: float = CLOUD_THRESHOLD, smooth_px: int = 2) -> np.ndarray:
    """(H, W) True where the photo's ln(R/B) exceeds the clear-sky model's by more than ``threshold``
    (after the median offset over ``used``). ``observed``, ``predicted``: (H, W, 3) linear R, G, B; the
    photo is first averaged over a (2 smooth_px + 1)^2 box of used pixels (per-pixel noise is no cloud)."""
    used = np.asarray(used, bool)
    obs = _box_mean(np.asarray(observed, float), used & _positive(np.asarray(observed, float)), smooth_px)
    pred = np.asarray(predicted, float)
    ok = used & _positive(obs, pred)
    d = np.full(ok.shape, np.nan)
    d[ok] = np.log(obs[ok, 0] / obs[ok, 2]) - np.log(pred[ok, 0] / pred[ok, 2])
    if not ok.any():
        return np.zeros(ok.shape, bool)
    d -= np.median(d[ok])
    with np.errstate(invalid="ignore"):
        return ok & (d > threshold)


def occluder_mask(observed, predicted, used, dark_fraction: float = DARK_FRACTION, grow_px: int = 2) -> np.ndarray:
    """(H, W) True where the photo is darker than ``dark_fraction`` of the exposure-matched model
    luminance (mean of the channels), grown by ``grow_px`` pixels, within ``used``."""
    obs, pred = np.asarray(observed, float), np.asarray(predicted, float)
    used = np.asarray(used, bool)
    lum_o, lum_p = obs.mean(axis=-1), pred.mean(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(used & (lum_p > 0) & np.isfinite(lum_o), lum_o / np.where(lum_p > 0, lum_p, 1.0), np.nan)
    if not np.isfinite(ratio).any():
        return np.zeros(used.shape, bool)
    ratio /= np.nanmedian(ratio)
    with np.errstate(invalid="ignore"):
        dark = np.isfinite(ratio) & (ratio < dark_fraction)
    return _grow(dark, grow_px) & used


def sky_masks(result, usable=None, cloud_threshold: float = CLOUD_THRESHOLD, dark_fraction: float = DARK_FRACTION,
              grow_px: int = 2) -> dict:
    """Cloud and occluder masks of a photo fit, against its own fitted clear sky.

    Args:
        result: a photo fit's ``FitResult``; usable: (H, W) the pixels the fit could use (``ImageInputs.usable``:
            the user mask, finite, not saturated); None: every finite pixel. Only sky pixels above the
            horizon in the camera's view (``result.image.sky``) are judged.

    Returns ``{"cloud": (H, W) bool, "occluder": ..., "used": the judged pixels less both, "facts": {...}}``.
    """
    observed = np.asarray(result.image.pixels, float)
    predicted = result.fitted_image()
    sky = np.asarray(result.image.sky, bool)
    base = np.all(np.isfinite(observed), axis=-1) if usable is None else np.asarray(usable, bool)
    used = base & sky
    cloud = cloud_mask(observed, predicted, used, cloud_threshold, smooth_px=2)
    occ = occluder_mask(observed, predicted, used, dark_fraction, grow_px)
    facts = {"method": "against the fitted clear sky (FitResult.fitted_image)", "cloud_threshold_ln_rb": cloud_threshold,
             "cloud_smoothing": "5x5 box mean of the photo", "dark_fraction": dark_fraction, "grow_px": grow_px,
             "pixels_judged": int(used.sum()),
             "cloud_pixels": int(cloud.sum()), "occluder_pixels": int(occ.sum())}
    return {"cloud": cloud, "occluder": occ, "used": used & ~cloud & ~occ, "facts": facts}


def write_mask_images(masks: dict, folder) -> list:
    """``mask_cloud.png``, ``mask_occluder.png`` (255 = flagged) and ``mask_used.png`` (255 = use: a user mask)."""
    import OpenImageIO as oiio

    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in ("cloud", "occluder", "used"):
        arr = (np.asarray(masks[name], bool)[..., None] * 255).astype(np.uint8)  # (H, W, 1): OIIO wants 3-D
        path = folder / f"mask_{name}.png"
        out = oiio.ImageOutput.create(str(path))
        out.open(str(path), oiio.ImageSpec(arr.shape[1], arr.shape[0], 1, oiio.UINT8))
        out.write_image(np.ascontiguousarray(arr))
        out.close()
        paths.append(path)
    return paths


def without_masked(inputs, masks: dict):
    """The photo fit's ``ImageInputs`` with the cloud and occluder pixels removed from ``usable``."""
    keep = ~(np.asarray(masks["cloud"], bool) | np.asarray(masks["occluder"], bool))
    return dataclasses.replace(inputs, usable=np.asarray(inputs.usable, bool) & keep)
