"""Mie optics of the Junge aerosol at runtime: the shipped table, interpolated differentiably in ``v``.

The table (``data/mie_junge_table.npz``, written by :func:`atmos_jax.build_mie_table` with
miepython; the method and its equations are in ``atmos_jax._mie_build``) holds, for the Junge
law ``dN/dr ~ r^-(v+1)`` on ``r = 0.03 ... 10 um`` and a refractive index ``m = 1.45 - 0.005i``
(both stored in the table's metadata), at 17 Chebyshev-Lobatto points of ``v`` in ``[2, 5]``
(the fitting box of v) and 14 wavelengths from 300 to 1100 nm: the phase function (1/sr,
normalised to 1 over the sphere) on 221 scattering angles (0.02 deg steps growing
geometrically to 5 deg for the forward peak, then 1 deg), its Legendre moments
``chi_0 .. chi_64``, the asymmetry ``g``, the single-scattering albedo and the extinction's
spectral shape ``C_ext(lambda) / C_ext(550 nm)``.

Interpolation (all of it smooth, so values and ``d/dv`` are finite everywhere in the box):

* in ``v``: the Chebyshev polynomial through the 17 nodes (of ``ln P``, of the moments, of
  ``ln ssa`` and ``ln C_ext`` ratio), evaluated by the three-term recurrence ``T_{k+1} = 2 t T_k -
  T_{k-1}``, ``t = (2 v - 7) / 3``. ``v`` outside ``[2, 5]`` is held at the bound (zero derivative
  beyond it, the full one at it);
* in wavelength: linear in ``ln(lambda)`` (weights computed in numpy: the wavelengths are static),
  constant outside 300-1100 nm;
* in scattering angle: ``ln P`` linear in ``1 - cos(theta)``; the resulting piecewise-exponential
  function is renormalised exactly (segment integrals ``dx e^{y_0} expm1(d) / d``) so that
  ``2 pi int P dmu = 1`` holds for the function actually evaluated.

Runtime needs numpy and JAX only; ``Model(aerosol_phase="mie")`` uses it (``atmos_jax._band_optics``
for single scattering, ``atmos_jax._multiple`` for the SOS moments).
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

__all__ = [
    "MIE_TABLE_PATH",
    "MieTable",
    "load_mie_table",
    "mie_phase",
    "mie_legendre_moments",
    "mie_optics",
    "representative_wavelength_nm",
]

#: The shipped table (next to this file, as ``atmos_jax._spectral``'s data).
MIE_TABLE_PATH = pathlib.Path(__file__).resolve().parent / "data" / "mie_junge_table.npz"


@dataclasses.dataclass(frozen=True, eq=False)
class MieTable:
    """A Junge-aerosol Mie table as read from its ``.npz`` (numpy arrays; see the module docstring).

    Attributes:
        v_nodes: (V,) Chebyshev-Lobatto points of v (ascending; the first and last are the box).
        wavelength_nm: (W,) table wavelengths (nm, ascending).
        theta_deg: (T,) scattering angles (deg, ascending from 0 to 180).
        log_phase: (V, W, T) ln of the phase function (1/sr, normalised to 1 over the sphere).
        moments: (V, W, L + 1) Legendre moments ``chi_0 = 1 .. chi_L``.
        g, ssa, ext_relative_550: (V, W) asymmetry, single-scattering albedo and
            ``C_ext(lambda) / C_ext(550 nm)`` (dimensionless).
        refractive_index: ``(n, k)`` of ``m = n - i k``; radius_range_um: ``(r_min, r_max)`` in um.
    """

    v_nodes: np.ndarray
    wavelength_nm: np.ndarray
    theta_deg: np.ndarray
    log_phase: np.ndarray
    moments: np.ndarray
    g: np.ndarray
    ssa: np.ndarray
    ext_relative_550: np.ndarray
    refractive_index: tuple[float, float]
    radius_range_um: tuple[float, float]

    @property
    def v_range(self) -> tuple[float, float]:
        """The v box of the table (its first and last node)."""
        return float(self.v_nodes[0]), float(self.v_nodes[-1])

    @property
    def max_moment(self) -> int:
        """The highest Legendre moment stored (``L``)."""
        return self.moments.shape[-1] - 1


@functools.lru_cache(maxsize=4)
def load_mie_table(path: str | None = None) -> MieTable:
    """Read a Mie table (default: the shipped ``MIE_TABLE_PATH``); cached per path.

    Example:
        >>> t = load_mie_table()
        >>> t.v_range, t.radius_range_um
        ((2.0, 5.0), (0.03, 10.0))
    """
    with np.load(MIE_TABLE_PATH if path is None else path) as f:
        return MieTable(
            v_nodes=np.asarray(f["v_nodes"], float),
            wavelength_nm=np.asarray(f["wavelength_nm"], float),
            theta_deg=np.asarray(f["theta_deg"], float),
            log_phase=np.asarray(f["log_phase"], float),
            moments=np.asarray(f["moments"], float),
            g=np.asarray(f["g"], float),
            ssa=np.asarray(f["ssa"], float),
            ext_relative_550=np.asarray(f["ext_relative_550"], float),
            refractive_index=tuple(float(x) for x in f["refractive_index"]),
            radius_range_um=tuple(float(x) for x in f["radius_range_um"]),
        )


def representative_wavelength_nm(wavelengths_nm) -> float:
    """One wavelength (nm) for a set of bands: their geometric mean, ``exp(mean ln lambda)``.

    Example:
        >>> round(representative_wavelength_nm((400.0, 900.0)), 6)
        600.0
    """
    return float(np.exp(np.mean(np.log(np.asarray(wavelengths_nm, float)))))


def _wavelength_weights(table: MieTable, wavelengths_nm: tuple[float, ...]) -> np.ndarray:
    """(B, W) weights: linear in ln(lambda) between table wavelengths, constant outside them."""
    ln_t = np.log(table.wavelength_nm)
    ln_b = np.clip(np.log(np.asarray(wavelengths_nm, float)), ln_t[0], ln_t[-1])
    out = np.zeros((ln_b.size, ln_t.size))
    j = np.clip(np.searchsorted(ln_t, ln_b, side="right") - 1, 0, ln_t.size - 2)
    t = (ln_b - ln_t[j]) / (ln_t[j + 1] - ln_t[j])
    out[np.arange(ln_b.size), j] = 1.0 - t
    out[np.arange(ln_b.size), j + 1] = t
    return out


@functools.lru_cache(maxsize=64)
def _chebyshev_coefficients(table: MieTable, name: str, wavelengths_nm: tuple[float, ...]) -> np.ndarray:
    """(V, B, ...) Chebyshev coefficients in v of a table field (``ln`` where it is positive) at the bands."""
    field = getattr(table, name)
    if name in ("ssa", "ext_relative_550"):
        field = np.log(field)
    at_bands = np.einsum("bw,vw...->vb...", _wavelength_weights(table, wavelengths_nm), field)
    lo, hi = table.v_range
    t = (2.0 * table.v_nodes - (lo + hi)) / (hi - lo)
    flat = at_bands.reshape(at_bands.shape[0], -1)
    coef = np.polynomial.chebyshev.chebfit(t, flat, table.v_nodes.size - 1)
    return coef.reshape(at_bands.shape)


def _chebyshev_basis(v, table: MieTable, dtype) -> Float[Array, " V"]:
    """``T_0(t) .. T_{V-1}(t)`` at ``t = (2 v - lo - hi) / (hi - lo)``, v held at the box's bounds."""
    lo, hi = table.v_range
    v = jnp.asarray(v, dtype)
    v = jnp.where(v > hi, hi, jnp.where(v < lo, lo, v))  # full derivative at the bounds (clip halves it)
    t = (2.0 * v - (lo + hi)) / (hi - lo)
    basis = [jnp.ones_like(t), t]
    for _ in range(table.v_nodes.size - 2):
        basis.append(2.0 * t * basis[-1] - basis[-2])
    return jnp.stack(basis[: table.v_nodes.size])


