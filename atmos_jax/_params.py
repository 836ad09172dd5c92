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
    "junge_angstrom_exponent",
    "turbidity",
    "rayleigh_optical_depth",
    "standard_pressure_hpa",
    "pressure_factor",
    "STANDARD_PRESSURE_HPA",
    "ALTITUDE_RANGE_M",
]

#: Sea-level pressure of the standard atmosphere (hPa), the reference of the Rayleigh column.
STANDARD_PRESSURE_HPA = 1013.25
#: Supported observer altitudes above sea level (m), inclusive: the Dead Sea shore to high mountains
#: (the troposphere of :func:`standard_pressure_hpa`).
ALTITUDE_RANGE_M = (-500.0, 8000.0)


def standard_pressure_hpa(altitude_m):
    """Pressure (hPa) of the U.S. Standard Atmosphere 1976 at ``altitude_m`` (m above sea level).

    Troposphere (lapse rate 6.5 K/km from 288.15 K): ``P = 1013.25 (1 - 2.25577e-5 h)^5.25588``.
    Works on traced values (the base is floored at 1e-6 so the power is finite).

    Example:
        >>> round(float(standard_pressure_hpa(1500.0)), 1)
        845.6
    """
    base = jnp.maximum(1.0 - 2.25577e-5 * jnp.asarray(altitude_m), 1e-6)
    return STANDARD_PRESSURE_HPA * base ** 5.25588


def pressure_factor(params: "Params") -> Float[Array, ""]:
    """Rayleigh column at the observer relative to sea level: ``pressure_hpa / 1013.25`` (dimensionless).

    The Rayleigh optical depth above the observer scales with the surface pressure
    (Bodhaine et al. 1999, eq. 30: tau ~ P / (m_air g)).
    """
    return params.pressure_hpa / STANDARD_PRESSURE_HPA


def _check_site(altitude_m, pressure_hpa) -> None:
    """ValueError for a concrete altitude outside ``ALTITUDE_RANGE_M`` or a pressure outside 100 ... 1100 hPa."""
    for name, value, (lo, hi), unit in (("altitude_m", altitude_m, ALTITUDE_RANGE_M, "m"),
                                        ("pressure_hpa", pressure_hpa, (100.0, 1100.0), "hPa")):
        if value is None or isinstance(value, jax.core.Tracer):
            continue
        arr = np.asarray(value, float)
        if not np.all((arr >= lo) & (arr <= hi)):
            raise ValueError(f"{name} = {float(arr.ravel()[0]):g} is outside {lo:g} ... {hi:g} {unit}; give the "
                             "observer's altitude above sea level in m and the surface pressure in hPa")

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
        ozone_du: total ozone column in Dobson units (used when ozone is on); the observer sees all of it
            (the layer sits at 22 km, above any supported altitude).
        altitude_m: observer (and ground) altitude above sea level, m (0; ``ALTITUDE_RANGE_M``). The
            density profiles start at the observer: ``c`` (hence the AOD) describes the aerosol ABOVE the
            observer, the Rayleigh column is scaled by ``pressure_hpa``, the ozone layer sits at
            22 km above sea level and the direct beam's spherical shell has radius ``R_earth + altitude_m``.
            Geometry, not a fittable parameter (fits take it fixed, from the data's site).
        pressure_hpa: surface pressure at the observer, hPa. When not given it is the standard
            atmosphere's at ``altitude_m`` (:func:`standard_pressure_hpa`; 1013.25 at sea level), at
            construction and in :meth:`replace` when ``altitude_m`` changes alone. The Rayleigh
            optical depth is ``pressure_hpa / 1013.25`` times the sea-level one.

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
    altitude_m: Float[Array, ""] = eqx.field(converter=float_array, default=0.0)
    pressure_hpa: Float[Array, ""] = eqx.field(converter=float_array, default=None)

    def __post_init__(self):
        if self.pressure_hpa is None:  # the standard atmosphere's at the observer's altitude
            self.pressure_hpa = standard_pressure_hpa(self.altitude_m)

    def __check_init__(self):
        check_asymmetry(self.g)
        _check_site(self.altitude_m, self.pressure_hpa)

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
        """A copy with the named fields replaced (``altitude_m`` alone also resets ``pressure_hpa`` to the
        standard atmosphere's there; give both to keep a measured pressure)."""
        if "g" in changes:
            check_asymmetry(changes["g"])
        if "altitude_m" in changes and "pressure_hpa" not in changes:
            changes = dict(changes, pressure_hpa=standard_pressure_hpa(changes["altitude_m"]))
        _check_site(changes.get("altitude_m"), changes.get("pressure_hpa"))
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


def angstrom_exponent(params: Params, wavelengths_m=(440e-9, 870e-9)) -> Float[Array, ""]:
    """Angstrom exponent ``alpha = -ln(tau_1 / tau_2) / ln(lambda_1 / lambda_2)`` of the AODs (dimensionless).

    The photometer definition (AERONET's alpha440-870 by default): from
    :func:`aerosol_optical_depth` at the two wavelengths (m), so K(lambda) is included. It differs
    from the Junge law's nominal ``v - 2`` (:func:`junge_angstrom_exponent`) by a few hundredths.

    Example:
        >>> p = Params(v=3.3)
        >>> round(float(angstrom_exponent(p)), 3), round(float(junge_angstrom_exponent(p)), 3)
        (1.243, 1.3)
    """
    l1, l2 = wavelengths_m
    t1, t2 = aerosol_optical_depth(params, l1), aerosol_optical_depth(params, l2)
    return -jnp.log(t1 / t2) / np.log(l1 / l2)


def junge_angstrom_exponent(params: Params) -> Float[Array, ""]:
    """Nominal Angstrom exponent of the Junge size law, ``v - 2`` (dimensionless).

    Eq. (12)'s ``beta_M ~ lambda^(2 - v)`` without K(lambda); the exponent users compare with
    photometers is :func:`angstrom_exponent` (alpha 440/870 from the AODs).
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
    """Vertical Rayleigh optical depth above the observer (dimensionless) for a constant set.

    ``PHYSICAL`` gives Bodhaine et al. (1999): 0.0969 at 550 nm for p_n = 0.0279
    (their fit: 0.0971) at sea level. ``SEED`` gives ``beta_R H_R`` = 0.108 at 550 nm. Both
    scale with the surface pressure, :func:`pressure_factor` (``pressure_hpa / 1013.25``).

    Example:
        >>> p0, p1 = Params(), Params(altitude_m=1449.0)
        >>> round(float(rayleigh_optical_depth(p1, 550e-9) / rayleigh_optical_depth(p0, 550e-9)), 3)
        0.84
    """
    h = params.rayleigh_scale_height
    return rayleigh_sea_level_coefficient(wavelength, params.p_n, h, constants) * h * pressure_factor(params)
