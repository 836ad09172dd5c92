"""AERONET Haifa fits with the Mie table (``--model '{"aerosol_phase":"mie"}'``) beside the HG defaults.

Usage::

    python -m benchmarks.mie_aeronet [--out benchmarks/results]

Two Haifa almucantar sequences with an AERONET inversion and a matched direct-sun AOD
(2017-09-05T05:46:19Z and 2017-05-19T12:38:32Z), each fitted by ``fitting.fit_aeronet`` with its
defaults (observer at the header's elevation, direct-sun AOD fitted with the radiances, ssa free,
multiple scattering chosen for the scene) and:

* ``hg``: the default model (HG, free c, v, g);
* ``mie``: ``model='{"aerosol_phase":"mie","multiple_scattering":"sos"}'`` (the SOS the default chose
  for these sequences: a JSON model otherwise gets ``sos-fast``) with free c, v (g has no effect with the table);
* ``mie, 3 deg``: the same with the scattering-angle mask lowered from 10 to 3 deg (the aureole fitted).

Reported against AERONET's own inversion: alpha(440/870), tau440, ssa440. Writes
``mie_aeronet.md`` / ``.json`` under ``--out``. Needs ``/work/shared/data/external`` (or
``ATMOS_JAX_SHARED``). Fitting defaults are not changed by this script.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHARED = pathlib.Path(os.environ.get("ATMOS_JAX_SHARED", "/work/shared/data")) / "external"
AERONET = SHARED / "aeronet-technion-haifa" / "data" / "aeronet"
SEQUENCES = (("2017_09/170901_170930_Technion_Haifa_IL.alm", "2017-09-05T05:46:19Z"),
             ("2017_05/170501_170531_Technion_Haifa_IL.alm", "2017-05-19T12:38:32Z"))
MIE = '{"aerosol_phase": "mie", "multiple_scattering": "sos"}'  # the configuration the HG default chose for both
VARIANTS = (("hg", {}), ("mie", dict(model=MIE, free="c,v")), ("mie, 3 deg", dict(model=MIE, free="c,v", sun_cone_deg=3.0)))


def row(res, wall):
    """The numbers compared: ours and AERONET's alpha(440/870), tau440, ssa440, fit status and chi^2."""
    ref, d = res.reference, res.diagnostics
    ours = ref["ours"]
    out = {"start": res.observation["sequence_start"], "status": res.status, "wall_s": round(wall, 1),
           "reduced_chi2": d.reduced_chi2, "alpha": ours["alpha440_870"]["value"], "aod440": ours["aod440"]["value"],
           "ssa440": ours.get("ssa440", {}).get("value"), "v": d.values.get("v"), "g": d.values.get("g"),
           "multiple_scattering": res.model.get("multiple_scattering") if isinstance(res.model, dict) else None,
           "warnings": list(d.warnings) if hasattr(d, "warnings") else None}
    if ref["available"]:
        out.update(aeronet_alpha=ref["alpha440_870"], aeronet_tau440=ref["tau440"],
                   aeronet_ssa440=ref.get("ssa440", ref["ssa"].get(441)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    if not AERONET.is_dir():
        print(f"no AERONET Haifa data under {AERONET}: set ATMOS_JAX_SHARED", file=sys.stderr)
        return 2
    from fitting import find_direct_sun, find_sequence, fit_aeronet, load_aeronet_sequences

    direct = find_direct_sun(sorted(AERONET.glob("*/*.lev15")) + sorted((AERONET.parent / "phase_functions").glob("*.lev15")))
    rows = []
    for f, start in SEQUENCES:
        q = find_sequence(load_aeronet_sequences(AERONET / f), start)
        for name, kw in VARIANTS:
            t0 = time.perf_counter()
            (res,) = fit_aeronet(q, direct=direct, **kw)
            r = row(res, time.perf_counter() - t0)
            r["variant"] = name
            rows.append(r)
            print(json.dumps({k: r[k] for k in ("start", "variant", "status", "alpha", "aeronet_alpha", "aod440",
                                                "aeronet_tau440", "ssa440", "aeronet_ssa440", "reduced_chi2", "wall_s")},
                             default=str), flush=True)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mie_aeronet.json").write_text(json.dumps(rows, indent=1, default=str))
    write_markdown(rows, out / "mie_aeronet.md")
    print(f"wrote {out / 'mie_aeronet.md'}")
    return 0


def write_markdown(rows, path):
    """The table of ``rows`` (``mie_aeronet.json``) as markdown."""
    f3 = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    lines = ["# AERONET Haifa: HG defaults against the Mie table", "",
             "`python -m benchmarks.mie_aeronet` (fit_aeronet defaults: observer at 230 m, direct-sun AOD fitted, ssa "
             "free, multiple scattering chosen; `mie`: `model='{\"aerosol_phase\":\"mie\",\"multiple_scattering\":\"sos\"}'`, "
             "free c, v; `mie, 3 deg`: scattering angles from 3 deg instead of 10).", "",
             "| sequence | variant | status | multiple scattering (chosen) | alpha (AERONET) | AOD440 (AERONET) "
             "| ssa440 (AERONET) | v | g | red. chi2 | s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['start']} | {r['variant']} | {r['status']} | {r['multiple_scattering']} | {f3(r['alpha'])} ({f3(r.get('aeronet_alpha'))}) | "
                     f"{f3(r['aod440'])} ({f3(r.get('aeronet_tau440'))}) | {f3(r['ssa440'])} ({f3(r.get('aeronet_ssa440'))}) | "
                     f"{f3(r['v'])} | {f3(r['g']) if r['variant'] == 'hg' else 'table'} | {r['reduced_chi2']:.2f} | {r['wall_s']:.0f} |")
    lines += ["", "The seconds include the compiles of the first fit of each model (later sequences reuse them).", ""]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    raise SystemExit(main())
