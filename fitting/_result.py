"""Fit results and their ``result.json`` form (docs/scene-format.md, "Result file").

:class:`FitResult` holds everything one fit reports; :meth:`FitResult.to_dict`
gives the schema exactly (``status``, ``n_steps``, ``cost``, ``wall_time_s``,
``model``, ``free``, ``estimates`` with ``c, v, K, p_n`` (and ``g``, ``ssa``) always
present and fixed ones marked ``"fixed": true``, ``derived`` (``aod`` is the
extinction AOD, i.e. includes 1/ssa; ``scattering_aod_440`` = ssa x AOD(440)), ``diagnostics``,
``provenance``; ``posterior`` after MCMC; ``reference`` for AERONET).
:func:`write_json` writes atomically (temporary file + ``os.replace``); JSON has
no NaN: non-finite numbers are written as ``null``.

Example:
    >>> res.to_dict()["estimates"]["c"]           # doctest: +SKIP
    {'value': 1.31e-16, 'std': 4e-18}
    >>> write_json(out / "result.json", res.to_dict())   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import sys
import tempfile

import numpy as np

from ._diagnostics import AOD_WAVELENGTHS_NM, Diagnostics
from ._parameters import DEFAULT_FIXED, PARAMETER_ORDER

__all__ = ["FitResult", "write_json", "to_jsonable", "provenance"]


def to_jsonable(x):
    """Plain JSON types: arrays -> lists, numpy scalars -> floats/ints, NaN/inf -> None."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, pathlib.Path):
        return str(x)
    if hasattr(x, "shape") and hasattr(x, "dtype"):  # jax arrays
        return to_jsonable(np.asarray(x))
    return x


