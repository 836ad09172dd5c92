"""Build the Mie table of a Junge aerosol with miepython (the ``mie`` extra; runtime needs numpy only).

The aerosol is an ensemble of homogeneous spheres of complex refractive index
``m = n - i k`` (miepython's sign convention: absorbing for ``k > 0``) whose number
density per radius follows the Junge law ``dN/dr ~ r^-(v+1)`` between ``r_min_um``
and ``r_max_um`` (micrometres). For radius ``r`` and wavelength ``lambda`` the size
parameter is ``x = 2 pi r / lambda``; miepython gives the efficiencies ``Q_ext``,
``Q_sca`` and the unpolarized intensity ``i(mu)`` (``norm="qsca"``: its integral over
4 pi sr is ``Q_sca``). With the number weights ``w_r ~ r^-v d(ln r)`` (trapezoid in
``ln r``) the ensemble quantities are (van de Hulst 1957; Hansen & Travis 1974, eqs. 2.47-2.50)

* ``C_ext = sum w_r pi r^2 Q_ext / sum w_r`` and ``C_sca`` alike (um^2 per particle),
  ``ssa = C_sca / C_ext``;
* the phase function ``P(mu) = sum w_r pi r^2 i_r(mu) / (sum w_r pi r^2 Q_sca)`` in 1/sr,
  normalised to 1 over the sphere (the convention of ``atmos_jax._phase``);
* its Legendre moments ``chi_l = 2 pi int P(mu) P_l(mu) dmu`` (``chi_0 = 1``, ``chi_1 = g``),
  by Gauss-Legendre quadrature with more nodes than the polynomial degree of the largest
  sphere's ``|S_1|^2 + |S_2|^2`` (so the quadrature is exact up to rounding).

:func:`build_mie_table` writes the table that ``atmos_jax._mie`` reads
(``atmos_jax/data/mie_junge_table.npz``; rebuild with
``python atmos_jax/data/make_mie_table.py``).
"""

from __future__ import annotations

import os

import numpy as np

__all__ = [
    "junge_mie_optics",
    "build_mie_table",
    "chebyshev_lobatto_nodes",
    "DEFAULT_REFRACTIVE_INDEX",
    "DEFAULT_RADIUS_RANGE_UM",
    "DEFAULT_THETA_DEG",
    "DEFAULT_TABLE_WAVELENGTHS_NM",
    "DEFAULT_V_RANGE",
]

#: Default complex refractive index ``n - i k``: a weakly absorbing continental / water-soluble
#: aerosol (d'Almeida et al. 1991 give n 1.43-1.53, k 0.005-0.01 at 550 nm for water-soluble
#: particles; 1.45 as in the DISORT reference skies of this project, which use k = 0.001).
DEFAULT_REFRACTIVE_INDEX = 1.45 - 0.005j
#: Radius limits of the Junge law (micrometres).
DEFAULT_RADIUS_RANGE_UM = (0.03, 10.0)
#: Junge exponents covered (the fitting box of ``v``).
DEFAULT_V_RANGE = (2.0, 5.0)
#: Scattering angles (deg) of the tabulated phase function: 0.02-5 deg geometric for the forward
#: peak, then 1 deg steps.
DEFAULT_THETA_DEG = np.concatenate([[0.0], np.geomspace(0.02, 5.0, 45), np.arange(6.0, 181.0, 1.0)])
#: Table wavelengths (nm): 300-1100 nm, uniform in ln(lambda).
DEFAULT_TABLE_WAVELENGTHS_NM = np.geomspace(300.0, 1100.0, 14)


def chebyshev_lobatto_nodes(n: int, lo: float, hi: float) -> np.ndarray:
    """``n`` Chebyshev-Gauss-Lobatto points on ``[lo, hi]`` in increasing order (both ends included)."""
    k = np.arange(n)
    return 0.5 * (lo + hi) - 0.5 * (hi - lo) * np.cos(np.pi * k / (n - 1))


def _miepython():
    # miepython's numba kernels are ~70x faster; the switch is read once, on its first import.
    os.environ.setdefault("MIEPYTHON_USE_JIT", "1")
    import miepython

    return miepython


