"""Loaders for the validation references: DISORT skies (npz) and the Natraj/Coulson Rayleigh tables.

Sources: ``shared/data/reference/disort/README.md`` (pydisort 64 streams, Mie aerosol) and
``shared/data/external/natraj-coulson-rayleigh-tables`` (Natraj, Li & Yung 2009, ApJ 691,
1909; corrected Coulson, Dave & Sekera 1960). Coulson ``I`` is for incident flux ``pi F`` with
``F = 1``: radiance per unit normal irradiance is ``I / pi``.

Example:
    >>> import pathlib
    >>> t = load_coulson(pathlib.Path("/work/shared"), 0.1)  # doctest: +SKIP
    >>> t["I"].shape  # doctest: +SKIP
    (3, 7, 16, 7)
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["disort_dir", "coulson_dir", "load_coulson", "load_disort", "load_aerosol_optics", "DISORT_CASES"]

DISORT_CASES = tuple(
    [f"v3.5_aod{a}_sza{s}" for a in ("0.05", "0.15", "0.4") for s in (20, 50, 75)]
    + ["v3.5_aod0.15_sza85", "v3.5_aod0.15_sza89", "v3.5_aod0.15_sza50_alb0.2", "rayleigh_sza50"]
)
COULSON_MU0 = (0.1, 0.2, 0.4, 0.6, 0.8, 0.92, 1.0)
COULSON_MU = (0.02, 0.06, 0.10, 0.16, 0.20, 0.28, 0.32, 0.40, 0.52, 0.64, 0.72, 0.84, 0.92, 0.96, 0.98, 1.0)
COULSON_PHI_DEG = (0, 30, 60, 90, 120, 150, 180)
COULSON_ALBEDO = (0.0, 0.25, 0.8)


def disort_dir(shared: pathlib.Path) -> pathlib.Path:
    """``shared/data/reference/disort``."""
    return pathlib.Path(shared) / "data" / "reference" / "disort"


def coulson_dir(shared: pathlib.Path) -> pathlib.Path:
    """``shared/data/external/natraj-coulson-rayleigh-tables/CDS``."""
    return pathlib.Path(shared) / "data" / "external" / "natraj-coulson-rayleigh-tables" / "CDS"


def load_coulson(shared: pathlib.Path, tau: float, stokes: str = "I", direction: str = "DN") -> dict:
    """One Coulson/Natraj table: ``values`` (albedo 3, mu0 7, mu 16, phi 7) plus the axes.

    ``direction="DN"`` is the diffuse sky radiance at the bottom of the layer.
    """
    name = f"{stokes}_{direction}_TAU_{tau:g}"
    rows = []
    for line in (coulson_dir(shared) / name).read_text().splitlines():
        parts = line.split()
        if len(parts) == 9:
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                continue
    arr = np.asarray(rows)
    if arr.shape != (3 * 7 * 16, 9):
        raise ValueError(f"{name}: expected 336 rows of 9 numbers, got {arr.shape}")
    vals = arr[:, 2:].reshape(3, 7, 16, 7)
    return dict(
        I=vals,
        mu0=np.asarray(COULSON_MU0),
        mu=np.asarray(COULSON_MU),
        phi_deg=np.asarray(COULSON_PHI_DEG, float),
        albedo=np.asarray(COULSON_ALBEDO),
        tau=tau,
        check_mu=arr[:112, 1].reshape(7, 16),
    )


def load_disort(shared: pathlib.Path, case: str) -> dict:
    """A DISORT sky: the npz arrays as float64 numpy (see the README's key table)."""
    with np.load(disort_dir(shared) / f"{case}.npz") as d:
        return {k: np.asarray(d[k], np.float64) for k in d.files}


def load_aerosol_optics(shared: pathlib.Path) -> dict:
    """The Mie optics of the v = 3.5 aerosol (``wl_nm``, ``ssa``, ``g``, ``moments``, ``P_fine`` ...)."""
    with np.load(disort_dir(shared) / "aerosol_optics_v3.5.npz") as d:
        return {k: np.asarray(d[k], np.float64) for k in d.files}


def disort_directions(d: dict) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) view directions of a DISORT file's (vza, raz) grid, and the sun (raz = 0 toward the sun)."""
    V, R = np.meshgrid(np.deg2rad(d["vza_deg"]), np.deg2rad(d["raz_deg"]), indexing="ij")
    dirs = np.stack([np.sin(V) * np.sin(R), np.sin(V) * np.cos(R), np.cos(V)], -1).reshape(-1, 3)
    sza = np.deg2rad(d["sun_zenith_deg"])
    return dirs, np.array([0.0, np.sin(sza), np.cos(sza)])
