"""AERONET fits: :func:`fit_aeronet` (almucantar / principal-plane sequences, absolute radiances).

Defaults (measured on the Haifa 2017 sequences, ``benchmarks/real_data.py``):
multiple scattering ``sos-fast`` (single scattering misses 10-50 % of the sky
and turns that into a wrong spectrum), scattering angles below 10 deg masked
(the HG phase cannot follow the real aureole peak), a Cauchy loss (isolated
outliers), and the channels 440-1020 nm (1640 nm dropped: K/Junge with one v
cannot follow it; see the benchmark).

The observer sits at the site's elevation (header ``elev=``; the standard atmosphere's pressure there
scales the Rayleigh column). Direct-sun AODs (``.lev15``/``.lev20``/``.aot`` beside the sky file, or
``direct=FILE``) measured within ``DIRECT_SUN_MATCH_S`` of a sequence's start are fitted jointly with
its radiances (``(tau_model - tau) / sigma``, sigma 0.01): the extinction is then measured, so the
single-scattering albedo is identifiable and is fitted by default (``ssa=`` still overrides). A fit
that stops at the step limit is restarted once from where it stopped (same compiled solver).

Example:
    >>> (res,) = fit_aeronet("170901_170930_Technion_Haifa_IL.alm", "2017-09-05T05:46:19Z")   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ._errors import InputError
from ._files import file_sha256
from ._fit import DEFAULT_FREE_ABSOLUTE, fit_observation, require_float64
from ._fit_spectra import DEFAULT_MS_ABSOLUTE
from ._fit_quality import stopped_at_step_limit
from ._io_aeronet import AeronetSequence, find_sequence, load_aeronet_sequences
from ._io_direct_sun import DIRECT_SUN_MATCH_S, DirectSunAOD, find_direct_sun
from ._model_choice import (auto_model_directions, is_auto, multiple_scattering_words, rechoose_directions_at_estimates,
                            with_multiple_scattering)
from ._observation import (DIRECT_AOD_SIGMA, NoiseModel, Observation, ObservationInfo, check_observation,
                           spectra_observation, with_direct_aod)
from ._parameters import parse_free
from ._radiance_units import ABSOLUTE_UNITS, fractional_day_of_year, unit_scale
from ._result import FitResult
from ._ssa import aeronet_ssa

__all__ = ["fit_aeronet", "AERONET_MIN_SCATTERING_DEG", "AERONET_ROBUST", "AERONET_CHANNELS_NM"]

#: AERONET defaults: scattering angles masked below this (HG cannot follow the aureole), the loss, the channels
AERONET_MIN_SCATTERING_DEG = 10.0
AERONET_ROBUST = "cauchy"
AERONET_CHANNELS_NM = (440, 500, 675, 870, 1020)


def fit_aeronet(path_or_sequence, time=None, *, free=None, model="auto", solver="lm", bandwidth_nm: float = 10.0,
                noise: NoiseModel = NoiseModel(rel=0.05, floor_fraction=0.001), robust: str = AERONET_ROBUST,
                sun_cone_deg: float = AERONET_MIN_SCATTERING_DEG, fixed=None, max_steps: int = 100,
                channels_nm=AERONET_CHANNELS_NM, multiple_scattering: str | None = DEFAULT_MS_ABSOLUTE,
                ssa=None, direct="auto", direct_sigma: float = DIRECT_AOD_SIGMA,
                direct_match_s: float = DIRECT_SUN_MATCH_S, inputs: dict | None = None, argv=None,
                on_checked=None) -> list[FitResult]:
    """Fit AERONET almucantar/principal-plane sequences (all wavelengths together, absolute radiances).

    Args:
        path_or_sequence: a .alm/.ppl file, an ``AeronetSequence`` or a list of them.
        time: ISO time of one sequence's 1020 nm scan start (None: every sequence of the file).
        sun_cone_deg: points at scattering angles below this are masked (default 10 deg).
        channels_nm: nominal AERONET channels to fit (None: all in the file).
        multiple_scattering: ``Model.multiple_scattering`` applied when ``model`` is a
            name (``auto|fast|accurate|JSON`` without that field); a ``Model`` object is used as given.
        ssa: None (aerosol_ssa fixed at 1 or ``fixed["aerosol_ssa"]``: the AOD then equals the scattering
            AOD), a value in (0, 1] (fixed), ``"free"`` (weakly separated from the AOD: the warnings give the
            correlation), or ``"aeronet"``: fixed at AERONET's own ssa440 of the matched inversion (AERONET's
            product used as an INPUT, labelled so in notes and ``observation["ssa_source"]``; 1 with a note
            when no inversion matched). With direct-sun AODs matched to the sequence, None means free.
        direct: direct-sun AODs fitted with the radiances: ``"auto"`` (the default: every
            ``.lev10/.lev15/.lev20/.aot`` file of the same site in the sky file's folder), a file or a
            list of files, a ``DirectSunAOD``, or None (sky radiances only). The measurement nearest a
            sequence's start within ``direct_match_s`` seconds (default 600) is used, at the fitted
            channels, each with the 1-sigma ``direct_sigma`` (default 0.01); a sequence without one is
            fitted from its radiances alone (a note says so).
        inputs: {file: sha256} for provenance when sequences are given (a path records itself).
        on_checked: called with no argument once every sequence passed its checks, before anything
            is compiled.

    Returns:
        One :class:`FitResult` per sequence, with ``reference`` holding AERONET's own
        inversion (alpha 440-870, tau 440) beside our values.
    """
    require_float64()
    if isinstance(path_or_sequence, AeronetSequence):
        seqs, inputs = [path_or_sequence], dict(inputs or {})
    elif isinstance(path_or_sequence, (list, tuple)):
        seqs, inputs = list(path_or_sequence), dict(inputs or {})
    else:
        seqs = load_aeronet_sequences(path_or_sequence)
        inputs = {str(path_or_sequence): file_sha256(path_or_sequence)}
        if time is not None:
            seqs = [find_sequence(seqs, time)]
    if not seqs:
        raise InputError("the AERONET file holds no complete scan sequence", "give another file")
    names = parse_free(free) if free is not None else DEFAULT_FREE_ABSOLUTE
    for q in seqs:
        if q.damaged_lines:
            (lineno, problem), more = q.damaged_lines[0], len(q.damaged_lines) - 1
            raise InputError(f"the AERONET sequence starting {q.start_time.isoformat()} has a damaged row ({problem}"
                             f"{f'; {more} more' if more else ''}), so its scans are incomplete",
                             "download the file again, or fit another sequence (--time)")
    base, ms_mode = with_multiple_scattering(model, multiple_scattering, absolute=True)
    keep_nm = None if channels_nm is None else {int(c) for c in channels_nm}
    direct_cache: dict = {}
    # every sequence's data are built and checked before anything is compiled
    prepared = []
    for q in seqs:
        p, view_dirs, sun_dirs = _aeronet_points(q, keep_nm)
        notes = [f"AERONET {q.kind} sequence starting {q.start_time.isoformat()} at {q.site.name}; "
                 "each scan uses its own sun zenith"]
        site = _site_fixed(q, notes)
        scale, _ = unit_scale(ABSOLUTE_UNITS, fractional_day_of_year(q.start_time), bandwidth_nm, notes)
        n_rows = len(np.unique(np.round(np.concatenate([view_dirs, sun_dirs], axis=1), 9), axis=0))
        obs, info = spectra_observation(p["wavelength_nm"], view_dirs, sun_dirs, p["radiance"], scale_per_nm=scale,
                                        noise=noise, exposure="fixed", robust=robust, sun_cone_deg=sun_cone_deg,
                                        pad_to=-(-n_rows // 64) * 64,  # padded: sequences reuse the compiled solver
                                        duplicates="average")  # the almucantar repeats its 6 deg points
        match = _direct_match(direct, q, direct_cache, direct_match_s)
        ssa_q = ssa
        if match is not None:
            nm = sorted(w for w in match.aod if keep_nm is None or w in keep_nm)
            obs = with_direct_aod(obs, nm, [match.aod[w] for w in nm], direct_sigma)
            notes.append(f"direct-sun AOD fitted with the radiances ({', '.join(f'{match.aod[w]:.3f}' for w in nm)} at "
                         f"{', '.join(map(str, nm))} nm, sigma {direct_sigma:g}) from {match.source}, measured "
                         f"{match.offset_s:+.0f} s from the sequence start")
            if ssa is None and "aerosol_ssa" not in names:
                ssa_q = "free"  # the extinction is measured: the sky's brightness separates ssa
        elif direct is not None:
            notes.append("no direct-sun AOD within "
                         f"{direct_match_s:g} s of this sequence: sky radiances alone (ssa not identifiable)")
        names_q, fixed_q, ssa_source = aeronet_ssa(ssa_q, q, names, fixed, notes)
        fixed_q = dict(site, **(fixed_q or {}))
        check_observation(obs, len(names_q), f"radiance (sequence {q.start_time.isoformat()})")
        prepared.append(_Prepared(q, p["wavelength_nm"], view_dirs, sun_dirs, obs, info, notes, names_q, fixed_q,
                                  ssa_source, match))
    if on_checked is not None:
        on_checked()
    choice, choice_notes, auto_base = None, [], base
    judged = (np.concatenate([s.view_dirs for s in prepared]), np.concatenate([s.sun_dirs for s in prepared]),
              np.unique(np.concatenate([s.wavelength_nm for s in prepared])))
    if is_auto(model):
        # one configuration for the whole file (judged at its lowest sun): every sequence reuses one compile
        base, choice = auto_model_directions(base, *judged, choice_notes, multiple_scattering=ms_mode)
    out = []
    for q, _, _, _, obs, info, notes, names_q, fixed_q, ssa_source, match in prepared:
        notes = choice_notes + notes
        notes.append(f"fitted channels {', '.join(info.channel_names)}; scattering angles < {sun_cone_deg:g} deg "
                     f"masked; robust loss {robust}; multiple scattering {multiple_scattering_words(base)}")
        mdl = base.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
        facts = {"ssa_source": ssa_source, "units": ABSOLUTE_UNITS, "bandwidth_nm": bandwidth_nm,
                 "sun_cone_deg": sun_cone_deg, "channels_nm": None if keep_nm is None else sorted(keep_nm),
                 "site": vars(q.site), "kind": q.kind,
                 "sequence_start": q.start_time.isoformat(), "wavelengths_nm": list(info.wavelengths_nm),
                 "altitude_m": fixed_q["altitude_m"], "pressure_hpa": fixed_q.get("pressure_hpa"),
                 "direct_sun": None if match is None else {
                     "source": match.source, "time": match.time.isoformat(), "offset_s": match.offset_s,
                     "aod": {str(k): v for k, v in match.aod.items()}, "sigma": direct_sigma}}
        kw = dict(free=names_q, model=mdl, fixed=fixed_q, solver=solver, max_steps=max_steps, observation_facts=facts,
                  inputs=inputs, argv=argv, noise=noise, model_choice=choice,
                  reference=lambda diag, q=q: _aeronet_reference(q, diag))
        res = fit_observation(obs, info, notes=notes, **kw)
        scatter = _sky_scatter(res, obs, info) if match is not None and res.success else 1.0
        if scatter > 1.0:
            # the sky's sigma is a noise model (5 %), the AOD's a measured uncertainty: weigh the two blocks by
            # their real scatter, or a sky misfit of a few sigma outvotes the direct-sun AOD
            obs = dataclasses.replace(obs, sigma=obs.sigma * scatter)
            notes = notes + [f"sky sigma scaled by {scatter:.2f} (the robust scatter of the sky residuals "
                             "about the first fit, 1.4826 MAD) and the fit repeated, so the direct-sun AOD "
                             "keeps its own weight"]
            res = fit_observation(obs, info, notes=notes, start=_start_from(res), **kw)
        if stopped_at_step_limit(res):
            # LM stopped on the step budget, not on its tolerances: go on from where it stopped (same shapes
            # and max_steps, so the compiled solver is reused); the note records it
            again = fit_observation(obs, info, start=_start_from(res), notes=notes + [
                f"the first solve stopped at the step limit ({max_steps} steps); restarted once from where it "
                f"stopped"], **kw)
            res = again if again.cost <= res.cost or not np.isfinite(res.cost) else res
        if choice is not None and np.all(np.isfinite(res.theta)):
            res = _rechecked(res, obs, info, notes, kw, auto_base, judged, base, choice, ms_mode)
        out.append(res)
    return out


def _rechecked(res, obs, info, notes, kw, auto_base, judged, model, choice, ms_mode):
    """The file's model choice judged again at this sequence's estimates (same directions as the first
    judgement, so its programs are reused); the sequence is fitted again from its estimates when they need
    a costlier configuration (a hazy, strongly forward-scattering sky)."""
    again, choice_q, refit = rechoose_directions_at_estimates(auto_base, *judged, model, choice, res.params(), ms_mode)
    notes_q = [choice_q["note"] if n == choice["note"] else n for n in res.notes]
    if not refit:
        return dataclasses.replace(res, model_choice=choice_q, notes=tuple(notes_q))
    words = f"multiple scattering {multiple_scattering_words(model)}"
    notes_q = [n.replace(words, f"multiple scattering {multiple_scattering_words(again)}") if words in n else
               choice_q["note"] if n == choice["note"] else n for n in notes]
    mdl = again.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
    return fit_observation(obs, info, notes=notes_q, start=_start_from(res), **dict(kw, model=mdl, model_choice=choice_q))


def _sky_scatter(res, obs, info) -> float:
    """Robust scatter of the whitened sky residuals of a fit, ``1.4826 median |(y - fit) / sigma|`` (1 when
    the noise model holds)."""
    n = info.n_rows_used
    used = np.asarray(obs.weight)[:n] > 0
    r = ((np.asarray(res.observed) - np.asarray(res.fitted)) / np.asarray(obs.sigma)[:n])[used]
    return float(1.4826 * np.median(np.abs(r))) if r.size else 1.0


def _start_from(res) -> dict:
    """Start values {name: value} from a result (c as its extinction AOD(550), the solver's coordinate)."""
    start = {n: v for n, v in res.diagnostics.values.items() if n != "c"}
    if "c" in res.diagnostics.values:
        start["aod550"] = res.diagnostics.derived["aod_550"][0]
    return start


def _site_fixed(q, notes: list) -> dict:
    """The observer's altitude of sequence ``q`` from the file header (``elev=``, m), as fixed values."""
    elev = q.site.elevation_m
    if elev != elev:  # NaN: the header gives no elevation
        notes.append("the AERONET header gives no elevation (elev=): the observer is put at sea level")
        return {"altitude_m": 0.0}
    notes.append(f"observer at the site's elevation {elev:g} m (header elev=), surface pressure of the standard "
                 "atmosphere there")
    return {"altitude_m": float(elev)}


def _direct_match(direct, q, cache: dict, match_s: float):
    """The direct-sun measurement nearest the start of sequence ``q`` (``direct`` as in :func:`fit_aeronet`)."""
    if direct is None or direct is False:
        return None
    if isinstance(direct, DirectSunAOD):
        data = direct
    elif isinstance(direct, str) and direct == "auto":
        path = q.scans[0].path
        if path is None:
            return None
        key = ("auto", str(path.parent), q.site.name)
        if key not in cache:
            cache[key] = find_direct_sun(path.parent, q.site.name)
        data = cache[key]
    else:
        key = ("files", str(direct))
        if key not in cache:
            cache[key] = find_direct_sun(direct)
        data = cache[key]
    return None if data is None else data.nearest(q.start_time, match_s)


class _Prepared(NamedTuple):
    """One sequence's data, built and checked before the model choice and the fits."""

    sequence: AeronetSequence
    wavelength_nm: np.ndarray
    view_dirs: np.ndarray
    sun_dirs: np.ndarray
    obs: Observation
    info: ObservationInfo
    notes: list
    free: tuple
    fixed: dict | None
    ssa_source: str
    direct: object  # the matched DirectSunMatch, or None


def _aeronet_points(q, keep_nm):
    """(points, view directions, sun directions) of sequence ``q``, restricted to the channels ``keep_nm``."""
    import atmos_jax

    p = q.points()
    if keep_nm is not None:
        sel = np.isin(p["nominal_nm"].astype(int), list(keep_nm))
        if not sel.any():
            raise InputError(f"the sequence at {q.start_time.isoformat()} has none of the channels "
                             f"{sorted(keep_nm)} nm", "give other channels_nm (or None for all)")
        p = {k: v[sel] for k, v in p.items()}
    view_dirs = np.asarray(atmos_jax.direction_from_angles(np.radians(p["view_zenith_deg"]),
                                                           np.radians(p["view_azimuth_deg"])))
    sun_dirs = np.asarray(atmos_jax.direction_from_angles(np.radians(p["sun_zenith_deg"]),
                                                          np.radians(p["sun_azimuth_deg"])))
    return p, view_dirs, sun_dirs


def _aeronet_reference(q, diag) -> dict:
    """AERONET's own inversion of sequence ``q`` beside ours (``diag``: our fit's diagnostics)."""
    inv = q.inversion
    ours = {"alpha440_870": diag.derived["angstrom_exponent"],  # alpha(440/870) of the fitted AODs
            "aod440": diag.derived["aod_440"],  # extinction AOD (1/ssa included)
            "scattering_aod440": diag.derived["scattering_aod_440"],
            "ssa440": (diag.values["aerosol_ssa"], diag.std["aerosol_ssa"]) if "aerosol_ssa" in diag.values
            else (None, None)}
    ref = {"source": "AERONET V2 almucantar inversion (.ssa/.pfn)", "available": inv is not None,
           "ours": {k: {"value": v[0], "std": v[1]} for k, v in ours.items()}}
    if inv is not None:
        ref.update(time=inv.time.isoformat(), alpha440_870=inv.alpha440_870, tau440=inv.tau440_measured,
                   ssa=inv.ssa, ssa440=inv.ssa440, sky_error_pct=inv.sky_error_pct, level=inv.level)
    return ref
