"""Validate single + multiple scattering against DISORT skies and the Coulson/Natraj tables; run retrievals.

Usage::

    python benchmarks/validate.py [--quick] [--shared PATH] [--out benchmarks/results]

Writes ``validation.json`` (all numbers), ``validation.md`` (tables) and ``validation.png``
(almucantar and principal plane, model vs DISORT) under ``--out``. ``--quick`` runs a subset
(4 DISORT cases, tau 0.1 / 0.25 tables, retrievals on 3 cases).

Forward-model comparisons feed the truth: Rayleigh and aerosol optical depths, SSA and
(exact Mie or HG with the true g) phase functions, plane-parallel geometry (DISORT is
plane-parallel). ``hg`` runs through the public ``Model`` path with ``c, v`` fitted to the
eight true AODs (closed-form least squares in log AOD); ``exact`` uses the Mie phase
function for single scattering (per band) and its Legendre moments in the SOS solve.
Errors are relative, ``model / DISORT - 1``, over the whole 45 x 37 dome and 8 bands
("dome") and excluding directions within 5 deg of the sun ("no-aureole").
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import atmos_jax as aj  # noqa: E402
from atmos_jax import inscattering_quadrature  # noqa: E402
from atmos_jax import atmosphere_layers, diffuse_radiance_layered, sos_config  # noqa: E402
from benchmarks._references import (DISORT_CASES, disort_directions, load_aerosol_optics, load_coulson,  # noqa: E402
                                    load_disort)
from benchmarks._retrieval import fit_case  # noqa: E402

MS_OPTIONS = ("none", "sos-fast", "sos")
SS_NODES = 16


def params_from_truth(d) -> aj.Params:
    """Params whose AOD(lambda) best matches ``truth_aod`` (log LSQ in ``log c, v``), true SSA, g(550), albedo."""
    wl = d["wavelength_nm"] * 1e-9
    aod = np.nan_to_num(d["truth_aod"])
    ssa = float(np.nan_to_num(d["truth_ssa_aerosol"], nan=1.0)[3]) or 1.0
    g = float(np.nan_to_num(d["truth_g_aerosol"], nan=0.7)[3]) or 0.7
    base = aj.Params(aerosol_ssa=ssa, g=g, ground_albedo=float(d["surface_albedo"]))
    if aod.max() <= 0:
        return base.replace(c=0.0)
    a3 = np.log(np.asarray(aj.aerosol_optical_depth(base.replace(c=1e-16, v=3.0), wl)))
    a4 = np.log(np.asarray(aj.aerosol_optical_depth(base.replace(c=1e-16, v=4.0), wl)))
    A = np.stack([np.ones_like(wl), a4 - a3], 1)  # log aod = a3 + log(c/1e-16) + (v - 3)(a4 - a3)
    sol, *_ = np.linalg.lstsq(A, np.log(aod) - a3, rcond=None)
    return base.replace(c=1e-16 * np.exp(sol[0]), v=3.0 + sol[1])


def _model(ms, wl):
    # DISORT solves the scalar equation: the like-for-like model is the scalar one (polarization="none")
    return aj.Model(spectral="spectrum", wavelengths_nm=tuple(wl), geometry="plane-parallel", multiple_scattering=ms,
                    nodes=SS_NODES, polarization="none")


@jax.jit
def _exact_ss(dirs, sun, tau_r, aod, ssa, rho, pm):
    """Single scattering with per-band phase ``pm`` (P, B) in 1/sr; truth optical depths."""
    mu_v = dirs[:, 2]
    cos_t = jnp.clip(dirs @ sun, -1.0, 1.0)
    pr = aj.rayleigh_phase_depolarized(cos_t, rho)
    hr, ha = 8000.0, 1200.0
    out = []
    for b in range(pm.shape[1]):
        sl = slice(b, b + 1)
        out.append(
            inscattering_quadrature(
                mu_v, cos_t, sun[2], pr, pm[:, b], tau_r[sl] / hr, aod[sl] * ssa[sl] / ha, tau_r[sl] / hr, aod[sl] / ha,
                hr, ha, n_nodes=SS_NODES, spherical=False, sun_path="chapman", n_sun=16,
            )
        )
    return jnp.concatenate(out, axis=1)


def exact_forward(d, optics, ms):
    """SS (Mie phase) + SOS (Mie moments) for a DISORT case; (P, B)."""
    dirs, sun = disort_directions(d)
    wl = d["wavelength_nm"]
    idx = [int(np.argmin(abs(optics["wl_nm"] - w))) for w in wl]
    aod = np.nan_to_num(d["truth_aod"])
    ssa = np.nan_to_num(d["truth_ssa_aerosol"], nan=1.0)
    rho = float(d["truth_rayleigh_depolarization"])
    theta = np.rad2deg(np.arccos(np.clip(dirs @ sun, -1, 1)))
    pm = np.stack([np.exp(np.interp(theta, optics["theta_fine_deg"], np.log(optics["P_fine"][i]))) for i in idx], 1) / (4 * np.pi)
    out = np.asarray(_exact_ss(dirs, sun, d["truth_tau_rayleigh"], aod, ssa, rho, pm))
    if ms != "none":
        cfg = sos_config(ms)
        chi = optics["moments"][idx, : 2 * cfg.n_streams + 1]
        out = out + np.asarray(_exact_ms(d["truth_tau_rayleigh"], aod, ssa, chi, sun, dirs, float(d["surface_albedo"]), rho, ms))
    return out


def _exact_ms(tau_r, aod, ssa, chi, sun, dirs, albedo, rho, ms):
    return _exact_ms_jit(tau_r, aod, ssa, chi, sun, dirs, albedo, rho, ms)


@jax.jit
def _cos_raz(dirs, sun):
    sv = jnp.sqrt(jnp.maximum(1 - dirs[:, 2] ** 2, 0.0))
    s0 = jnp.sqrt(jnp.maximum(1 - sun[2] ** 2, 0.0))
    return jnp.where(sv * s0 > 0, (dirs @ sun - dirs[:, 2] * sun[2]) / jnp.where(sv * s0 > 0, sv * s0, 1.0), 1.0)


def _ms_fn(tau_r, aod, ssa, chi, sun, dirs, albedo, rho, ms):
    cfg = sos_config(ms)
    tr, ta, _ = atmosphere_layers(tau_r, aod, 8000.0, 1200.0, cfg.n_layers)
    return diffuse_radiance_layered(tr, ta, ssa, chi, sun[2], dirs[:, 2], _cos_raz(dirs, sun), albedo, cfg, rho / (2 - rho))


_exact_ms_jit = jax.jit(_ms_fn, static_argnums=8)


def _errors(model, ref, mask):
    e = model / ref - 1.0
    ek = e[mask]
    return dict(
        rms=float(np.sqrt(np.mean(e**2))), max=float(np.abs(e).max()),
        rms_no_aureole=float(np.sqrt(np.mean(ek**2))), max_no_aureole=float(np.abs(ek).max()),
    )


def disort_forward(shared, cases, optics):
    rows, curves = [], {}
    for case in cases:
        d = load_disort(shared, case)
        wl = d["wavelength_nm"]
        dirs, sun = disort_directions(d)
        ref = d["radiance"].transpose(1, 2, 0).reshape(-1, 8)
        mask = (np.rad2deg(np.arccos(np.clip(dirs @ sun, -1, 1))) >= 5.0)[:, None] & np.ones((1, 8), bool)
        p = params_from_truth(d)
        row = dict(case=case, c=float(p.c), v=float(p.v))
        curves[case] = dict(ref=ref)
        for ms in MS_OPTIONS:
            f = jax.jit(lambda dd, s, pp, m=_model(ms, wl): aj.sky_spectral_radiance(dd, s, pp, m))
            t0 = time.perf_counter()
            L_hg = np.asarray(f(dirs, sun, p))
            L_ex = exact_forward(d, optics, ms)
            row[f"hg/{ms}"] = _errors(L_hg, ref, mask)
            row[f"exact/{ms}"] = _errors(L_ex, ref, mask)
            curves[case][f"hg/{ms}"] = L_hg
            curves[case][f"exact/{ms}"] = L_ex
            row[f"seconds/{ms}"] = time.perf_counter() - t0
        rows.append(row)
        print(case, {k: round(v["rms"] * 100, 2) for k, v in row.items() if isinstance(v, dict)}, flush=True)
    return rows, curves


def coulson(shared, taus):
    rows = []
    t0 = load_coulson(shared, taus[0])
    MU, PHI = np.meshgrid(t0["mu"], np.deg2rad(t0["phi_deg"]), indexing="ij")
    for ms, pol in [(ms, pol) for ms in ("sos-fast", "sos") for pol in ("none", "rayleigh")]:
        cfg = sos_config(ms)
        f = jax.jit(jax.vmap(lambda tau, m0, a: aj_homog(tau, m0, MU.ravel(), PHI.ravel(), a, cfg, pol), in_axes=(None, 0, None)))
        for tau in taus:
            t = load_coulson(shared, tau)
            for ia, a in enumerate(t["albedo"]):
                ss, msr = f(tau, jnp.asarray(t["mu0"]), a)
                ref = t["I"][ia].reshape(7, -1) / np.pi
                e = np.asarray(ss + msr) / ref - 1
                es = np.asarray(ss) / ref - 1
                rows.append(dict(tau=tau, albedo=float(a), config=ms, polarization=pol, rms=float(np.sqrt(np.mean(e**2))), max=float(np.abs(e).max()),
                                 ss_rms=float(np.sqrt(np.mean(es**2))), ss_max=float(np.abs(es).max())))
    return rows


def aj_homog(tau, mu0, mu, phi, a, cfg, polarization="rayleigh"):
    from atmos_jax import diffuse_radiance_homogeneous

    return diffuse_radiance_homogeneous(tau, mu0, mu, phi, a, config=cfg, polarization=polarization)


def timings():
    """Seconds per 512 x 512 RGB frame and per 200-band spectrum (one direction), jitted, after compile."""
    out = {}
    el = np.linspace(0.01, 1.5, 512)
    az = np.linspace(0, 2 * np.pi, 512)
    E, A = np.meshgrid(el, az, indexing="ij")
    frame = jnp.asarray(np.stack([np.cos(E) * np.sin(A), np.cos(E) * np.cos(A), np.sin(E)], -1), jnp.float32)
    sun = jnp.asarray(aj.sun_direction(50.0, 180.0), jnp.float32)
    p32 = aj.Params().astype(jnp.float32)
    for ms in MS_OPTIONS:
        m = aj.Model(multiple_scattering=ms)
        f = jax.jit(lambda v, s, p, m=m: aj.sky_radiance(v, s, p, m))
        t0 = time.perf_counter()
        f(frame, sun, p32).block_until_ready()
        tc = time.perf_counter() - t0
        t0 = time.perf_counter()
        f(frame, sun, p32).block_until_ready()
        out[f"frame512_rgb/{ms}"] = dict(seconds=time.perf_counter() - t0, compile_and_first=tc)
        ms_model = aj.Model(multiple_scattering=ms, spectral="spectrum", wavelengths_nm=tuple(np.linspace(380, 1000, 200)))
        g = jax.jit(lambda v, s, p, m=ms_model: aj.sky_spectral_radiance(v, s, p, m))
        v1 = jnp.asarray([[0.3, 0.2, 0.93]])
        g(v1, aj.sun_direction(50.0, 180.0), aj.Params()).block_until_ready()
        t0 = time.perf_counter()
        for _ in range(5):
            g(v1, aj.sun_direction(50.0, 180.0), aj.Params()).block_until_ready()
        out[f"spectrum200_f64/{ms}"] = dict(seconds=(time.perf_counter() - t0) / 5)
        print("timing", ms, out[f"frame512_rgb/{ms}"], out[f"spectrum200_f64/{ms}"], flush=True)
    return out


def figure(curves, shared, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in ("v3.5_aod0.15_sza50", "v3.5_aod0.4_sza75", "v3.5_aod0.15_sza85") if c in curves][:3] or list(curves)[:3]
    fig, axes = plt.subplots(len(cases), 2, figsize=(11, 3.2 * len(cases)), squeeze=False)
    for row, case in zip(axes, cases):
        d = load_disort(shared, case)
        nv, nr = d["vza_deg"].size, d["raz_deg"].size
        iv = int(np.argmin(abs(d["vza_deg"] - d["sun_zenith_deg"])))
        for b, col in ((1, "C0"), (7, "C3")):
            get = lambda k: curves[case][k][:, b].reshape(nv, nr)  # noqa: E731
            row[0].plot(d["raz_deg"], get("ref")[iv], "k-", lw=2, alpha=0.4)
            row[0].plot(d["raz_deg"], get("exact/none")[iv], ":", color=col)
            row[0].plot(d["raz_deg"], get("exact/sos")[iv], "-", color=col, label=f"{d['wavelength_nm'][b]:.0f} nm")
            row[0].plot(d["raz_deg"], get("hg/sos")[iv], "--", color=col)
            pp_x = np.concatenate([-d["vza_deg"][::-1], d["vza_deg"]])
            for k, st in (("ref", "k-"), ("exact/none", ":"), ("exact/sos", "-"), ("hg/sos", "--")):
                y = np.concatenate([get(k)[::-1, 0], get(k)[:, -1]])
                row[1].plot(pp_x, y, st, **({} if k == "ref" else {"color": col}), lw=2 if k == "ref" else 1, alpha=0.4 if k == "ref" else 1)
        row[0].set_yscale("log"); row[1].set_yscale("log")
        row[0].set_title(f"{case}: almucantar (vza {d['vza_deg'][iv]:.0f})", fontsize=9)
        row[1].set_title(f"{case}: principal plane (- toward sun)", fontsize=9)
        row[0].set_xlabel("relative azimuth (deg)"); row[1].set_xlabel("view zenith (deg)")
        row[0].set_ylabel("L / E0 (1/sr)")
        row[0].legend(fontsize=7, title="grey DISORT; dotted SS; solid SS+sos (Mie); dashed SS+sos (HG)", title_fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _fmt(x):
    return f"{100 * x:.2f}"


def write_markdown(res, path):
    L = ["# Validation: single + multiple scattering vs DISORT and Coulson/Natraj", "",
         f"Generated by `python benchmarks/validate.py{' --quick' if res['quick'] else ''}` ({res['date']}).", "",
         "## DISORT skies (relative error %, model/DISORT - 1, 45 x 37 dome x 8 bands; plane-parallel; truth optics)", "",
         "`hg`: public Model path, HG with true g(550), c,v fitted to the 8 true AODs. `exact`: Mie phase in SS and its moments in SOS.",
         "`no-aur`: directions >= 5 deg from the sun.", "",
         "| case | config | SS rms | SS max | +sos-fast rms | +sos-fast max | +sos rms | +sos max | +sos rms no-aur | +sos max no-aur |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["disort"]:
        for ph in ("hg", "exact"):
            a, b, c = r[f"{ph}/none"], r[f"{ph}/sos-fast"], r[f"{ph}/sos"]
            L.append(f"| {r['case']} | {ph} | {_fmt(a['rms'])} | {_fmt(a['max'])} | {_fmt(b['rms'])} | {_fmt(b['max'])} | {_fmt(c['rms'])} | {_fmt(c['max'])} | {_fmt(c['rms_no_aureole'])} | {_fmt(c['max_no_aureole'])} |")
    L += ["", "## Coulson/Natraj Rayleigh tables (homogeneous layer, rho = 0; relative error % of SS+MS and SS only)", "",
          "The exact vector solution against the scalar kernel (`none`) and the polarized Rayleigh term (`rayleigh`,",
          "`Model(polarization=...)`; only I is compared). Single scattering is exact in both."
          + (f" (This section regenerated on {res['coulson_date']} with `--only coulson`; the others are from the date above.)"
             if res.get("coulson_date") else ""), "",
          "| tau | albedo | config | polarization | SS+MS rms | SS+MS max | SS rms | SS max |", "|---|---|---|---|---|---|---|---|"]
    for r in res["coulson"]:
        L.append(f"| {r['tau']} | {r['albedo']} | {r['config']} | {r.get('polarization', 'none')} | {_fmt(r['rms'])} | {_fmt(r['max'])} | {_fmt(r['ss_rms'])} | {_fmt(r['ss_max'])} |")
    L += ["", "## Retrievals (LM on log radiance, c, v, g free; K, p_n fixed; truth SSA and albedo)", "",
          "| case | MS | alpha | alpha err | AOD550 | AOD550 err % | g | steps | log-rms | seconds |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["retrievals"]:
        L.append(f"| {r['case']} | {r['ms']} | {r['alpha']:.3f} | {r['alpha_error']:+.3f} | {r['aod550']:.4f} | {100 * r['aod550_rel_error']:+.1f} | {r['g']:.3f} | {r['steps']} | {r['log_rms']:.4f} | {r['seconds']:.1f} |")
    if res.get("retrieval_summary"):
        L += ["", "| MS | median abs alpha err | max abs alpha err | median abs AOD err % | max abs AOD err % |", "|---|---|---|---|---|"]
        for ms, s in res["retrieval_summary"].items():
            L.append(f"| {ms} | {s['median_alpha']:.3f} | {s['max_alpha']:.3f} | {100 * s['median_aod']:.1f} | {100 * s['max_aod']:.1f} |")
    if res.get("timings"):
        L += ["", "## Cost (CPU, jitted, after compile)", "", "| what | MS | seconds | compile+first |", "|---|---|---|---|"]
        for k, v in res["timings"].items():
            what, ms = k.split("/")
            L.append(f"| {what} | {ms} | {v['seconds']:.3f} | {v.get('compile_and_first', float('nan')):.1f} |")
    path.write_text("\n".join(L) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--shared", default=str(ROOT.parent / "shared"))
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--no-timings", action="store_true")
    ap.add_argument("--only", choices=("coulson",), help="recompute one section into the existing results (the rest is kept)")
    a = ap.parse_args(argv)
    shared, out = pathlib.Path(a.shared), pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.only == "coulson":
        suffix = "_quick" if a.quick else ""
        res = json.loads((out / f"validation{suffix}.json").read_text())
        res["coulson"] = coulson(shared, (0.1, 0.25) if a.quick else (0.02, 0.05, 0.1, 0.15, 0.25, 0.5, 1.0))
        res["coulson_date"] = time.strftime("%Y-%m-%d %H:%M")
        (out / f"validation{suffix}.json").write_text(json.dumps(res, indent=1))
        write_markdown(res, out / f"validation{suffix}.md")
        return
    cases = ("v3.5_aod0.15_sza50", "v3.5_aod0.4_sza75", "v3.5_aod0.15_sza85", "rayleigh_sza50") if a.quick else DISORT_CASES
    fit_cases = ("v3.5_aod0.15_sza50", "v3.5_aod0.4_sza20", "v3.5_aod0.05_sza75") if a.quick else [c for c in DISORT_CASES if c != "rayleigh_sza50"]
    res = dict(quick=a.quick, date=time.strftime("%Y-%m-%d %H:%M"))
    optics = load_aerosol_optics(shared)
    res["disort"], curves = disort_forward(shared, cases, optics)
    res["coulson"] = coulson(shared, (0.1, 0.25) if a.quick else (0.02, 0.05, 0.1, 0.15, 0.25, 0.5, 1.0))
    res["retrievals"] = []
    for case in fit_cases:
        d = load_disort(shared, case)
        for ms in MS_OPTIONS:
            r = fit_case(d, ms)
            r["case"] = case
            res["retrievals"].append(r)
            print("fit", case, ms, round(r["alpha_error"], 3), round(r["aod550_rel_error"], 3), flush=True)
    res["retrieval_summary"] = {
        ms: dict(
            median_alpha=float(np.median([abs(r["alpha_error"]) for r in res["retrievals"] if r["ms"] == ms])),
            max_alpha=float(np.max([abs(r["alpha_error"]) for r in res["retrievals"] if r["ms"] == ms])),
            median_aod=float(np.median([abs(r["aod550_rel_error"]) for r in res["retrievals"] if r["ms"] == ms])),
            max_aod=float(np.max([abs(r["aod550_rel_error"]) for r in res["retrievals"] if r["ms"] == ms])),
        )
        for ms in MS_OPTIONS
    }
    if not a.no_timings:
        res["timings"] = timings()
    suffix = "_quick" if a.quick else ""
    (out / f"validation{suffix}.json").write_text(json.dumps(res, indent=1))
    write_markdown(res, out / f"validation{suffix}.md")
    figure(curves, shared, out / f"validation{suffix}.png")
    print("wrote", out / f"validation{suffix}.md")


if __name__ == "__main__":
    main()
