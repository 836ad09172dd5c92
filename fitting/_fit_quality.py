"""Is the fit any good? Reduced chi-square with the sigma actually used, and residual structure.

Run after the (reweighted) solve by :func:`fitting._fit.fit_observation`; the
result is the declared ``FitResult.quality`` field and ``result.json``'s
``diagnostics.fit_quality``. Calibrated or not, a poor fit says so: its
warnings join the result's warnings and the status becomes
``"converged (poor fit: see warnings)"`` (always prefixed ``"converged"`` when
the solver converged).

Residuals: ``r = (data - fit) / sigma`` (sigma the one the solver used: given
with the data, or the :class:`~fitting._observation.NoiseModel` applied to the
fitted values after the reweighted solve) and ``q = (data - fit) / fit`` (relative).
They are binned, per channel, against

* scattering angle (deg): 0-10, 10-20, 20-40, 40-70, 70-110, 110-180;
* view zenith (deg): 0-30, 30-60, 60-75, 75-90;
* relative azimuth (view minus sun, deg, signed): -180..-90, -90..0, 0..90, 90..180
  (the model is symmetric about the solar meridian: a left/right difference
  points at the camera's north or geometry).

Per bin: ``n``, ``mean`` of r, ``z = sqrt(n) * mean(r) / max(1, sd(r))`` (the
z-score of the bin mean; the within-bin scatter replaces 1 when it is larger,
so data noisier than the assumed sigma do not inflate it), and ``rel`` = mean q.

Rules (thresholds are module constants):

* A bin is **significant** when ``n >= MIN_BIN`` (10), ``|z| > Z_LIMIT`` (4) and
  ``|rel| > REL_LIMIT`` (0.02: a 2 % mean misfit; noise-free fits with a negligible
  misfit stay quiet however large z is). Structure is significant when any bin is.
* **Geometry pattern** (checked first): a mirror pair of relative-azimuth bins
  (-90..0 vs 0..90, -180..-90 vs 90..180) differs by ``|z| > Z_LIMIT`` and by more
  than ``REL_LIMIT`` in some channel: the model is symmetric about the solar
  meridian, the data are not: camera geometry / north first.
* **Colour pattern**: structure is significant and the channels disagree within
  the same bins: the share of the binned misfit (n-weighted squares of the bins'
  mean q, all three tables) that differs between channels (q minus its mean over
  the channels, bin by bin) is at least ``COLOUR_SHARE`` (0.5). A geometric error
  moves all channels together; swapped channels do not (share ~0.95). Also
  colour: a channel's overall mean relative residual differs from the mean over
  the channels by more than ``2 * REL_LIMIT`` with ``|z| > Z_LIMIT`` (an
  encoding error also bends the brightness scale, common to all channels, so
  its share is only ~0.3, but its channel offsets differ by 10-40 %): colour
  space / encoding first.
* **Angular pattern**: other significant structure (fisheye radius, clouds, a
  model too simple): the causes are listed without a favourite.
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

__all__ = ["FitQuality", "assess_fit", "stopped_at_step_limit", "residual_structure", "bin_table", "SCATTERING_BINS_DEG",
           "ZENITH_BINS_DEG", "AZIMUTH_BINS_DEG", "Z_LIMIT", "REL_LIMIT", "MIN_BIN", "CHI2_LIMIT",
           "MOVE_LIMIT", "LIKELY_CAUSES"]

SCATTERING_BINS_DEG = (0.0, 10.0, 20.0, 40.0, 70.0, 110.0, 180.0)
ZENITH_BINS_DEG = (0.0, 30.0, 60.0, 75.0, 90.0)
AZIMUTH_BINS_DEG = (-180.0, -90.0, 0.0, 90.0, 180.0)
Z_LIMIT = 4.0
REL_LIMIT = 0.02
MIN_BIN = 10
CHI2_LIMIT = 3.0
MOVE_LIMIT = 1e-3
COLOUR_SHARE = 0.5
CAUSE_WORDS = {"geometry": "camera geometry or north", "colour": "colour space or encoding",
               "clouds": "clouds or obstructions", "model": "a model too simple (multiple scattering off, g fixed)"}
LIKELY_CAUSES = {
    "geometry": "the camera geometry or north wrong (sun position, fisheye radius/centre, azimuth)",
    "colour": "the colour space, white balance or encoding wrong (sRGB-encoded data declared linear, "
              "channels swapped, a camera profile)",
    "clouds": "clouds, haze layers or obstructions in the unmasked sky",
    "model": "the model too simple (multiple scattering off, g fixed, a single aerosol mode)",
}
_AXES = {"scattering_angle": ("scattering angle", SCATTERING_BINS_DEG),
         "view_zenith": ("view zenith", ZENITH_BINS_DEG),
         "relative_azimuth": ("azimuth from the sun", AZIMUTH_BINS_DEG)}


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


def _angles(view_dirs, sun_dirs):
    """(scattering angle, view zenith, relative azimuth in (-180, 180]) in degrees for each row."""
    v = np.asarray(view_dirs, float)
    s = np.asarray(sun_dirs, float)
    scat = np.degrees(np.arccos(np.clip(np.sum(v * s, axis=1), -1.0, 1.0)))
    zen = np.degrees(np.arccos(np.clip(v[:, 2], -1.0, 1.0)))
    daz = np.degrees(np.arctan2(v[:, 0], v[:, 1]) - np.arctan2(s[:, 0], s[:, 1]))
    daz = (daz + 180.0) % 360.0 - 180.0
    return {"scattering_angle": scat, "view_zenith": zen, "relative_azimuth": daz}


def _stats(r, q, used, members):
    """n, mean r, z, mean q and the standard error of mean r over the used entries of ``members`` (rows), per channel."""
    u = used & members[:, None]
    n = u.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.sum(np.where(u, r, 0.0), axis=0) / np.maximum(n, 1), 0.0)
        var = np.sum(np.where(u, (r - mean[None, :]) ** 2, 0.0), axis=0) / np.maximum(n - 1, 1)
        se = np.maximum(1.0, np.sqrt(var)) / np.sqrt(np.maximum(n, 1))
        rel = np.where(n > 0, np.sum(np.where(u, q, 0.0), axis=0) / np.maximum(n, 1), 0.0)
    return n, mean, mean / se, rel, se


def bin_table(r, q, used, coord, edges, channels=()) -> dict:
    """Binned residual statistics of (N, C) ``r`` (normalized) and ``q`` (relative) against ``coord`` (N,).

    Returns {"edges_deg", "channels", "n", "mean", "z", "rel", "se"} with (B, C) arrays (B = len(edges) - 1);
    the last bin includes its upper edge.
    """
    r, q, used, coord = (np.asarray(x) for x in (r, q, used, coord))
    edges = tuple(float(e) for e in edges)
    cols = {k: [] for k in ("n", "mean", "z", "rel", "se")}
    for b in range(len(edges) - 1):
        lo, hi = edges[b], edges[b + 1]
        members = (coord >= lo) & ((coord <= hi) if b == len(edges) - 2 else (coord < hi))
        for k, v in zip(cols, _stats(r, q, used, members)):
            cols[k].append(v)
    channels = tuple(channels) or tuple(str(c) for c in range(r.shape[1]))
    return {"edges_deg": edges, "channels": channels, **{k: np.asarray(v) for k, v in cols.items()}}


def _is_significant(n, z, rel):
    return (np.asarray(n) >= MIN_BIN) & (np.abs(z) > Z_LIMIT) & (np.abs(rel) > REL_LIMIT)


def residual_structure(r, q, used, view_dirs, sun_dirs, channels=()) -> dict:
    """The binned tables, channel offsets, significant bins, azimuthal asymmetry and pattern of residuals.

    Args:
        r, q: (N, C) normalized ``(data - fit) / sigma`` and relative ``(data - fit) / fit`` residuals.
        used: (N, C) bool; view_dirs, sun_dirs: (N, 3) unit vectors (x east, y north, z up).
    Returns:
        {"tables", "channel_offsets", "significant", "asymmetry", "pattern"} (see :class:`FitQuality`).
    """
    r = np.where(used, np.asarray(r, float), 0.0)
    q = np.where(used, np.asarray(q, float), 0.0)
    used = np.asarray(used, bool)
    coords = _angles(view_dirs, sun_dirs)
    channels = tuple(channels) or tuple(str(c) for c in range(r.shape[1]))
    tables = {ax: bin_table(r, q, used, coords[ax], edges, channels) for ax, (_, edges) in _AXES.items()}
    n_c, _, z_c, rel_c, _ = _stats(r, q, used, np.ones(r.shape[0], bool))
    offsets = {"rel": rel_c, "z": z_c, "n": n_c}
    significant = []
    for ax, t in tables.items():
        sig = _is_significant(t["n"], t["z"], t["rel"])
        for b, c in zip(*np.nonzero(sig)):
            significant.append({"axis": ax, "bin": [t["edges_deg"][b], t["edges_deg"][b + 1]], "channel": channels[c],
                                "n": int(t["n"][b, c]), "z": round(float(t["z"][b, c]), 2),
                                "rel": round(float(t["rel"][b, c]), 4)})
    significant.sort(key=lambda s: -abs(s["z"]))
    # mirror pairs about the solar meridian: bins (1, 2) and (0, 3) of AZIMUTH_BINS_DEG
    t = tables["relative_azimuth"]
    asym = []
    for a, b in ((1, 2), (0, 3)):
        for c in range(r.shape[1]):
            na, nb = t["n"][a, c], t["n"][b, c]
            if min(na, nb) < MIN_BIN:
                continue
            zd = (t["mean"][b, c] - t["mean"][a, c]) / np.hypot(t["se"][a, c], t["se"][b, c])
            dr = t["rel"][b, c] - t["rel"][a, c]
            if abs(zd) > Z_LIMIT and abs(dr) > REL_LIMIT:
                asym.append({"bins": [list(t["edges_deg"][a:a + 2]), list(t["edges_deg"][b:b + 2])],
                             "channel": channels[c], "z": round(float(zd), 2), "rel": round(float(dr), 4),
                             "rel_each": [round(float(t["rel"][a, c]), 4), round(float(t["rel"][b, c]), 4)]})
    asym.sort(key=lambda s: -abs(s["z"]))
    # colour: the channels disagree within the same bins (a geometric error moves all channels together)
    share = _channel_share(tables)
    spread = np.abs(rel_c - rel_c.mean()) if r.shape[1] > 1 else np.zeros(1)
    offset_differs = bool(np.any((spread > 2 * REL_LIMIT) & (np.abs(z_c) > Z_LIMIT) & (n_c >= MIN_BIN)))
    if asym:
        pattern = "geometry"
    elif significant and (share >= COLOUR_SHARE or offset_differs):
        pattern = "colour"
    elif significant:
        pattern = "angular"
    else:
        pattern = None
    return {"tables": tables, "channel_offsets": offsets, "significant": significant, "asymmetry": asym,
            "pattern": pattern, "channel_share": share}


def _channel_share(tables) -> float:
    """Share of the binned relative misfit (n-weighted squares of the bin means, bins with n >= MIN_BIN)
    that differs between channels: 0 when all channels share the same residual pattern, 1 when
    the channels' residuals cancel in every bin."""
    num = den = 0.0
    for t in tables.values():
        n = np.asarray(t["n"], float)
        m = np.where(n >= MIN_BIN, np.asarray(t["rel"], float), 0.0)
        w = np.where(n >= MIN_BIN, n, 0.0)
        if m.shape[1] < 2:
            return 0.0
        num += float(np.sum(w * (m - m.mean(axis=1, keepdims=True)) ** 2))
        den += float(np.sum(w * m ** 2))
    return num / den if den > 0 else 0.0


