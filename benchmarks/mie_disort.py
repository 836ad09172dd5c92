"""HG against the Mie table (``Model(aerosol_phase="mie")``) on the DISORT skies, public path, side by side.

Usage::

    python -m benchmarks.mie_disort [--shared PATH] [--out benchmarks/results] [--ms sos] [--cases ...]

For every DISORT case with AOD(550) <= 0.4 and sun zenith <= 75 deg (``../shared/data/reference/
disort``; Junge v = 3.5 on 0.03-10 um, m = 1.45 - 0.001i, 64-stream DISORT) the public
``sky_spectral_radiance`` is evaluated on the file's 45 x 37 directions x 8 bands with
``c, v`` fitted to the eight true AODs (``benchmarks.validate.params_from_truth``: log least
squares; true ssa, ground albedo; HG takes the true g(550)), plane-parallel geometry (DISORT is
plane-parallel), 16 view nodes and ``multiple_scattering=--ms``:

* ``hg``: ``aerosol_phase="hg"`` (the default);
* ``mie``: ``aerosol_phase="mie"``, one model for the 8 bands (single scattering takes the table's
  phase function at the bands' geometric mean wavelength, the SOS each band's moments);
* ``mie/band``: the same, one model per band (the phase function at each band's own wavelength).

The Mie table is the shipped one (m = 1.45 - 0.005i, v from the AOD fit, not the file's 3.5):
nothing is tuned to these files. Errors are ``model / DISORT - 1``: RMS and maximum over the
dome and bands, and RMS without the 5 deg around the sun. Writes ``mie_disort.md`` and
``mie_disort.json`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import atmos_jax as aj  # noqa: E402
from benchmarks._references import disort_directions, load_disort  # noqa: E402
from benchmarks.validate import params_from_truth  # noqa: E402

CASES = tuple(f"v3.5_aod{a}_sza{s}" for a in ("0.05", "0.15", "0.4") for s in (20, 50, 75)) + ("v3.5_aod0.15_sza50_alb0.2",)
NODES = 16


_FUNCS: dict = {}


def radiance(dirs, sun, params, model):
    """``sky_spectral_radiance`` jitted once per model (the cases share the compiles)."""
    if model not in _FUNCS:
        _FUNCS[model] = jax.jit(lambda dd, s, p, m=model: aj.sky_spectral_radiance(dd, s, p, m))
    return np.asarray(_FUNCS[model](dirs, sun, params))


def errors(model, ref, away):
    e = model / ref - 1.0
    return dict(rms=float(np.sqrt(np.mean(e**2))), max=float(np.abs(e).max()),
                rms_no_aureole=float(np.sqrt(np.mean(e[away] ** 2))))


def run_case(shared, case, ms):
    d = load_disort(shared, case)
    wl = tuple(float(w) for w in d["wavelength_nm"])
    dirs, sun = disort_directions(d)
    ref = d["radiance"].transpose(1, 2, 0).reshape(-1, len(wl))
    away = np.rad2deg(np.arccos(np.clip(dirs @ sun, -1, 1))) >= 5.0
    p = params_from_truth(d)
    base = aj.Model(spectral="spectrum", wavelengths_nm=wl, geometry="plane-parallel", multiple_scattering=ms, nodes=NODES)
    row = dict(case=case, c=float(p.c), v=float(p.v), g_hg=float(p.g))
    t0 = time.perf_counter()
    out = {"hg": radiance(dirs, sun, p, base), "mie": radiance(dirs, sun, p, base.replace(aerosol_phase="mie"))}
    out["mie/band"] = np.concatenate(
        [radiance(dirs, sun, p, base.replace(aerosol_phase="mie", wavelengths_nm=(w,))) for w in wl], axis=1)
    for k, L in out.items():
        row[k] = errors(L, ref, away[:, None] & np.ones((1, len(wl)), bool))
        row[k]["min_radiance"] = float(L.min())
    row["seconds"] = time.perf_counter() - t0
    row["phase_wavelength_nm"] = aj.representative_wavelength_nm(wl)
    row["table_g_550"] = float(aj.mie_optics(p.v, 550.0)["g"])
    row["truth_g_550"] = float(np.nan_to_num(d["truth_g_aerosol"])[3])
    return row


def write_markdown(rows, ms, path):
    pc = lambda x: f"{100 * x:.2f}"  # noqa: E731
    lines = [
        "# HG against the Mie table on the DISORT skies (public path)",
        "",
        f"`python -m benchmarks.mie_disort --ms {ms}`. DISORT: Junge v = 3.5 (0.03-10 um), m = 1.45 - 0.001i, 64 streams, "
        "45 x 37 directions x 8 bands (400-870 nm). Model: plane-parallel, 16 view nodes, "
        f"`multiple_scattering=\"{ms}\"`, c and v fitted to the 8 true AODs, true ssa and albedo; `hg` with the true "
        "g(550); `mie` with the shipped table (m = 1.45 - 0.005i) at the fitted v, one model for all bands "
        f"(single scattering at the bands' geometric-mean wavelength, {rows[0]['phase_wavelength_nm']:.0f} nm); `mie/band` one model per band. "
        "Relative error model / DISORT - 1 in %.",
        "",
        "| case | v fitted | g(550) true / table | RMS hg | RMS mie | RMS mie/band | max hg | max mie | max mie/band "
        "| RMS >5 deg hg | mie | mie/band |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['v']:.3f} | {r['truth_g_550']:.3f} / {r['table_g_550']:.3f} | "
            + " | ".join(pc(r[k]["rms"]) for k in ("hg", "mie", "mie/band")) + " | "
            + " | ".join(pc(r[k]["max"]) for k in ("hg", "mie", "mie/band")) + " | "
            + " | ".join(pc(r[k]["rms_no_aureole"]) for k in ("hg", "mie", "mie/band")) + " |")
    for k in ("hg", "mie", "mie/band"):
        rms = [r[k]["rms"] for r in rows]
        lines.append("")
        lines.append(f"- `{k}`: median RMS {pc(np.median(rms))} %, worst {pc(max(rms))} %, worst max "
                     f"{pc(max(r[k]['max'] for r in rows))} %, smallest radiance {min(r[k]['min_radiance'] for r in rows):.3g} 1/sr")
    lines += ["", "Target (issue 14): <= 3 % RMS over the dome for AOD <= 0.4, sun zenith <= 75 deg.", ""]
    path.write_text("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared"))
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--ms", default="sos")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)
    shared, out = pathlib.Path(args.shared), pathlib.Path(args.out)
    if not (shared / "data" / "reference" / "disort").is_dir():
        print(f"no DISORT skies under {shared}/data/reference/disort: pass --shared PATH", file=sys.stderr)
        return 2
    rows = []
    for case in args.cases:
        rows.append(run_case(shared, case, args.ms))
        r = rows[-1]
        print(case, {k: round(100 * r[k]["rms"], 2) for k in ("hg", "mie", "mie/band")}, f"{r['seconds']:.0f}s", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    stem = "mie_disort" if args.ms == "sos" else f"mie_disort_{args.ms}"
    (out / f"{stem}.json").write_text(json.dumps(rows, indent=1))
    write_markdown(rows, args.ms, out / f"{stem}.md")
    print(f"wrote {out / (stem + '.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
