"""The ``Model`` configuration (static) and the entry points ``sky_radiance``, ``transmittance``.

A ``Model`` names the physics a scene pays for: density profile, geometry,
integration and its node counts, phase functions, Rayleigh constants, and the
spectral sampling. It is hashable and passed to ``jax.jit`` as a static
argument; ``Params`` (the pytree) carries everything one may differentiate.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._coefficients import mie_coefficient, rayleigh_sea_level_coefficient
from ._constants import EARTH_RADIUS_M, PHYSICAL, SEED, rgb_wavelengths
from ._integrate import HORIZON_TOLERANCE, inscattering_plane_parallel_layers, inscattering_quadrature
from ._optical import optical_length_to_top_plane_parallel, optical_length_to_top_quadrature, optical_length_to_top_spherical
from ._params import Params
from ._phase import cornette_shanks_phase, henyey_greenstein_phase, rayleigh_phase, rayleigh_phase_depolarized

__all__ = ["Model", "sky_radiance", "sky_radiance_scans", "sky_spectral_radiance", "transmittance", "SPECTRAL_MODES"]

SPECTRAL_MODES = ("rgb", "spectrum", "xyz", "linear-srgb", "camera")
_CHOICES = {
    "rayleigh": ("physical", "seed"),
    "rayleigh_phase": ("depolarized", "seed"),
    "aerosol_phase": ("hg", "cornette-shanks"),
    "density": ("exponential", "constant"),
    "geometry": ("spherical", "plane-parallel"),
    "integration": ("quadrature", "closed-form"),
    "sun_path": ("chapman", "quadrature"),
    "spectral": SPECTRAL_MODES,
    "solar": ("flat", "astm-g173"),
}


@dataclasses.dataclass(frozen=True)
class Model:
    """Which physics to compute (hashable; a static argument to ``jax.jit``).

    Attributes:
        rayleigh: ``"physical"`` (Bodhaine et al. 1999) or ``"seed"`` constants (eq. 7).
        rayleigh_phase: ``"depolarized"`` (p_n shapes the phase) or ``"seed"`` (eq. 1).
        aerosol_phase: ``"hg"`` (eq. 2) or ``"cornette-shanks"``.
        density: ``"exponential"`` profiles or ``"constant"`` layers (the seed's eq. 15 world).
        geometry: ``"spherical"`` shell (Earth radius) or ``"plane-parallel"``.
        integration: ``"quadrature"`` along the view ray, or ``"closed-form"``
            (constant density, plane-parallel: exact).
        nodes: Gauss-Legendre nodes along each view ray (static).
        sun_path: ``"chapman"`` (analytic optical length toward the sun and of the
            view segment) or ``"quadrature"`` (nested quadrature, the reference).
        sun_nodes: nodes of the nested quadrature (``sun_path="quadrature"``).
        spectral: ``"rgb"`` (the seed's 700/530/400 nm, eqs. 9-11, returned as
            R, G, B), ``"spectrum"`` (one channel per wavelength of
            ``wavelengths_nm``), or ``"xyz"`` / ``"linear-srgb"`` / ``"camera"``
            (``n_bands`` bands integrated with colour-science's CMFs or the
            named ``camera`` sensitivities).
        wavelengths_nm: wavelengths for ``"spectrum"`` (nm, a tuple).
        n_bands: number of bands for the colour outputs.
        camera: colour-science camera sensitivity name for ``"camera"``.
        solar: ``"flat"`` (radiance per unit extraterrestrial irradiance, 1/sr)
            or ``"astm-g173"`` (absolute W m-2 sr-1 nm-1 at 1 AU for
            ``"spectrum"``; solar-weighted colours otherwise).
        multiple_scattering: ``"none"`` or a multiple-scattering approximation
            (see ``atmos_jax._multiple``).
        ozone: absorb in the Chappuis band with ``Params.ozone_du``.
        differentiate_nodes: ``True`` (default): derivatives are exact for the
            computed value, including the motion of the view nodes with the
            extinction. ``False``: the node placement is held fixed under
            differentiation (same values; derivatives are the quadrature of the
            integrand's derivative, within the quadrature error of the exact
            ones, about 6x cheaper). The fitting package uses ``False``.

    Example:
        >>> m = Model(geometry="plane-parallel", nodes=8)
        >>> m.n_channels
        3
    """

    rayleigh: Literal["physical", "seed"] = "physical"
    rayleigh_phase: Literal["depolarized", "seed"] = "depolarized"
    aerosol_phase: Literal["hg", "cornette-shanks"] = "hg"
    density: Literal["exponential", "constant"] = "exponential"
    geometry: Literal["spherical", "plane-parallel"] = "spherical"
    integration: Literal["quadrature", "closed-form"] = "quadrature"
    nodes: int = 8
    sun_path: Literal["chapman", "quadrature"] = "chapman"
    sun_nodes: int = 16
    spectral: Literal["rgb", "spectrum", "xyz", "linear-srgb", "camera"] = "rgb"
    wavelengths_nm: tuple[float, ...] | None = None
    n_bands: int = 16
    camera: str | None = None
    solar: Literal["flat", "astm-g173"] = "flat"
    multiple_scattering: str = "none"
    ozone: bool = False
    differentiate_nodes: bool = True

    def __post_init__(self):
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"Model.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not isinstance(self.nodes, int) or self.nodes < 1:
            raise ValueError(f"Model.nodes must be a positive int, got {self.nodes!r}")
        if not isinstance(self.sun_nodes, int) or self.sun_nodes < 1:
            raise ValueError(f"Model.sun_nodes must be a positive int, got {self.sun_nodes!r}")
        if self.wavelengths_nm is not None:
            object.__setattr__(self, "wavelengths_nm", tuple(float(w) for w in self.wavelengths_nm))
        if self.spectral == "spectrum" and not self.wavelengths_nm:
            raise ValueError("Model(spectral='spectrum') needs wavelengths_nm=(...) in nm")
        if self.spectral == "camera" and not self.camera:
            raise ValueError("Model(spectral='camera') needs camera=<colour-science camera name>")
        if self.density == "constant" and self.integration != "closed-form":
            raise ValueError("density='constant' is integrated in closed form: use integration='closed-form'")
        if self.integration == "closed-form" and (self.density != "constant" or self.geometry != "plane-parallel"):
            raise ValueError("integration='closed-form' needs density='constant' and geometry='plane-parallel'")

    @classmethod
    def auto(cls, scene, tolerance: float = 0.01, base: "Model | None" = None, *, return_info: bool = False, **kwargs):
        """The cheapest configuration meeting ``tolerance`` on ``scene`` (see ``atmos_jax._auto.choose_model``).

        ``scene``: dict/object with ``sun_dir`` (or ``sun_zenith_deg``/``sun_azimuth_deg``),
        ``view_dirs`` (or a ``camera``) and optionally ``params``. ``base`` keeps
        the physics (spectral mode, phases); only geometry and node count are
        chosen. Returns the ``Model``, or ``(Model, info)`` with
        ``return_info=True`` (``info["error_max"]``, ``["error_rms"]``, ``["candidates"]``).
        """
        from ._auto import choose_model

        model, info = choose_model(scene, tolerance, cls() if base is None else base, **kwargs)
        return (model, info) if return_info else model

    def replace(self, **changes) -> "Model":
        """A copy with the given fields changed."""
        return dataclasses.replace(self, **changes)

    @property
    def constants(self):
        """The Rayleigh constant set (``SEED`` or ``PHYSICAL``)."""
        return SEED if self.rayleigh == "seed" else PHYSICAL

    @property
    def band_wavelengths_nm(self) -> tuple[float, ...]:
        """Wavelengths (nm) at which the spectrum is computed."""
        if self.spectral == "rgb":
            return tuple(w * 1e9 for w in rgb_wavelengths())
        if self.spectral == "spectrum":
            return self.wavelengths_nm
        if self.wavelengths_nm:
            return self.wavelengths_nm
        from ._spectral import band_wavelengths

        return band_wavelengths(self.n_bands)

    @property
    def n_channels(self) -> int:
        """Number of output channels (3 for colours, one per wavelength for spectra)."""
        return len(self.wavelengths_nm) if self.spectral == "spectrum" else 3

    def channel_weights(self) -> np.ndarray | None:
        """(3, n_bands) map from spectral samples to channels, or None (rgb / spectrum)."""
        return _channel_weights(self)

    def describe(self) -> dict:
        """A JSON-able description of the configuration (for provenance)."""
        return dataclasses.asdict(self)


@functools.lru_cache(maxsize=64)
def _channel_weights(model: Model):
    if model.spectral in ("rgb", "spectrum"):
        return None
    from ._spectral import color_weights

    return color_weights(model.band_wavelengths_nm, model.spectral, model.camera, model.solar)


def _float_dtype(x):
    """The floating dtype of ``x`` (float32 stays float32 under x64), else the default float."""
    return x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.result_type(float)


def _solar_factor(model: Model, dtype):
    if model.spectral == "spectrum" and model.solar == "astm-g173":
        from ._spectral import solar_spectrum

        return jnp.asarray(solar_spectrum(model.band_wavelengths_nm), dtype)
    return None


def _coefficients(params: Params, model: Model, wl_m):
    sca_r = rayleigh_sea_level_coefficient(wl_m, params.p_n, params.rayleigh_scale_height, model.constants)
    sca_m = mie_coefficient(wl_m, params.c, params.v, params.K)
    ext_m = sca_m / params.aerosol_ssa
    return sca_r, sca_m, sca_r, ext_m


def _phases(cos_theta, params: Params, model: Model):
    if model.rayleigh_phase == "seed":
        pr = rayleigh_phase(cos_theta)
    else:
        pr = rayleigh_phase_depolarized(cos_theta, params.p_n)
    if model.aerosol_phase == "hg":
        pm = henyey_greenstein_phase(cos_theta, params.g)
    else:
        pm = cornette_shanks_phase(cos_theta, params.g)
    return pr, pm


def _ozone_tau(params: Params, model: Model, dtype):
    """Vertical ozone optical depth per band (zeros when ozone is off)."""
    if not model.ozone:
        return None
    from ._spectral import ozone_cross_section

    sigma = jnp.asarray(ozone_cross_section(model.band_wavelengths_nm), dtype)  # cm^2
    return sigma * 1e-4 * params.ozone_du * 2.6867e20


def _ozone_airmass(mu_sun, geometry: str):
    """Air mass of a thin ozone layer at 22 km (spherical shell; 1/mu plane-parallel)."""
    if geometry == "plane-parallel":
        return 1.0 / jnp.maximum(mu_sun, 1e-4)
    x = 22_000.0 / EARTH_RADIUS_M
    return (1.0 + x) / jnp.sqrt(jnp.maximum(mu_sun * mu_sun + 2.0 * x + x * x, 1e-12))


def sky_spectral_radiance(
    view_dirs: Float[ArrayLike, "... 3"],
    sun_dir: Float[ArrayLike, "3"] | Float[ArrayLike, "... 3"],
    params: Params,
    model: Model,
) -> Float[Array, "... B"]:
    """Single-scattered (plus optional multiple-scattered) spectral sky radiance.

    Per band of ``model.band_wavelengths_nm``, in 1/sr per unit extraterrestrial
    irradiance (before any solar spectrum or colour weighting). ``sun_dir`` is
    one direction (3,) or one per view direction (shaped like ``view_dirs``).
    """
    view_dirs = jnp.asarray(view_dirs)
    dtype = _float_dtype(view_dirs)
    sun_dir = jnp.asarray(sun_dir, dtype)
    batch = view_dirs.shape[:-1]
    v = view_dirs.reshape(-1, 3).astype(dtype)
    per_row = sun_dir.ndim > 1
    if per_row:  # one sun per view direction (e.g. scans taken minutes apart)
        if sun_dir.shape != view_dirs.shape:
            raise ValueError(f"sun_dir must be (3,) or shaped like view_dirs {view_dirs.shape}, got {sun_dir.shape}")
        suns = sun_dir.reshape(-1, 3)
        if model.multiple_scattering != "none":
            one = lambda d, s: sky_spectral_radiance(d, s, params, model)  # noqa: E731
            return jax.vmap(one)(v, suns).reshape(batch + (len(model.band_wavelengths_nm),))
        cos_t = jnp.clip(jnp.sum(v * suns, axis=-1), -1.0, 1.0)
        mu_s = suns[:, 2]
    else:
        cos_t = jnp.clip(v @ sun_dir, -1.0, 1.0)
        mu_s = sun_dir[2]
    mu_s_col = mu_s[:, None] if per_row else mu_s  # broadcasts against (P, B)
    params = params.astype(dtype)
    wl = jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9, dtype)
    mu_v = v[:, 2]
    sca_r, sca_m, ext_r, ext_m = _coefficients(params, model, wl)
    pr, pm = _phases(cos_t, params, model)
    if model.integration == "closed-form":
        out = inscattering_plane_parallel_layers(
            mu_v,
            mu_s_col,
            sca_r * pr[:, None],
            sca_m * pm[:, None],
            ext_r,
            ext_m,
            params.rayleigh_scale_height,
            params.aerosol_scale_height,
        )
        out = jnp.where((mu_v >= -HORIZON_TOLERANCE)[:, None], out, 0.0)
    else:
        out = inscattering_quadrature(
            mu_v,
            cos_t,
            mu_s,
            pr,
            pm,
            sca_r,
            sca_m,
            ext_r,
            ext_m,
            params.rayleigh_scale_height,
            params.aerosol_scale_height,
            n_nodes=model.nodes,
            spherical=model.geometry == "spherical",
            sun_path=model.sun_path,
            n_sun=model.sun_nodes,
            differentiate_nodes=model.differentiate_nodes,
        )
    tau_o3 = _ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        out = out * jnp.exp(-tau_o3 * _ozone_airmass(mu_s_col, model.geometry))
    if model.multiple_scattering != "none":
        from ._multiple import multiple_scattering_radiance

        out = out + multiple_scattering_radiance(mu_v, cos_t, mu_s, params, model, wl)
    return out.reshape(batch + (wl.shape[0],))


def sky_radiance(
    view_dirs: Float[ArrayLike, "... 3"],
    sun_dir: Float[ArrayLike, "3"] | Float[ArrayLike, "... 3"],
    params: Params,
    model: Model = Model(),
) -> Float[Array, "... C"]:
    """Sky radiance per view direction and channel.

    Args:
        view_dirs: unit vectors the observer looks along (x east, y north, z up).
        sun_dir: unit vector toward the sun, (3,), or one per view direction
            (shaped like ``view_dirs``; e.g. AERONET scans minutes apart).
        params: atmosphere parameters (a pytree; differentiate with respect to it).
        model: the physics configuration (static).

    Returns:
        ``(..., model.n_channels)``. Units: 1/sr per unit extraterrestrial
        irradiance (``solar="flat"``), or W m-2 sr-1 nm-1 at 1 AU for
        ``spectral="spectrum", solar="astm-g173"``; colour outputs are the
        band spectra weighted by ``Model.channel_weights`` (flat L = 1 gives
        Y = 1). Directions below the horizon give 0.

    Example:
        >>> from atmos_jax import Params, sun_direction
        >>> L = sky_radiance(jnp.array([0.0, 0.0, 1.0]), sun_direction(40.0, 180.0), Params())
        >>> L.shape
        (3,)
    """
    return _to_channels(sky_spectral_radiance(view_dirs, sun_dir, params, model), model)


def _to_channels(spec, model: Model):
    """Spectral samples -> output channels: solar spectrum (absolute spectra) and colour weights."""
    solar = _solar_factor(model, spec.dtype)
    if solar is not None:
        spec = spec * solar
    weights = model.channel_weights()
    if weights is None:
        return spec
    return spec @ jnp.asarray(weights.T, spec.dtype)


def sky_radiance_scans(
    view_dirs: Float[ArrayLike, "P 3"],
    suns: Float[ArrayLike, "U 3"],
    sun_index: Int[ArrayLike, " P"],
    params: Params,
    model: Model = Model(),
) -> Float[Array, "P C"]:
    """Sky radiance for directions observed under a few different suns (scans minutes apart).

    Equal to ``sky_radiance(view_dirs, suns[sun_index], params, model)``, but the
    multiple-scattering field is solved once per distinct sun (``U`` solves)
    instead of once per direction. ``sun_index`` (ints in ``[0, U)``) names the
    sun of each direction. Units as :func:`sky_radiance`.

    Example:
        >>> from atmos_jax import Params, sun_direction
        >>> suns = jnp.stack([sun_direction(40.0, 180.0), sun_direction(41.0, 181.0)])
        >>> L = sky_radiance_scans(jnp.array([[0.0, 0.0, 1.0], [0.0, 0.6, 0.8]]), suns, jnp.array([0, 1]), Params())
        >>> L.shape
        (2, 3)
    """
    view_dirs = jnp.asarray(view_dirs)
    dtype = _float_dtype(view_dirs)
    suns = jnp.asarray(suns, dtype)
    sun_index = jnp.asarray(sun_index)
    single = model.replace(multiple_scattering="none")
    spec = sky_spectral_radiance(view_dirs, suns[sun_index], params, single)
    if model.multiple_scattering != "none":
        from ._multiple import multiple_scattering_radiance

        p = params.astype(dtype)
        wl = jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9, dtype)
        v = view_dirs.astype(dtype)

        def per_sun(sun):
            cos_t = jnp.clip(v @ sun, -1.0, 1.0)
            return multiple_scattering_radiance(v[:, 2], cos_t, sun[2], p, model, wl)

        ms = jax.vmap(per_sun)(suns)  # (U, P, B)
        spec = spec + ms[sun_index, jnp.arange(v.shape[0])]
    return _to_channels(spec, model)


def transmittance(
    sun_dir: Float[ArrayLike, "3"], params: Params, model: Model = Model()
) -> Float[Array, " C"]:
    """Direct-beam transmittance from space to the observer, per channel (dimensionless).

    ``exp(-sum_i beta_ext,i l_i)`` with eq. (6)'s optical lengths toward the sun
    (Chapman / quadrature / plane-parallel per ``model``), times ozone when on.
    Colour outputs return the channel-weighted mean transmittance.

    Example:
        >>> from atmos_jax import Params, sun_direction
        >>> t = transmittance(sun_direction(0.0, 0.0), Params(c=0.0))
        >>> bool(t[2] < t[0])  # blue is attenuated more than red
        True
    """
    sun_dir = jnp.asarray(sun_dir)
    dtype = _float_dtype(sun_dir)
    params = params.astype(dtype)
    wl = jnp.asarray(np.asarray(model.band_wavelengths_nm) * 1e-9, dtype)
    _, _, ext_r, ext_m = _coefficients(params, model, wl)
    mu = jnp.asarray(sun_dir[2], dtype)
    R = EARTH_RADIUS_M
    hr, hm = params.rayleigh_scale_height, params.aerosol_scale_height
    if model.geometry == "plane-parallel":
        lr = optical_length_to_top_plane_parallel(0.0, mu, hr)
        lm = optical_length_to_top_plane_parallel(0.0, mu, hm)
    elif model.sun_path == "quadrature":
        from ._constants import ATMOSPHERE_HEIGHT_M

        lr = optical_length_to_top_quadrature(R, mu, hr, R, R + ATMOSPHERE_HEIGHT_M, model.sun_nodes)
        lm = optical_length_to_top_quadrature(R, mu, hm, R, R + ATMOSPHERE_HEIGHT_M, model.sun_nodes)
    else:
        lr = optical_length_to_top_spherical(R, mu, hr, R)
        lm = optical_length_to_top_spherical(R, mu, hm, R)
    tau = ext_r * lr + ext_m * lm
    tau_o3 = _ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        tau = tau + tau_o3 * _ozone_airmass(mu, model.geometry)
    t = jnp.exp(-jnp.minimum(tau, 80.0))
    weights = model.channel_weights()
    if weights is None:
        return t
    w = jnp.asarray(weights, dtype)
    return (w @ t) / jnp.sum(w, axis=1)