def junge_mie_optics(
    v_values,
    wavelengths_nm,
    refractive_index: complex = DEFAULT_REFRACTIVE_INDEX,
    radius_range_um: tuple[float, float] = DEFAULT_RADIUS_RANGE_UM,
    theta_deg=DEFAULT_THETA_DEG,
    n_moments: int = 64,
    n_radii: int = 1500,
) -> dict:
    """Mie optics of Junge ensembles for every ``v`` of ``v_values`` at every wavelength (nm).

    Returns a dict of numpy float64 arrays, ``V = len(v_values)``, ``W = len(wavelengths_nm)``:
    ``phase`` (V, W, T) in 1/sr on ``theta_deg`` (deg, T angles), normalised to 1 over the sphere;
    ``moments`` (V, W, n_moments + 1) Legendre moments ``chi_0 = 1 .. chi_n``; ``g`` (V, W)
    asymmetry (= ``chi_1``); ``ssa`` (V, W); ``c_ext``, ``c_sca`` (V, W) mean cross sections per
    particle (um^2, the number distribution normalised to one particle over the radius range).
    Needs miepython (the ``mie`` extra).

    Example:
        >>> out = junge_mie_optics([3.5], [550.0], n_radii=200, n_moments=4)  # doctest: +SKIP
        >>> round(float(out["g"][0, 0]), 2)  # doctest: +SKIP
        0.62
    """
    mp = _miepython()
    v_values = np.atleast_1d(np.asarray(v_values, float))
    wavelengths_nm = np.atleast_1d(np.asarray(wavelengths_nm, float))
    theta = np.asarray(theta_deg, float)
    mu_t = np.cos(np.radians(theta))
    r = np.geomspace(radius_range_um[0], radius_range_um[1], n_radii)
    dlnr = np.full(n_radii, np.log(r[1] / r[0]))
    dlnr[[0, -1]] *= 0.5  # trapezoid in ln r
    w = r[None, :] ** (-v_values[:, None]) * dlnr[None, :]  # (V, R): number per ln r
    w = w / w.sum(axis=1, keepdims=True)
    area = np.pi * r * r  # um^2
    nv, nw = v_values.size, wavelengths_nm.size
    out = {k: np.zeros((nv, nw)) for k in ("g", "ssa", "c_ext", "c_sca")}
    out["phase"] = np.zeros((nv, nw, theta.size))
    out["moments"] = np.zeros((nv, nw, n_moments + 1))
    for j, lam in enumerate(wavelengths_nm):
        x = 2.0 * np.pi * r / (lam * 1e-3)
        n_max = int(x.max() + 4.0 * x.max() ** (1.0 / 3.0) + 2.0)
        mu_g, w_g = np.polynomial.legendre.leggauss(n_max + n_moments // 2 + 16)  # exact: degree 2 n_max + L
        leg = np.polynomial.legendre.legvander(mu_g, n_moments)  # (G, L+1)
        qext, qsca, _, _ = mp.efficiencies_mx(refractive_index, x)
        i_t = np.empty((n_radii, theta.size))
        mom = np.empty((n_radii, n_moments + 1))
        for i, xi in enumerate(x):
            both = mp.i_unpolarized(refractive_index, xi, np.concatenate([mu_t, mu_g]), norm="qsca")
            i_t[i] = both[: theta.size]
            mom[i] = 2.0 * np.pi * (both[theta.size:] * w_g) @ leg  # per sphere: chi_0 = Q_sca
        ws = w * area[None, :]  # (V, R)
        c_sca = ws @ np.asarray(qsca)
        out["c_ext"][:, j] = ws @ np.asarray(qext)
        out["c_sca"][:, j] = c_sca
        out["phase"][:, j] = (ws @ i_t) / c_sca[:, None]
        m = ws @ mom
        out["moments"][:, j] = m / m[:, :1]
    out["ssa"] = out["c_sca"] / out["c_ext"]
    out["g"] = out["moments"][..., 1]
    return out


def build_mie_table(
    path,
    refractive_index: complex = DEFAULT_REFRACTIVE_INDEX,
    radius_range_um: tuple[float, float] = DEFAULT_RADIUS_RANGE_UM,
    n_v: int = 17,
    v_range: tuple[float, float] = DEFAULT_V_RANGE,
    wavelengths_nm=DEFAULT_TABLE_WAVELENGTHS_NM,
    theta_deg=DEFAULT_THETA_DEG,
    n_moments: int = 64,
    n_radii: int = 1500,
) -> dict:
    """Compute the Junge-aerosol Mie table and write it to ``path`` (a compressed ``.npz``).

    ``v`` is sampled at ``n_v`` Chebyshev-Lobatto points of ``v_range`` (the runtime interpolates
    in ``v`` by the Chebyshev polynomial through them, so values and derivatives are smooth);
    wavelengths (nm) are interpolated linearly in ``ln(lambda)`` at runtime. Stored (float32
    tables, float64 grids): ``v_nodes``, ``wavelength_nm``, ``theta_deg``, ``log_phase``
    (ln of the phase function in 1/sr), ``moments``, ``g``, ``ssa``, ``ext_relative_550``
    (``C_ext(lambda) / C_ext(550 nm)`` at each v), and the metadata ``refractive_index``,
    ``radius_range_um``, ``n_radii``, ``distribution``, ``miepython_version``. Returns the arrays
    written. Needs miepython (``pip install "atmos-jax[mie]"``); about 1-2 minutes on one core.
    """
    mp = _miepython()
    v_nodes = chebyshev_lobatto_nodes(n_v, *v_range)
    lam = np.asarray(wavelengths_nm, float)
    opt = junge_mie_optics(v_nodes, np.append(lam, 550.0), refractive_index, radius_range_um, theta_deg,
                           n_moments, n_radii)
    table = {
        "v_nodes": v_nodes,
        "wavelength_nm": lam,
        "theta_deg": np.asarray(theta_deg, float),
        "log_phase": np.log(opt["phase"][:, :-1]).astype(np.float32),
        "moments": opt["moments"][:, :-1].astype(np.float32),
        "g": opt["g"][:, :-1].astype(np.float32),
        "ssa": opt["ssa"][:, :-1].astype(np.float32),
        "ext_relative_550": (opt["c_ext"][:, :-1] / opt["c_ext"][:, -1:]).astype(np.float32),
        "refractive_index": np.array([refractive_index.real, -refractive_index.imag]),
        "radius_range_um": np.asarray(radius_range_um, float),
        "n_radii": np.array(n_radii),
        "distribution": np.array("junge dN/dr ~ r^-(v+1)"),
        "miepython_version": np.array(mp.__version__),
    }
    with open(path, "wb") as f:
        np.savez_compressed(f, **table)
    return table
