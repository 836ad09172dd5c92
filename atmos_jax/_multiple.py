"""The ``Model`` hook of multiple scattering: ``Params`` and ``Model`` -> the SOS kernel's inputs.

``multiple_scattering_radiance`` builds the per-band layer optical depths,
aerosol Legendre moments and beam air masses for ``Model.multiple_scattering``
(``"sos"``, ``"sos-fast"`` or ``"sos:N,L,M,K[,O]"``), calls the SOS kernel
(``atmos_jax._sos``; with ``Model.polarization="rayleigh"`` its polarized Rayleigh term,
``atmos_jax._sos_vector``) and applies the sun-path ozone transmittance and the
below-horizon fade. The result adds to the single-scattered sky; it is >= 0
(the kernel clamps its azimuth series at 0) and uses the aerosol asymmetry
clipped to the supported range ``G_MIN ... G_MAX`` of ``atmos_jax._params``
(concrete values outside are rejected by ``Params``; traced ones are clipped
here, with zero derivative outside).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._band_optics import band_coefficients, ozone_air_mass, ozone_tau
from ._constants import EARTH_RADIUS_M
from ._numerics import safe_div, safe_sqrt
from ._optical import chapman_function
from ._params import G_MAX, G_MIN
from ._mie import mie_legendre_moments
from ._phase import cornette_shanks_phase
from ._sos import DiffuseField, diffuse_field_layered, diffuse_radiance_from_field
from ._sos_tables import atmosphere_layers, sos_config

__all__ = ["multiple_scattering_radiance", "MultipleScatteringField", "multiple_scattering_field",
           "multiple_scattering_from_field"]


def _aerosol_moments(params, model, n_terms: int, dtype):
    """Aerosol Legendre moments ``chi_0 .. chi_L`` (L + 1,): HG ``g^l``; Cornette-Shanks by quadrature.

    ``g`` is clipped to ``[G_MIN, G_MAX]`` (dimensionless) first. ``"mie"``: the table's moments
    at ``v``, per band of ``model.band_wavelengths_nm`` (B, L + 1) (``atmos_jax._mie``).
    """
    if model.aerosol_phase == "mie":
        return mie_legendre_moments(jnp.asarray(params.v, dtype), tuple(model.band_wavelengths_nm), n_terms)
    g = jnp.asarray(params.g, dtype)
    g = jnp.where(g > G_MAX, G_MAX, jnp.where(g < G_MIN, G_MIN, g))  # full derivative at the bounds (clip halves it)
    if model.aerosol_phase == "hg":
        # g^l as a running product (a scan: jnp.cumprod's associative scan costs XLA a dozen small kernels, its
        # JVP more): exact, with the right derivative l g^(l-1) also at g = 0
        _, powers = jax.lax.scan(lambda acc, _: (acc * g, acc * g), jnp.ones_like(g), None, length=n_terms)
        return jnp.concatenate([jnp.ones((1,), dtype), powers])
    x, w = np.polynomial.legendre.leggauss(256)
    p = cornette_shanks_phase(jnp.asarray(x, dtype), g) * (4.0 * jnp.pi)
    leg = np.polynomial.legendre.legvander(x, n_terms).T  # (L+1, 256)
    return 0.5 * jnp.asarray(leg * w, dtype) @ p


def _beam_air_mass(mu_sun, z, h, geometry: str):
    """Air mass of the optical depth above each level (``z``, m) along the sun: Chapman (spherical) or 1/mu_sun."""
    if geometry == "plane-parallel":
        return jnp.broadcast_to(1.0 / jnp.maximum(mu_sun, 1e-6), z.shape)
    return chapman_function((EARTH_RADIUS_M + z) / h, jnp.maximum(mu_sun, 0.0))


@functools.partial(jax.jit, static_argnames=("model",))
def multiple_scattering_radiance(
    mu_view: Float[Array, " P"],
    cos_theta: Float[Array, " P"],
    mu_sun: Float[Array, ""],
    params,
    model,
    wavelength_m: Float[Array, " B"],
) -> Float[Array, "P B"]:
    """Multiple-scattered (orders >= 2, plus ground-reflected) sky radiance for ``Model.multiple_scattering``
    (compiled, ``jax.jit`` with the model static).

    Args:
        mu_view: view zenith cosines; cos_theta: scattering cosines (``view . sun``);
        mu_sun: sun zenith cosine;
        params: ``Params`` (c, v, K, p_n, g, scale heights, aerosol_ssa, ground_albedo, ozone_du);
        model: the ``Model``; wavelength_m: band wavelengths in m.

    Returns:
        (P, B) in 1/sr per unit extraterrestrial normal irradiance (as the single-scattering part).

    Example:
        >>> from atmos_jax import Model, Params, sky_radiance, sun_direction
        >>> model = Model(geometry="plane-parallel", nodes=2, multiple_scattering="sos:2,4,2,4")
        >>> L = sky_radiance(jnp.array([0.0, 0.0, 1.0]), sun_direction(40.0, 180.0), Params(), model)
        >>> L.shape
        (3,)
    """
    field = multiple_scattering_field(mu_sun, params, model, wavelength_m, jnp.result_type(mu_view.dtype, float))
    return multiple_scattering_from_field(field, mu_view, cos_theta, model)


class MultipleScatteringField(eqx.Module):
    """The multiple-scattered sky of one sun, solved once, to evaluate at any number of views.

    Attributes:
        diffuse: the SOS solution (``atmos_jax._sos.DiffuseField``, per band).
        mu_sun: the sun zenith cosine (clipped to [-1, 1]).
        factor: (B,) what multiplies the diffuse radiance: the below-horizon fade of the sun and the
            sun-path ozone transmittance.
    """

    diffuse: DiffuseField
    mu_sun: Float[Array, ""]
    factor: Float[Array, " B"]


def multiple_scattering_field(mu_sun, params, model, wavelength_m, dtype=None) -> MultipleScatteringField:
    """The SOS solve of :func:`multiple_scattering_radiance` for one sun (``mu_sun``: zenith cosine;
    ``wavelength_m``: band wavelengths, m; ``dtype``: the float type, default that of ``wavelength_m``)."""
    cfg = sos_config(model.multiple_scattering)
    dtype = jnp.result_type(wavelength_m.dtype if dtype is None else dtype, float)
    sca_r, sca_m, ext_r, ext_m = band_coefficients(params, model, wavelength_m)
    h_r, h_a = params.rayleigh_scale_height, params.aerosol_scale_height
    tr, ta, z = atmosphere_layers(ext_r * h_r, ext_m * h_a, h_r, h_a, cfg.n_layers)
    L = 2 * cfg.n_streams
    chi = jnp.broadcast_to(_aerosol_moments(params, model, L, dtype), (wavelength_m.shape[0], L + 1))
    if model.rayleigh_phase == "seed":
        gamma = jnp.asarray(0.0, dtype)
    else:
        gamma = params.p_n / (2.0 - params.p_n)
    mu_sun = jnp.clip(jnp.asarray(mu_sun, dtype), -1.0, 1.0)
    am_r = _beam_air_mass(mu_sun, z, h_r, model.geometry)[None]
    am_a = _beam_air_mass(mu_sun, z, h_a, model.geometry)[None]
    diffuse = diffuse_field_layered(tr, ta, params.aerosol_ssa, chi, jnp.maximum(mu_sun, 0.0), params.ground_albedo,
                                    cfg, gamma, am_r, am_a, polarization=model.polarization)
    fade = jnp.clip(1.0 + mu_sun / 0.02, 0.0, 1.0)  # sun below the horizon: fade to 0 at mu_sun = -0.02
    if model.geometry == "plane-parallel":
        fade = jnp.where(mu_sun > 0.0, 1.0, 0.0)
    factor = jnp.broadcast_to(fade, wavelength_m.shape).astype(diffuse.modes.dtype)
    tau_o3 = ozone_tau(params, model, dtype)
    if tau_o3 is not None:
        factor = factor * jnp.exp(-tau_o3 * ozone_air_mass(mu_sun, model.geometry))
    return MultipleScatteringField(diffuse=diffuse, mu_sun=mu_sun, factor=factor)


def multiple_scattering_from_field(field: MultipleScatteringField, mu_view, cos_theta, model) -> Float[Array, "P B"]:
    """:class:`MultipleScatteringField` at views (``mu_view``: zenith cosines; ``cos_theta``: ``view . sun``):
    (P, B) as :func:`multiple_scattering_radiance`."""
    cfg = sos_config(model.multiple_scattering)
    mu_sun = field.mu_sun
    sin_view = safe_sqrt(1.0 - mu_view * mu_view)
    sin_sun = safe_sqrt(1.0 - mu_sun * mu_sun)
    cos_raz = jnp.clip(safe_div(cos_theta - mu_view * mu_sun, sin_view * sin_sun, 1.0), -1.0, 1.0)
    return diffuse_radiance_from_field(field.diffuse, mu_view, cos_raz, cfg) * field.factor
