"""Spectral sampling, the solar spectrum and ozone absorption.

Everything here is trace-time NumPy: wavelengths are static Python tuples (nm)
and the results are constant arrays that a jitted model bakes in. colour-science
(``import colour``) is imported lazily, on first use, and every table is cached,
so ``import atmos_jax`` stays fast.

Colours (the CIE functions, camera responses and colour weights): ``atmos_jax._colorimetry``.
"""

from __future__ import annotations

import functools
import math
import pathlib
from collections.abc import Sequence

import numpy as np
from jaxtyping import Float

from ._constants import DOBSON_UNIT

__all__ = [
    "as_wavelength_tuple",
    "band_edges",
    "band_wavelengths",
    "solar_spectrum",
    "solar_irradiance_at",
    "earth_sun_distance_factor",
    "ozone_cross_section",
    "ozone_optical_depth",
]

_OZONE_MIN_NM, _OZONE_MAX_NM = 300.0, 840.0
# Next to this file rather than importlib.resources: under pytest a tests/atmos_jax
# folder can shadow the package name as a namespace package.
_DATA_DIR = pathlib.Path(__file__).resolve().parent / "data"


# --------------------------------------------------------------------------- bands


def band_edges(n_bands: int, lo_nm: float = 380.0, hi_nm: float = 780.0) -> tuple[float, ...]:
    """Edges (nm) of ``n_bands`` equal-width bands that tile ``[lo_nm, hi_nm]``.

    Returns ``n_bands + 1`` Python floats, ``lo_nm`` first and ``hi_nm`` last.

    >>> band_edges(4, 400.0, 800.0)
    (400.0, 500.0, 600.0, 700.0, 800.0)
    """
    n = int(n_bands)
    if n < 1:
        raise ValueError(f"n_bands must be >= 1, got {n_bands!r}")
    if not (0.0 < lo_nm < hi_nm):
        raise ValueError(f"need 0 < lo_nm < hi_nm, got {lo_nm!r}, {hi_nm!r}")
    width = (hi_nm - lo_nm) / n
    return tuple(float(lo_nm + i * width) for i in range(n)) + (float(hi_nm),)


def band_wavelengths(n_bands: int, lo_nm: float = 380.0, hi_nm: float = 780.0) -> tuple[float, ...]:
    """Centres (nm) of the ``n_bands`` equal-width bands of :func:`band_edges`.

    A static tuple, fit to be a jit-static model field.

    >>> band_wavelengths(4, 400.0, 800.0)
    (450.0, 550.0, 650.0, 750.0)
    """
    e = band_edges(n_bands, lo_nm, hi_nm)
    return tuple(0.5 * (a + b) for a, b in zip(e[:-1], e[1:]))


def as_wavelength_tuple(wavelengths_nm) -> tuple[float, ...]:
    """Wavelengths (nm, any array-like) as a static tuple of Python floats; ValueError unless finite and > 0.

    >>> as_wavelength_tuple([440, 550.0])
    (440.0, 550.0)
    """
    wl = tuple(float(w) for w in np.asarray(wavelengths_nm, dtype=float).ravel())
    if not wl:
        raise ValueError("need at least one wavelength")
    if not all(math.isfinite(w) and w > 0 for w in wl):
        raise ValueError(f"wavelengths must be finite and positive (nm), got {wl}")
    return wl


# ------------------------------------------------------------------- data tables


def _read_table(name: str) -> np.ndarray:
    """Read a packaged CSV (``#`` comments, one header line) as a float array."""
    text = (_DATA_DIR / name).read_text()
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    return np.array([[float(v) for v in ln.split(",")] for ln in rows[1:]], dtype=float)


@functools.lru_cache(maxsize=None)
def _astm_table() -> tuple[np.ndarray, np.ndarray]:
    """ASTM G173-03 AM0 1 nm cell averages: (cell centres nm, W m-2 nm-1)."""
    t = _read_table("astm_g173_am0_1nm.csv")
    return t[:, 0], t[:, 1]


