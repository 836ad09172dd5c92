"""AERONET fits: :func:`fit_aeronet` (almucantar / principal-plane sequences, absolute radiances).

Defaults (measured on the Haifa 2017 sequences, ``benchmarks/real_data.py``):
multiple scattering ``sos-fast`` (single scattering misses 10-50 % of the sky
and turns that into a wrong spectrum), scattering angles below 10 deg masked
(the HG phase cannot follow the real aureole peak), a Cauchy loss (isolated
outliers), and the channels 440-1020 nm (1640 nm dropped: K/Junge with one v
cannot follow it; see the benchmark).

Example:
    >>> (res,) = fit_aeronet("170901_170930_Technion_Haifa_IL.alm", "2017-09-05T05:46:19Z")   # doctest: +SKIP
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._errors import InputError
from ._files import file_sha256
from ._fit import DEFAULT_FREE_ABSOLUTE, fit_observation, require_float64
from ._fit_spectra import DEFAULT_MS_ABSOLUTE
from ._io_aeronet import AeronetSequence, find_sequence, load_aeronet_sequences
from ._model_choice import auto_model_directions, is_auto, multiple_scattering_words, with_multiple_scattering
from ._observation import NoiseModel, Observation, ObservationInfo, check_observation, spectra_observation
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
                ssa=None, inputs: dict | None = None, argv=None, on_checked=None) -> list[FitResult]:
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
            when no inversion matched).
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
    # every sequence's data are built and checked before anything is compiled
    prepared = []
    for q in seqs:
        p, view_dirs, sun_dirs = _aeronet_points(q, keep_nm)
        notes = [f"AERONET {q.kind} sequence starting {q.start_time.isoformat()} at {q.site.name}; "
                 "each scan uses its own sun zenith"]
        scale, _ = unit_scale(ABSOLUTE_UNITS, fractional_day_of_year(q.start_time), bandwidth_nm, notes)
        n_rows = len(np.unique(np.round(np.concatenate([view_dirs, sun_dirs], axis=1), 9), axis=0))
        obs, info = spectra_observation(p["wavelength_nm"], view_dirs, sun_dirs, p["radiance"], scale_per_nm=scale,
                                        noise=noise, exposure="fixed", robust=robust, sun_cone_deg=sun_cone_deg,
                                        pad_to=-(-n_rows // 64) * 64,  # padded: sequences reuse the compiled solver
                                        duplicates="average")  # the almucantar repeats its 6 deg points
        names_q, fixed_q, ssa_source = aeronet_ssa(ssa, q, names, fixed, notes)
        check_observation(obs, len(names_q), f"radiance (sequence {q.start_time.isoformat()})")
        prepared.append(_Prepared(q, p["wavelength_nm"], view_dirs, sun_dirs, obs, info, notes, names_q, fixed_q,
                                  ssa_source))
    if on_checked is not None:
        on_checked()
    choice, choice_notes = None, []
    if is_auto(model):
        # one configuration for the whole file (judged at its lowest sun): every sequence reuses one compile
        base, choice = auto_model_directions(base, np.concatenate([s.view_dirs for s in prepared]),
                                             np.concatenate([s.sun_dirs for s in prepared]),
                                             np.unique(np.concatenate([s.wavelength_nm for s in prepared])),
                                             choice_notes, multiple_scattering=ms_mode)
    out = []
    for q, _, _, _, obs, info, notes, names_q, fixed_q, ssa_source in prepared:
        notes = choice_notes + notes
        notes.append(f"fitted channels {', '.join(info.channel_names)}; scattering angles < {sun_cone_deg:g} deg "
                     f"masked; robust loss {robust}; multiple scattering {multiple_scattering_words(base)}")
        mdl = base.replace(spectral="spectrum", wavelengths_nm=info.wavelengths_nm, solar="flat")
        facts = {"ssa_source": ssa_source, "units": ABSOLUTE_UNITS, "bandwidth_nm": bandwidth_nm,
                 "sun_cone_deg": sun_cone_deg, "channels_nm": None if keep_nm is None else sorted(keep_nm),
                 "site": vars(q.site), "kind": q.kind,
                 "sequence_start": q.start_time.isoformat(), "wavelengths_nm": list(info.wavelengths_nm)}
        out.append(fit_observation(obs, info, free=names_q, model=mdl, fixed=fixed_q, solver=solver,
                                   max_steps=max_steps, notes=notes, observation_facts=facts, inputs=inputs,
                                   argv=argv, noise=noise, model_choice=choice,
                                   reference=lambda diag, q=q: _aeronet_reference(q, diag)))
    return out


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
    ours = {"alpha440_870": diag.derived["angstrom_exponent_440_870"],
            "aod440": diag.derived["aod_440"],  # extinction AOD (1/ssa included)
            "scattering_aod440": diag.derived["scattering_aod_440"]}
    ref = {"source": "AERONET V2 almucantar inversion (.ssa/.pfn)", "available": inv is not None,
           "ours": {k: {"value": v[0], "std": v[1]} for k, v in ours.items()}}
    if inv is not None:
        ref.update(time=inv.time.isoformat(), alpha440_870=inv.alpha440_870, tau440=inv.tau440_measured,
                   ssa=inv.ssa, sky_error_pct=inv.sky_error_pct, level=inv.level)
    return ref
