"""``atmos-fit aeronet FILE.alm|FILE.ppl [--time ISO]``: fit AERONET sky-scan sequences.

A sequence is the 1020 nm scan starting at ``--time`` and the scans that
follow within minutes, all wavelengths together, absolute radiances (each
scan with its own sun zenith). Without ``--time`` every sequence of the file
is fitted, each into its own sub-folder ``<start>_<kind>/`` of ``--out``.
``result.json`` carries AERONET's own inversion (alpha 440-870, tau 440, ssa440)
under ``"reference"`` beside ours. Direct-sun AODs (``.lev15``/``.lev20``/``.aot`` of the
same site beside the file, or ``--direct FILE``) measured within 10 min of a sequence are
fitted with its radiances, and the single-scattering albedo is then fitted too.

Example:
    atmos-fit aeronet 170901_170930_Technion_Haifa_IL.alm --time 2017-09-05T05:46:19Z --out fit/
"""

from __future__ import annotations

from ._common import (POSITIVE, add_fit_options, command_line, make_parser, progress,
                      run_guarded, start_fit, write_outputs)


def build_parser():
    p = make_parser("aeronet", __doc__.split("\n\n")[0] + "\n\n" + __doc__.split("Example:")[1])
    p.add_argument("path", help="AERONET V2 raw almucantar (.alm) or principal-plane (.ppl) file")
    p.add_argument("--time", metavar="ISO", help="start of one sequence's 1020 nm scan, UTC (default: all)")
    p.add_argument("--bandwidth", type=POSITIVE, default=10.0, metavar="NM", help="filter width (default 10 nm)")
    p.add_argument("--rel-noise", type=POSITIVE, default=0.05, metavar="F", help="relative noise (default 0.05)")
    p.add_argument("--channels", default="440,500,675,870,1020", metavar="NM,..",
                   help="nominal channels to fit, or 'all' (default 440,500,675,870,1020: 1640 nm dropped)")
    p.add_argument("--direct", action="append", metavar="FILE",
                   help="AERONET direct-sun AOD file (.lev15, .lev20, .aot; V2 or V3), repeatable (default: those of "
                        "the same site in the sky file's folder). With a match the AOD is fitted jointly and ssa is "
                        "free unless --ssa says otherwise")
    p.add_argument("--no-direct", action="store_true", help="sky radiances only (no direct-sun AOD; ssa 1 by default)")
    p.add_argument("--direct-sigma", type=POSITIVE, default=0.01, metavar="TAU",
                   help="1-sigma of a direct-sun AOD (default 0.01)")
    p.add_argument("--multiple-scattering", default="auto", metavar="auto|none|sos-fast|sos",
                   help="multiple scattering: auto (default: chosen with the model for the scene; sos-fast for a "
                        "--model given by name) or a fixed setting")
    # AERONET defaults (benchmarks/real_data.py): HG cannot follow the aureole inside 10 deg; Cauchy drops outliers
    add_fit_options(p, "c,v,g", aeronet_ssa=True, robust="cauchy",
                    robust_help="robust loss (default cauchy: isolated outliers in the scans)", sun_cone=10.0,
                    sun_cone_help="ignore points within DEG scattering angle of the sun (default 10: HG cannot "
                                  "follow the aureole)")
    return p


def _channels(text: str):
    import fitting

    if text.strip().lower() == "all":
        return None
    try:
        return tuple(int(float(c)) for c in text.split(",") if c.strip())
    except ValueError:
        raise fitting.InputError(f"--channels {text!r} is not a comma-separated list of nm", "e.g. 440,500,675,870") from None


def main(argv=None) -> int:
    """Entry point of ``atmos-fit aeronet``."""
    return run_guarded(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    if a.direct and a.no_direct:
        import fitting

        raise fitting.InputError("--direct and --no-direct contradict each other", "give one of them")
    out = start_fit(a)
    import fitting

    channels_nm = _channels(a.channels)
    seqs = fitting.load_aeronet_sequences(a.path)
    if a.time is not None:
        seqs = [fitting.find_sequence(seqs, a.time)]
    inputs = {str(a.path): fitting.file_sha256(a.path)}
    skipped = []
    for i, q in enumerate(seqs):
        try:
            (res,) = fitting.fit_aeronet(q, free=a.free, model=a.model, solver=a.solver, bandwidth_nm=a.bandwidth,
                                         noise=fitting.NoiseModel(rel=a.rel_noise, floor_fraction=0.001),
                                         robust=a.robust, sun_cone_deg=a.sun_cone, channels_nm=channels_nm,
                                         multiple_scattering=a.multiple_scattering, ssa=a.ssa, inputs=inputs,
                                         direct=None if a.no_direct else (a.direct or "auto"),
                                         direct_sigma=a.direct_sigma,
                                         argv=command_line("aeronet", argv),
                                         on_checked=lambda i=i: progress(
                                             f"[{i + 1}/{len(seqs)}] fitting the sequence at {seqs[i].start_time.isoformat()}"
                                             f"{' (the first fit compiles, ~30 s)' if i == 0 else ''} ..."))
        except fitting.InputError as e:
            if len(seqs) == 1:
                raise
            # one bad sequence (damaged rows, too few points) does not stop the others
            skipped.append(str(e))
            progress(f"[{i + 1}/{len(seqs)}] {q.start_time.isoformat()}: skipped: {e}")
            continue
        sub = out if len(seqs) == 1 else out / f"{q.start_time.strftime('%Y-%m-%dT%H%M%SZ')}_{q.kind}"
        res, _ = write_outputs(res, sub, force=a.force, mcmc=(a.walkers, a.steps) if a.mcmc else None,
                               chain=a.chain_mode)
        ref = res.reference
        ours = ref["ours"]
        theirs = (f"AERONET alpha440-870 {ref.get('alpha440_870')}, tau440 {ref.get('tau440')}, "
                  f"ssa440 {ref.get('ssa440')}" if ref["available"] else "no AERONET inversion matched")
        ssa_ours = ours["ssa440"]
        ssa_txt = (f", ssa {ssa_ours['value']:.3f} +- {ssa_ours['std']:.3f}" if ssa_ours["value"] is not None else "")
        progress(f"[{i + 1}/{len(seqs)}] {q.start_time.isoformat()}: {res.status}; ssa {res.observation['ssa_source']}; "
                 f"ours alpha440-870 "
                 f"{ours['alpha440_870']['value']:.3f} +- {ours['alpha440_870']['std']:.3f}, extinction AOD440 "
                 f"{ours['aod440']['value']:.3f} +- {ours['aod440']['std']:.3f}{ssa_txt}; {theirs}")
        if len(seqs) == 1:
            print(res.summary())
    if len(skipped) == len(seqs):
        raise fitting.InputError(f"no sequence of {a.path} could be fitted (first: {skipped[0]})")
    if skipped:
        print(f"{len(skipped)} of {len(seqs)} sequences skipped (see the lines above)")
    print(f"wrote {out}")
    return 0