@functools.lru_cache(maxsize=None)
def _astm_cumulative() -> tuple[np.ndarray, np.ndarray]:
    """Exact cumulative integral of the piecewise-constant 1 nm table, W m-2."""
    wl, e = _astm_table()
    lo, hi = wl[0], wl[-1]
    edges = np.concatenate([[lo], wl[:-1] + 0.5, [hi]])
    cum = np.concatenate([[0.0], np.cumsum(e * np.diff(edges))])
    return edges, cum


# ---------------------------------------------------------------- solar spectrum


def solar_spectrum(
    wavelengths_nm: Sequence[float], kind: str = "astm-g173", bandwidth_nm: float | None = None
) -> Float[np.ndarray, " n"]:
    """Extraterrestrial solar spectral irradiance at 1 AU, W m-2 nm-1.

    Args:
        wavelengths_nm: sample wavelengths, nm (280-4000 nm for ``"astm-g173"``).
        kind: ``"astm-g173"`` (ASTM G173-03 AM0, from the packaged 1 nm table
            ``data/astm_g173_am0_1nm.csv``) or ``"flat"`` (all ones, in the same
            unit: a white reference, not a physical spectrum).
        bandwidth_nm: ``None`` gives the 1 nm table linearly interpolated at each
            wavelength (so a 1 nm smoothing window). A number gives the average
            over a rectangular band ``[lambda - bw/2, lambda + bw/2]`` (exact on
            the 1 nm cells; bands are clipped to 280-4000 nm).

    Returns:
        ``(n,)`` float64 array, W m-2 nm-1.

    >>> round(float(solar_spectrum((550.0,))[0]), 2)          # W m-2 nm-1
    1.86
    >>> solar_spectrum((440.0, 870.0), bandwidth_nm=10.0).shape
    (2,)
    """
    wl = np.asarray(as_wavelength_tuple(wavelengths_nm))
    if kind == "flat":
        return np.ones_like(wl)
    if kind != "astm-g173":
        raise ValueError(f"kind must be 'astm-g173' or 'flat', got {kind!r}")
    twl, te = _astm_table()
    if wl.min() < twl[0] or wl.max() > twl[-1]:
        raise ValueError(f"ASTM G173 covers {twl[0]:.0f}-{twl[-1]:.0f} nm; got {wl.min()}-{wl.max()} nm")
    if bandwidth_nm is None:
        return np.interp(wl, twl, te)
    bw = float(bandwidth_nm)
    if not bw > 0:
        raise ValueError(f"bandwidth_nm must be > 0, got {bandwidth_nm!r}")
    edges, cum = _astm_cumulative()
    a = np.clip(wl - 0.5 * bw, edges[0], edges[-1])
    b = np.clip(wl + 0.5 * bw, edges[0], edges[-1])
    return (np.interp(b, edges, cum) - np.interp(a, edges, cum)) / (b - a)


def solar_irradiance_at(wavelengths_nm: Sequence[float], bandwidth_nm: float | None = 10.0) -> Float[np.ndarray, " n"]:
    """ASTM G173-03 extraterrestrial irradiance (W m-2 nm-1, 1 AU) averaged over a band.

    The divisor that turns an absolute radiance (W m-2 sr-1 nm-1) into radiance
    per unit extraterrestrial irradiance (1/sr). ``bandwidth_nm`` is the width of
    a rectangular filter centred on each wavelength (AERONET filters are about
    10 nm FWHM; a spectroradiometer's resolution for Kider/ASD scans, a few nm);
    ``None`` interpolates the 1 nm table. Multiply by
    :func:`earth_sun_distance_factor` for the irradiance on a given day.

    >>> e = solar_irradiance_at((440.0, 675.0, 870.0, 1020.0), 10.0)   # W m-2 nm-1
    >>> e.shape
    (4,)

    then ``radiance_per_toa = radiance_abs / (e * earth_sun_distance_factor(day))``.
    """
    return solar_spectrum(wavelengths_nm, "astm-g173", bandwidth_nm)


