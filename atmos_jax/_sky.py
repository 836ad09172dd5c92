"""The forward model's entry points: sky radiance per band and channel, and transmittance.

``sky_spectral_radiance`` dispatches a ``Model`` to its single-scattering
integrator (view-ray quadrature, eqs. 13-14, or the closed form of eq. 15's
constant-density layers), applies ozone absorption and adds the
multiple-scattering term; ``sky_radiance`` / ``sky_radiance_scans`` map the
band spectra to the output channels; ``transmittance`` is the direct beam.

Each entry point is compiled (``jax.jit``, the ``Model`` static). Called eagerly, the model ran its
thousands of operations one by one: for the default model at two directions in float64 (ad hoc), 5.8 s
for the first call and 2.4 s for each later one, against 1.9 s and then 1.1 ms compiled. Inside a
caller's ``jit``, ``grad`` or ``vmap``, the entry is traced into the caller's program as before.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int

from ._band_optics import band_coefficients, band_wavelengths_m, ozone_air_mass, ozone_tau, phase_values, solar_factor
from ._constants import ATMOSPHERE_HEIGHT_M, EARTH_RADIUS_M, HORIZON_TOLERANCE
from ._integrate import inscattering_plane_parallel_layers, inscattering_quadrature, inscattering_spherical
from ._model import Model
from ._multiple import (MultipleScatteringField, multiple_scattering_field, multiple_scattering_from_field,
                        multiple_scattering_radiance)
from ._numerics import dot3, float_array
from ._optical import optical_length_to_top_plane_parallel, optical_length_to_top_quadrature, optical_length_to_top_spherical
from ._params import Params

__all__ = ["sky_radiance", "sky_radiance_scans", "multiple_scattering_scans", "sky_spectral_radiance", "transmittance",
           "solve_multiple_scattering", "multiple_scattering_at"]

#: an entry point compiled with its ``Model`` static (see the module docstring)
_compiled = functools.partial(jax.jit, static_argnames=("model",))


@_compiled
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
    view_dirs = float_array(view_dirs)
    dtype = view_dirs.dtype
    sun_dir = jnp.asarray(sun_dir, dtype)
    batch = view_dirs.shape[:-1]
    v = view_dirs.reshape(-1, 3)
    per_row = sun_dir.ndim > 1
    if per_row:  # one sun per view direction (e.g. scans taken minutes apart)
        if sun_dir.shape != view_dirs.shape:
            raise ValueError(f"sun_dir must be (3,) or shaped like view_dirs {view_dirs.shape}, got {sun_dir.shape}")
        sun_dirs = sun_dir.reshape(-1, 3)
        if model.multiple_scattering != "none":
            one = lambda d, s: sky_spectral_radiance(d, s, params, model)  # noqa: E731
            return jax.vmap(one)(v, sun_dirs).reshape(batch + (len(model.band_wavelengths_nm),))
        cos_t = jnp.clip(jnp.sum(v * sun_dirs, axis=-1), -1.0, 1.0)
        mu_sun = sun_dirs[:, 2]
    else:
        cos_t = jnp.clip(dot3(v, sun_dir), -1.0, 1.0)
        mu_sun = sun_dir[2]
    mu_sun_col = mu_sun[:, None] if per_row else mu_sun  # broadcasts against (P, B)
    params = params.astype(dtype)
    wavelength_m = band_wavelengths_m(model, dtype)
    mu_v = v[:, 2]
    sca_r, sca_m, ext_r, ext_m = band_coefficients(params, model, wavelength_m)
    pr, pm = phase_values(cos_t, params, model, per_band=True)  # pm: (P,), or (P, B) for the Mie table
    # the view-ray kernels' common arguments (both quadrature kernels take them in this order)
    kernel_args = (mu_v, cos_t, mu_sun, pr, pm, sca_r, sca_m, ext_r, ext_m, params.rayleigh_scale_height,
                   params.aerosol_scale_height)
    if model.integration == "closed-form":
        out = inscattering_plane_parallel_layers(
            mu_v,
            mu_sun_col,
            sca_r * pr[:, None],
            sca_m * (pm if pm.ndim == 2 else pm[:, None]),
            ext_r,
            ext_m,
            params.rayleigh_scale_height,
            params.aerosol_scale_height,
        )
        out = jnp.where((mu_v >= -HORIZON_TOLERANCE)[:, None], out, 0.0)
    elif model.geometry == "spherical" and model.sun_path == "chapman" and not per_row:  # the default: fast kernel
        out = inscattering_spherical(*kernel_args, n_nodes=model.nodes, differentiate_nodes=model.differentiate_nodes)
    else:
        out = inscattering_quadrature(
            *kernel_args,
            n_nodes=model.nodes,
            spherical=model.geometry == "spherical",
            sun_path=model.sun_path,
            n_sun=model.sun_nodes,
            differentiate_nodes=model.differentiate_nodes,
        )
    tau_o3 = ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        out = out * jnp.exp(-tau_o3 * ozone_air_mass(mu_sun_col, model.geometry, params.altitude_m))
    if model.multiple_scattering != "none":
        out = out + multiple_scattering_radiance(mu_v, cos_t, mu_sun, params, model, wavelength_m)
    return out.reshape(batch + (wavelength_m.shape[0],))


@_compiled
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
    return to_channels(sky_spectral_radiance(view_dirs, sun_dir, params, model), model)


def to_channels(spec, model: Model):
    """Spectral samples -> output channels: solar spectrum (absolute spectra) and colour weights."""
    solar = solar_factor(model, spec.dtype)
    if solar is not None:
        spec = spec * solar
    weights = model.channel_weights()
    if weights is None:
        return spec
    return spec @ jnp.asarray(weights.T, spec.dtype)


@_compiled
def sky_radiance_scans(
    view_dirs: Float[ArrayLike, "P 3"],
    sun_dirs: Float[ArrayLike, "U 3"],
    sun_index: Int[ArrayLike, " P"],
    params: Params,
    model: Model = Model(),
) -> Float[Array, "P C"]:
    """Sky radiance for directions observed under a few different suns (scans minutes apart).

    Equal to ``sky_radiance(view_dirs, sun_dirs[sun_index], params, model)``, but the
    multiple-scattering field is solved once per distinct sun (``U`` solves)
    instead of once per direction. ``sun_index`` (ints in ``[0, U)``) names the
    sun of each direction. Units as :func:`sky_radiance`.

    Example:
        >>> from atmos_jax import Params, sun_direction
        >>> sun_dirs = jnp.stack([sun_direction(40.0, 180.0), sun_direction(41.0, 181.0)])
        >>> L = sky_radiance_scans(jnp.array([[0.0, 0.0, 1.0], [0.0, 0.6, 0.8]]), sun_dirs, jnp.array([0, 1]), Params())
        >>> L.shape
        (2, 3)
    """
    view_dirs = float_array(view_dirs)
    single = model.replace(multiple_scattering="none")
    sun_dirs = jnp.asarray(sun_dirs, view_dirs.dtype)
    sun_index = jnp.asarray(sun_index)
    spec = sky_spectral_radiance(view_dirs, sun_dirs[sun_index], params, single)
    out = to_channels(spec, model)
    if model.multiple_scattering != "none":
        out = out + multiple_scattering_scans(view_dirs, sun_dirs, sun_index, params, model)
    return out


@_compiled
def multiple_scattering_scans(
    view_dirs: Float[ArrayLike, "P 3"],
    sun_dirs: Float[ArrayLike, "U 3"],
    sun_index: Int[ArrayLike, " P"],
    params: Params,
    model: Model = Model(),
) -> Float[Array, "P C"]:
    """The multiple-scattered part of :func:`sky_radiance_scans` alone, in output channels (1/sr units as it).

    ``sky_radiance_scans(..., model) = sky_radiance(..., model.replace(multiple_scattering="none"))
    + multiple_scattering_scans(..., model)`` (the channel weights are linear). The field is solved once
    per distinct sun. Zero for ``multiple_scattering="none"``; >= 0 otherwise.

    Example:
        >>> from atmos_jax import Params, sun_direction
        >>> model = Model(geometry="plane-parallel", nodes=2, multiple_scattering="sos:2,4,2,4")
        >>> ms = multiple_scattering_scans(jnp.array([[0.0, 0.0, 1.0]]), sun_direction(40.0, 180.0)[None],
        ...                                jnp.array([0]), Params(), model)
        >>> ms.shape, bool(ms.min() > 0)
        ((1, 3), True)
    """
    v = float_array(view_dirs)
    dtype = v.dtype
    wavelength_m = band_wavelengths_m(model, dtype)
    if model.multiple_scattering == "none":
        return to_channels(jnp.zeros((v.shape[0], wavelength_m.shape[0]), dtype), model)
    sun_dirs = jnp.asarray(sun_dirs, dtype)
    p = params.astype(dtype)

    def per_sun(sun_dir):
        cos_t = jnp.clip(dot3(v, sun_dir), -1.0, 1.0)
        return multiple_scattering_radiance(v[:, 2], cos_t, sun_dir[2], p, model, wavelength_m)

    ms = jax.vmap(per_sun)(sun_dirs)  # (U, P, B)
    return to_channels(ms[jnp.asarray(sun_index), jnp.arange(v.shape[0])], model)


@_compiled
def solve_multiple_scattering(sun_dir: Float[ArrayLike, "3"], params: Params, model: Model) -> MultipleScatteringField:
    """The multiple-scattering field of one sun, solved once (``atmos_jax._multiple``'s SOS), to evaluate at
    any number of view directions with :func:`multiple_scattering_at` (what chunked renders do: one
    solve per frame, not per chunk). In the float type of ``sun_dir``."""
    sun_dir = float_array(sun_dir)
    wavelength_m = band_wavelengths_m(model, sun_dir.dtype)
    return multiple_scattering_field(sun_dir[2], params.astype(sun_dir.dtype), model, wavelength_m)


@_compiled
def multiple_scattering_at(view_dirs: Float[ArrayLike, "P 3"], sun_dir: Float[ArrayLike, "3"],
                           field: MultipleScatteringField, model: Model) -> Float[Array, "P C"]:
    """The multiple-scattered sky of ``field`` (:func:`solve_multiple_scattering` for ``sun_dir``) at
    ``view_dirs``, in output channels (units of :func:`sky_radiance`): with the single-scattered
    ``sky_radiance(..., model.replace(multiple_scattering="none"))`` it adds up to ``sky_radiance(..., model)``."""
    v = float_array(view_dirs)
    sun_dir = jnp.asarray(sun_dir, v.dtype)
    cos_t = jnp.clip(dot3(v, sun_dir), -1.0, 1.0)
    return to_channels(multiple_scattering_from_field(field, v[:, 2], cos_t, model).astype(v.dtype), model)


@_compiled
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
    sun_dir = float_array(sun_dir)
    dtype = sun_dir.dtype
    params = params.astype(dtype)
    wavelength_m = band_wavelengths_m(model, dtype)
    _, _, ext_r, ext_m = band_coefficients(params, model, wavelength_m)
    mu_sun = jnp.asarray(sun_dir[2], dtype)
    R = EARTH_RADIUS_M + params.altitude_m  # the observer's radius: profiles start at the observer
    hr, hm = params.rayleigh_scale_height, params.aerosol_scale_height
    if model.geometry == "plane-parallel":
        lr = optical_length_to_top_plane_parallel(0.0, mu_sun, hr)
        lm = optical_length_to_top_plane_parallel(0.0, mu_sun, hm)
    elif model.sun_path == "quadrature":
        lr = optical_length_to_top_quadrature(R, mu_sun, hr, R, R + ATMOSPHERE_HEIGHT_M, model.sun_nodes)
        lm = optical_length_to_top_quadrature(R, mu_sun, hm, R, R + ATMOSPHERE_HEIGHT_M, model.sun_nodes)
    else:
        lr = optical_length_to_top_spherical(R, mu_sun, hr, R)
        lm = optical_length_to_top_spherical(R, mu_sun, hm, R)
    tau = ext_r * lr + ext_m * lm
    tau_o3 = ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        tau = tau + tau_o3 * ozone_air_mass(mu_sun, model.geometry, params.altitude_m)
    t = jnp.exp(-jnp.minimum(tau, 80.0))
    weights = model.channel_weights()
    if weights is None:
        return t
    w = jnp.asarray(weights, dtype)
    return (w @ t) / jnp.sum(w, axis=1)

