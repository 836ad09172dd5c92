"""Fit results and their ``result.json`` form (docs/scene-format.md, "Result file").

:class:`FitResult` holds everything one fit reports, every field declared and
set once when the fit builds it (a frozen dataclass: nothing is patched on
afterwards). The MCMC posterior is an optional declared field:
``fitting.sample_posterior`` returns a NEW result
(``dataclasses.replace(result, posterior=...)``). :meth:`FitResult.to_dict`
gives the schema exactly (``status``, ``n_steps``, ``cost``, ``wall_time_s``,
``model``, ``free``, ``estimates`` with ``c, v, K, p_n, g, aerosol_ssa`` always
present and fixed ones marked ``"fixed": true``, ``derived`` (``aod`` is the
extinction AOD, i.e. includes 1/ssa; ``scattering_aod_440`` = ssa x AOD(440)),
``diagnostics``, ``provenance``; ``posterior`` after MCMC; ``reference`` for
AERONET). Files are written by :func:`fitting._files.write_json` (atomic).

Example:
    >>> res.to_dict()["estimates"]["c"]           # doctest: +SKIP
    {'value': 1.31e-16, 'std': 4e-18}
    >>> write_json(out / "result.json", res.to_dict())   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import numpy as np

from ._diagnostics import AOD_WAVELENGTHS_NM, Diagnostics
from ._files import to_jsonable
from ._fit_quality import FitQuality
from ._least_squares import FitArgs
from ._observation import NoiseModel, ObservationInfo
from ._parameters import DEFAULT_FIXED, PARAMETER_ORDER, coordinate_name

__all__ = ["FitResult", "ImageFit", "Posterior", "provenance"]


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


@dataclasses.dataclass(frozen=True)
class ImageFit:
    """What a photo fit keeps of its image (for the fitted render, residual maps and panels).

    Attributes:
        path: the image file (None for an in-memory image); sha256: its digest.
        pixels: (H, W, 3) the observed linear values.
        camera: the ``atmos_jax`` camera of the scene; sun_dir: (3,) unit vector toward the sun.
        sky: (H, W) pixels the camera sees above the horizon.
        scene: the :class:`~fitting._scene_record.Scene` used.
    """

    path: pathlib.Path | None
    sha256: str
    pixels: np.ndarray
    camera: object
    sun_dir: np.ndarray
    sky: np.ndarray
    scene: object

    @property
    def shape(self) -> tuple[int, int]:
        return self.pixels.shape[:2]


@dataclasses.dataclass(frozen=True)
class Posterior:
    """An emcee posterior around a fit (physical units, c physical).

    Attributes:
        summary: the ``result.json`` ``posterior`` object (median/q16/q84 per parameter,
            acceptance, autocorrelation times, chain file, likelihood, prior).
        names: the free parameters, in column order.
        samples: (S, n) samples after burn-in; chain: (steps, walkers, n) every step.
    """

    summary: dict
    names: tuple
    samples: np.ndarray
    chain: np.ndarray


@dataclasses.dataclass(frozen=True)
class FitResult:
    """One fit's outcome (built once by the fit; never modified).

    Attributes:
        solver_result: the ``optx.RESULTS`` member of the best start (None: no finite start).
        status: ``"converged"``, ``"converged (poor fit: see warnings)"`` (or ``estimates did not move``,
            ``standard errors not finite``: :meth:`~fitting._fit_quality.FitQuality.status`), or the
            solver's reason in words (from ``solver_result``).
        n_steps, cost (0.5 * sum of squared whitened residuals), wall_time_s.
        model: ``Model.describe()``; free: fitted names; fixed: {name: value}
            of the others with ``fixed_reason``.
        diagnostics: :class:`~fitting._diagnostics.Diagnostics`.
        observation: facts about the data used (pixels, masks, budget, exposure mode, scene).
        theta: the solver's optimum (unbounded coordinates).
        notes: plain-language remarks (defaults chosen and why).
        provenance: command line, versions, {input: sha256}.
        fitted: (N_used, C) model values at the optimum (data units, exposure applied); observed: same.
        fit_args: the :class:`~fitting._least_squares.FitArgs` solved (data, model, free set).
        observation_info: the :class:`~fitting._observation.ObservationInfo` (rows, mask, channels).
        noise: the :class:`~fitting._observation.NoiseModel` of the data.
        model_choice: facts of the per-scene model choice (``model="auto"``), else None.
        image: :class:`ImageFit` for photo fits, else None.
        reference: another retrieval beside ours (AERONET's inversion), else None.
        posterior: :class:`Posterior` after ``fitting.sample_posterior``, else None.
        quality: :class:`~fitting._fit_quality.FitQuality` (reduced chi-square with the sigma used,
            binned residuals, poor-fit flags); ``result.json`` ``diagnostics.fit_quality``.
    """

    solver_result: object
    status: str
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
    notes: tuple
    provenance: dict
    fitted: np.ndarray
    observed: np.ndarray
    fit_args: FitArgs
    observation_info: ObservationInfo
    noise: NoiseModel
    model_choice: dict | None = None
    image: ImageFit | None = None
    reference: dict | None = None
    posterior: Posterior | None = None
    quality: FitQuality | None = None

    @property
    def success(self) -> bool:
        """Whether the solver converged (``solver_result == optx.RESULTS.successful``)."""
        import optimistix as optx

        return self.solver_result is not None and bool(self.solver_result == optx.RESULTS.successful)

    @property
    def estimates(self) -> dict:
        """{name: value} of all six parameters (free ones fitted)."""
        out = {n: DEFAULT_FIXED[n] for n in PARAMETER_ORDER if n not in self.free}
        out.update(self.fixed)
        out.update(self.diagnostics.values)
        return out

    def params(self):
        """``atmos_jax.Params`` at the estimates (fixed values where not free)."""
        import atmos_jax

        return atmos_jax.Params(**{n: float(v) for n, v in self.estimates.items()})

    def fitted_image(self) -> np.ndarray:
        """(H, W, C) the fitted model rendered over the whole photo in the photo's units: times the fitted
        exposure and a calibrated photo's channel scale (photo fits)."""
        import atmos_jax
        import jax.numpy as jnp

        if self.image is None:
            raise ValueError("fitted_image() needs a photo fit (result.image is None)")
        rendered = atmos_jax.render(self.image.camera, jnp.asarray(self.image.sun_dir), self.params(),
                                    self.fit_args.model)
        channel_scale = np.asarray(self.fit_args.obs.scale)[0]  # a photo's rows share one scale per channel
        return np.asarray(rendered) * (np.asarray(self.diagnostics.exposure) * channel_scale)[None, None, :]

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
            "junge_v_minus_2": _pair(*dv["junge_v_minus_2"]),
            "angstrom_definition": "alpha(440/870) = -ln(AOD440/AOD870)/ln(440/870) of the fitted AODs; "
                                   "junge_v_minus_2 is the Junge law's nominal v - 2",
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
            "singular_values_units": "weighted Jacobian w.r.t. the solver coordinates (log_aod550 for c; "
                                     "v, K, p_n, g, aerosol_ssa as they are)",
            "coordinate_correlation": {"names": [coordinate_name(n) for n in d.names],
                                       "matrix": d.coordinate_correlation},
            "condition_number": d.condition_number,
            "reduced_chi2": d.reduced_chi2,
            "dof": d.dof,
            "covariance_scaled_by_reduced_chi2": d.covariance_scaled,
            "exposure": exposure,
            "warnings": list(d.warnings),
            "notes": list(self.notes),
        }
        if self.quality is not None:
            diagnostics["fit_quality"] = self.quality.to_dict()
        observation = dict(self.observation, noise=self.noise.describe())
        if self.model_choice is not None:
            observation["model_choice"] = self.model_choice
        out = {"status": self.status, "n_steps": self.n_steps, "cost": self.cost,
               "wall_time_s": self.wall_time_s, "model": self.model, "free": list(self.free),
               "estimates": est, "derived": derived, "diagnostics": diagnostics,
               "observation": observation, "provenance": self.provenance}
        if self.posterior is not None:
            out["posterior"] = self.posterior.summary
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
        a4 = dv["angstrom_exponent_440_870"]
        lines.append(f"  Angstrom exponent 440/870 {a4[0]:.3f} +- {a4[1]:.2g} (Junge v - 2 = "
                     f"{dv['junge_v_minus_2'][0]:.3f}); "
                     f"AOD 440/550/870 = {dv['aod_440'][0]:.3f}/{dv['aod_550'][0]:.3f}/{dv['aod_870'][0]:.3f}"
                     f" (+- {dv['aod_550'][1]:.2g} at 550); turbidity {dv['turbidity'][0]:.2f}")
        for w in self.diagnostics.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)
