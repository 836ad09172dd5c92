"""The ``Params`` pytree and the derived, unit-independent quantities.

Derived outputs (aerosol optical depth, Angstrom exponent, turbidity, Rayleigh
optical depth) do not depend on the unit convention chosen for ``c``, so they
are what users should compare with photometer retrievals.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._coefficients import (
    concentration_from_turbidity,
    mie_coefficient,
    rayleigh_sea_level_coefficient,
    turbidity_from_concentration,
)
from ._constants import (
    AEROSOL_SCALE_HEIGHT_M,
    PHYSICAL,
    RAYLEIGH_SCALE_HEIGHT_M,
    RayleighConstants,
)
from ._numerics import float_array

__all__ = [
    "Params",
    "PARAMETER_NAMES",
    "aerosol_optical_depth",
    "angstrom_exponent",
    "turbidity",
    "rayleigh_optical_depth",
]

#: Parameters a fit may free, in canonical order.
PARAMETER_NAMES = ("c", "v", "K", "p_n", "g")


class Params(eqx.Module):
    """Atmosphere parameters (a pytree of scalars; differentiate with respect to any).

    Attributes:
        c: aerosol concentration factor of eq. (12), seed / Preetham convention
            (6e-17 ... 25e-17 for turbidity 1.9 ... 4.8; see ``mie_coefficient``).
        v: Junge exponent (Angstrom exponent ``v - 2``), 2 ... 5.
        K: Mie factor K at 550 nm; K(lambda) follows Preetham's v = 4 curve.
        p_n: Rayleigh depolarization factor (0.0279 physical, 0.035 seed).
        g: Henyey-Greenstein asymmetry of the aerosol phase function, (-1, 1).
        rayleigh_scale_height: m (8000).
        aerosol_scale_height: m (1200).
        aerosol_ssa: aerosol single-scattering albedo (1 = no absorption).
        ground_albedo: Lambertian ground albedo (used by multiple scattering).
        ozone_du: total ozone column in Dobson units (used when ozone is on).

    Example:
        >>> p = Params.from_turbidity(3.0)
        >>> round(float(turbidity(p)), 6)
        3.0
    """

    c: Float[Array, ""] = eqx.field(converter=float_array, default=(0.6544 * 3.0 - 0.6510) * 1e-16)
    v: Float[Array, ""] = eqx.field(converter=float_array, default=4.0)
    K: Float[Array, ""] = eqx.field(converter=float_array, default=0.6777)
    p_n: Float[Array, ""] = eqx.field(converter=float_array, default=PHYSICAL.p_n)
    g: Float[Array, ""] = eqx.field(converter=float_array, default=0.76)
    rayleigh_scale_height: Float[Array, ""] = eqx.field(converter=float_array, default=RAYLEIGH_SCALE_HEIGHT_M)
    aerosol_scale_height: Float[Array, ""] = eqx.field(converter=float_array, default=AEROSOL_SCALE_HEIGHT_M)
    aerosol_ssa: Float[Array, ""] = eqx.field(converter=float_array, default=1.0)
    ground_albedo: Float[Array, ""] = eqx.field(converter=float_array, default=0.0)
    ozone_du: Float[Array, ""] = eqx.field(converter=float_array, default=300.0)

    @classmethod
    def from_turbidity(cls, turbidity: float, **kwargs) -> "Params":
        """Parameters with the aerosol amount of Preetham's turbidity (other fields as given).

        For v = 4 this is ``c = (0.6544 T - 0.6510) 1e-16``; for another ``v`` the
        concentration giving the same AOD(550) (see :func:`turbidity`).
        """
        p = cls(c=0.0, **kwargs)
        ratio = mie_coefficient(550e-9, 1.0, 4.0, p.K) / mie_coefficient(550e-9, 1.0, p.v, p.K)
        return p.replace(c=concentration_from_turbidity(turbidity) * ratio)

    @classmethod
    def seed(cls, turbidity: float = 3.0, **kwargs) -> "Params":
        """The seed's defaults: p_n = 0.035 (use with ``Model(rayleigh="seed")``)."""
        kwargs.setdefault("p_n", 0.035)
        return cls.from_turbidity(turbidity, **kwargs)

    def replace(self, **changes) -> "Params":
        """A copy with the named fields replaced."""
        new = self
        for name, value in changes.items():
            new = eqx.tree_at(lambda p, n=name: getattr(p, n), new, float_array(value))
        return new

    def astype(self, dtype) -> "Params":
        """The same parameters in another float dtype (float32 rendering, float64 fitting)."""
        import jax

        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


def aerosol_optical_depth(params: Params, wavelength: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """Vertical aerosol optical depth (dimensionless): ``beta_M(lambda) * H_M / ssa``.

    The extinction column of eq. (12)'s sea-level coefficient with an
    exponential (or equal-column constant) profile of scale height ``H_M``.
    ``wavelength`` in m.

    Example:
        >>> round(float(aerosol_optical_depth(Params.from_turbidity(2.0), 550e-9)), 3)
        0.095
    """
    beta = mie_coefficient(wavelength, params.c, params.v, params.K)
    return beta * params.aerosol_scale_height / params.aerosol_ssa


def angstrom_exponent(params: Params) -> Float[Array, ""]:
    """Nominal Angstrom exponent ``alpha = v - 2`` of the Junge distribution (dimensionless).

    (K(lambda) adds a small wavelength dependence; the 440/870 nm ratio of
    :func:`aerosol_optical_depth` gives the photometer-style value.)
    """
    return params.v - 2.0


def turbidity(params: Params) -> Float[Array, ""]:
    """Preetham turbidity with the same aerosol optical depth at 550 nm (dimensionless).

    Preetham's relation ``T = (c 1e16 + 0.6510) / 0.6544`` holds for v = 4; for
    other Junge exponents ``c`` means a different amount of aerosol (eq. 12
    scales as ``(2 pi / lambda)^(v-2) 0.01^(v-3)``), so ``c`` is first mapped to
    the v = 4 concentration with the same AOD(550). At v = 4 this is exactly
    Preetham's relation.

    Example:
        >>> round(float(turbidity(Params.from_turbidity(3.0))), 6)
        3.0
    """
    v4 = params.replace(v=4.0)
    ratio = mie_coefficient(550e-9, 1.0, params.v, params.K) / mie_coefficient(550e-9, 1.0, v4.v, params.K)
    return turbidity_from_concentration(params.c * ratio)


def rayleigh_optical_depth(
    params: Params, wavelength: Float[ArrayLike, "..."], constants: RayleighConstants = PHYSICAL
) -> Float[Array, "..."]:
    """Vertical Rayleigh optical depth (dimensionless) for a constant set.

    ``PHYSICAL`` gives Bodhaine et al. (1999): 0.0969 at 550 nm for p_n = 0.0279
    (their fit: 0.0971). ``SEED`` gives ``beta_R H_R`` = 0.108 at 550 nm.
    """
    h = params.rayleigh_scale_height
    return rayleigh_sea_level_coefficient(wavelength, params.p_n, h, constants) * h
