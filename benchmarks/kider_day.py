"""Kider et al. 2013-05-27 through the day: every radiance scan fitted with ``fit_spectra``'s defaults.

Each scan's ``.7z`` (``kider-cornell-2013/2013-05-27/RADIANCE``, read with py7zr) becomes a long-format
CSV and a scene (``fitting.kider_to_csv``; the sun from the scan time and the site, the observer at the
estimated 250 m) and is fitted with the defaults (multiple scattering and quadrature chosen against the
all-physics reference, c, v, g free, ssa fixed at 1: without a direct-sun AOD the sky radiance alone does
not separate absorption). Reported per scan: alpha(440/870) and AOD(550) from the fitted AODs, g, the
reduced chi-square and the status, beside the published fit of the same day's scans in Bruneton's
clear-sky-models comparison (libRadtran grid search: Angstrom alpha 0.8, beta 0.04, so AOD(550) =
0.04 x 0.55^-0.8 = 0.065; g 0.7).

Usage:
    python -m benchmarks.kider_day [--limit N]   # writes benchmarks/results/kider_day.{md,json}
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
DAY = SHARED / "kider-cornell-2013" / "2013-05-27" / "RADIANCE"
OUT = pathlib.Path(__file__).resolve().parent / "results"
#: Bruneton's clear-sky-models comparison, libRadtran fit of these scans: Angstrom alpha, beta, g
PUBLISHED = {"alpha": 0.8, "beta": 0.04, "g": 0.7}
PUBLISHED_AOD550 = PUBLISHED["beta"] * 0.55 ** -PUBLISHED["alpha"]


def fit_scan(archive: pathlib.Path, tmp: pathlib.Path) -> dict:
    from fitting import fit_spectra, kider_to_csv

    t0 = time.perf_counter()
    csv_path, scene_path = kider_to_csv(archive, tmp)
    res = fit_spectra(csv_path, scene_path)
    d = res.diagnostics
    return {"scan": archive.name.split(".7z")[0], "status": res.status, "wall_s": round(time.perf_counter() - t0, 1),
            "reduced_chi2": d.reduced_chi2, "model": f"{res.model['geometry']} {res.model['nodes']} nodes, "
            f"{res.model['multiple_scattering']}",
            "alpha": d.derived["angstrom_exponent_440_870"][0], "alpha_std": d.derived["angstrom_exponent_440_870"][1],
            "aod550": d.derived["aod_550"][0], "aod550_std": d.derived["aod_550"][1],
            "g": d.values.get("g"), "g_std": d.std.get("g"), "n_warnings": len(d.warnings)}


def markdown(rows: list) -> str:
    ok = [r for r in rows if "error" not in r]
    L = ["# Kider 2013-05-27 through the day (`python -m benchmarks.kider_day`)", "",
         f"{time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()}-core CPU. `fit_spectra` defaults per scan (c, v, g free; "
         "ssa 1, not identifiable without a direct-sun AOD). Published (Bruneton's clear-sky-models comparison, "
         f"libRadtran grid search over the same scans): alpha {PUBLISHED['alpha']}, beta {PUBLISHED['beta']} "
         f"(AOD(550) {PUBLISHED_AOD550:.3f}), g {PUBLISHED['g']}.", "",
         "| scan (local EDT) | status | model | alpha(440/870) | AOD(550) | g | reduced chi2 | warnings | wall s |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            L.append(f"| {r['scan']} | error: {r['error'][:120]} | | | | | | | |")
            continue
        L.append(f"| {r['scan']} | {r['status']} | {r['model']} | {r['alpha']:.3f} +- {r['alpha_std']:.3f} | "
                 f"{r['aod550']:.4f} +- {r['aod550_std']:.4f} | {r['g']:.3f} | {r['reduced_chi2']:.2f} | "
                 f"{r['n_warnings']} | {r['wall_s']:.0f} |")
    if ok:
        a, t, g = (np.array([r[k] for r in ok]) for k in ("alpha", "aod550", "g"))
        L += ["", f"Over {len(ok)} scans: alpha median {np.median(a):.3f} (range {a.min():.3f} - {a.max():.3f}; "
              f"published {PUBLISHED['alpha']}), AOD(550) median {np.median(t):.4f} ({t.min():.4f} - {t.max():.4f}; "
              f"published {PUBLISHED_AOD550:.3f}), g median {np.median(g):.3f} (published {PUBLISHED['g']}).", ""]
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--limit", type=int, default=None, help="fit only the first N scans")
    a = ap.parse_args(argv)
    archives = sorted(DAY.glob("*.7z"))[: a.limit]
    if not archives:
        print(f"no Kider scans under {DAY}")
        return 2
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="kider_day_"))
    rows = []
    for archive in archives:
        try:
            rows.append(fit_scan(archive, tmp))
        except Exception as e:  # one bad scan is reported, the day goes on
            rows.append({"scan": archive.name, "error": f"{type(e).__name__}: {e}"})
        r = rows[-1]
        print(r["scan"], r.get("error") or f"alpha {r['alpha']:.3f} AOD550 {r['aod550']:.4f} g {r['g']:.3f} "
              f"chi2r {r['reduced_chi2']:.2f} {r['status']} {r['wall_s']} s", flush=True)
        (OUT / "kider_day.json").write_text(json.dumps({"published": PUBLISHED, "rows": rows}, indent=1,
                                                       default=float) + "\n")
        (OUT / "kider_day.md").write_text(markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
