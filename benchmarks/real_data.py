"""Real-data fits: AERONET Haifa almucantar sequences (vs AERONET's own inversion) and the Kider 11:45 scan.

One command writes ``benchmarks/results/real_data.{json,md}``::

    /work/venv/bin/python -m benchmarks.real_data            # everything (~15-20 min on CPU)
    /work/venv/bin/python -m benchmarks.real_data --quick    # the ablation sequence + Kider only

Parts:

* ``ablation``: 2017-09-05T05:46:19Z with the old defaults (single scattering, 5 deg sun cone, no robust
  loss, all 6 channels) and each change of the new defaults in turn (plus ``sos`` vs ``sos-fast``).
* ``aeronet``: every Haifa almucantar sequence of 2017-04, 2017-05 and 2017-09 with an AERONET V2
  inversion, fitted with ``fit_aeronet``'s defaults (observer at the header's 230 m; the direct-sun
  AODs of every Haifa ``.lev15`` file, matched within 10 min, fitted with the radiances, ssa then free);
  ours alpha(440-870), AOD(440) and ssa vs AERONET's alpha440-870, tau440 and ssa440. Targets (issue 14):
  median |d alpha| <= 0.2, median |d tau440| <= 0.03, median |d ssa440| <= 0.05 where direct-sun data exist.
* ``ssa``: the 2017-05 and 2017-09 sequences with an inversion, ``fit_aeronet`` defaults with the aerosol
  single-scattering albedo fixed at 1 (the default), fixed at 0.9, free, and fixed at AERONET's own
  ssa440 (``ssa="aeronet"``: AERONET's product used as an input, a comparison mode). Our AOD440 is the
  extinction AOD (scattering / ssa). Run alone: ``--skip ablation,aeronet,kider`` (parts not run keep
  their previous results in the written files).
* ``kider``: the Kider et al. 2013-05-27 11:45 scan (``examples/kider_to_csv.py``) with and without
  multiple scattering, to compare with Egbert's AERONET values (alpha ~0.9-1.1, tau440 ~0.12, 330 km away).

Needs the shared data (``/work/shared/data/external``, or ``ATMOS_JAX_SHARED``).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

SHARED = pathlib.Path(os.environ.get("ATMOS_JAX_SHARED", "/work/shared/data")) / "external"
AERONET = SHARED / "aeronet-technion-haifa" / "data" / "aeronet"
FILES = ("2017_04/170401_170430_Technion_Haifa_IL.alm", "2017_05/170501_170531_Technion_Haifa_IL.alm",
         "2017_09/170901_170930_Technion_Haifa_IL.alm")
ABLATION = ("2017_09/170901_170930_Technion_Haifa_IL.alm", "2017-09-05T05:46:19Z")
KIDER = SHARED / "kider-cornell-2013" / "extracted" / "2013-05-27___11.45.00"
OUT = pathlib.Path(__file__).resolve().parent / "results"
ALPHA_TOL, AOD_TOL = 0.3, 0.05


def _row(res, wall):
    ref, d = res.reference, res.diagnostics
    ours = ref["ours"]
    row = {"start": res.observation["sequence_start"], "status": res.status, "wall_s": round(wall, 1),
           "cost": res.cost, "reduced_chi2": d.reduced_chi2, "n_values": res.observation["n_values"],
           "alpha": ours["alpha440_870"]["value"], "alpha_std": ours["alpha440_870"]["std"],
           "aod440": ours["aod440"]["value"], "aod440_std": ours["aod440"]["std"],
           "g": d.values.get("g"), "v": d.values.get("v"), "at_bound": list(res.fit_args.free.at_bound(res.theta)),
           "ssa": res.estimates.get("aerosol_ssa"), "ssa_std": d.std.get("aerosol_ssa", 0.0),
           "scat_aod440": d.derived["scattering_aod_440"][0],
           "model": res.model.get("multiple_scattering") if isinstance(res.model, dict) else None}
    row["direct_sun"] = res.observation.get("direct_sun") is not None
    row["ssa440"] = ours.get("ssa440", {}).get("value")
    if ref["available"]:
        ssa440 = ref.get("ssa440", ref["ssa"].get(441))
        row.update(aeronet_alpha=ref["alpha440_870"], aeronet_tau440=ref["tau440"], aeronet_ssa440=ssa440,
                   aeronet_scat_tau440=None if ssa440 is None else ssa440 * ref["tau440"],
                   aeronet_sky_error_pct=ref["sky_error_pct"])
        row["d_alpha"] = row["alpha"] - row["aeronet_alpha"]
        row["d_aod440"] = row["aod440"] - row["aeronet_tau440"]
        row["d_ssa440"] = None if row["ssa440"] is None or ssa440 is None else row["ssa440"] - ssa440
        row["ok_alpha"] = abs(row["d_alpha"]) <= ALPHA_TOL
        row["ok_aod440"] = abs(row["d_aod440"]) <= AOD_TOL
        if row["aeronet_scat_tau440"] is not None:
            row["d_scat_aod440"] = row["aod440"] - row["aeronet_scat_tau440"]
            row["ok_scat_aod440"] = abs(row["d_scat_aod440"]) <= AOD_TOL
    return row


def _fit(q, **kw):
    from fitting import fit_aeronet

    t0 = time.perf_counter()
    (res,) = fit_aeronet(q, **kw)
    return _row(res, time.perf_counter() - t0)


def ablation(quick: bool) -> list:
    import atmos_jax
    from fitting import find_sequence, load_aeronet_sequences

    q = find_sequence(load_aeronet_sequences(AERONET / ABLATION[0]), ABLATION[1])
    old = dict(model=atmos_jax.Model(nodes=8), robust="none", sun_cone_deg=5.0, channels_nm=None)
    ms = atmos_jax.Model(nodes=8, multiple_scattering="sos-fast")
    variants = [
        ("old defaults (SS, 5 deg, no robust, 6 channels)", old),
        ("+ MS sos-fast", dict(old, model=ms)),
        ("+ MS, 10 deg", dict(old, model=ms, sun_cone_deg=10.0)),
        ("+ MS, 10 deg, cauchy (6 channels incl. 1640)", dict(old, model=ms, sun_cone_deg=10.0, robust="cauchy")),
        ("new defaults (MS sos-fast, 10 deg, cauchy, 440-1020)", {}),
        ("new defaults, single scattering", dict(multiple_scattering="none")),
    ]
    if not quick:
        variants += [("new defaults, MS sos", dict(multiple_scattering="sos")),
                     ("new defaults, free c,v (g fixed 0.76)", dict(free="c,v"))]
    out = []
    for name, kw in variants:
        r = _fit(q, **kw)
        r["variant"] = name
        print(f"  {name}: alpha {r['alpha']:.3f} aod440 {r['aod440']:.3f} g {r['g']} ({r['wall_s']} s)", flush=True)
        out.append(r)
    return out


def direct_sun_files() -> list:
    """Every Haifa direct-sun file (the April days lie in ``phase_functions/``, not beside their ``.alm``)."""
    return sorted(AERONET.glob("*/*.lev15")) + sorted((AERONET.parent / "phase_functions").glob("*.lev15"))


def aeronet_all(limit: int | None = None) -> list:
    from fitting import find_direct_sun, fit_aeronet, load_aeronet_sequences

    direct = find_direct_sun(direct_sun_files())
    rows = []
    seqs = [(f, q) for f in FILES for q in load_aeronet_sequences(AERONET / f) if q.inversion is not None][:limit]
    for f in FILES:  # one fit_aeronet call per file: one model choice for its sequences, as the CLI does
        batch = [q for ff, q in seqs if ff == f]
        if not batch:
            continue
        t0 = time.perf_counter()
        results = fit_aeronet(batch, direct=direct)
        wall = (time.perf_counter() - t0) / len(batch)
        for res in results:
            r = _row(res, wall)
            r["file"] = f
            rows.append(r)
            print(f"  {r['start']}: alpha {r['alpha']:.3f} vs {r['aeronet_alpha']:.3f}, aod440 {r['aod440']:.3f} "
                  f"vs {r['aeronet_tau440']:.3f}, ssa {_f(r['ssa440'])} vs {_f(r['aeronet_ssa440'])} "
                  f"(direct {r['direct_sun']}) {r['status'][:9]} {r['wall_s']} s/sequence", flush=True)
    return rows


SSA_FILES = ("2017_05/170501_170531_Technion_Haifa_IL.alm", "2017_09/170901_170930_Technion_Haifa_IL.alm")
SSA_VARIANTS = (("ssa 1 (default)", None), ("ssa 0.9", 0.9), ("ssa free", "free"),
                ("ssa = AERONET ssa440 (input)", "aeronet"))


def ssa_variants() -> list:
    from fitting import load_aeronet_sequences

    rows = []
    seqs = [(f, q) for f in SSA_FILES for q in load_aeronet_sequences(AERONET / f) if q.inversion is not None]
    for name, ssa in SSA_VARIANTS:
        for f, q in seqs:
            r = _fit(q, ssa=ssa)
            r.update(file=f, variant=name)
            rows.append(r)
            print(f"  {name} {r['start'][:19]}: ssa {_f(r['ssa'])} alpha {r['alpha']:.3f} vs {r['aeronet_alpha']:.3f}, "
                  f"aod440 {r['aod440']:.3f} vs {r['aeronet_tau440']:.3f} ({r['status'][:9]}, {r['wall_s']} s)",
                  flush=True)
    return rows


def ssa_summary(rows: list) -> list:
    out = []
    for name, _ in SSA_VARIANTS:
        for grp, prefix in (("2017-05-19", "2017-05"), ("2017-09", "2017-09")):
            sel = [r for r in rows if r["variant"] == name and r["start"].startswith(prefix)]
            if not sel:
                continue
            out.append({"variant": name, "group": grp, "n": len(sel),
                        "n_converged": sum(r["status"].startswith("converged") for r in sel),
                        "ok_alpha": sum(r["ok_alpha"] for r in sel), "ok_aod440": sum(r["ok_aod440"] for r in sel),
                        "median_d_alpha": float(np.median([r["d_alpha"] for r in sel])),
                        "median_abs_d_alpha": float(np.median([abs(r["d_alpha"]) for r in sel])),
                        "median_d_aod440": float(np.median([r["d_aod440"] for r in sel])),
                        "median_abs_d_aod440": float(np.median([abs(r["d_aod440"]) for r in sel])),
                        "median_ssa": float(np.median([r["ssa"] for r in sel])),
                        "median_aeronet_ssa440": float(np.median([r["aeronet_ssa440"] for r in sel
                                                                  if r["aeronet_ssa440"] is not None]))})
    return out


def kider() -> list:
    import atmos_jax
    from fitting import fit_spectra, kider_to_csv

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="kider_"))
    csv_path, scene_path = kider_to_csv(KIDER, tmp)
    out = []
    for name, kw in (("single scattering (old default)", dict(model=atmos_jax.Model(nodes=8))),
                     ("MS sos-fast (new default)", {}),
                     ("MS sos-fast, cauchy, 10 deg", dict(robust="cauchy", sun_cone_deg=10.0))):
        t0 = time.perf_counter()
        res = fit_spectra(csv_path, scene_path, **kw)
        d = res.diagnostics
        r = {"variant": name, "status": res.status, "wall_s": round(time.perf_counter() - t0, 1),
             "cost": res.cost, "reduced_chi2": d.reduced_chi2,
             "alpha": d.derived["angstrom_exponent_440_870"][0], "alpha_std": d.derived["angstrom_exponent_440_870"][1],
             "aod440": d.derived["aod_440"][0], "aod440_std": d.derived["aod_440"][1],
             "g": d.values.get("g"), "v": d.values.get("v"), "at_bound": list(res.fit_args.free.at_bound(res.theta))}
        print(f"  kider {name}: alpha {r['alpha']:.3f} aod440 {r['aod440']:.3f} v {r['v']:.3f} {r['status']}",
              flush=True)
        out.append(r)
    return out


def _f(x, fmt=".3f"):
    return "-" if x is None else format(x, fmt)


def _variant_row(r: dict) -> str:
    """One fit variant as a table row: variant, status, alpha, AOD440, g, v, reduced chi2."""
    return (f"| {r['variant']} | {r['status'][:24]} | {_f(r['alpha'])} ± {_f(r['alpha_std'])} | "
            f"{_f(r['aod440'])} ± {_f(r['aod440_std'])} | {_f(r['g'])} | {_f(r['v'])} | "
            f"{_f(r['reduced_chi2'], '.1f')} |")


def markdown(res: dict) -> str:
    L = ["# Real-data fits", "", f"Command: `{res['command']}`; {res['date']}; total {res['wall_s']:.0f} s (CPU).", ""]
    if res.get("ablation"):
        L += ["## Ablation: Haifa 2017-09-05T05:46:19Z (AERONET alpha 1.028, tau440 0.336, ssa440 0.888)", "",
              "| variant | status | alpha | AOD440 | g | v | red. chi2 | s |", "|---|---|---|---|---|---|---|---|"]
        L += [_variant_row(r) + f" {r['wall_s']} |" for r in res["ablation"]]
        L.append("")
    rows = res.get("aeronet") or []
    if rows:
        L += ["## AERONET Haifa sequences with a V2 inversion (fit_aeronet defaults)", "",
              "Observer at 230 m (header elev=); direct-sun AOD (Haifa .lev15, nearest within 10 min, sigma 0.01) "
              "fitted with the radiances where one matched, ssa then free; ours AOD440 is the extinction AOD; "
              "`ssa·tau` = AERONET ssa440 × tau440.", "",
              "| start (UTC) | status | direct | ours alpha | AERONET alpha | Δalpha | ours AOD440 | AERONET tau440 | "
              "ΔAOD | ours ssa | AERONET ssa440 | g | red. chi2 |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            L.append(f"| {r['start'][:19]} | {r['status'][:9]} | {'yes' if r.get('direct_sun') else 'no'} | "
                     f"{_f(r['alpha'])} ± {_f(r['alpha_std'])} | "
                     f"{_f(r['aeronet_alpha'])} | {_f(r['d_alpha'], '+.2f')} | {_f(r['aod440'])} ± "
                     f"{_f(r['aod440_std'])} | {_f(r['aeronet_tau440'])} | "
                     f"{_f(r['d_aod440'], '+.3f')} | {_f(r.get('ssa440'))} | {_f(r.get('aeronet_ssa440'))} | "
                     f"{_f(r['g'], '.2f')} | {_f(r['reduced_chi2'], '.1f')} |")
        L += ["", "| group | n | converged | direct-sun | median abs Δalpha (target 0.2) | median abs ΔAOD440 "
              "(target 0.03) | median abs Δssa440, direct-sun (target 0.05) | median Δalpha | median ΔAOD |",
              "|---|---|---|---|---|---|---|---|---|"]
        for name, sel in res["summary"].items():
            L.append(f"| {name} | {sel['n']} | {sel.get('n_converged', '-')} | {sel.get('n_direct', '-')} | "
                     f"{_f(sel.get('median_abs_d_alpha'))} | {_f(sel.get('median_abs_d_aod440'))} | "
                     f"{_f(sel.get('median_abs_d_ssa440'))} | "
                     f"{_f(sel['median_d_alpha'], '+.2f')} | {_f(sel['median_d_aod440'], '+.3f')} |")
        L.append("")
    if res.get("ssa"):
        L += ["## Aerosol single-scattering albedo: Haifa 2017-05 and 2017-09 (fit_aeronet defaults otherwise)", "",
              "AOD440 is the extinction AOD (scattering / ssa). `ssa = AERONET ssa440` fixes ssa to AERONET's own "
              "retrieval: it uses AERONET's product as an input (comparison mode, not an independent retrieval).", "",
              "| variant | group | n | converged | median ssa (AERONET) | alpha within 0.3 | AOD440 within 0.05 | "
              "median Δalpha | median abs Δalpha | median ΔAOD440 | median abs ΔAOD440 |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for g in res["ssa_summary"]:
            L.append(f"| {g['variant']} | {g['group']} | {g['n']} | {g['n_converged']} | {_f(g['median_ssa'])} "
                     f"({_f(g['median_aeronet_ssa440'])}) | {g['ok_alpha']} | {g['ok_aod440']} | "
                     f"{_f(g['median_d_alpha'], '+.2f')} | {_f(g['median_abs_d_alpha'], '.2f')} | "
                     f"{_f(g['median_d_aod440'], '+.3f')} | {_f(g['median_abs_d_aod440'], '.3f')} |")
        L += ["", "| variant | start (UTC) | status | ssa | alpha | AERONET alpha | AOD440 | AERONET tau440 | "
              "scat. AOD440 | AERONET ssa·tau |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in res["ssa"]:
            ssa_txt = _f(r["ssa"]) + (f" ± {_f(r['ssa_std'])}" if r.get("ssa_std") else "")
            L.append(f"| {r['variant']} | {r['start'][:19]} | {r['status'][:9]} | {ssa_txt} | {_f(r['alpha'])} ± "
                     f"{_f(r['alpha_std'])} | {_f(r['aeronet_alpha'])} | {_f(r['aod440'])} ± {_f(r['aod440_std'])} | "
                     f"{_f(r['aeronet_tau440'])} | {_f(r['scat_aod440'])} | {_f(r['aeronet_scat_tau440'])} |")
        L.append("")
    if res.get("kider"):
        L += ["## Kider 2013-05-27 11:45 (Egbert AERONET, 330 km: alpha ~0.9-1.1, tau440 ~0.12)", "",
              "| variant | status | alpha | AOD440 | g | v | red. chi2 |", "|---|---|---|---|---|---|---|"]
        L += [_variant_row(r) for r in res["kider"]]
        L.append("")
    return "\n".join(L)


def summarise(rows: list) -> dict:
    groups = {"all": rows, "2017-09 (fine/mixed)": [r for r in rows if r["start"].startswith("2017-09")],
              "2017-05-19": [r for r in rows if r["start"].startswith("2017-05")],
              "2017-04-22 (dust)": [r for r in rows if r["start"].startswith("2017-04")]}
    out = {}
    for name, sel in groups.items():
        if not sel:
            continue
        out[name] = {"n": len(sel), "ok_alpha": sum(r["ok_alpha"] for r in sel),
                     "ok_aod440": sum(r["ok_aod440"] for r in sel),
                     "ok_scat_aod440": sum(r.get("ok_scat_aod440", False) for r in sel),
                     "median_d_alpha": float(np.median([r["d_alpha"] for r in sel])),
                     "median_d_aod440": float(np.median([r["d_aod440"] for r in sel])),
                     "median_abs_d_alpha": float(np.median([abs(r["d_alpha"]) for r in sel])),
                     "median_abs_d_aod440": float(np.median([abs(r["d_aod440"]) for r in sel])),
                     "n_direct": sum(bool(r.get("direct_sun")) for r in sel),
                     "median_abs_d_ssa440": _median_abs([r.get("d_ssa440") for r in sel if r.get("direct_sun")]),
                     "n_converged": sum(r["status"].startswith("converged") for r in sel)}
    return out


def _median_abs(values) -> float | None:
    vals = [abs(v) for v in values if v is not None]
    return float(np.median(vals)) if vals else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the ablation sequence and Kider")
    ap.add_argument("--skip", default="", help="comma-separated parts to skip: ablation,aeronet,ssa,kider")
    ap.add_argument("--limit", type=int, default=None, help="fit only the first N AERONET sequences (a quick check)")
    a = ap.parse_args(argv)
    skip = {s.strip() for s in a.skip.split(",") if s.strip()}
    if not AERONET.is_dir():
        print(f"no shared data at {AERONET}")
        return 2
    t0 = time.perf_counter()
    res = {"command": "python -m benchmarks.real_data" + (" --quick" if a.quick else "")
           + (f" --skip {a.skip}" if skip else "") + (f" --limit {a.limit}" if a.limit else ""),
           "date": time.strftime("%Y-%m-%d %H:%M")}
    if "ablation" not in skip:
        print("ablation ...", flush=True)
        res["ablation"] = ablation(a.quick)
    if not a.quick and "aeronet" not in skip:
        print("AERONET sequences ...", flush=True)
        res["aeronet"] = aeronet_all(a.limit)
        res["summary"] = summarise(res["aeronet"])
    if not a.quick and "ssa" not in skip:
        print("ssa variants ...", flush=True)
        res["ssa"] = ssa_variants()
        res["ssa_summary"] = ssa_summary(res["ssa"])
    if "kider" not in skip:
        print("Kider ...", flush=True)
        res["kider"] = kider()
    res["wall_s"] = time.perf_counter() - t0
    OUT.mkdir(parents=True, exist_ok=True)
    old_path = OUT / "real_data.json"
    if skip and old_path.exists():  # parts not run keep their previous results
        old = json.loads(old_path.read_text())
        kept = [k for k in ("ablation", "aeronet", "summary", "ssa", "ssa_summary", "kider") if k not in res and k in old]
        res.update({k: old[k] for k in kept})
        if kept:
            res["command"] += f" (kept from {old.get('command', 'the previous run')}, {old.get('date')}: {', '.join(kept)})"
    (OUT / "real_data.json").write_text(json.dumps(res, indent=1, default=float))
    (OUT / "real_data.md").write_text(markdown(res))
    print(markdown(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
