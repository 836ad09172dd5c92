"""What ``atmos-fit image`` with default options retrieves from sky photos (issue 15).

Photos come from the DISORT reference skies (``benchmarks.disort_photos``: an
all-sky fisheye and a pinhole camera, each as a linear EXR and an 8-bit sRGB
PNG). Each photo is fitted by running, as a new user would,

    atmos-fit image PHOTO --scene SCENE --out DIR --force [FIT_ARGS]

in a subprocess (``sys.executable -m fitting.cli``), and its ``result.json``
is compared with the DISORT truth:

* ``d_alpha``: alpha(440/870) = -ln(AOD440 / AOD870) / ln(440 / 870) from the
  fitted ``derived.aod`` minus the truth (1.486 for the v = 3.5 aerosol);
* ``rel_aod550``: fitted AOD(550) / truth - 1;
* wall time per fit (s, the subprocess), reduced chi^2, status, warnings.

Targets (issue 15), over AOD(550) 0.05-0.4 and sun zenith 20-75 deg:
median |d_alpha| <= 0.2 and median |rel_aod550| <= 15 % for linear EXR;
<= 0.3 and <= 25 % for 8-bit sRGB PNG. A failed fit counts as an infinite
error in the medians. The albedo-0.2 case is reported separately.

Usage::

    python -m benchmarks.photo_retrieval [--quick] [--photos DIR] [--fit-args "--free c,v,g"]

Results accumulate per (quick, fit-args) run in
``benchmarks/results/photo_retrieval.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import shlex
import subprocess
import sys
import os
import time

import numpy as np

from benchmarks import disort_photos as dp

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
QUICK_CASES = ["v3.5_aod0.05_sza50", "v3.5_aod0.15_sza20", "v3.5_aod0.4_sza75"]
TARGETS = {"exr": (0.2, 0.15), "png": (0.3, 0.25)}  # (median |d alpha|, median |rel AOD550|)
RETRY_WAIT_S = 120


def alpha_440_870(aod440: float, aod870: float) -> float:
    """Angstrom exponent between 440 and 870 nm from two AODs."""
    return -math.log(aod440 / aod870) / math.log(440.0 / 870.0)


def run_fit(photo: pathlib.Path, scene: pathlib.Path, out: pathlib.Path, fit_args: list[str],
            code: str | None = None, retries: int = 3) -> tuple[dict | None, float, str, int]:
    """Run atmos-fit once (retrying on internal Import/AttributeErrors); (result, wall s, log tail, tries)."""
    cmd = [sys.executable, "-m", "fitting.cli", "image", str(photo), "--scene", str(scene),
           "--out", str(out), "--force", *fit_args]
    for attempt in range(retries + 1):
        t0 = time.perf_counter()
        env = dict(os.environ, PYTHONPATH=code) if code else None
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=code or dp.ASTM_CSV.parents[2], env=env)
        wall = time.perf_counter() - t0
        log = (p.stdout + p.stderr).strip()
        res_path = out / "result.json"
        if p.returncode == 0 and res_path.exists():
            return json.loads(res_path.read_text()), wall, log[-400:], attempt + 1
        internal = "ImportError" in log or "AttributeError" in log or "ModuleNotFoundError" in log
        if not internal or attempt == retries:
            return None, wall, log[-400:], attempt + 1
        print(f"  internal error (package mid-restructure?), retry in {RETRY_WAIT_S} s: {log[-200:]}", flush=True)
        time.sleep(RETRY_WAIT_S)
    return None, 0.0, "", retries + 1


def evaluate(case: str, camera: str, enc: str, photos: pathlib.Path, fits: pathlib.Path,
             fit_args: list[str], code: str | None = None) -> dict:
    """Fit one photo and compare with the truth; one table row."""
    folder = photos / case / camera
    truth = json.loads((folder / "truth.json").read_text())
    out = fits / case / camera / enc
    res, wall, log, tries = run_fit(folder / f"photo.{enc}", folder / f"scene_{enc}.json", out, fit_args, code)
    row = {"case": case, "camera": camera, "encoding": enc, "wall_s": round(wall, 1), "tries": tries,
           "truth_aod550": truth["aod"]["550"], "truth_alpha": truth["angstrom_440_870"],
           "sun_zenith_deg": truth["sun_zenith_deg"]}
    if res is None:
        row.update(ok=False, error=log)
        return row
    aod = {k: v["value"] for k, v in res["derived"]["aod"].items()}
    alpha = alpha_440_870(aod["440"], aod["870"])
    diag = res.get("diagnostics", {})
    mc = res.get("observation", {}).get("model_choice")
    row.update(ok=True, status=res.get("status"), n_steps=res.get("n_steps"),
               fit_wall_time_s=res.get("wall_time_s"), aod550=aod["550"], alpha=alpha,
               d_alpha=alpha - truth["angstrom_440_870"], rel_aod550=aod["550"] / truth["aod"]["550"] - 1.0,
               reduced_chi2=diag.get("reduced_chi2"), warnings=list(diag.get("warnings", [])),
               estimates={k: v.get("value") for k, v in res.get("estimates", {}).items()},
               model_choice=mc.get("chosen", mc) if isinstance(mc, dict) else mc)
    return row


def _commit(code: str | None = None) -> str:
    """The fitter's commit: ``CODE/COMMIT`` for a snapshot (write it there), else the repository's HEAD."""
    if code and (pathlib.Path(code) / "COMMIT").exists():
        return (pathlib.Path(code) / "COMMIT").read_text().strip()
    p = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                       cwd=dp.ASTM_CSV.parents[2])
    return p.stdout.strip()


def _median_abs(rows: list, key: str) -> float:
    vals = [abs(r[key]) if r.get("ok") else math.inf for r in rows]
    return float(np.median(vals)) if vals else math.nan


def summarise(rows: list) -> dict:
    """Medians per encoding (all cameras; target cases only) and per camera x encoding."""
    target = [r for r in rows if r["case"] in dp.TARGET_CASES]
    out = {}
    for enc, (ta, taod) in TARGETS.items():
        groups = {"all": [r for r in target if r["encoding"] == enc]}
        for cam in dp.CAMERAS:
            groups[cam] = [r for r in target if r["encoding"] == enc and r["camera"] == cam]
        for name, g in groups.items():
            if not g:
                continue
            ma, mr = _median_abs(g, "d_alpha"), _median_abs(g, "rel_aod550")
            fin = lambda x: x if math.isfinite(x) else None  # noqa: E731 (JSON has no infinity)
            out[f"{enc}/{name}"] = {"n": len(g), "n_failed": sum(not r["ok"] for r in g),
                                    "median_abs_d_alpha": fin(ma), "median_abs_rel_aod550": fin(mr),
                                    "target_d_alpha": ta, "target_rel_aod550": taod,
                                    "meets": bool(ma <= ta and mr <= taod),
                                    "median_wall_s": float(np.median([r["wall_s"] for r in g]))}
    return out


def _f(x, fmt=".3f"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def markdown(runs: list) -> str:
    """The whole results file: per run, a table per fit and the medians against the targets."""
    lines = ["# Photo retrieval from DISORT skies (issue 15)", "",
             "Generated by `python -m benchmarks.photo_retrieval`; photos by `benchmarks/disort_photos.py` "
             "(DISORT v = 3.5 skies -> fisheye 128x128 / pinhole 160x120 65 deg at elevation 30, azimuth sun+90; "
             "ASTM G173 x CIE 1931 -> linear sRGB via colour-science, no white balance; random exposure, "
             "Poisson-Gaussian noise 20000 e- full well, 5 e- read; linear EXR and 8-bit sRGB PNG). "
             "Truth alpha(440/870) = 1.486. Failed fits count as infinite errors in the medians.", ""]
    for run in runs:
        lines += [f"## {'quick' if run['quick'] else 'full'} run, options: "
                  f"`{run['fit_args'] or '(defaults)'}`", "",
                  f"{run['date']}, {len(run['rows'])} fits, total {run['total_wall_s']:.0f} s, fitter from "
                  f"{run.get('code')} (commit {run.get('code_commit')}); "
                  f"command per fit: `atmos-fit image PHOTO --scene SCENE --out DIR --force {run['fit_args']}`.", "",
                  "| case | camera | enc | AOD550 fit / truth | rel err | alpha | d alpha | red. chi2 | "
                  "status | steps | wall s | warnings |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in run["rows"]:
            if r["ok"]:
                w = "; ".join(r["warnings"])[:160].replace("|", "/") or "-"
                lines.append(f"| {r['case']} | {r['camera']} | {r['encoding']} | {r['aod550']:.4f} / "
                             f"{r['truth_aod550']:.2f} | {100 * r['rel_aod550']:+.1f} % | {r['alpha']:.3f} | "
                             f"{r['d_alpha']:+.3f} | {_f(r['reduced_chi2'], '.3g')} | {r['status']} | "
                             f"{r['n_steps']} | {r['wall_s']:.0f} | {w} |")
            else:
                lines.append(f"| {r['case']} | {r['camera']} | {r['encoding']} | FAILED | | | | | | | "
                             f"{r['wall_s']:.0f} | {r['error'][-120:].replace(chr(10), ' ').replace('|', '/')} |")
        lines += ["", "| target set | n (failed) | median abs d alpha | target | median abs rel AOD550 | "
                      "target | met | median wall s |", "|---|---|---|---|---|---|---|---|"]
        for k, s in run["summary"].items():
            lines.append(f"| {k} | {s['n']} ({s['n_failed']}) | {_f(s['median_abs_d_alpha'])} | "
                         f"{s['target_d_alpha']} | {_f(None if s['median_abs_rel_aod550'] is None else 100 * s['median_abs_rel_aod550'], '.1f')} % | "
                         f"{100 * s['target_rel_aod550']:.0f} % | {'yes' if s['meets'] else 'no'} | "
                         f"{s['median_wall_s']:.0f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 cases x fisheye x {exr, png}")
    ap.add_argument("--photos", default="/tmp/disort_photos", help="photo folder (made if missing)")
    ap.add_argument("--fits", default="/tmp/photo_retrieval_fits", help="fit output folder")
    ap.add_argument("--fit-args", default="", help='extra atmos-fit options, e.g. "--free c,v,g"')
    ap.add_argument("--code", default=None,
                    help="run the fitter from this source tree (PYTHONPATH), e.g. a `git archive HEAD` "
                         "snapshot while the working tree is mid-edit; default: the installed package")
    ap.add_argument("--out-md", default=str(RESULTS / "photo_retrieval.md"))
    ap.add_argument("--out-json", default=str(RESULTS / "photo_retrieval.json"))
    a = ap.parse_args(argv)
    photos = pathlib.Path(a.photos)
    cases = QUICK_CASES if a.quick else dp.TARGET_CASES + dp.EXTRA_CASES
    cameras = ["fisheye"] if a.quick else list(dp.CAMERAS)
    for case in cases:
        for cam in cameras:
            if not (photos / case / cam / "truth.json").exists():
                dp.make_photo(case, cam, photos)
    fit_args = shlex.split(a.fit_args)
    tag = "quick" if a.quick else "full"
    fits = pathlib.Path(a.fits) / (tag + ("_" + "_".join(fit_args).replace("-", "").replace(",", "")
                                          if fit_args else "_defaults"))
    rows, t0 = [], time.perf_counter()
    for case in cases:
        for cam in cameras:
            for enc in ("exr", "png"):
                r = evaluate(case, cam, enc, photos, fits, fit_args, a.code)
                rows.append(r)
                print(f"{case} {cam} {enc}: " + (f"AOD550 {r['aod550']:.4f} ({100 * r['rel_aod550']:+.1f} %), "
                      f"alpha {r['alpha']:.3f} ({r['d_alpha']:+.3f}), chi2r {_f(r['reduced_chi2'], '.3g')}, "
                      f"{r['wall_s']:.0f} s" if r["ok"] else f"FAILED: {r['error'][-200:]}"), flush=True)
    run = {"quick": a.quick, "fit_args": a.fit_args, "code": a.code or "installed package",
           "code_commit": _commit(a.code), "date": time.strftime("%Y-%m-%d %H:%M"),
           "total_wall_s": time.perf_counter() - t0, "rows": rows, "summary": summarise(rows)}
    jpath = pathlib.Path(a.out_json)
    runs = json.loads(jpath.read_text())["runs"] if jpath.exists() else []
    runs = [r for r in runs if (r["quick"], r["fit_args"]) != (a.quick, a.fit_args)] + [run]
    jpath.parent.mkdir(parents=True, exist_ok=True)
    jpath.write_text(json.dumps({"runs": runs}, indent=1, default=float) + "\n")
    pathlib.Path(a.out_md).write_text(markdown(runs))
    for k, s in run["summary"].items():
        ma, mr = s["median_abs_d_alpha"], s["median_abs_rel_aod550"]
        print(f"{k}: median |d alpha| {_f(ma)} (target {s['target_d_alpha']}), "
              f"median |rel AOD550| {_f(None if mr is None else 100 * mr, '.1f')} % (target "
              f"{100 * s['target_rel_aod550']:.0f} %), {'met' if s['meets'] else 'not met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
