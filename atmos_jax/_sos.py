"""The SOS kernel: successive orders of scattering in a plane-parallel layered atmosphere.

The single-scattered sky stays the exact view-ray quadrature of ``_integrate``
(sharp aureole, spherical view paths). This module computes everything else
that reaches a ground observer: orders >= 2 of atmospheric scattering and all
light reflected once or more by a Lambertian ground (static tables and layer
levels: ``atmos_jax._sos_tables``; the orders' iteration: ``atmos_jax._sos_orders``; the ``Model``
hook: ``atmos_jax._multiple``).

Method (scalar radiative transfer, Chandrasekhar 1950; Lenoble 1985, ch. 6):

* ``n_layers`` homogeneous layers between fixed altitudes (levels equally
  spaced in ``u = (f_R + f_A) / 2``, the mean of the column fractions of an
  8 km Rayleigh and a 1.2 km aerosol exponential profile), each with
  Rayleigh + aerosol optical depth from ``Params`` (``tau_R = beta_R H_R``,
  ``tau_A = beta_M H_M / ssa``).
* Double-Gauss quadrature, ``n_streams`` per hemisphere; Fourier azimuth modes
  ``m < n_modes``; phase functions as Legendre series of ``L = 2 n_streams``
  terms (Rayleigh with depolarization exactly; aerosol Henyey-Greenstein
  ``chi_l = g^l`` or Cornette-Shanks moments), with delta-M truncation of the
  aerosol forward peak (Wiscombe 1977: ``f = chi_L``). As in DISORT's
  Nakajima-Tanaka (1988) correction only orders >= 2 of the scaled problem are
  used (the exact single scattering comes from the view-ray quadrature).
* Order 1 is integrated analytically through each layer for the
  exponentially attenuated beam (pseudo-spherical: Chapman air mass of the
  beam for ``geometry="spherical"``, ``1/mu0`` for plane-parallel); orders >= 2
  assume the source linear in optical depth inside a layer (layer transport
  as dense ``(levels x layers)`` matrices; Lambertian ground reflection of the
  previous order's flux in mode 0). The series is closed by a geometric tail
  ``I_n r / (1 - r)`` with ``r = |I_n| / |I_(n-1)|`` per band and mode.
* The ground-level diffuse radiance of orders >= 2 is obtained by
  source-function integration on ``n_out`` fixed view elevations
  (uniform in elevation, horizon to zenith), summed over ``cos(m phi)`` on a
  1-degree grid of azimuths and interpolated bilinearly to each requested view
  (``atmos_jax._sos_views.field_at_views``).
* Non-negativity (a documented correction, ``field_at_views``): the azimuth
  series stops at ``n_modes`` (``sos``: 8, ``sos-fast``: 4) while the scaled
  phase function has ``2 n_streams`` Legendre terms (16, 8). For strongly
  forward-scattering, hazy skies with a low sun (g >= 0.9, AOD(550) >= 0.8,
  sun zenith 60-81 deg) the truncated series rings (Gibbs) to negative values
  near the horizon, 60-110 deg in azimuth from the sun. The summed radiance is
  clamped at 0 (``max(., 0)``: zero derivative where clamped, finite
  everywhere). Measured with ``benchmarks/nonnegative_sweep.py``'s draws (16
  views each, float64, the kernel with and without the clamp): 10,000 random
  draws in the fitting box change 0 (``sos-fast``) and 3 (``sos``) of 480,000
  values, by at most 4.1e-4 (1/sr per unit irradiance; 1.6 % of that sky's
  maximum); the 1152 box corners x suns change 76 / 50 values, by at most
  2.8e-3 / 1.2e-3 and at most 2.6 % / 3.4 % of the sky's maximum (worst: AOD 3,
  v 2, g 0.95, ssa 0.5, sun zenith 60 deg). The
  converged solution (``2 n_streams`` modes) is >= 0 there and the clamp moves
  the value toward it; the ``sos`` error at g 0.95 is dominated by the same
  mode truncation (see ``G_MAX`` in ``atmos_jax._params``).

Polarization (``polarization="rayleigh"``, ``atmos_jax._sos_vector``): the Stokes ``Q, U`` of the
modes ``m < 3`` travel as extra channels beside ``I`` (same transport matrices, sources, order series
and output integration; only ``I`` is returned), coupled by the Rayleigh phase matrix; aerosol and
ground do not polarize.

Assumptions / limits: against the exact (vector) Coulson/Natraj Rayleigh tables ``sos`` is <= 0.20 % RMS
for tau 0.02-0.25, albedo 0-0.8 (0.18 % at tau 0.1, 0.19 % at 0.25; max 1.1 %, horizon views under a low
sun; 0.57 % at tau 1) with ``polarization="rayleigh"``, 2.8 % and 4.9 % scalar (``"none"``); aerosol treated as non-polarizing (its P11 only; not measured
against a polarized aerosol reference); plane-parallel diffuse field
(the view-ray path curvature is ignored for orders >= 2; the sun beam is
pseudo-spherical); the level altitudes assume the nominal 8 km / 1.2 km scale
heights (other heights are integrated correctly but less finely);
``density="constant"`` is treated as the exponential profile of equal column;
ozone multiplies the result by the sun-path ozone transmittance. The sun below
the horizon fades the term linearly to 0 at ``mu0 = -0.02``.

Cost per band: ``O(K M N n (n + L))`` for the field (``K`` orders, ``M`` modes, ``N``
streams, ``n`` layers) plus ``O(M)`` per pixel; timings in ``benchmarks/results/validation.md``.

Example:
    >>> import jax.numpy as jnp
    >>> from atmos_jax import sos_config
    >>> ss, ms = diffuse_radiance_homogeneous(0.1, 0.6, jnp.array([1.0]), jnp.array([0.0]), config=sos_config("sos-fast"))
    >>> bool(ms[0] > 0)
    True
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._numerics import safe_div, safe_sqrt
from ._sos_orders import exp_divided_difference, ground_diffuse_modes
from ._sos_tables import MS_CONFIGS, SOSConfig
from ._sos_views import field_at_views
from ._sos_vector import rayleigh_depolarization_ratio

__all__ = ["diffuse_radiance_layered", "diffuse_radiance_homogeneous", "DiffuseField", "diffuse_field_layered",
           "diffuse_radiance_from_field"]


def _layer_optics(tau_r, tau_a, ssa_a, chi_a, gamma, cfg: SOSConfig):
    """Delta-M scaled layer optics. tau_r, tau_a: (B, n) extinction; chi_a: (B, L+1) aerosol moments.

    The truncated fraction is ``f = chi_L`` for a forward-peaked phase (``chi_1 > 0``) and 0
    otherwise: delta-M removes a *forward* peak. (``chi_L = g^L > 0`` also for a backward HG,
    ``g < 0``, where ``f = g^L`` gave ``|chi'_1| > 1``, a scaled phase function that is not
    one, and diverging orders: radiance -1e2 ... -1e9 at g = -0.95.)
    """
    L = 2 * cfg.n_streams
    dtype = tau_r.dtype
    chi_r = jnp.zeros((L,), dtype).at[0].set(1.0)
    if L > 2:
        chi_r = chi_r.at[2].set((1.0 - gamma) / (10.0 * (1.0 + 2.0 * gamma)))
    f = jnp.where(chi_a[:, 1] > 0.0, jnp.clip(chi_a[:, L], 0.0, 0.999), 0.0)[:, None]  # (B, 1)
    s_a = tau_a * ssa_a
    dtau = tau_r + tau_a - f * s_a
    s_scaled = tau_r[..., None] * chi_r + s_a[..., None] * (chi_a[:, None, :L] - f[..., None])  # (B, n, L)
    Y = safe_div(s_scaled, dtau[..., None], 0.0) * (2.0 * np.arange(L) + 1.0)
    a_scaled = tau_a * (1.0 - f)  # aerosol extinction left after truncation, for the slant path
    return dtau, Y, a_scaled


@functools.partial(jax.jit, static_argnames=("config", "polarization"))
def diffuse_radiance_layered(
    tau_r: Float[ArrayLike, "B n"],
    tau_a: Float[ArrayLike, "B n"],
    ssa_a: Float[ArrayLike, "B"],
    chi_a: Float[ArrayLike, "B L1"],
    mu0: Float[ArrayLike, ""],
    mu_v: Float[ArrayLike, " P"],
    cos_raz: Float[ArrayLike, " P"],
    albedo: Float[ArrayLike, ""] = 0.0,
    config: SOSConfig = MS_CONFIGS["sos"],
    rayleigh_gamma: Float[ArrayLike, ""] = 0.0,
    airmass_r: Float[ArrayLike, "B n1"] | None = None,
    airmass_a: Float[ArrayLike, "B n1"] | None = None,
    polarization: str = "none",
) -> Float[Array, "P B"]:
    """Orders >= 2 (and all ground-reflected) downward diffuse radiance at the ground, 1/sr per unit normal irradiance
    (compiled, ``jax.jit`` with ``config`` and ``polarization`` static).

    Args:
        tau_r, tau_a: Rayleigh and aerosol extinction optical depth per layer (top first).
        ssa_a: aerosol single-scattering albedo per band. chi_a: aerosol Legendre moments
            ``chi_0 .. chi_L`` (``chi_0 = 1``, ``L = 2 n_streams``; ``chi_L`` is the delta-M fraction).
        mu0: sun zenith cosine; mu_v: view zenith cosines (looking up); cos_raz: cosine of
            view minus sun azimuth (0 looks toward the sun).
        rayleigh_gamma: ``rho / (2 - rho)`` (0: classical Rayleigh).
        airmass_r, airmass_a: beam air mass of the optical depth above each level (B, n+1);
            ``None`` means plane-parallel ``1 / mu0``.
        polarization: ``"none"`` (scalar) or ``"rayleigh"``: the Rayleigh phase matrix couples
            ``I`` to ``Q, U`` in orders >= 2 (``atmos_jax._sos_vector``; only ``I`` is returned).

    Example:
        >>> import jax.numpy as jnp
        >>> from atmos_jax import sos_config
        >>> cfg = sos_config("sos-fast")  # 4 streams, 8 layers
        >>> tr = jnp.full((1, 8), 0.1 / 8); ta = jnp.zeros((1, 8)); chi = jnp.zeros((1, 9)).at[:, 0].set(1.0)
        >>> L = diffuse_radiance_layered(tr, ta, jnp.ones(1), chi, 0.5, jnp.array([1.0]), jnp.array([1.0]), config=cfg)
        >>> L.shape
        (1, 1)
    """
    field = diffuse_field_layered(tau_r, tau_a, ssa_a, chi_a, mu0, albedo, config, rayleigh_gamma, airmass_r, airmass_a,
                                  polarization)
    return diffuse_radiance_from_field(field, mu_v, cos_raz, config)


class DiffuseField(eqx.Module):
    """The SOS solution for one sun, before it is evaluated at view directions.

    Attributes:
        modes: (B, M, O) the Fourier azimuth modes of the ground-level diffuse radiance (orders >= 2 and
            ground-reflected, 1/sr per unit normal irradiance) on the ``n_out`` fixed view elevations.
        tau_total: (B,) the delta-M scaled column optical depth (the horizon factor of the interpolation).
    """

    modes: Float[Array, "B M O"]
    tau_total: Float[Array, " B"]


def diffuse_field_layered(
    tau_r: Float[ArrayLike, "B n"],
    tau_a: Float[ArrayLike, "B n"],
    ssa_a: Float[ArrayLike, "B"],
    chi_a: Float[ArrayLike, "B L1"],
    mu0: Float[ArrayLike, ""],
    albedo: Float[ArrayLike, ""] = 0.0,
    config: SOSConfig = MS_CONFIGS["sos"],
    rayleigh_gamma: Float[ArrayLike, ""] = 0.0,
    airmass_r: Float[ArrayLike, "B n1"] | None = None,
    airmass_a: Float[ArrayLike, "B n1"] | None = None,
    polarization: str = "none",
) -> DiffuseField:
    """The SOS solve of :func:`diffuse_radiance_layered` (same arguments but the views): a
    :class:`DiffuseField` to evaluate at any number of views with :func:`diffuse_radiance_from_field`."""
    tau_r = jnp.asarray(tau_r)
    dtype = jnp.result_type(tau_r.dtype, float)
    tau_r = tau_r.astype(dtype)
    tau_a = jnp.asarray(tau_a, dtype)
    ssa_a = jnp.broadcast_to(jnp.asarray(ssa_a, dtype), tau_r.shape[:1])[:, None]
    chi_a = jnp.asarray(chi_a, dtype)
    mu0 = jnp.asarray(mu0, dtype)
    dtau, Y, a_scaled = _layer_optics(tau_r, tau_a, ssa_a, chi_a, jnp.asarray(rayleigh_gamma, dtype), config)
    zero = jnp.zeros((tau_r.shape[0], 1), dtype)
    cum_r = jnp.concatenate([zero, jnp.cumsum(tau_r, axis=1)], axis=1)
    cum_a = jnp.concatenate([zero, jnp.cumsum(a_scaled, axis=1)], axis=1)
    if airmass_r is None:
        m = 1.0 / jnp.maximum(mu0, 1e-6)
        slant = (cum_r + cum_a) * m
    else:
        slant = cum_r * airmass_r + cum_a * airmass_a
    slant = jnp.minimum(slant, 200.0)
    if polarization not in ("none", "rayleigh"):
        raise ValueError(f"polarization must be 'none' or 'rayleigh', got {polarization!r}")
    pol = None
    if polarization == "rayleigh":
        pol = rayleigh_depolarization_ratio(jnp.asarray(rayleigh_gamma, dtype)) * safe_div(tau_r, dtau, 0.0)
    Im = ground_diffuse_modes(dtau, Y, slant, jnp.clip(mu0, -1.0, 1.0), jnp.asarray(albedo, dtype), config, pol)
    return DiffuseField(modes=Im, tau_total=jnp.sum(dtau, axis=1))


def diffuse_radiance_from_field(field: DiffuseField, mu_v: Float[ArrayLike, " P"], cos_raz: Float[ArrayLike, " P"],
                                config: SOSConfig = MS_CONFIGS["sos"]) -> Float[Array, "P B"]:
    """:class:`DiffuseField` at views (``mu_v`` view zenith cosines, ``cos_raz`` cosines of view minus sun
    azimuth): (P, B) in 1/sr per unit normal irradiance, 0 below the horizon, >= 0."""
    dtype = field.modes.dtype
    mu_v = jnp.asarray(mu_v, dtype)
    out = field_at_views(field.modes, field.tau_total, mu_v, jnp.clip(jnp.asarray(cos_raz, dtype), -1.0, 1.0), config)
    return jnp.where((mu_v >= -1e-6)[:, None], out, 0.0)


@functools.partial(jax.jit, static_argnames=("config", "polarization"))
def diffuse_radiance_homogeneous(
    tau: Float[ArrayLike, ""],
    mu0: Float[ArrayLike, ""],
    mu_v: Float[ArrayLike, " P"],
    phi: Float[ArrayLike, " P"],
    albedo: Float[ArrayLike, ""] = 0.0,
    ssa: Float[ArrayLike, ""] = 1.0,
    config: SOSConfig = MS_CONFIGS["sos"],
    rayleigh_gamma: Float[ArrayLike, ""] = 0.0,
    polarization: str = "none",
) -> tuple[Float[Array, " P"], Float[Array, " P"]]:
    """Sky radiance under one homogeneous plane-parallel Rayleigh layer (Coulson et al. 1960 setting; compiled,
    ``jax.jit`` with ``config`` and ``polarization`` static).

    Args:
        tau: layer optical depth; mu0: sun zenith cosine (> 0); mu_v: view zenith cosines;
        phi: relative azimuth (rad; 0 looks toward the sun); albedo: Lambertian; ssa: single-scattering albedo.
        polarization: ``"none"`` or ``"rayleigh"`` (see :func:`diffuse_radiance_layered`).

    Returns:
        ``(single, multiple)``, each (P,) in 1/sr per unit normal irradiance (Coulson's
        ``I`` is ``pi`` times their sum). ``single`` is exact:
        ``omega p(Theta) / (4 pi) * (tau/mu) h(tau/mu, tau/mu0)``.

    Example:
        >>> ss, ms = diffuse_radiance_homogeneous(0.25, 0.6, jnp.array([1.0]), jnp.array([0.0]))
        >>> round(float(jnp.pi * (ss + ms)[0]), 3)  # scalar; Coulson/Natraj (polarized): 0.06246
        0.063
    """
    dtype = jnp.result_type(jnp.asarray(tau).dtype, float)
    n = config.n_layers
    tau = jnp.asarray(tau, dtype)
    mu0 = jnp.asarray(mu0, dtype)
    mu_v = jnp.asarray(mu_v, dtype)
    phi = jnp.asarray(phi, dtype)
    tr = jnp.full((1, n), 1.0, dtype) * (tau / n)
    chi = jnp.zeros((1, 2 * config.n_streams + 1), dtype).at[:, 0].set(1.0)
    ms = diffuse_radiance_layered(
        tr * ssa, tr * (1.0 - ssa), jnp.zeros((1,), dtype), chi, mu0, mu_v, jnp.cos(phi), albedo, config, rayleigh_gamma,
        polarization=polarization,
    )[:, 0]
    # exact single scattering at the bottom of the layer
    sv = safe_sqrt(1.0 - mu_v * mu_v)
    s0 = safe_sqrt(1.0 - mu0 * mu0)
    ct = mu_v * mu0 + sv * s0 * jnp.cos(phi)
    g = rayleigh_gamma
    p = 0.75 / (1.0 + 2.0 * g) * ((1.0 + 3.0 * g) + (1.0 - g) * ct * ct)
    a = tau / jnp.maximum(mu_v, 1e-6)
    ss = ssa * p / (4.0 * jnp.pi) * a * exp_divided_difference(a, tau / mu0)
    return ss, ms