def _interpolate(v, table: MieTable, name: str, wavelengths_nm: tuple[float, ...], dtype):
    coef = jnp.asarray(_chebyshev_coefficients(table, name, wavelengths_nm), dtype)
    return jnp.tensordot(_chebyshev_basis(v, table, dtype), coef, axes=1)  # (B, ...)


def _bands(wavelength_nm) -> tuple[tuple[float, ...], bool]:
    scalar = np.ndim(wavelength_nm) == 0
    return tuple(float(w) for w in np.atleast_1d(np.asarray(wavelength_nm, float))), scalar


def _dtype(*xs):
    return jnp.result_type(*[jnp.asarray(x).dtype for x in xs], float)


def _expm1_over_x(d):
    """``expm1(d) / d`` with its limit 1 at ``d = 0`` (double where: finite gradients)."""
    small = jnp.abs(d) < 1e-4
    d_safe = jnp.where(small, 1.0, d)
    return jnp.where(small, 1.0 + 0.5 * d + d * d / 6.0, jnp.expm1(d_safe) / d_safe)


def mie_phase(
    cos_theta: Float[ArrayLike, "..."],
    v: Float[ArrayLike, ""],
    wavelength_nm,
    table: MieTable | None = None,
) -> Float[Array, "..."]:
    """Phase function of the Junge aerosol (1/sr, normalised to 1 over the sphere) from the Mie table.

    Args:
        cos_theta: cosines of the scattering angle (1 = forward).
        v: Junge exponent (traced; differentiable; held at the table's box ``[2, 5]``).
        wavelength_nm: one wavelength (nm, static) or a sequence of B of them.
        table: a :class:`MieTable` (default: the shipped one).

    Returns:
        ``cos_theta``'s shape for one wavelength, with a trailing (B,) axis for a sequence.

    Example:
        >>> import numpy as np
        >>> x, w = np.polynomial.legendre.leggauss(2000)
        >>> p = mie_phase(jnp.asarray(x), 3.5, 550.0)
        >>> round(float(2 * np.pi * jnp.sum(p * w)), 3)  # the integral over the sphere
        1.0
    """
    table = load_mie_table() if table is None else table
    bands, scalar = _bands(wavelength_nm)
    dtype = _dtype(cos_theta, v)
    y = _interpolate(v, table, "log_phase", bands, dtype)  # (B, T)
    x_nodes = 1.0 - np.cos(np.radians(table.theta_deg))  # ascending 0 .. 2
    dx = jnp.asarray(np.diff(x_nodes), dtype)
    integral = jnp.sum(dx * jnp.exp(y[:, :-1]) * _expm1_over_x(y[:, 1:] - y[:, :-1]), axis=-1)  # int P dmu
    y = y - jnp.log(2.0 * jnp.pi * integral)[:, None]
    x = 1.0 - jnp.clip(jnp.asarray(cos_theta, dtype), -1.0, 1.0)
    idx = jnp.clip(jnp.searchsorted(jnp.asarray(x_nodes, dtype), x, side="right") - 1, 0, x_nodes.size - 2)
    frac = jnp.clip((x - jnp.asarray(x_nodes[:-1], dtype)[idx]) / dx[idx], 0.0, 1.0)
    out = jnp.exp(y[:, idx] * (1.0 - frac) + y[:, idx + 1] * frac)  # (B, ...)
    return out[0] if scalar else jnp.moveaxis(out, 0, -1)