def earth_sun_distance_factor(day_of_year: float | np.ndarray) -> float | np.ndarray:
    """Eccentricity correction (r0 / r)^2 of the extraterrestrial irradiance (dimensionless).

    Spencer, J. W. (1971), "Fourier series representation of the position of the
    sun", Search 2(5), 172 (as given by Iqbal 1983, eq. 1.2.1), with the day
    angle ``Gamma = 2 pi (day_of_year - 1) / 365``; accurate to about 1e-4.
    ``day_of_year`` is 1 on January 1 (fractions allowed). About 1.035 in early
    January (perihelion) and 0.967 in early July (aphelion).

    >>> round(earth_sun_distance_factor(3), 4), round(earth_sun_distance_factor(185), 4)
    (1.0351, 0.9666)
    """
    g = 2.0 * np.pi * (np.asarray(day_of_year, dtype=float) - 1.0) / 365.0
    f = (
        1.000110
        + 0.034221 * np.cos(g)
        + 0.001280 * np.sin(g)
        + 0.000719 * np.cos(2.0 * g)
        + 0.000077 * np.sin(2.0 * g)
    )
    return float(f) if f.ndim == 0 else f


# ------------------------------------------------------------------------- ozone


@functools.lru_cache(maxsize=None)
def _ozone_table() -> tuple[np.ndarray, np.ndarray]:
    t = _read_table("ozone_cross_section.csv")
    return t[:, 0], np.log(t[:, 1])


def ozone_cross_section(wavelengths_nm: Sequence[float]) -> Float[np.ndarray, " n"]:
    """Ozone absorption cross-section, cm^2 per molecule, 300-1000 nm.

    From a transcribed coarse table (``data/ozone_cross_section.csv``, which
    cites its sources: Iqbal 1983 / Leckner 1978 for the Huggins band 300-350 nm;
    10 nm bin averages of the Bremen 233 K data, Gorshelev et al. 2014 and
    Serdyuchenko et al. 2014, for 360-840 nm), interpolated linearly in
    log(sigma). Beyond 840 nm the weak Wulf band (below ~1e-22 cm^2, optical
    depth < 1e-3 for 300 DU) is neglected: 0 is returned. Below 300 nm (Hartley
    band) it raises. Peak about 5.0e-21 cm^2 near 605 nm (Chappuis band).

    >>> round(float(ozone_cross_section((600.0,))[0]) * 1e21, 2)    # 1e-21 cm^2
    4.86
    """
    wl = np.asarray(as_wavelength_tuple(wavelengths_nm))
    if wl.min() < _OZONE_MIN_NM:
        raise ValueError(f"ozone cross-sections are tabulated from {_OZONE_MIN_NM:.0f} nm; got {wl.min()} nm")
    twl, tlog = _ozone_table()
    sigma = np.exp(np.interp(wl, twl, tlog))
    return np.where(wl > _OZONE_MAX_NM, 0.0, sigma)


def ozone_optical_depth(wavelengths_nm: Sequence[float], column_du=300.0):
    """Vertical ozone absorption optical depth (dimensionless) of a column of ``column_du`` DU.

    ``tau = sigma * column``, with 1 DU = 2.6867e20 molecules m^-2 and sigma
    from :func:`ozone_cross_section` (converted to m^2). ``column_du`` may be a
    Python number (NumPy result) or a JAX array / tracer (JAX result, so the
    ozone column can be fitted); a scalar column gives an ``(n,)`` result
    (array columns broadcast against the ``(n,)`` wavelengths).

    >>> round(float(ozone_optical_depth((600.0,), 300.0)[0]), 3)
    0.039
    """
    per_du = ozone_cross_section(wavelengths_nm) * 1e-4 * DOBSON_UNIT  # m^2 * (molecules m^-2 per DU)
    if isinstance(column_du, (int, float, np.ndarray, np.floating)):
        return per_du * np.asarray(column_du, dtype=float)
    import jax.numpy as jnp

    column = jnp.asarray(column_du)
    return jnp.asarray(per_du, dtype=jnp.result_type(column, float)) * column
