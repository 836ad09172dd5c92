"""Wall time of a 256 x 256 photo fit: the defaults (multiple scattering chosen) against single scattering.

Renders a 256 x 256 all-sky fisheye (sun zenith 50 deg, AOD(550) 0.15, v 3.3, spherical 8 nodes +
``sos`` multiple scattering, linear sRGB with the ASTM G173 sun, 2 % noise, exposure 25), writes it
with a scene file, and runs ``atmos-fit image`` twice per configuration in fresh processes: the
first run pays the compiles (the persistent compilation cache is cleared before it), the second
finds them in the cache (what a second process on a same-shaped scene costs: with the persistent
program cache of ``atmos_jax.persistent_call`` it neither traces nor compiles). Reported per run:
the process wall time, the fit's own ``wall_time_s`` (solve + diagnostics), the steps, and the
fitted AOD(550) and v. With the defaults' cache, a third process fits ANOTHER photo (200 x 180,
another sun and sky): what a new image size costs once the programs of a first one are kept. Then the same command twice in ONE process: the second call is the fit after
compile (model choice, both solves, diagnostics, outputs), and a process's wall time minus that call
is what the process pays for starting, importing, tracing and compiling (or reading the caches).

Usage:
    python -m benchmarks.bench_photo_fit [--out DIR]   # writes benchmarks/results/photo_fit.md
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
SCENE = {"sun": {"zenith_deg": 50.0, "azimuth_deg": 135.0},
         "camera": {"model": "fisheye-equidistant", "width": 256, "height": 256, "cx": 128.0, "cy": 128.0,
                    "radius_px": 128.0},
         "color": {"space": "linear-srgb"}}
AOD550, V, EXPOSURE, REL_NOISE, SEED = 0.15, 3.3, 25.0, 0.02, 7


#: a second photo for the cache's reuse across image sizes: another camera size, sun and sky
OTHER_SCENE = {"sun": {"zenith_deg": 38.0, "azimuth_deg": 210.0},
               "camera": {"model": "fisheye-equidistant", "width": 200, "height": 180, "cx": 100.0, "cy": 90.0,
                          "radius_px": 88.0},
               "color": {"space": "linear-srgb"}}
OTHER_AOD550, OTHER_V = 0.22, 3.6


def make_photo(folder: pathlib.Path, scene: dict = SCENE, aod550: float = AOD550,
               v: float = V) -> tuple[pathlib.Path, pathlib.Path]:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import atmos_jax as aj
    import fitting

    folder.mkdir(parents=True, exist_ok=True)
    c = aod550 / float(fitting.aod_per_unit_c(v, aj.Params().K))
    model = aj.Model(nodes=8, multiple_scattering="sos", spectral="linear-srgb", solar="astm-g173")
    cam = aj.camera_from_dict(scene["camera"])
    sun = aj.sun_direction(scene["sun"]["zenith_deg"], scene["sun"]["azimuth_deg"])
    clean = np.asarray(aj.render(cam, sun, aj.Params(c=c, v=v), model)) * EXPOSURE
    noisy = clean * (1.0 + REL_NOISE * np.random.default_rng(SEED).standard_normal(clean.shape))
    photo, scene_file = folder / "sky.exr", folder / "scene.json"
    aj.write_exr(photo, noisy, overwrite=True)
    scene_file.write_text(json.dumps(scene, indent=2) + "\n")
    return photo, scene_file


#: one `atmos-fit image` in a process that adds up JAX's own compile events (jax.monitoring)
_ONCE = """
import collections, json, sys
from jax._src import monitoring
events = collections.defaultdict(float)
programs = collections.defaultdict(lambda: [0, 0.0])  # per program name (the event's fun_name): compiles, s
def listen(e, d, **kw):
    events[e] += d
    if e == "/jax/core/compile/backend_compile_duration":
        programs[kw.get("fun_name", "?")][0] += 1
        programs[kw.get("fun_name", "?")][1] += d
monitoring.register_event_duration_secs_listener(listen)
from fitting.cli import main
rc = main(["image", *sys.argv[1:]])
assert rc in (0, None), rc
print("EVENTS", json.dumps(events))
print("PROGRAMS", json.dumps(programs))
"""


def run_fit(photo, scene, out, extra, cache) -> dict:
    env = dict(os.environ, ATMOS_JAX_CACHE=str(cache))
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _ONCE, str(photo), "--scene", str(scene),
                           "--out", str(out), "--force", *extra], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    events = json.loads(done.stdout.split("EVENTS", 1)[1].split("PROGRAMS", 1)[0])
    programs = json.loads(done.stdout.split("PROGRAMS", 1)[1])
    loaded = events.get("/jax/compilation_cache/cache_retrieval_time_sec", 0.0)
    r = json.loads((out / "result.json").read_text())
    return {"process_s": wall, "fit_s": r["wall_time_s"], "steps": r["n_steps"], "status": r["status"],
            "aod550": r["derived"]["aod"]["550"]["value"], "v": r["estimates"]["v"]["value"],
            "multiple_scattering": r["model"]["multiple_scattering"], "nodes": r["model"]["nodes"],
            # XLA compiles (the backend event, less the executables read back from the cache inside it)
            "compile_s": events.get("/jax/core/compile/backend_compile_duration", 0.0) - loaded,
            "cache_load_s": loaded, "programs_compile_s": programs,
            "trace_lower_s": events.get("/jax/core/compile/jaxpr_trace_duration", 0.0)
            + events.get("/jax/core/compile/jaxpr_to_mlir_module_duration", 0.0)}


_TWICE = """
import json, sys, time
from fitting.cli import main
calls = []
for out in sys.argv[2:4]:
    t0 = time.perf_counter()
    rc = main(["image", sys.argv[1], "--scene", sys.argv[4], "--out", out, "--force", *sys.argv[5:]])
    calls.append(time.perf_counter() - t0)
    assert rc in (0, None), rc