def write_json(path, data: dict) -> pathlib.Path:
    """Write ``data`` as indented JSON atomically (temp file in the same folder, then ``os.replace``)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(to_jsonable(data), f, indent=2, allow_nan=False)
            f.write("\n")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def provenance(inputs: dict | None = None, argv=None) -> dict:
    """Command line, package and library versions, and {input path: sha256}."""
    import jax

    try:
        from importlib.metadata import version

        pkg = version("atmos-jax")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        import atmos_jax

        pkg = atmos_jax.__version__
    return {"command_line": list(sys.argv if argv is None else argv), "package_version": pkg,
            "jax_version": jax.__version__, "python": sys.version.split()[0],
            "inputs": {str(k): v for k, v in (inputs or {}).items()}}


def _pair(value, std) -> dict:
    return {"value": value, "std": std}


@dataclasses.dataclass
class FitResult:
    """One fit's outcome.

    Attributes:
        status: ``"converged"`` or the solver's reason in words; success: bool.
        n_steps, cost (0.5 * sum of squared whitened residuals), wall_time_s.
        model: ``Model.describe()``; free: fitted names; fixed: {name: value}
            of the others with ``fixed_reason``.
        diagnostics: :class:`~fitting._diagnostics.Diagnostics`.
        observation: facts about the data used (pixels, masks, budget, noise, exposure mode).
        theta: the solver's optimum (unbounded coordinates).
        notes: plain-language remarks (defaults chosen and why).
        provenance, posterior, reference: dicts (posterior/reference may be None).
        fitted: (N_used, C) model values at the optimum (data units, exposure applied); observed: same.
    """

    status: str
    success: bool
    n_steps: int
    cost: float
    wall_time_s: float
    model: dict
    free: tuple
    fixed: dict
    fixed_reason: str
    diagnostics: Diagnostics
    observation: dict
    theta: np.ndarray
    notes: list = dataclasses.field(default_factory=list)
    provenance: dict = dataclasses.field(default_factory=dict)
    posterior: dict | None = None
    reference: dict | None = None
    fitted: np.ndarray | None = None
    observed: np.ndarray | None = None
    args: object = None
    info: object = None

    @property
    def estimates(self) -> dict:
        """{name: value} of all six parameters (free ones fitted)."""
        out = {n: DEFAULT_FIXED[n] for n in PARAMETER_ORDER if n not in self.free}
        out.update(self.fixed)
        out.update(self.diagnostics.values)
        return out

    def to_dict(self) -> dict:
        """The ``result.json`` object."""
        d = self.diagnostics
        est = {}
        for name in PARAMETER_ORDER:
            if name in self.free:
                est[name] = _pair(d.values[name], d.std[name])
            else:
                est[name] = {"value": self.fixed.get(name, DEFAULT_FIXED[name]), "std": 0.0, "fixed": True,
                             "why": self.fixed_reason}
        dv = d.derived
        derived = {
            "angstrom_exponent": _pair(*dv["angstrom_exponent"]),
            "angstrom_exponent_440_870": _pair(*dv["angstrom_exponent_440_870"]),
            "aod": {str(w): _pair(*dv[f"aod_{w}"]) for w in AOD_WAVELENGTHS_NM},
            "turbidity": _pair(*dv["turbidity"]),
            "rayleigh_optical_depth_550nm": _pair(*dv["rayleigh_optical_depth_550nm"]),
            "aod_definition": "extinction (scattering / ssa, as a sun photometer measures)",
        }
        if "scattering_aod_440" in dv:
            derived["scattering_aod_440"] = _pair(*dv["scattering_aod_440"])
        exposure = {"values": d.exposure, "std": d.exposure_std,
                    "mode": self.observation.get("exposure")}
        diagnostics = {
            "correlation": {"names": list(d.names), "matrix": d.correlation},
            "covariance": {"names": list(d.names), "matrix": d.covariance},
            "singular_values": d.singular_values,
            "singular_values_units": "weighted Jacobian w.r.t. the solver coordinates (log AOD550 for c; v, K, p_n, g, ssa as they are)",
            "coordinate_correlation": {"names": [("log_aod550" if n == "c" else n) for n in d.names],
                                       "matrix": d.coordinate_correlation},
            "condition_number": d.condition_number,
            "reduced_chi2": d.reduced_chi2,
            "dof": d.dof,
            "covariance_scaled_by_reduced_chi2": d.covariance_scaled,
            "exposure": exposure,
            "warnings": list(d.warnings),
            "notes": list(self.notes),
        }
        out = {"status": self.status, "n_steps": self.n_steps, "cost": self.cost,
               "wall_time_s": self.wall_time_s, "model": self.model, "free": list(self.free),
               "estimates": est, "derived": derived, "diagnostics": diagnostics,
               "observation": self.observation, "provenance": self.provenance}
        if self.posterior is not None:
            out["posterior"] = self.posterior
        if self.reference is not None:
            out["reference"] = self.reference
        return to_jsonable(out)

    def summary(self, truth: dict | None = None) -> str:
        """A few human-readable lines (estimates +- std, derived AOD/alpha, warnings)."""
        lines = [f"status: {self.status} after {self.n_steps} steps, cost {self.cost:.6g}, "
                 f"{self.wall_time_s:.1f} s"]
        for name in PARAMETER_ORDER:
            if name in self.free:
                v, s = self.diagnostics.values[name], self.diagnostics.std[name]
                t = f"   (truth {truth[name]:.5g}, pull {(v - truth[name]) / s:+.2f})" if truth and s > 0 else ""
                lines.append(f"  {name:4s} = {v:.5g} +- {s:.2g}{t}")
            else:
                lines.append(f"  {name:4s} = {self.fixed.get(name, DEFAULT_FIXED[name]):.5g} (fixed)")
        dv = self.diagnostics.derived
        lines.append(f"  Angstrom exponent {dv['angstrom_exponent'][0]:.3f} +- {dv['angstrom_exponent'][1]:.2g}; "
                     f"AOD 440/550/870 = {dv['aod_440'][0]:.3f}/{dv['aod_550'][0]:.3f}/{dv['aod_870'][0]:.3f}"
                     f" (+- {dv['aod_550'][1]:.2g} at 550); turbidity {dv['turbidity'][0]:.2f}")
        for w in self.diagnostics.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)