def _bin_words(s) -> str:
    lo, hi = s["bin"]
    if s["axis"] == "scattering_angle":
        where = "near the sun" if hi <= 20 else ("opposite the sun" if lo >= 110 else "")
        label = f"{lo:g}-{hi:g} deg scattering angle"
    elif s["axis"] == "view_zenith":
        where = "near the zenith" if hi <= 30 else ("near the horizon" if lo >= 75 else "")
        label = f"view zenith {lo:g}-{hi:g} deg"
    else:
        where = ""
        label = f"azimuth {lo:+g}..{hi:+g} deg from the sun"
    return where, label


def _structure_sentence(st: dict, pattern: str | None) -> str:
    """'the fit is too dark near the sun ...: residuals +8.1 sigma (+5.2 %) at ..., ...' (top bins)."""
    shown, parts, regions, seen = [], [], [], set()
    for s in st["significant"]:
        key = (s["axis"], tuple(s["bin"]))
        if key in seen:
            continue
        seen.add(key)
        shown.append(s)
        if len(shown) == 3:
            break
    for s in shown:
        where, label = _bin_words(s)
        chans = [x["channel"] for x in st["significant"] if (x["axis"], tuple(x["bin"])) == (s["axis"], tuple(s["bin"]))
                 and np.sign(x["z"]) == np.sign(s["z"])]
        cw = "all channels" if len(chans) == len(st["tables"]["view_zenith"]["channels"]) else "/".join(chans)
        parts.append(f"{s['z']:+.1f} sigma ({100 * s['rel']:+.1f} %) at {label} ({cw})")
        if where:
            regions.append(f"too {'dark' if s['z'] > 0 else 'bright'} {where}")
    if pattern == "colour":
        off = st["channel_offsets"]
        chans = st["tables"]["view_zenith"]["channels"]
        head = ("the colours do not match (the channels' residuals differ in the same places; mean "
                + ", ".join(f"{c} {100 * o:+.1f} %" for c, o in zip(chans, off["rel"])) + ")")
        return head + (f"; residuals {', '.join(parts)}" if parts else "")
    head = f"the fit is {' and '.join(dict.fromkeys(regions))}" if regions else "the residuals have structure"
    text = f"{head}: residuals {', '.join(parts)}" if parts else head
    if st["asymmetry"]:
        a = st["asymmetry"][0]
        (lo_a, hi_a), (lo_b, hi_b) = a["bins"]
        text += (f"; the two sides of the solar meridian differ ({a['channel']}: {100 * a['rel_each'][0]:+.1f} % at "
                 f"azimuth {lo_a:+g}..{hi_a:+g} deg, {100 * a['rel_each'][1]:+.1f} % at {lo_b:+g}..{hi_b:+g} deg, "
                 f"{abs(a['z']):.1f} sigma apart), which the model, symmetric about it, cannot produce")
    return text


def _causes(pattern: str | None) -> str:
    """'most likely <cause>; else ...' for a pattern that points at one cause, else the plain list."""
    order = {"colour": ["colour", "geometry", "clouds", "model"],
             "geometry": ["geometry", "clouds", "colour", "model"]}.get(pattern, ["geometry", "colour", "clouds",
                                                                                   "model"])
    if pattern in ("colour", "geometry"):
        return f"most likely {LIKELY_CAUSES[order[0]]}; else {', '.join(CAUSE_WORDS[k] for k in order[1:])}"
    return ("likely causes: " + ", ".join(LIKELY_CAUSES[k] for k in order[:-1]) + ", or "
            + LIKELY_CAUSES[order[-1]])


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
        warnings.append(f"poor fit: {_structure_sentence(st, st['pattern'])} (reduced chi-square {chi2:.3g}). "
                        f"The estimates are biased by this misfit: {_causes(st['pattern'])}")
    if chi2_bad:
        if calibrated:
            warnings.append(f"poor fit: reduced chi-square {chi2:.3g} > {CHI2_LIMIT:g}: the model does not fit the "
                            f"data within the given sigmas; {_causes(st['pattern'])}")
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
