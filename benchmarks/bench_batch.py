"""Many skies: ``atmos-fit batch`` against separate ``atmos-fit image`` processes.

Renders N (default 100) same-shaped 128 x 128 all-sky fisheye photos (AOD(550) 0.06-0.35,
v 3.0-3.6, sun zenith 45-58 deg, azimuths 90-180 deg: one sun-zenith band, so one group;
2 % noise, exposure 25) and fits them

* as separate processes: ``atmos-fit image`` on the first few photos (default 3) in fresh
  processes, the first with an empty persistent compilation cache, the others with the cache it
  filled; the cost of N separate processes is extrapolated as first + (N - 1) x the mean of the
  others (generous to the baseline: every later process is assumed to find a warm cache);
* as one batch: ``atmos-fit batch MANIFEST --workers W`` in a fresh process with an empty cache,
  for W = 0 (in-process), 1 and 2 Dask workers;
* one by one in one process (``fitting.fit_image``, the reference for the equality check: every
  estimate of the batch equal to the single-item fit within 1e-3 relative or 0.1 sigma).

The model is modest so the benchmark runs in minutes on a 2-core VM: ``--model fast``
(spherical, 6 view nodes, 8 colour bands) with single scattering (``--multiple-scattering none``);
the photos are rendered with the same model. Free parameters: the defaults (c, v, g: the aureole
is in view). The projected site-year: one frame every 30 s for 12 h a day, 525,600 frames.

``--aeronet``: instead, one ``atmos-fit batch`` over the shared AERONET Technion Haifa almucantar
files (2017-04, 2017-05, 2017-09; every sequence with an AERONET inversion: ``sequences=inversion``)
with ``fit_aeronet``'s defaults, and the table against AERONET's inversions (alpha 440-870, tau440,
ssa440) as a figure: ``benchmarks/results/batch_aeronet.{md,png}``.

Usage:
    python -m benchmarks.bench_batch [--n 100] [--baseline 3] [--workers 0,1,2]
    # writes benchmarks/results/batch.md and batch.json
    python -m benchmarks.bench_batch --aeronet [--workers 0]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
CAMERA = {"model": "fisheye-equidistant", "width": 128, "height": 128, "cx": 64.0, "cy": 64.0, "radius_px": 64.0}
FIT_FLAGS = ["--model", "fast", "--multiple-scattering", "none"]
EXPOSURE, REL_NOISE = 25.0, 0.02
FRAMES_PER_SITE_YEAR = 2 * 60 * 12 * 365


def make_photos(folder: pathlib.Path, n: int) -> pathlib.Path:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import atmos_jax as aj
    import fitting

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(12)
    model = fitting.model_from_name("fast").replace(spectral="linear-srgb", solar="astm-g173")
    cam = aj.camera_from_dict(CAMERA)
    render = jax.jit(lambda sun, p: aj.render(cam, sun, p, model))
    rows = ["id,kind,data,scene,time"]
    truth = {}
    for k in range(n):
        aod, v = rng.uniform(0.06, 0.35), rng.uniform(3.0, 3.6)
        zen, azi = rng.uniform(45.0, 58.0), rng.uniform(90.0, 180.0)
        c = aod / float(fitting.aod_per_unit_c(v, aj.Params().K))
        clean = np.asarray(render(aj.sun_direction(zen, azi), aj.Params(c=c, v=v))) * EXPOSURE
        noisy = clean * (1.0 + REL_NOISE * rng.standard_normal(clean.shape))
        name = f"frame{k:03d}"
        aj.write_exr(folder / f"{name}.exr", noisy, overwrite=True)
        (folder / f"{name}.json").write_text(json.dumps({"sun": {"zenith_deg": zen, "azimuth_deg": azi},
                                                         "camera": CAMERA, "color": {"space": "linear-srgb"}}))
        t = f"2024-06-01T{8 + k * 30 // 3600:02d}:{(k * 30 // 60) % 60:02d}:{k * 30 % 60:02d}Z"
        rows.append(f"{name},image,{name}.exr,{name}.json,{t}")
        truth[name] = {"aod550": aod, "v": v, "sun_zenith_deg": zen}
    (folder / "frames.csv").write_text("\n".join(rows) + "\n")
    (folder / "truth.json").write_text(json.dumps(truth, indent=1))
    return folder / "frames.csv"


def _run(cmd, cache) -> float:
    env = dict(os.environ, ATMOS_JAX_CACHE=str(cache))
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed: {done.stderr[-1500:]}")
    return wall


def separate_processes(folder, n_base, work) -> list:
    cache = work / "cache-separate"
    shutil.rmtree(cache, ignore_errors=True)
    walls = []
    for k in range(n_base):
        name = f"frame{k:03d}"
        walls.append(_run([sys.executable, "-m", "fitting.cli", "image", str(folder / f"{name}.exr"), "--scene",
                           str(folder / f"{name}.json"), "--out", str(work / "separate" / name), "--force",
                           *FIT_FLAGS], cache))
        print(f"  separate process {k}: {walls[-1]:.1f} s", flush=True)
    return walls


def batch_process(manifest, workers, work) -> tuple[float, pathlib.Path]:
    cache = work / f"cache-batch-{workers}"
    shutil.rmtree(cache, ignore_errors=True)
    out = work / f"batch-w{workers}"
    shutil.rmtree(out, ignore_errors=True)
    wall = _run([sys.executable, "-m", "fitting.cli", "batch", str(manifest), "--out", str(out), "--workers",
                 str(workers), "--no-progress", *FIT_FLAGS], cache)
    print(f"  batch, {workers} workers: {wall:.1f} s", flush=True)
    return wall, out


def single_fits(folder, names) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import fitting

    out, t0 = {}, time.perf_counter()
    for name in names:
        r = fitting.fit_image(str(folder / f"{name}.exr"), str(folder / f"{name}.json"), model="fast",
                              multiple_scattering="none")
        out[name] = {n: (r.diagnostics.values[n], r.diagnostics.std[n]) for n in r.free}
        out[name].update({k: r.diagnostics.derived[k] for k in ("aod_550", "angstrom_exponent_440_870")})
    wall = time.perf_counter() - t0
    print(f"  {len(names)} single fits in one process: {wall:.1f} s", flush=True)
    return out, wall


def compare(batch_out: pathlib.Path, singles: dict) -> dict:
    worst_rel, worst_sigma, n_ok, n = 0.0, 0.0, 0, 0
    for name, ref in singles.items():
        res = json.loads((batch_out / name / "result.json").read_text())
        got = {k: (res["estimates"][k]["value"], res["estimates"][k]["std"]) for k in res["free"]}
        got["aod_550"] = (res["derived"]["aod"]["550"]["value"], res["derived"]["aod"]["550"]["std"])
        got["angstrom_exponent_440_870"] = (res["derived"]["angstrom_exponent_440_870"]["value"],
                                            res["derived"]["angstrom_exponent_440_870"]["std"])
        for k, (v, s) in ref.items():
            n += 1
            rel = abs(got[k][0] - v) / max(abs(v), 1e-300)
            sig = abs(got[k][0] - v) / s if s > 0 else float("inf")
            worst_rel, worst_sigma = max(worst_rel, rel), max(worst_sigma, sig)
            n_ok += rel <= 1e-3 or sig <= 0.1
    return {"n_values": n, "n_equal": n_ok, "worst_rel": worst_rel, "worst_sigma": worst_sigma}


AERONET_DIR = pathlib.Path(os.environ.get("ATMOS_JAX_SHARED", "/work/shared/data")) / "external" / \
    "aeronet-technion-haifa" / "data" / "aeronet"
AERONET_FILES = ("2017_04/170401_170430_Technion_Haifa_IL.alm", "2017_05/170501_170531_Technion_Haifa_IL.alm",
                 "2017_09/170901_170930_Technion_Haifa_IL.alm")


def aeronet_batch(work: pathlib.Path, outdir: pathlib.Path, workers: int) -> int:
    import pandas as pd

    work.mkdir(parents=True, exist_ok=True)
    # every Haifa direct-sun file (the April days lie in phase_functions/, not beside their .alm), as
    # benchmarks.real_data gives them
    direct = ";".join(str(p) for p in sorted(AERONET_DIR.glob("*/*.lev15"))
                      + sorted((AERONET_DIR.parent / "phase_functions").glob("*.lev15")))
    rows = ["id,kind,data,scene,sequences,direct"]
    for f in AERONET_FILES:
        rows.append(f"haifa-{f[:7]},aeronet,{AERONET_DIR / f},,inversion,{direct}")
    manifest = work / "aeronet.csv"
    manifest.write_text("\n".join(rows) + "\n")
    out = work / "batch-aeronet"
    shutil.rmtree(out, ignore_errors=True)
    wall = _run([sys.executable, "-m", "fitting.cli", "batch", str(manifest), "--out", str(out), "--workers",
                 str(workers), "--no-progress"], work / "cache-aeronet")
    table = pd.read_csv(out / "results.csv")
    ok = table[table["status"] != "error"]
    pairs = [("angstrom_exponent_440_870", "aeronet_alpha440_870", "alpha (440-870)"),
             ("aod_440", "aeronet_tau440", "AOD / tau (440 nm)"), ("aerosol_ssa", "aeronet_ssa440", "ssa (440 nm)")]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    lines = ["# Batch: AERONET Technion Haifa almucantars (every sequence with an inversion)", "",
             f"`atmos-fit batch` over {len(AERONET_FILES)} files, `fit_aeronet` defaults, --workers {workers}: "
             f"{len(ok)} of {len(table)} sequences fitted in {wall:.0f} s (one process, empty compile cache).", "",
             "| quantity | n | median ours - AERONET | median abs |", "|---|---|---|---|"]
    for ax, (ours, ref, label) in zip(axes, pairs):
        sub = ok[[ours, f"{ours}_std", ref]].dropna()
        ax.errorbar(sub[ref], sub[ours], yerr=sub[f"{ours}_std"], fmt="o", ms=4, capsize=2)
        lo, hi = float(min(sub[ref].min(), sub[ours].min())), float(max(sub[ref].max(), sub[ours].max()))
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
        ax.set_xlabel(f"AERONET {label}")
        ax.set_ylabel(f"atmos-fit {label}")
        d = sub[ours] - sub[ref]
        lines.append(f"| {label} | {len(sub)} | {d.median():+.3f} | {d.abs().median():.3f} |")
    fig.tight_layout()
    outdir.mkdir(parents=True, exist_ok=True)
    fig.savefig(outdir / "batch_aeronet.png", dpi=110)
    n_free = int(ok["aerosol_ssa_free"].astype(str).str.lower().isin(["true", "1", "1.0"]).sum())
    lines += ["", f"The manifest's `direct` column gives every Haifa direct-sun file (`.lev15`); ssa is fitted where a "
              f"direct-sun AOD matched the sequence ({n_free} of {len(ok)}) and fixed at 1 elsewhere, so those rows "
              "compare a fixed value.", "", "![ours vs AERONET](batch_aeronet.png)"]
    (outdir / "batch_aeronet.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--aeronet", action="store_true", help="the AERONET Haifa batch instead of the photos")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--baseline", type=int, default=3)
    ap.add_argument("--workers", default="0,1,2")
    ap.add_argument("--work", default="/tmp/atmos-bench-batch")
    ap.add_argument("--out", default=str(HERE / "results"))
    a = ap.parse_args(argv)
    work = pathlib.Path(a.work)
    if a.aeronet:
        return aeronet_batch(work, pathlib.Path(a.out), int(a.workers.split(",")[0]))
    t0 = time.perf_counter()
    manifest = make_photos(work / "photos", a.n)
    print(f"rendered {a.n} photos in {time.perf_counter() - t0:.1f} s", flush=True)
    walls = separate_processes(work / "photos", a.baseline, work)
    sep_total = walls[0] + (a.n - 1) * (sum(walls[1:]) / max(len(walls) - 1, 1) if len(walls) > 1 else walls[0])
    runs = {}
    for w in [int(x) for x in a.workers.split(",")]:
        wall, out = batch_process(manifest, w, work)
        import pandas as pd

        table = pd.read_csv(out / "results.csv")
        runs[w] = {"wall_s": wall, "fits_per_s": a.n / wall, "n_fitted": int((table["status"] != "error").sum()),
                   "median_item_wall_s": float(table["wall_time_s"].median()), "out": str(out)}
    singles, singles_wall = single_fits(work / "photos", [f"frame{k:03d}" for k in range(a.n)])
    equal = {w: compare(pathlib.Path(r["out"]), singles) for w, r in runs.items()}
    summary = {"n": a.n, "separate_walls_s": walls, "separate_total_extrapolated_s": sep_total,
               "batch": runs, "single_loop_wall_s": singles_wall, "equality": equal, "flags": FIT_FLAGS, "cpus": os.cpu_count(),
               "load_average_at_end": os.getloadavg()}
    outdir = pathlib.Path(a.out)
    outdir.mkdir(parents=True, exist_ok=True)
    (outdir / "batch.json").write_text(json.dumps(summary, indent=1) + "\n")
    (outdir / "batch.md").write_text(report(summary) + "\n")
    print(report(summary))
    return 0


def report(s: dict) -> str:
    n = s["n"]
    sep_rate = n / s["separate_total_extrapolated_s"]
    lines = [f"# Batch fitting: {n} same-shaped 128x128 photos", "",
             f"Machine: {s['cpus']} CPU cores (a shared VM; load average at the end "
             f"{', '.join(f'{x:.1f}' for x in s['load_average_at_end'])}). Model: `{' '.join(s['flags'])}` "
             "(spherical, 6 nodes, 8 colour bands, single scattering), default free set (c, v, g), "
             "4096-pixel budget. `python -m benchmarks.bench_batch`.", "",
             "| run | wall s | fits / s | speed-up vs separate processes |", "|---|---|---|---|",
             f"| {len(s['separate_walls_s'])} separate `atmos-fit image` processes, measured | "
             f"{' / '.join(f'{w:.1f}' for w in s['separate_walls_s'])} (first: empty cache) | | |",
             f"| {n} separate processes, extrapolated (first + {n - 1} x later) | "
             f"{s['separate_total_extrapolated_s']:.0f} | {sep_rate:.3f} | 1 |"]
    for w, r in s["batch"].items():
        where = "in-process" if int(w) == 0 else f"{w} Dask workers"
        lines.append(f"| `atmos-fit batch --workers {w}` ({where}), one fresh process, empty cache | "
                     f"{r['wall_s']:.1f} | {r['fits_per_s']:.3f} | {r['fits_per_s'] / sep_rate:.1f}x |")
    if s.get("single_loop_wall_s"):
        loop = s["single_loop_wall_s"]
        lines.append(f"| a Python loop of `fitting.fit_image` in one process (no outputs written; the equality "
                     f"reference, run after the batches: warm in-process caches) | {loop:.1f} | {n / loop:.3f} | "
                     f"{n / loop / sep_rate:.1f}x |")
    lines += ["", "Equality with the single-item fit (`fitting.fit_image`, same model and free set; estimates "
              "c, v, g, AOD(550), alpha(440/870)):", "",
              "| run | values within 1e-3 rel or 0.1 sigma | worst relative | worst in sigma |", "|---|---|---|---|"]
    for w, e in s["equality"].items():
        lines.append(f"| workers {w} | {e['n_equal']} / {e['n_values']} | {e['worst_rel']:.2e} | "
                     f"{e['worst_sigma']:.2e} |")
    per_fit = {w: r["wall_s"] / n for w, r in s["batch"].items()}
    best = min(per_fit, key=per_fit.get)
    cost = per_fit[best] * (1 if int(best) == 0 else int(best))  # CPU-seconds of one worker per fit
    lines += ["", f"Projection for a site-year ({FRAMES_PER_SITE_YEAR:,} frames: one every 30 s, 12 h a day), "
              f"from the measured cost of {cost:.2f} worker-s per fit (the best run, compile included):", "",
              "| workers | days |", "|---|---|"]
    for nw in (1, 2, 8, 32, 128):
        lines.append(f"| {nw} | {FRAMES_PER_SITE_YEAR * cost / nw / 86400:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