def mie_legendre_moments(
    v: Float[ArrayLike, ""], wavelength_nm, n_terms: int, table: MieTable | None = None
) -> Float[Array, "... L1"]:
    """Legendre moments ``chi_0 = 1, chi_1 = g, .. chi_L`` (``L = n_terms``) of :func:`mie_phase`'s aerosol.

    ``chi_l = 2 pi int P(mu) P_l(mu) dmu`` (dimensionless), the expansion the SOS uses
    (``P = sum (2 l + 1) chi_l P_l / (4 pi)``). ``(n_terms + 1,)`` for one wavelength (nm),
    ``(B, n_terms + 1)`` for a sequence. ``n_terms`` up to the table's ``max_moment`` (64).

    Example:
        >>> chi = mie_legendre_moments(3.5, 550.0, 2)
        >>> float(chi[0]), round(float(chi[1]), 2)
        (1.0, 0.62)
    """
    table = load_mie_table() if table is None else table
    if n_terms > table.max_moment:
        raise ValueError(f"the Mie table holds Legendre moments up to {table.max_moment}, {n_terms} were asked for: "
                         f"use fewer SOS streams (L = 2 n_streams) or rebuild the table with more moments")
    bands, scalar = _bands(wavelength_nm)
    dtype = _dtype(v)
    chi = _interpolate(v, table, "moments", bands, dtype)[:, : n_terms + 1]
    chi = chi.at[:, 0].set(1.0)
    return chi[0] if scalar else chi


def mie_optics(v: Float[ArrayLike, ""], wavelength_nm, table: MieTable | None = None) -> dict:
    """The table's ``g``, ``ssa`` and ``ext_relative_550`` (``C_ext(lambda) / C_ext(550 nm)``) at v and wavelength (nm).

    Dimensionless arrays, scalar for one wavelength, (B,) for a sequence. Note that
    ``Model(aerosol_phase="mie")`` takes only the phase function from the table: extinction and
    ssa stay eq. (12) and ``Params.aerosol_ssa`` (see ``Model``); these are for comparison.

    Example:
        >>> o = mie_optics(3.5, (440.0, 870.0))
        >>> round(float(-jnp.log(o["ext_relative_550"][0] / o["ext_relative_550"][1]) / np.log(440 / 870)), 2)
        1.47
    """
    table = load_mie_table() if table is None else table
    bands, scalar = _bands(wavelength_nm)
    dtype = _dtype(v)
    out = {
        "g": _interpolate(v, table, "moments", bands, dtype)[:, 1],
        "ssa": jnp.exp(_interpolate(v, table, "ssa", bands, dtype)),
        "ext_relative_550": jnp.exp(_interpolate(v, table, "ext_relative_550", bands, dtype)),
    }
    return {k: (a[0] if scalar else a) for k, a in out.items()}
