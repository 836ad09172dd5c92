"""Residual structure of a fit: binned residuals, their significant bins and the pattern they point at.

Used by :func:`fitting._fit_quality.assess_fit`.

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

The words: :func:`structure_sentence` says where the fit misses, :func:`likely_causes` what most likely
causes the pattern.
"""

from __future__ import annotations

import numpy as np

__all__ = ["residual_structure", "bin_table", "structure_sentence", "likely_causes", "SCATTERING_BINS_DEG",
           "ZENITH_BINS_DEG", "AZIMUTH_BINS_DEG", "Z_LIMIT", "REL_LIMIT", "MIN_BIN", "COLOUR_SHARE", "LIKELY_CAUSES"]

SCATTERING_BINS_DEG = (0.0, 10.0, 20.0, 40.0, 70.0, 110.0, 180.0)
ZENITH_BINS_DEG = (0.0, 30.0, 60.0, 75.0, 90.0)
AZIMUTH_BINS_DEG = (-180.0, -90.0, 0.0, 90.0, 180.0)
Z_LIMIT = 4.0
REL_LIMIT = 0.02
MIN_BIN = 10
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


def structure_sentence(st: dict, pattern: str | None) -> str:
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


def likely_causes(pattern: str | None) -> str:
    """'most likely <cause>; else ...' for a pattern that points at one cause, else the plain list."""
    order = {"colour": ["colour", "geometry", "clouds", "model"],
             "geometry": ["geometry", "clouds", "colour", "model"]}.get(pattern, ["geometry", "colour", "clouds",
                                                                                   "model"])
    if pattern in ("colour", "geometry"):
        return f"most likely {LIKELY_CAUSES[order[0]]}; else {', '.join(CAUSE_WORDS[k] for k in order[1:])}"
    return ("likely causes: " + ", ".join(LIKELY_CAUSES[k] for k in order[:-1]) + ", or "
            + LIKELY_CAUSES[order[-1]])
