"""``atmos-fit batch MANIFEST --out DIR``: fit many skies, one compile per shape, on this machine or Dask.

MANIFEST is a CSV (``id,kind,data,scene`` + optional ``time`` and fit-option columns; paths
relative to it; docs/scene-format.md, "Batch manifests"), a case folder (``scene.json`` + one
data file), a folder of case folders, or a quoted glob of them. Photos of the same shape and
settings share one model choice and one compiled solver and are fitted in vectorized batches.
Writes ``DIR/<id>/result.json`` per item, ``DIR/results.parquet`` and ``DIR/results.csv`` (one
row per item: status, the one-line error of a bad item, estimates and derived values with their
std, reduced chi-square, model, wall time), ``DIR/timeseries.png`` when items carry times and
``DIR/batch.json`` (provenance). A rerun into the same DIR skips the items whose result exists
for the same inputs and options (``--refit`` fits them again).

Example:
    atmos-fit batch frames.csv --out batch-out --workers 0
    atmos-fit batch 'cases/*' --out batch-out --workers 2 --free c,v
    atmos-fit batch frames.csv --out batch-out --scheduler tcp://10.0.0.5:8786
"""

from __future__ import annotations

import os
import pathlib

from ._common import (COUNT, POSITIVE, UsageError, check_writable, command_line, enable_float64, make_parser,
                      number_type, progress, run_guarded, ssa_value)

DESCRIPTION = __doc__.split("\n\n")[0] + "\n\n" + __doc__.split("Example:")[1]


def build_parser():
    p = make_parser("batch", DESCRIPTION)
    p.add_argument("manifest", help="manifest CSV, case folder, folder of case folders, or a quoted glob")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (reused by a rerun: finished items "
                   "are skipped)")
    r = p.add_argument_group("running")
    r.add_argument("--workers", type=number_type(int, low=0, what="a whole number"), default=None, metavar="N",
                   help=f"Dask LocalCluster workers (default: the machine's cores, {os.cpu_count()}); 0 fits in this "
                        "process")
    r.add_argument("--scheduler", metavar="ADDRESS", help="submit to a running Dask scheduler (tcp://host:8786)")
    r.add_argument("--batch-size", type=COUNT, default=32, metavar="N", help="most items per vectorized solve "
                   "(default 32)")
    r.add_argument("--sun-band", type=number_type(float, low=0.0, high=90.0), default=15.0, metavar="DEG",
                   help="a chosen model is shared by the items within one sun-zenith band of DEG (default 15; "
                        "0: one model per group whatever the sun)")
    r.add_argument("--refit", action="store_true", help="fit every item again (ignore finished results)")
    r.add_argument("--force", action="store_true", help="write into a non-empty folder that is not a batch's")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("fit options (defaults for every item; a manifest column overrides them)")
    g.add_argument("--free", metavar="NAMES", help="comma-separated free parameters (default: as atmos-fit image / "
                   "spectrum / aeronet)")
    g.add_argument("--ssa", type=lambda t: ssa_value(t, True), metavar="VALUE|free|aeronet")
    g.add_argument("--model", metavar="auto|fast|accurate|JSON", help="forward model (default auto, chosen once "
                   "per group)")
    g.add_argument("--multiple-scattering", metavar="auto|none|sos-fast|sos")
    g.add_argument("--solver", choices=("lm", "dogleg", "gauss-newton"))
    g.add_argument("--max-steps", type=COUNT, metavar="N")
    g.add_argument("--max-pixels", type=COUNT, metavar="N", help="photo pixel budget (default 4096)")
    g.add_argument("--gains", action="store_true", default=None, help="photos: one exposure per channel")
    g.add_argument("--noise", choices=("relative", "poisson-gaussian"))
    g.add_argument("--rel-noise", type=POSITIVE, metavar="F")
    g.add_argument("--robust", choices=("none", "huber", "cauchy"))
    g.add_argument("--sun-cone", type=number_type(float, low=0.0, high=60.0), metavar="DEG")
    return p


def _options(a) -> dict:
    names = ("free", "ssa", "model", "multiple_scattering", "solver", "max_steps", "max_pixels", "gains", "noise",
             "rel_noise", "robust", "sun_cone")
    return {n: getattr(a, n) for n in names if getattr(a, n) is not None}


def _check_out(out: pathlib.Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder; fix: give a folder name")
    is_batch = (out / ".batch").is_dir() or (out / "results.csv").is_file()
    if out.is_dir() and any(out.iterdir()) and not is_batch and not force:
        raise UsageError(f"output folder {out} exists, is not empty and holds no batch; fix: give another --out, "
                         "or --force to write into it")
    check_writable(out)


def main(argv=None) -> int:
    """Entry point of ``atmos-fit batch``."""
    return run_guarded(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    out = pathlib.Path(a.out)
    _check_out(out, a.force)
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise UsageError("pyarrow is not installed (results.parquet needs it); fix: pip install "
                         "'atmos-jax[batch]'") from None
    workers = (os.cpu_count() or 1) if a.workers is None else a.workers
    import fitting

    if a.free is not None:
        fitting.parse_free(a.free)
    if workers or a.scheduler:
        fitting.require_dask()

    items = fitting.manifest_items(a.manifest)  # a bad manifest: one line, before anything is compiled
    n_bad = sum(i.error is not None for i in items)
    enable_float64()
    where = f"on Dask at {a.scheduler}" if a.scheduler else (f"on {workers} Dask workers" if workers else
                                                              "in this process")
    progress(f"{len(items)} items ({n_bad} refused by the manifest checks), {where} ...")
    argv_words = command_line("batch", argv)
    table, _ = fitting.fit_many(items, out, options=_options(a), batch_size=a.batch_size, workers=workers,
                                scheduler=a.scheduler, resume=not a.refit, sun_band_deg=a.sun_band or None,
                                progress=not a.no_progress, argv=argv_words)
    failed = table[table["status"] == "error"]
    for _, row in failed.iterrows():
        progress(f"{row['id']}: {row['error']}")
    print(f"{len(table) - len(failed)} of {len(table)} items fitted; wrote {out}/results.parquet, {out}/results.csv")
    return 0 if len(failed) < len(table) else 2
