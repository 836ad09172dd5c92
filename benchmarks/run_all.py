"""Run every benchmark and write ``benchmarks/results/{benchmarks.json, summary.md, *.png}``.

    python -m benchmarks.run_all [--quick] [--only forward,gradients,...]

``XLA_FLAGS=--xla_cpu_prefer_vector_width=512`` is set for this process only (about 25 % faster
on AVX-512 CPUs) unless XLA_FLAGS is already set.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

from .targets import ms_failed, ms_reference_words, targets

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_prefer_vector_width=512")

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
ORDER = ("forward", "gradients", "fitting", "mcmc", "ms", "scaling", "gpu")


def rewrite(path=None):
    """Regenerate summary.md and the plots from a saved ``benchmarks.json``."""
    path = pathlib.Path(path or RESULTS / "benchmarks.json")
    d = json.loads(path.read_text())
    plots(d["results"])
    (path.parent / path.name.replace("benchmarks", "summary").replace(".json", ".md")).write_text(
        markdown(d["results"], d["meta"]))


def plots(res: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fw = res.get("forward")
    if fw:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
        for ax, sz in zip(axes, (50, 85)):
            for r in fw["rows"]:
                key = ("table" if "table" in r["label"] or "rows" in r["label"] else r["geometry"]) + ("" if r["spectral"] == "rgb" else
                                                                              f" {r['n_bands']} bands")
                mk = {"plane-parallel": "s", "spherical": "o", "table": "*"}.get(key.split()[0], "^")
                ax.scatter(r["frame_ms"], max(r[f"sz{sz}_dome_max"], 1e-7), marker=mk,
                           c="C0" if r["dtype"] == "float32" else "C3", s=40)
                tag = "T" if "table" in r["label"] else "R" if "rows" in r["label"] else r["nodes"]
                ax.annotate(f"{tag}", (r["frame_ms"],
                            max(r[f"sz{sz}_dome_max"], 1e-7)), fontsize=7, xytext=(3, 3), textcoords="offset points")
            ax.axhline(0.01, ls="--", c="gray")
            ax.axvline(10, ls=":", c="gray")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("512x512 frame time (ms)")
            ax.set_title(f"sun zenith {sz} deg (o spherical, s plane-parallel, * table (T) or rows (R); red float64)")
        axes[0].set_ylabel("max relative error over the dome")
        fig.tight_layout()
        fig.savefig(RESULTS / "pareto.png", dpi=110)
        plt.close(fig)
    sc = res.get("scaling")
    if sc:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        px = [r for r in sc["pixels"] if "time_ms" in r]
        ax[0].loglog([r["pixels"] for r in px], [r["time_ms"] for r in px], "o-", label="time (ms)")
        ax[0].loglog([r["pixels"] for r in px], [max(r["peak_rss_delta_mb"], 1) for r in px], "s--", label="peak RSS + (MB)")
        ax[0].set_xlabel("pixels")
        ax[0].legend()
        nd = [r for r in sc["nodes"] if "time_ms" in r]
        ax[1].plot([r["nodes"] for r in nd], [r["time_ms"] for r in nd], "o-")
        ax[1].set_xlabel("view nodes (512x512, spherical)")
        ax[1].set_ylabel("ms")
        fig.tight_layout()
        fig.savefig(RESULTS / "scaling.png", dpi=110)
        plt.close(fig)


def markdown(res: dict, meta: dict) -> str:
    L = ["# atmos-jax: speed against error", ""]
    m = meta["machine"]
    L += [f"Machine: {m['cpu']}, {m['cores']} cores, {m['device']}; jax {m['jax']}, Python {m['python']}; "
          f"XLA_FLAGS=`{m['xla_flags']}`; load average at start {m['load_average_at_start']} "
          "(the machine was shared with other jobs: times are upper bounds).", "",
          f"Command: `{meta['command']}` ({meta['wall_s']:.0f} s, {meta['date']})."]
    for r in meta.get("reruns", []):
        cpu = f" on {r['cpu']}" if r.get("cpu") and r["cpu"] != m["cpu"] else ""  # a rerun may land on another VM
        L.append(f"Rerun and merged: {', '.join(r['sections'])} (`{r['command']}`, {r['wall_s']:.0f} s, {r['date']}{cpu}; "
                 f"load average at start {r.get('load_average')}).")
    L.append("")
    L += ["## Targets", "", "| target | measured | status | note |", "|---|---|---|---|"]
    L += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in targets(res)]
    fw = res.get("forward")
    if fw:
        ref = fw["reference"]
        L += ["", "## Forward model (512x512, median of 9 after compile)", "",
              f"Error vs reference (spherical, sun_path=quadrature, {ref['nodes']} x {ref['sun_nodes']} nodes, "
              f"float64) on a {ref['error_grid']}x{ref['error_grid']} dome grid + horizon band + rings around the "
              "sun; T = Preetham turbidity 3; horizon = zenith >= 85 deg, sun = within 5 deg of the sun.", "",
              "| configuration | nodes | bands | dtype | ms | compile s | sz50 max | sz50 rms | sz50 horizon | "
              "sz50 sun | sz85 max | sz85 rms | sz85 horizon | sz85 sun |", "|---" * 14 + "|"]
        for r in fw["rows"]:
            L.append(f"| {r['label']} | {r['nodes']} | {r['n_bands']} | {r['dtype']} | {r['frame_ms']:.1f} | "
                     f"{r['compile_s']:.1f} | " + " | ".join(
                         f"{r[f'sz{s}_{k}']:.2e}" for s in (50, 85) for k in ("dome_max", "dome_rms", "horizon_max",
                                                                            "sun_max")) + " |")
        L += ["", "Caveat: for the 16/41-band `linear-srgb` rows the relative error is per output channel; near a "
              "low sun some linear-sRGB channels approach zero, so their sz85 relative errors (tens of %) measure "
              "a tiny denominator, not a wrong spectrum (their sz50 errors match the RGB rows).", "",
              "![pareto](pareto.png)"]
    gr = res.get("gradients")
    if gr:
        L += ["", "## Gradients (64x64 pixels x 3 channels, float64, jacfwd w.r.t. c, v, K, p_n, g)", "",
              "| geometry | node tangents | forward ms | value + Jacobian ms | ratio | max deviation from exact |",
              "|---|---|---|---|---|---|"]
        L += [f"| {r['geometry']} {r['nodes']} nodes | {'exact' if r.get('differentiate_nodes', True) else 'frozen'} | "
              f"{r['forward_ms']:.1f} | {r['value_and_jacobian_ms']:.1f} | x{r['ratio']:.2f} | "
              f"{r.get('jacobian_deviation_from_exact', 0.0):.1e} |" for r in gr["rows"]]
    ft = res.get("fitting")
    if ft:
        L += ["", f"## Fitting ({ft['pixels']} pixels x 3, free AOD(550), v, g; 1 % noise; both from the package's "
              "default start)", "",
              "| solver | time s | evaluations | max rel param error |", "|---|---|---|---|",
              f"| optimistix LM, autodiff Jacobian with frozen view nodes, materialised once per step (`fitting.dense_jacobian`; jit) | {ft['jax']['time_s']:.2f} "
              f"({ft['jax']['time_with_compile_s']:.2f} incl. compile) | {ft['jax']['steps']} steps | "
              f"{max(ft['jax']['rel_error']):.2e} |",
              f"| scipy least_squares LM, 2-point FD, NumPy model | {ft['scipy']['time_s']:.2f} | "
              f"{ft['scipy']['nfev']} fev | {max(ft['scipy']['rel_error']):.2e} |",
              "", f"Speed-up x{ft['speedup']:.1f} (x{ft['speedup_with_compile']:.1f} counting the compile)."]
        if "floor" in ft:
            fl = ft["floor"]
            L += ["", f"The solve's floor at this start: {ft['jax']['steps']} steps, each one value + Jacobian pass of the "
                  f"residual ({fl['value_and_jacobian_ms']:.1f} ms; the forward alone {fl['forward_ms']:.1f} ms): "
                  f"{fl['steps_times_value_and_jacobian_ms']:.0f} ms, x{fl['speedup_at_floor']:.1f} scipy's time."]
    mc = res.get("mcmc")
    if mc:
        e = mc["evals_per_s"]
        L += ["", "## MCMC (200-sample spectrum, one direction, free c, v, g)", "",
              f"log-prob evaluations/s: jit+vmap 1024 walkers {e['vmap_1024']:.3g}, 32 walkers {e['vmap_32']:.3g}, "
              f"one Python call per walker {e['python_loop']:.3g}. emcee ({mc['n_walkers']} walkers, "
              f"{mc['n_steps']} steps, vectorized): {mc['ess']:.0f} effective samples in {mc['wall_s']:.1f} s = "
              f"{mc['ess_per_s']:.1f} ESS/s (acceptance {mc['acceptance']:.2f})."]
    L += ms_markdown(res.get("ms"))
    sc = res.get("scaling")
    if sc:
        L += ["", "## Scaling (render of an equirectangular camera, spherical, chunks of 16384 pixels)", "",
              "| size | nodes | ms | compile s | peak RSS increase MB |", "|---|---|---|---|---|"]
        for r in sc["pixels"] + sc["nodes"]:
            if "time_ms" in r:
                L.append(f"| {r['width']}x{r['height']} | {r['nodes']} | {r['time_ms']:.1f} | {r['compile_s']:.1f} | "
                         f"{r['peak_rss_delta_mb']:.0f} |")
        L += ["", "![scaling](scaling.png)"]
    gp = res.get("gpu")
    if gp:
        L += ["", "## GPU", "", "skipped: " + gp["reason"] if gp.get("skipped") else json.dumps(gp)]
    return "\n".join(L) + "\n"


def ms_markdown(ms) -> list[str]:
    """The multiple-scattering section (``bench_ms``); nothing for results without it."""
    if not ms:
        return []
    if any(ms_failed(ms, name, missing=True) for name in ("fit", "forward", "jacobian", "mcmc")):
        return ["", "## With multiple scattering", "", "Incomplete (see the targets table): "
                + "; ".join(f"{k}: {v['error']}" for k, v in ms.items() if isinstance(v, dict) and "error" in v)]
    fit = ms["fit"]
    L = ["", "## With multiple scattering (the models the default fits choose)", "",
         f"Photo fit's model: {fit['model_words']} (chosen by `fit_image`'s `model=\"auto\"` for a {fit['grid']} "
         f"fisheye photo rendered with {fit['truth_model']['nodes']} nodes + {fit['truth_model']['multiple_scattering']},"
         f" sun zenith 50 deg); spectrum's: {ms['mcmc']['model_words']} (`fitting.auto_model` as `fit_spectra`).", "",
         "| forward | ms | compile s | single scattering alone ms | the field alone ms | sz50 max | sz50 rms | "
         "sz85 max | sz85 rms |", "|---|---|---|---|---|---|---|---|---|"]
    for r in ms["forward"]:
        errs = " | ".join(f"{r[k]:.2e}" if k in r else "" for k in ("sz50_dome_max", "sz50_dome_rms", "sz85_dome_max",
                                                                   "sz85_dome_rms"))
        ss = f"{r['single_scattering_ms']:.1f}" if "single_scattering_ms" in r else ""
        field = f"{r['field_ms']:.1f}" if "field_ms" in r else ""
        L.append(f"| {r['label']} ({r['model_words']}) | {r['frame_ms']:.1f} | {r['compile_s']:.1f} | {ss} | {field} | "
                 f"{errs} |")
    L += ["", "Errors " + ms_reference_words(ms) + ", on the `bench_forward` direction set (no exposure factor).", ""]
    jc = ms["jacobian"]
    L += [f"Jacobian ({jc['rows']} rows x {jc['channels']} channels of the photo fit, free {', '.join(jc['free'])}, "
          f"float64, jacfwd, the fit's own residual programs; the residual reproduces the fit's cost to "
          f"{jc['cost_rel_diff']:.1e}):", "", "| program | ms | compile s |", "|---|---|---|"]
    L += [f"| {name} | {t['ms']:.1f} | {t['compile_s']:.1f} |" for name, t in jc["times"].items()]
    w, f = fit["warm"], fit["first_call"]
    L += ["", "| fit_image call | wall s | fit's own wall_time_s | steps | outer iterations | expansions | AOD(550) | v | "
          "status |", "|---|---|---|---|---|---|---|---|---|"]
    for name, r in (("first (compiles)", f), ("second (after compile)", w)):
        L.append(f"| {name} | {r['wall_s']:.2f} | {r['fit_wall_time_s']:.2f} | {r['steps']} | {r['outer_iterations']} | "
                 f"{r['expansions']} | {r['aod550']:.4f} | {r['v']:.3f} | {r['status']} |")
    L += ["", f"Truth AOD(550) {fit['truth']['aod550']}, v {fit['truth']['v']}."]
    mc = ms["mcmc"]
    rates = "; ".join(f"{label.replace('_', ' ')}: " + ", ".join(f"{k.replace('_', ' ')} {v:.3g}" for k, v in r.items())
                      for label, r in mc["evals_per_s"].items())
    L += ["", f"MCMC log-prob evaluations/s ({mc['model_words']}, jit+vmap): {rates}."]
    return L


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer configurations and sizes (the multiple-scattering "
                    "rows of bench_ms add ~9 min on 2 cores: their compiles dominate)")
    ap.add_argument("--only", default=",".join(ORDER), help="comma-separated subset of " + ",".join(ORDER))
    ap.add_argument("--merge", action="store_true", help="replace only the sections run in the existing "
                    "benchmarks.json (the others and their metadata kept; the summary says which were rerun)")
    args = ap.parse_args(argv)
    import importlib

    import jax

    jax.config.update("jax_enable_x64", True)  # float32 runs pass float32 arrays explicitly
    from . import machine_info

    RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    command = "python -m benchmarks.run_all" + (" --quick" if args.quick else "")
    if args.only != ",".join(ORDER):
        command += f" --only {args.only}"
    meta = dict(machine=machine_info(), command=command,
                date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), quick=args.quick)
    res = {}
    for name in [n for n in ORDER if n in args.only.split(",")]:
        print(f"[{name}]", flush=True)
        t1 = time.time()
        res[name] = importlib.import_module(f"benchmarks.bench_{name}").run(quick=args.quick)
        res[name]["wall_s"] = time.time() - t1
    meta["wall_s"] = time.time() - t0
    suffix = "_quick" if args.quick else ""
    if args.merge and (RESULTS / f"benchmarks{suffix}.json").is_file():
        old = json.loads((RESULTS / f"benchmarks{suffix}.json").read_text())
        reruns = list(old["meta"].get("reruns", [])) + [dict(sections=sorted(res), command=command + " --merge",
                                                            date=meta["date"], wall_s=meta["wall_s"],
                                                            cpu=meta["machine"]["cpu"],
                                                            load_average=meta["machine"].get("load_average_at_start"))]
        res = {**old["results"], **res}
        meta = dict(old["meta"], reruns=reruns)
    (RESULTS / f"benchmarks{suffix}.json").write_text(json.dumps(dict(meta=meta, results=res), indent=1, default=str))
    plots(res)
    md = markdown(res, meta)
    (RESULTS / f"summary{suffix}.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
