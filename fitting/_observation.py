"""The observation model: what was measured, how it relates to ``sky_radiance``, and its noise.

Every data set (a photo's pixels, sky spectra, an AERONET sequence) becomes one
:class:`Observation`: ``N`` rows (a view direction with its own sun direction)
by ``C`` channels (colours, or wavelengths), with

    data[n, c] ~ exposure[c] * scale[n, c] * sky_radiance(view[n], sun[n])[c]

* ``scale`` turns the model's radiance per unit extraterrestrial irradiance
  (1/sr, ``solar="flat"``) into the data's units: ``solar_irradiance_at(wl,
  bandwidth) * earth_sun_distance_factor(day)`` for ``W m-2 sr-1 nm-1``, 1 for
  ``per_toa_irradiance`` and for photos (whose colours already carry the
  solar spectrum via ``Model(solar="astm-g173")``).
* ``exposure`` is **profiled out in closed form** on every residual call
  (variable projection): for the weighted linear least-squares problem in E
  the optimum is ``E = sum(w y m) / sum(w m^2)`` (``"global"``: one scale for an
  uncalibrated photo or relative spectra; ``"per-channel"``: one gain per
  channel, e.g. an unknown white balance; ``"fixed"``: E = 1, absolute data).
* ``weight`` (0/1) marks used entries: masked pixels, channels a row does not
  have (AERONET rows hold one wavelength), and padding rows. Rows are padded to
  a fixed budget so that another image of the same size and budget reuses the
  compiled solver.
* Noise: ``sigma = rel * |y| + floor`` (``"relative"``) or ``sqrt(a |y| + b^2)``
  (``"poisson-gaussian"``). Unless ``sigma_calibrated``, covariances are scaled
  by the reduced chi-square (see :mod:`fitting._diagnostics`).

Example:
    >>> obs, info = observation_from_points(view_dirs, sun_dirs, values)   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._errors import InputError

__all__ = ["Observation", "ObservationInfo", "NoiseModel", "EXPOSURE_MODES",
           "ROBUST_LOSSES", "image_observation", "spectra_observation", "pad_rows", "check_observation",
           "with_direct_aod", "DIRECT_AOD_SIGMA"]

#: default 1-sigma of a direct-sun AOD (AERONET's stated uncertainty, 0.01-0.02 in the visible; Holben et al. 1998)
DIRECT_AOD_SIGMA = 0.01

EXPOSURE_MODES = ("fixed", "global", "per-channel")
ROBUST_LOSSES = ("none", "huber", "cauchy")
DEFAULT_MAX_PIXELS = 4096
DEFAULT_SUN_CONE_DEG = 5.0


class Observation(eqx.Module):
    """Data arrays of one fit (a pytree; static fields change the compiled residual).

    Attributes:
        view_dirs: (N, 3) unit view vectors (x east, y north, z up).
        sun_dirs: (N, 3) unit vectors toward the sun, one per row.
        observed: (N, C) data values (0 where unused).
        sigma: (N, C) 1-sigma noise in data units (1 where unused).
        weight: (N, C) 1 for used entries, 0 otherwise.
        scale: (N, C) model (1/sr per unit TOA irradiance) -> data units.
        aod_wavelength_m, aod, aod_sigma: (K,) direct-sun aerosol optical depths measured with the
            sky data (wavelengths in m, AOD, its 1-sigma), or None (no direct-sun block; see
            :func:`with_direct_aod`).
        exposure: ``"fixed"``, ``"global"`` or ``"per-channel"`` (static).
        robust: ``"none"``, ``"huber"`` or ``"cauchy"`` (static).
        robust_scale: residual (in sigmas) where the robust loss turns over (static).
    """

    view_dirs: Float[Array, "N 3"]
    sun_dirs: Float[Array, "N 3"]
    observed: Float[Array, "N C"]
    sigma: Float[Array, "N C"]
    weight: Float[Array, "N C"]
    scale: Float[Array, "N C"]
    aod_wavelength_m: Float[Array, " K"] | None = None
    aod: Float[Array, " K"] | None = None
    aod_sigma: Float[Array, " K"] | None = None
    exposure: str = eqx.field(static=True, default="global")
    robust: str = eqx.field(static=True, default="none")
    robust_scale: float = eqx.field(static=True, default=3.0)

    @property
    def n_used(self) -> int:
        """Number of data values that enter the fit."""
        return int(np.asarray(self.weight).sum())


@dataclasses.dataclass
class ObservationInfo:
    """What the fit needs to report and to draw (not traced).

    rows: (N_used,) flat pixel indices (images) or row numbers; n_rows_used;
    image_shape (H, W) or None; mask (H, W) of the pixels used, or None;
    channel_names; counts of what the automatic masks removed; sigma_calibrated;
    notes (plain-language sentences for the result).
    """

    rows: np.ndarray
    n_rows_used: int
    image_shape: tuple | None = None
    mask: np.ndarray | None = None
    channel_names: tuple = ()
    masked: dict = dataclasses.field(default_factory=dict)
    sigma_calibrated: bool = False
    max_pixels: int | None = None
    notes: list = dataclasses.field(default_factory=list)
    wavelengths_nm: tuple | None = None


@dataclasses.dataclass(frozen=True)
class NoiseModel:
    """Per-value noise. ``relative``: sigma = rel * |y| + floor_fraction * median|y| (per channel);
    ``poisson-gaussian``: sigma = sqrt(gain * |y| + read_noise^2), data units.

    Example:
        >>> NoiseModel().sigma(np.array([[1.0, 2.0]])).round(3).tolist()
        [[0.03, 0.06]]
    """

    kind: str = "relative"
    rel: float = 0.02
    floor_fraction: float = 0.01
    gain: float = 1e-4
    read_noise: float = 1e-3

    def __post_init__(self):
        if self.kind not in ("relative", "poisson-gaussian"):
            raise InputError(f"unknown noise model {self.kind!r}", "use relative or poisson-gaussian")

    def sigma(self, values: np.ndarray, used: np.ndarray | None = None) -> np.ndarray:
        y = np.abs(np.asarray(values, float))
        if self.kind == "poisson-gaussian":
            return np.sqrt(self.gain * y + self.read_noise ** 2)
        use = np.ones(y.shape, bool) if used is None else np.asarray(used, bool)
        med = np.array([np.median(y[:, c][use[:, c]]) if use[:, c].any() else 1.0 for c in range(y.shape[1])])
        floor = np.maximum(self.floor_fraction * med, 1e-300)
        return self.rel * y + floor[None, :]

    def describe(self) -> dict:
        return dataclasses.asdict(self)


def check_observation(obs: Observation, n_free: int, what: str = "data") -> None:
    """Refuse data that cannot constrain a fit, before anything is compiled (one-line InputError).

    * fewer used values than the free parameters plus the fitted exposure factors plus one
      (the fit would be undetermined, its errors meaningless);
    * every used value zero (a black frame, a wrong column);
    * radiance negative beyond noise: more than 1 % of the used values (and more than one) below
      -3 sigma, or no positive value at all (a sign error, wrong units, an unsubtracted black level).
      Negative values within the noise (dark, noisy samples) are kept.

    Example:
        >>> obs = _build({"view_dirs": np.zeros((2, 3)), "sun_dirs": np.zeros((2, 3)),
        ...               "observed": np.ones((2, 1)), "sigma": np.ones((2, 1)), "weight": np.ones((2, 1)),
        ...               "scale": np.ones((2, 1))}, "global", "none", 3.0)
        >>> check_observation(obs, 2)
        Traceback (most recent call last):
        ...
        fitting._errors.InputError: only 2 usable data values for 2 free parameters and 1 exposure factor: the fit is undetermined; fix: give more data (unmasked samples, a larger pixel budget) or free fewer parameters
    """
    used = np.asarray(obs.weight) > 0
    y = np.asarray(obs.observed)[used]
    sigma = np.asarray(obs.sigma)[used]
    n = int(y.size)
    n_exposure = {"fixed": 0, "global": 1, "per-channel": int(np.asarray(obs.weight).shape[1])}[obs.exposure]
    if n < n_free + n_exposure + 1:
        exposure = f" and {n_exposure} exposure factor{'s' if n_exposure > 1 else ''}" if n_exposure else ""
        raise InputError(f"only {n} usable {what} value{'s' if n != 1 else ''} for {n_free} free parameter"
                         f"{'s' if n_free != 1 else ''}{exposure}: the fit is undetermined",
                         "give more data (unmasked samples, a larger pixel budget) or free fewer parameters")
    if not np.any(y != 0):
        raise InputError(f"every usable {what} value is zero", "check the file (a black frame, the wrong column, "
                         "a missing scale factor)")
    negative = int(np.sum(y < -3.0 * sigma))
    if not np.any(y > 0) or (negative > 1 and negative > 0.01 * n):
        raise InputError(f"{negative} of {n} usable {what} values are negative beyond 3 sigma (lowest {y.min():.4g}); "
                         "radiance cannot be negative", "check the sign, the units and the black level (dark "
                         "frame) of the data")


def with_direct_aod(obs: Observation, wavelength_nm, aod, sigma=DIRECT_AOD_SIGMA) -> Observation:
    """``obs`` with a direct-sun AOD block: the fit adds ``(tau_model - aod) / sigma`` per wavelength.

    ``wavelength_nm``, ``aod`` (K,) the measured extinction optical depths (e.g. AERONET's
    ``AOD_440nm``), ``sigma`` a number or (K,) (default 0.01). Non-finite entries are dropped; none
    left returns ``obs`` unchanged.

    Raises:
        InputError: a negative AOD or a non-positive sigma.
    """
    wl = np.atleast_1d(np.asarray(wavelength_nm, float))
    tau = np.atleast_1d(np.asarray(aod, float))
    sg = np.broadcast_to(np.asarray(sigma, float), tau.shape)
    keep = np.isfinite(wl) & np.isfinite(tau) & np.isfinite(sg)
    if not keep.any():
        return obs
    wl, tau, sg = wl[keep], tau[keep], sg[keep]
    if np.any(tau < 0) or np.any(sg <= 0):
        raise InputError(f"direct-sun AOD {tau.min():g} or sigma {sg.min():g} is not positive",
                         "give the measured aerosol optical depths (>= 0) and their uncertainty (> 0)")
    f = jnp.result_type(float)
    return dataclasses.replace(obs, aod_wavelength_m=jnp.asarray(wl * 1e-9, f), aod=jnp.asarray(tau, f),
                               aod_sigma=jnp.asarray(sg, f))


def pad_rows(arrays: dict, n_rows: int) -> dict:
    """Pad (N, ...) arrays to ``n_rows`` rows: views to the zenith, weights to 0, sigma/scale to 1, and the
    sun of the first row (a sun of its own would add a multiple-scattering field to every evaluation)."""
    n = arrays["observed"].shape[0]
    if n >= n_rows:
        return arrays
    extra = n_rows - n
    out = {}
    for k, a in arrays.items():
        own_sun = a[0] if k == "sun_dirs" and n > 0 else np.array([0.0, 0.0, 1.0])
        fill = {"view_dirs": np.array([0.0, 0.0, 1.0]), "sun_dirs": own_sun, "sigma": 1.0, "scale": 1.0}.get(k, 0.0)
        pad = np.broadcast_to(np.asarray(fill, float), (extra,) + a.shape[1:])
        out[k] = np.concatenate([a, pad], axis=0)
    return out


def _build(arrays: dict, exposure: str, robust: str, robust_scale: float) -> Observation:
    if exposure not in EXPOSURE_MODES:
        raise InputError(f"unknown exposure mode {exposure!r}", f"use one of {', '.join(EXPOSURE_MODES)}")
    if robust not in ROBUST_LOSSES:
        raise InputError(f"unknown robust loss {robust!r}", f"use one of {', '.join(ROBUST_LOSSES)}")
    f = jnp.result_type(float)
    return Observation(**{k: jnp.asarray(v, f) for k, v in arrays.items()}, exposure=exposure,
                       robust=robust, robust_scale=float(robust_scale))


def image_observation(pixels, view_dirs, sun_dir, *, usable, saturated=None, camera_valid=None,
                      noise: NoiseModel = NoiseModel(), exposure: str = "global", robust: str = "none",
                      robust_scale: float = 3.0, max_pixels: int = DEFAULT_MAX_PIXELS,
                      sun_cone_deg: float = DEFAULT_SUN_CONE_DEG, horizon_margin_deg: float = 1.0,
                      black_fraction: float = 0.01, seed: int = 0, sigma_calibrated: bool = False,
                      channel_names=("R", "G", "B"), channel_scale=None) -> tuple[Observation, ObservationInfo]:
    """Pixels (H, W, C) and their directions (H, W, 3) -> a padded :class:`Observation`.

    ``usable`` (H, W) is the user mask & finite & not saturated (see
    ``fitting._io_image.validate_image``). Also removed: pixels the camera does
    not see, below ``horizon_margin_deg`` of elevation, within ``sun_cone_deg``
    of the sun, and near-black ones (any channel below ``black_fraction`` of
    that channel's median). The rest is subsampled (seeded, uniformly) to at
    most ``max_pixels`` and padded to exactly ``max_pixels`` rows. ``channel_scale`` (C,): the
    model -> pixel-value factor of a calibrated photo (``fitting._photo_calibration``; default 1).

    Raises:
        InputError: fewer than 8 pixels survive the masks.
    """
    if isinstance(max_pixels, bool) or not isinstance(max_pixels, (int, np.integer)) or max_pixels < 1:
        raise InputError(f"the pixel budget is {max_pixels!r}, not a positive whole number",
                         "give max_pixels (--max-pixels) of at least a few hundred, e.g. 4096")
    pix = np.asarray(pixels, float)
    h, w, nch = pix.shape
    dirs = np.asarray(view_dirs, float).reshape(h, w, 3)
    sun = np.asarray(sun_dir, float)
    use = np.asarray(usable, bool).copy()
    masked = {"user_or_invalid": int((~use).sum())}

    def drop(name, bad):
        nonlocal use
        masked[name] = int((use & bad).sum())
        use &= ~bad

    if camera_valid is not None:
        drop("outside_camera", ~np.asarray(camera_valid, bool))
    with np.errstate(invalid="ignore"):
        drop("below_horizon", ~(dirs[..., 2] > np.sin(np.radians(horizon_margin_deg))))
        cosang = np.clip(dirs @ sun, -1.0, 1.0)
        drop("sun_cone", np.degrees(np.arccos(cosang)) < sun_cone_deg)
        if use.any():
            med = np.median(pix[use], axis=0)
            drop("near_black", np.any(pix <= black_fraction * med[None, None, :], axis=2))
    n_avail = int(use.sum())
    if n_avail < 8:
        raise InputError(f"only {n_avail} pixels remain after masking (user mask, saturation, horizon, "
                         f"{sun_cone_deg:g} deg sun cone, near-black: {masked})",
                         "check the camera geometry and sun position, enlarge the mask, or use --sun-cone 0")
    flat = np.flatnonzero(use.reshape(-1))
    if flat.size > max_pixels:
        rng = np.random.default_rng(seed)
        flat = np.sort(rng.choice(flat, size=max_pixels, replace=False))
    y = pix.reshape(-1, nch)[flat]
    arrays = {"view_dirs": dirs.reshape(-1, 3)[flat], "sun_dirs": np.broadcast_to(sun, (flat.size, 3)).copy(),
              "observed": y, "sigma": noise.sigma(y), "weight": np.ones_like(y),
              "scale": np.ones_like(y) * (1.0 if channel_scale is None else np.asarray(channel_scale, float)[None])}
    arrays = pad_rows(arrays, max(int(max_pixels), flat.size))
    used_mask = np.zeros(h * w, bool)
    used_mask[flat] = True
    info = ObservationInfo(rows=flat, n_rows_used=int(flat.size), image_shape=(h, w),
                           mask=used_mask.reshape(h, w), channel_names=tuple(channel_names), masked=masked,
                           sigma_calibrated=sigma_calibrated, max_pixels=int(max_pixels))
    if n_avail > flat.size:
        info.notes.append(f"{n_avail} usable pixels were subsampled to the pixel budget of {flat.size}")
    return _build(arrays, exposure, robust, robust_scale), info


def _refuse_duplicates(count: np.ndarray, wls: np.ndarray, key: np.ndarray) -> None:
    """InputError when two samples share a view direction, sun direction and wavelength (``count``: (rows,
    wavelengths) samples per entry; ``key``: the rows' view and sun directions)."""
    if np.any(count > 1):
        r, c = np.argwhere(count > 1)[0]
        v = key[r, :3]
        zen = np.degrees(np.arccos(np.clip(v[2], -1.0, 1.0)))
        azi = np.degrees(np.arctan2(v[0], v[1])) % 360.0
        extra = int(np.sum(count[count > 1] - 1))
        raise InputError(f"{extra} sample(s) repeat a direction and wavelength already given "
                         f"(e.g. {wls[c]:g} nm at view zenith {zen:.2f} deg, azimuth {azi:.2f} deg), which would "
                         "count one measurement twice", "average repeated measurements into one row (with their "
                         "sigma), or drop the duplicates")


def spectra_observation(wavelength_nm, view_dirs, sun_dirs, radiance, *, sigma=None, scale_per_nm=None,
                        noise: NoiseModel = NoiseModel(rel=0.05, floor_fraction=0.001),
                        exposure: str = "fixed", robust: str = "none", robust_scale: float = 3.0,
                        sun_cone_deg: float = DEFAULT_SUN_CONE_DEG, pad_to: int | None = None,
                        duplicates: str = "refuse") -> tuple[Observation, ObservationInfo]:
    """Long-format samples -> an :class:`Observation` with one channel per distinct wavelength.

    Samples sharing a view and a sun direction form one row. ``scale_per_nm``
    maps wavelength (nm) -> model-to-data factor (e.g. TOA irradiance); default 1.
    ``sigma`` given per sample means the noise is calibrated (no chi-square scaling).
    ``duplicates``: samples repeating a view, sun and wavelength are refused (``"refuse"``, the
    default: a user's file that lists one measurement twice) or averaged (``"average"``: an
    instrument's deliberate repeats, e.g. AERONET's two 6 deg almucantar points; given sigmas
    combine as sqrt(sum sigma^2) / n, a noise model is applied to the mean).

    Raises:
        InputError: no sample outside the sun cone and above the horizon.
    """
    wl = np.asarray(wavelength_nm, float)
    vd = np.asarray(view_dirs, float).reshape(-1, 3)
    sd = np.asarray(sun_dirs, float).reshape(-1, 3)
    y = np.asarray(radiance, float)
    keep = np.isfinite(y) & (vd[:, 2] > -1e-9)
    masked = {"below_horizon_or_nan": int((~keep).sum())}
    ang = np.degrees(np.arccos(np.clip(np.sum(vd * sd, axis=1), -1, 1)))
    cone = keep & (ang < sun_cone_deg)
    masked["sun_cone"] = int(cone.sum())
    keep &= ~cone
    if not keep.any():
        raise InputError(f"no sky sample remains outside the {sun_cone_deg:g} deg sun cone and above the horizon",
                         "check the view/sun angles or lower --sun-cone")
    wl, vd, sd, y = wl[keep], vd[keep], sd[keep], y[keep]
    sg = None if sigma is None else np.asarray(sigma, float)[keep]
    wls = np.unique(wl)
    col = np.searchsorted(wls, wl)
    key = np.round(np.concatenate([vd, sd], axis=1), 9)
    uniq, row = np.unique(key, axis=0, return_inverse=True)
    row = row.reshape(-1)
    n, c = uniq.shape[0], wls.size
    obs, wt = np.zeros((n, c)), np.zeros((n, c))
    if duplicates not in ("refuse", "average"):
        raise ValueError(f"duplicates={duplicates!r}: use 'refuse' or 'average'")
    count = np.zeros((n, c))
    np.add.at(count, (row, col), 1.0)
    if duplicates == "refuse":
        _refuse_duplicates(count, wls, uniq)
    np.add.at(obs, (row, col), y)
    obs = obs / np.maximum(count, 1.0)        # repeated measurements averaged (one per entry otherwise)
    wt[row, col] = 1.0
    n_averaged = int(np.sum(count > 1))
    if sg is None:
        s_full = noise.sigma(obs, wt > 0)
    else:
        var = np.zeros((n, c))
        np.add.at(var, (row, col), sg ** 2)
        s_full = np.where(count > 0, np.sqrt(var) / np.maximum(count, 1.0), 1.0)
    s_full = np.where(wt > 0, s_full, 1.0)
    factor = np.ones(c) if scale_per_nm is None else np.asarray([scale_per_nm(w) for w in wls], float)
    arrays = {"view_dirs": uniq[:, :3], "sun_dirs": uniq[:, 3:], "observed": obs, "sigma": s_full,
              "weight": wt, "scale": np.broadcast_to(factor, (n, c)).copy()}
    if pad_to:
        arrays = pad_rows(arrays, pad_to)
    info = ObservationInfo(rows=np.arange(n), n_rows_used=n, channel_names=tuple(f"{w:g}nm" for w in wls),
                           masked=masked, sigma_calibrated=sigma is not None,
                           wavelengths_nm=tuple(float(w) for w in wls))
    if n_averaged:
        info.notes.append(f"{n_averaged} repeated measurements (same direction and wavelength) averaged")
    return _build(arrays, exposure, robust, robust_scale), info