print("TIMES", json.dumps(calls))
"""


def run_twice_in_one_process(photo, scene, out, extra, cache) -> dict:
    """Two fits of the same photo in ONE process: the second call's time is the fit after compile."""
    env = dict(os.environ, ATMOS_JAX_CACHE=str(cache))
    done = subprocess.run([sys.executable, "-c", _TWICE, str(photo), str(out / "a"), str(out / "b"), str(scene),
                           *extra], env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    first, second = json.loads(done.stdout.split("TIMES", 1)[1])
    r = json.loads((out / "b" / "result.json").read_text())
    return {"call_1_s": first, "call_2_s": second, "fit_2_s": r["wall_time_s"]}


def _by_program(programs: dict, floor_s: float = 0.1) -> list:
    """[(name, compiles, seconds)], the largest first: programs whose compiles take ``floor_s`` or more each on
    average by name, the rest (small programs, operations run one by one outside any program) summed in one row."""
    big = [(k, n, sec) for k, (n, sec) in programs.items() if sec >= floor_s * n]
    small = [(n, sec) for k, (n, sec) in programs.items() if sec < floor_s * n]
    rows = sorted(big, key=lambda r: -r[2])
    if small:
        rows.append((f"the rest (under {floor_s:g} s each)", sum(n for n, _ in small), sum(sec for _, sec in small)))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="/tmp/bench_photo_fit")
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out)
    photo, scene = make_photo(out)
    rows, warm = [], {}
    other_photo, other_scene = make_photo(out / "other", OTHER_SCENE, OTHER_AOD550, OTHER_V)
    for label, extra in (("defaults", []), ("single scattering", ["--multiple-scattering", "none"])):
        cache = out / f"cache-{label.replace(' ', '-')}"
        shutil.rmtree(cache, ignore_errors=True)
        for attempt in ("first process (compiles)", "second process (cache)"):
            rec = run_fit(photo, scene, out / "fit", extra, cache)
            rows.append({"config": label, "run": attempt, **rec})
            print(rows[-1], flush=True)
        if label == "defaults":  # another photo, another size, the same cache
            rec = run_fit(other_photo, other_scene, out / "fit-other", extra, cache)
            rows.append({"config": label, "run": "another photo, 200 x 180 (the same cache)", **rec})
            print(rows[-1], flush=True)
        warm[label] = run_twice_in_one_process(photo, scene, out / "twice", extra, cache)
        print(label, warm[label], flush=True)
    lines = ["# 256 x 256 photo fit: wall time (`python -m benchmarks.bench_photo_fit`)", "",
             f"Truth AOD(550) {AOD550}, v {V} (the other photo: {OTHER_AOD550}, {OTHER_V}, sun zenith "
             f"{OTHER_SCENE['sun']['zenith_deg']:g} deg); {time.strftime('%Y-%m-%d %H:%M')}, machine: "
             f"{os.cpu_count()}-core CPU, load average {os.getloadavg()[0]:.1f} at the end.", "",
             "XLA compile s: JAX's backend-compile events (jax.monitoring) less the time spent reading "
             "executables back from the persistent cache, which the next column gives.", "",
             "| config | run | process s | fit s | XLA compile s | executables read back s | tracing + lowering s "
             "| steps | model | AOD(550) | v | status |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['run']} | {r['process_s']:.1f} | {r['fit_s']:.1f} | "
                     f"{r['compile_s']:.1f} | {r['cache_load_s']:.1f} | {r['trace_lower_s']:.1f} | {r['steps']} | "
                     f"{r['nodes']} nodes, {r['multiple_scattering']} | {r['aod550']:.4f} | {r['v']:.3f} | "
                     f"{r['status']} |")
    lines += ["", "After compile (two calls of `atmos-fit image`'s `main` in one process, the second timed; model "
              "choice, both solves, diagnostics and outputs included), and what a new process pays beyond that "
              "(process wall time minus the warm call: start-up, imports, tracing or reading the cached programs, "
              "compiling or loading the executables):", "",
              "| config | warm call s | warm fit s | first process: beyond the warm call s | "
              "second process: beyond the warm call s |", "|---|---|---|---|---|"]
    for label, w in warm.items():
        first, second = (r["process_s"] for r in rows if r["config"] == label and "another" not in r["run"])
        lines.append(f"| {label} | {w['call_2_s']:.1f} | {w['fit_2_s']:.1f} | {first - w['call_2_s']:.1f} | "
                     f"{second - w['call_2_s']:.1f} |")
    lines += ["", "Where a first process's XLA compile goes (backend-compile events by program name: the package's "
              "kept programs, `atmos_jax.persistent_call`, under their functions' names; a name compiled more than "
              "once is one program per model or shape, e.g. the model choice's candidates):", "",
              "| config | program | compiles | XLA compile s |", "|---|---|---|---|"]
    for r in rows:
        if r["run"].startswith("first"):
            lines += [f"| {r['config']} | {name} | {n} | {sec:.1f} |" for name, n, sec in _by_program(r["programs_compile_s"])]
    if len(warm) == 2:
        ratio = warm["defaults"]["call_2_s"] / warm["single scattering"]["call_2_s"]
        lines += ["", f"Defaults / single scattering, warm call: {ratio:.2f}x."]
    (HERE / "results" / "photo_fit.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
