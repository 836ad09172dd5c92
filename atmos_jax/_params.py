"""The ``Params`` pytree and the derived, unit-independent quantities.

Derived outputs (aerosol optical depth, Angstrom exponent, turbidity, Rayleigh
optical depth) do not depend on the unit convention chosen for ``c``, so they
are what users should compare with photometer retrievals.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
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
    "G_MIN",
    "G_MAX",
    "check_asymmetry",
    "aerosol_optical_depth",
    "angstrom_exponent",
    "turbidity",
    "rayleigh_optical_depth",
]

#: Parameters a fit may free, in canonical order.
PARAMETER_NAMES = ("c", "v", "K", "p_n", "g")

#: Supported Henyey-Greenstein asymmetry, inclusive (dimensionless). The single-scattering
#: quadrature handles any |g| < 1; the bounds are the multiple-scattering solver's
#: (``atmos_jax._sos``), measured by ``python -m benchmarks.nonnegative_sweep --g-accuracy``
#: (error of the multiple-scattered part against a 16-stream, 32-mode SOS, relative to the sky,
#: max over the dome at AOD 0.2 / 0.5 / 1.5): delta-M removes only a forward peak, so a backward
#: one rings in the truncated Legendre series: ``sos`` 2.6-5.2 % at g = -0.8, 23-70 % at -0.9,
#: 200-810 % at -0.95 (before the delta-M fix -0.95 gave radiance -1e2 ... -1e9). 0.95 is the
#: fitting box's upper bound; ``sos`` is already 18-117 % off there (RMS 7-26 %; 2.6-9 % at 0.8),
#: the azimuth series truncated at ``n_modes = n_streams`` (2 n_streams modes: 19 %).
G_MIN, G_MAX = -0.8, 0.95


def check_asymmetry(g) -> None:
    """Raise ``ValueError`` when a concrete ``g`` (number or array) lies outside ``[G_MIN, G_MAX]``.

    Traced values (inside ``jit``/``vmap``/``grad``) cannot be checked and pass.

    Example:
        >>> check_asymmetry(0.76)
        >>> check_asymmetry(-0.95)
        Traceback (most recent call last):
        ...
        ValueError: g = -0.95 is outside the supported range -0.8 ... 0.95; use a Henyey-Greenstein asymmetry in that range (aerosols: about 0.6 ... 0.8)
    """
    if isinstance(g, jax.core.Tracer):
        return
    arr = np.asarray(g)
    dtype = arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64
    arr = arr.astype(dtype)
    ok = (arr >= np.asarray(G_MIN, dtype)) & (arr <= np.asarray(G_MAX, dtype))  # the bounds as stored in dtype
    if not np.all(ok):
        bad = arr[~ok].ravel()[0] if arr.ndim else arr
        raise ValueError(f"g = {float(bad):g} is outside the supported range {G_MIN:g} ... {G_MAX:g}; use a "
                         f"Henyey-Greenstein asymmetry in that range (aerosols: about 0.6 ... 0.8)")


class Params(eqx.Module):
    """Atmosphere parameters (a pytree of scalars; differentiate with respect to any).

    Attributes:
        c: aerosol concentration factor of eq. (12), seed / Preetham convention
            (6e-17 ... 25e-17 for turbidity 1.9 ... 4.8; see ``mie_coefficient``).
        v: Junge exponent (Angstrom exponent ``v - 2``), 2 ... 5.
        K: Mie factor K at 550 nm; K(lambda) follows Preetham's v = 4 curve.
        p_n: Rayleigh depolarization factor (0.0279 physical, 0.035 seed).
        g: Henyey-Greenstein asymmetry of the aerosol phase function, ``G_MIN ... G_MAX``
            (-0.8 ... 0.95, inclusive; see ``G_MIN``). A concrete value outside raises
            ``ValueError`` at construction and in :meth:`replace`. Traced values (inside
            ``jit``/``vmap``/``grad``) cannot be checked: there the multiple-scattering term
            uses ``g`` clipped to the range (zero derivative outside it), single scattering
            uses ``g`` as given (Henyey-Greenstein is valid for any ``|g| < 1``).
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

    def __check_init__(self):
        check_asymmetry(self.g)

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
        if "g" in changes:
            check_asymmetry(changes["g"])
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
