"""Is the fit any good? Reduced chi-square with the sigma actually used, and residual structure.

Run after the (reweighted) solve by :func:`fitting._fit.fit_observation`; the
result is the declared ``FitResult.quality`` field and ``result.json``'s
``diagnostics.fit_quality``. Calibrated or not, a poor fit says so: its
warnings join the result's warnings and the status becomes
``"converged (poor fit: see warnings)"`` (always prefixed ``"converged"`` when
the solver converged).

Residuals: ``r = (data - fit) / sigma`` and ``q = (data - fit) / fit``, binned and judged by
:mod:`fitting._residual_structure` (the bins, their significance and the colour, geometry and angular
patterns). Here, besides:

* **Reduced chi-square**: ``chi2_red > CHI2_LIMIT`` (3) warns whatever the sigma:
  with calibrated sigma it means the model does not fit within the errors; with
  a noise model's sigma it means the scatter is sqrt(chi2_red) times the assumed
  noise (a noisier photo than assumed, or a misfit).
* **Did not move**: every free parameter within ``MOVE_LIMIT`` (1e-3) of its
  standard error (and 1e-9 relative) from its start, while the standard errors
  are finite (the data are informative).
* **Standard errors not finite**: a free parameter's std is NaN, infinite or 0.

Example:
    >>> q = assess_fit(args, theta, diag, theta0=theta0, sigma_source="calibrated")  # doctest: +SKIP
    >>> q.status("converged"), q.warnings                                                       # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._residual_structure import MIN_BIN, REL_LIMIT, Z_LIMIT, likely_causes, residual_structure, structure_sentence

__all__ = ["FitQuality", "assess_fit", "stopped_at_step_limit", "CHI2_LIMIT", "MOVE_LIMIT"]

CHI2_LIMIT = 3.0
MOVE_LIMIT = 1e-3


@dataclasses.dataclass(frozen=True)
class FitQuality:
    """Fit-quality facts of one fit (see the module docstring for the rules).

    Attributes:
        reduced_chi2, dof: with ``sigma_source`` (words: which sigma the residuals are divided by).
        tables: {axis: {"edges_deg", "channels", "n" (B, C), "mean", "z", "rel"}} binned residuals.
        channel_offsets: {"rel" (C,), "z" (C,)} each channel's overall mean residual.
        significant: list of {"axis", "bin", "channel", "n", "z", "rel"}, |z| largest first.
        asymmetry: list of the significant mirror-pair differences of the relative-azimuth bins.
        pattern: ``"colour"``, ``"geometry"``, ``"angular"`` (structure pointing at no single cause) or None;
            channel_share: the share of the binned misfit that differs between channels; poor_fit, did_not_move, std_not_finite (bool).
        warnings: plain-language sentences (go to the result's warnings).
    """

    reduced_chi2: float
    dof: int
    sigma_source: str
    tables: dict
    channel_offsets: dict
    significant: list
    asymmetry: list
    pattern: str | None
    channel_share: float
    poor_fit: bool
    did_not_move: bool
    std_not_finite: bool
    warnings: list

    def status(self, solver_status: str) -> str:
        """``"converged"`` with the qualifiers in parentheses (the solver's words unchanged when it failed)."""
        if solver_status != "converged":
            return solver_status
        quals = [w for w, on in (("poor fit", self.poor_fit), ("estimates did not move", self.did_not_move),
                                 ("standard errors not finite", self.std_not_finite)) if on]
        return f"converged ({'; '.join(quals)}: see warnings)" if quals else "converged"

    def to_dict(self) -> dict:
        """The compact ``result.json`` form (``diagnostics.fit_quality``)."""
        rnd = lambda a, k: np.round(np.asarray(a, float), k)  # noqa: E731
        tables = {ax: {"edges_deg": list(t["edges_deg"]), "channels": list(t["channels"]),
                       "n": np.asarray(t["n"]).astype(int), "z": rnd(t["z"], 2), "rel": rnd(t["rel"], 4)}
                  for ax, t in self.tables.items()}
        return {"reduced_chi2": self.reduced_chi2, "dof": self.dof, "sigma": self.sigma_source,
                "poor_fit": self.poor_fit, "pattern": self.pattern,
                "channel_share": round(self.channel_share, 3), "did_not_move": self.did_not_move,
                "standard_errors_not_finite": self.std_not_finite,
                "rules": {"z_limit": Z_LIMIT, "rel_limit": REL_LIMIT, "min_bin": MIN_BIN,
                          "chi2_limit": CHI2_LIMIT,
                          "z": "sqrt(n) * mean((data - fit) / sigma) / max(1, sd); rel: mean((data - fit) / fit)"},
                "channel_offsets": {k: rnd(v, 4) for k, v in self.channel_offsets.items()},
                "significant_bins": self.significant[:6], "asymmetry": self.asymmetry[:4],
                "binned_residuals": tables}


def stopped_at_step_limit(result) -> bool:
    """Whether a fit's solver stopped on its step budget (``optx.RESULTS.max_steps_reached``) rather than on
    its tolerances (``max_steps_reached`` or ``nonlinear_max_steps_reached``). Such a fit already warns ("the
    solver did not converge (failed: the maximum number of steps was reached ...)"); the fronts may restart it from where it stopped (``fit_aeronet`` does, once).
    ``result``: a ``FitResult`` (its ``solver_result``) or an ``optx.RESULTS`` member."""
    import optimistix as optx

    member = getattr(result, "solver_result", result)
    limits = [getattr(optx.RESULTS, n) for n in ("max_steps_reached", "nonlinear_max_steps_reached")
              if hasattr(optx.RESULTS, n)]  # optx.least_squares reports the second
    return member is not None and any(bool(member == m) for m in limits)


def assess_fit(args, theta, diag, *, theta0, sigma_source: str = "", starts=None, channels=()) -> FitQuality:
    """Fit-quality diagnostics at the optimum (``args`` the solved :class:`~fitting._least_squares.FitArgs`).

    Args:
        theta: the optimum (solver coordinates).
        diag: the :class:`~fitting._diagnostics.Diagnostics` at the optimum (its ``fitted``, chi2, values, std).
        theta0: the start (solver coordinates); starts: the extra starts (rows) or None.
        channels: channel names (for the words).
        sigma_source: words for the sigma of ``args.obs`` (calibrated, or which noise model on what).
    """
    obs = args.obs
    y, sig, wt = (np.asarray(x, float) for x in (obs.observed, obs.sigma, obs.weight))
    fitted = np.asarray(diag.fitted, float)
    used = wt > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(used, (y - fitted) / sig, 0.0)
        q = np.where(used & (np.abs(fitted) > 0), (y - fitted) / np.abs(fitted), 0.0)
    st = residual_structure(r, q, used, np.asarray(obs.view_dirs), np.asarray(obs.sun_dirs), channels)
    chi2 = float(diag.reduced_chi2)
    warnings = []
    structured = bool(st["significant"]) or bool(st["asymmetry"]) or st["pattern"] is not None
    chi2_bad = chi2 > CHI2_LIMIT
    calibrated = sigma_source.startswith("calibrated")
    if structured:
        warnings.append(f"poor fit: {structure_sentence(st, st['pattern'])} (reduced chi-square {chi2:.3g}). "
                        f"The estimates are biased by this misfit: {likely_causes(st['pattern'])}")
    if chi2_bad:
        if calibrated:
            warnings.append(f"poor fit: reduced chi-square {chi2:.3g} > {CHI2_LIMIT:g}: the model does not fit the "
                            f"data within the given sigmas; {likely_causes(st['pattern'])}")
        elif not structured:
            warnings.append(f"poor fit: reduced chi-square {chi2:.3g} > {CHI2_LIMIT:g} with the assumed noise ({sigma_source}): "
                            f"the scatter about the fit is {np.sqrt(chi2):.2g}x that noise; either the data are "
                            f"noisier than assumed (give the noise model) or the model misses structure "
                            f"(clouds, obstructions, compression, geometry)")
    # did the estimates move from the start? (compare with the closest start)
    names = tuple(diag.names)
    std = np.array([diag.std[n] for n in names], float)
    at_bound = set(args.free.at_bound(np.asarray(theta))) if names else set()
    ok = np.isfinite(std) & ((std > 0) | np.array([n in at_bound for n in names], bool))
    std_bad = bool(names) and not bool(np.all(ok))  # at a bound: the std is 0 and diagnose says why
    fixed = args.fixed_dict()
    values = np.array([diag.values[n] for n in names], float)
    cands = [np.asarray(theta0, float)] + ([np.asarray(s, float) for s in starts] if starts is not None else [])
    not_moved = False
    if names and not std_bad:
        for t0 in cands:
            sv = args.free.values(np.asarray(t0), fixed)
            start_vals = np.array([float(sv[n]) for n in names])
            d = np.abs(values - start_vals)
            if np.all((d <= MOVE_LIMIT * std) | (d <= 1e-9 * np.abs(start_vals))):
                not_moved = True
    if not_moved:
        warnings.append("the estimates did not move from their start values although the data constrain them "
                        "(standard errors finite): the solver may have stopped at once; check the start values, "
                        "the data scale and the mask")
    if std_bad:
        bad = [n for n, good in zip(names, ok) if not good]
        warnings.append(f"the standard errors of {', '.join(bad)} are not finite (or zero): the data do not "
                        "constrain them at the optimum (check the mask, the free set and the data)")
    return FitQuality(reduced_chi2=chi2, dof=int(diag.dof), sigma_source=sigma_source, tables=st["tables"],
                      channel_offsets={k: st["channel_offsets"][k] for k in ("rel", "z")},
                      significant=st["significant"], asymmetry=st["asymmetry"], pattern=st["pattern"],
                      channel_share=float(st["channel_share"]),
                      poor_fit=structured or chi2_bad, did_not_move=not_moved, std_not_finite=std_bad,
                      warnings=warnings)
