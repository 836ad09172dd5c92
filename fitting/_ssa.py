"""The aerosol single-scattering albedo option of the fits (``ssa=`` / ``--ssa``).

``aerosol_ssa`` (``atmos_jax.Params.aerosol_ssa``) is fixed at 1 by default (no
absorption). ``ssa=0.9`` (or ``fixed={"ssa": 0.9}``) fixes it, ``ssa="free"``
(or ``ssa`` / ``aerosol_ssa`` in ``free``) fits it in [0.5, 1]; ``fit_aeronet``
also takes ``ssa="aeronet"`` (AERONET's own ssa440 from the matched inversion:
a comparison mode that uses AERONET's product as an input); with a direct-sun AOD matched to an
AERONET sequence ``fit_aeronet`` frees ssa when ``ssa`` is None (the extinction is then measured,
so the sky's brightness separates ssa from the AOD). The reported AOD
is always the extinction AOD (scattering / ssa); with ssa = 1 it equals the
scattering AOD that sky radiance measures.

Example:
    >>> apply_ssa(0.9, ("c", "v"), None)
    (('c', 'v'), {'aerosol_ssa': 0.9}, 'ssa fixed at 0.9')
"""

from __future__ import annotations

from ._errors import InputError
from ._parameters import BOUNDS, DEFAULT_FIXED, canonical_values, parse_free

__all__ = ["apply_ssa", "aeronet_ssa"]


def apply_ssa(ssa, free: tuple, fixed: dict | None) -> tuple[tuple, dict | None, str | None]:
    """(free, fixed, note) with the ``ssa`` option applied.

    ``ssa``: None (keep ``free`` / ``fixed``: aerosol_ssa fixed at ``fixed["aerosol_ssa"]`` or 1), a
    number in (0, 1] (fixed there), or ``"free"`` (added to the free set, box [0.5, 1]).

    Raises:
        InputError: another word, a number outside (0, 1], or a fixed ssa while ``free`` names it.
    """
    free = parse_free(free)
    fixed = None if fixed is None else canonical_values(fixed)
    if ssa is None:
        return free, fixed, None
    if isinstance(ssa, str):
        word = ssa.strip().lower()
        if word == "free":
            lo, hi = BOUNDS["aerosol_ssa"]
            return parse_free(free + (("aerosol_ssa",) if "aerosol_ssa" not in free else ())), fixed, \
                f"ssa free (box {lo:g}..{hi:g})"
        try:
            ssa = float(word)
        except ValueError:
            raise InputError(f"ssa {ssa!r} is neither a number nor 'free'",
                             "give a single-scattering albedo in (0, 1], e.g. 0.9, or 'free'") from None
    ssa = float(ssa)
    if not (0.0 < ssa <= 1.0):
        raise InputError(f"ssa {ssa:g} is outside (0, 1]", "give a single-scattering albedo in (0, 1], e.g. 0.9")
    if "aerosol_ssa" in free:
        raise InputError(f"ssa is both fixed ({ssa:g}) and free", "drop ssa from the free list, or give ssa free")
    return free, dict(fixed or {}, aerosol_ssa=ssa), f"ssa fixed at {ssa:g}"


def aeronet_ssa(ssa, sequence, free, fixed, notes: list):
    """(free, fixed, ssa source in words) for ``fit_aeronet``'s ``ssa`` option on one sequence."""
    free = parse_free(free)
    if isinstance(ssa, str) and ssa.strip().lower() == "aeronet":
        inv = sequence.inversion
        value = None if inv is None else inv.ssa440
        if value is None:
            notes.append("ssa=aeronet but no AERONET inversion (ssa440) matched this sequence: ssa fixed at 1")
            return free, dict(canonical_values(fixed), aerosol_ssa=1.0), \
                "default 1 (ssa=aeronet asked, no AERONET ssa440 matched)"
        if "aerosol_ssa" in free:
            raise InputError("ssa is both free and fixed to AERONET's ssa440", "drop ssa from the free list")
        notes.append(f"ssa fixed at AERONET's own ssa440 = {value:.3f} of the inversion at {inv.time.isoformat()}: "
                     "AERONET's product is used as an INPUT (comparison mode, not an independent retrieval)")
        return free, dict(canonical_values(fixed), aerosol_ssa=float(value)), \
            "AERONET inversion ssa440 (input from AERONET's product)"
    free, fixed_q, note = apply_ssa(ssa, free, fixed)
    if note:
        notes.append(note)
    if "aerosol_ssa" in free:
        return free, fixed_q, "fitted"
    value = float((fixed_q or {}).get("aerosol_ssa", DEFAULT_FIXED["aerosol_ssa"]))
    return free, fixed_q, f"fixed {value:g}" + (" (default: no absorption; AOD = scattering AOD)"
                                                if ssa is None and value == 1.0 else "")
