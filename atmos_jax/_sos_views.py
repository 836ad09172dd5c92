"""The multiple-scattering field at view directions: one (elevation, azimuth) table per call, bilinear per view.

The SOS solution holds, per band, the Fourier modes ``I^m`` of the downward diffuse radiance at
``n_out`` view elevations. :func:`field_at_views` sums the azimuth series once, on a grid of
:data:`N_AZIMUTH` azimuths (relative to the sun, 0 ... 180 deg), and interpolates that
(elevation, azimuth) table bilinearly at each view: per view and band 4 table entries instead of
2 x ``n_modes`` modes and their Chebyshev recurrence. What is tabulated is
``I / (1 - exp(-tau / mu))`` (``tau``: the band's scaled column optical depth), smooth down to
the horizon, where ``I`` itself rises steeply over the last degrees for a thin atmosphere
(Coulson/Natraj tau 0.02, ground albedo 0.8, ``"sos"``, polarized: the views at mu = 0.02
(1.1 deg) miss by 4.6 % RMS linear in ``I``, 0.6 % this way; all views 1.4 % -> 0.19 %). The
factor is ~1 for optically thick paths.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._bilinear import bilinear_lookup
from ._fusion import computed_once
from ._numerics import arcsin_unit
from ._sos_tables import SOSConfig, sos_tables

__all__ = ["field_at_views", "horizon_factor", "N_AZIMUTH"]

#: Relative azimuths (0 ... 180 deg, 1 deg apart) at which :func:`field_at_views` sums the azimuth series.
#: Linear interpolation between them misses the series by at most ``(1 deg)^2 m^2 / 8`` of mode ``m``
#: (against the series summed per view: within 3e-4 of the multiple-scattered radiance, tests/atmos_jax/test_sos_views.py).
N_AZIMUTH = 181


def horizon_factor(tau_total: Float[Array, " B"], mu: Float[Array, " N"]) -> Float[Array, "B N"]:
    """``1 - exp(-tau / mu)`` (B, N), dimensionless: the view-path shape of a thin layer's diffuse radiance
    (> 0 for ``tau > 0``; ``tau`` clamped at 1e-12, ``mu`` at 1e-4)."""
    x = jnp.maximum(tau_total, 1e-12)[:, None] / jnp.maximum(mu, 1e-4)[None, :]
    return -jnp.expm1(-x)


def field_at_views(modes: Float[Array, "B M O"], tau_total: Float[Array, " B"], mu_v: Float[Array, " P"],
                   cos_raz: Float[Array, " P"], cfg: SOSConfig) -> Float[Array, "P B"]:
    """The diffuse radiance ``sum_m I^m(mu) cos(m phi)`` at views, (P, B), in the units of ``modes``, >= 0.

    Args:
        modes: ``I^m`` per band at the ``cfg.n_out`` output elevations (0 ... 90 deg).
        tau_total: (B,) scaled column optical depth (for :func:`horizon_factor`).
        mu_v: view zenith cosines (clipped to [0, 1]).
        cos_raz: cosines of the view's azimuth minus the sun's, in [-1, 1] (1 looks toward the sun).
        cfg: the SOS configuration ``modes`` was solved with.

    Bilinear in (elevation, azimuth) over the table of ``I / (1 - exp(-tau / mu))`` (module
    docstring), times the view's own factor, then clamped at 0: the azimuth series stops at
    ``n_modes`` and can ring slightly negative (``atmos_jax._sos``' module docstring: where and how
    large); ``jnp.maximum`` has derivative 0 where it clamps.
    """
    t = sos_tables(cfg)
    dtype = modes.dtype
    n_bands, n_modes, n_out = modes.shape
    phi = np.linspace(0.0, np.pi, N_AZIMUTH)
    cos_m_phi = jnp.asarray(np.cos(np.arange(n_modes)[:, None] * phi[None, :]), dtype)  # (M, A)

    def table_of(modes, tau_total):  # (O * A, B): the rows a view's corners are gathered from
        f_out = horizon_factor(tau_total, jnp.asarray(t["mu_out"], dtype))  # (B, O)
        return jnp.einsum("bmo,ma->oab", modes / f_out[:, None, :], cos_m_phi).reshape(n_out * N_AZIMUTH, n_bands)

    def corners(mu_v, cos_raz):  # each view's first corner in the table and its two interpolation weights
        s = arcsin_unit(mu_v) * (1.0 / t["d_elev"])  # elevation (a polynomial: XLA's arcsin is ~20x slower) in steps
        i0 = jnp.clip(jnp.floor(s), 0, n_out - 2)
        c = jnp.clip(cos_raz, -1.0, 1.0)
        a = (0.5 * np.pi - jnp.sign(c) * arcsin_unit(jnp.abs(c))) * ((N_AZIMUTH - 1) / np.pi)  # azimuth in steps
        j0 = jnp.clip(jnp.floor(a), 0, N_AZIMUTH - 2)
        return (i0 * N_AZIMUTH + j0).astype(jnp.int32), jnp.clip(s - i0, 0.0, 1.0), jnp.clip(a - j0, 0.0, 1.0)

    def view_factor(tau_total, mu_v):  # (P, B)
        return horizon_factor(tau_total, jnp.clip(mu_v, 0.0, 1.0)).T

    # the table, the corners and the views' factor each computed into a buffer of their own (``computed_once``):
    # fused into the gathers' loop, which does not vectorise, XLA recomputed the table's transpose and each
    # view's corner arithmetic for every gathered element (ad hoc, 512 x 512 views, 3 bands, float32: that
    # fusion took 8.7 of 10.4 ms)
    table = computed_once(table_of, (modes, tau_total), tau_total[0])
    k, fe, fa = computed_once(corners, (mu_v, cos_raz), jnp.sum(mu_v[:1]))
    f_view = computed_once(view_factor, (tau_total, mu_v), tau_total[0])
    val = bilinear_lookup(table, k, N_AZIMUTH, fe[:, None], fa[:, None])
    return jnp.maximum(val * f_view, 0.0)
