"""Shared pieces of the ``atmos-fit`` subcommands: parser, errors, float64, outputs.

Bad input ends every subcommand the same way: ONE line on stderr,
``atmos-fit: error: <problem>; fix: <remedy>``, exit status 2, no traceback and
nothing written. Outputs go to ``--out DIR``; an existing non-empty folder is
only reused with ``--force`` (or ``--resume`` / ``--restart-chain``). An MCMC
chain there (``chain.h5``) is never deleted by ``--force``: ``--resume`` continues
it (``--steps`` more), ``--restart-chain`` replaces it, and with neither the run
is refused up front; Ctrl-C while sampling saves every completed step and prints
the command that resumes (exit 130). Heavy modules (jax, numpy, OpenImageIO) are
imported inside functions so ``--help`` is instant.

Example:
    >>> parser = make_parser("image", "fit a sky photograph")       # doctest: +SKIP
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys

PROG = "atmos-fit"
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1


class UsageError(Exception):
    """Bad command-line usage: a one-line message ``problem; fix: remedy``."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (raised as :class:`UsageError`)."""

    def error(self, message):
        raise UsageError(f"{message}; fix: see '{self.prog} --help'")


def make_parser(command: str, description: str) -> Parser:
    """A subcommand parser named ``atmos-fit COMMAND``."""
    return Parser(prog=f"{PROG} {command}", description=description,
                  formatter_class=argparse.RawDescriptionHelpFormatter)


def ssa_value(text: str, allow_aeronet: bool = False):
    """``--ssa`` text -> float in (0, 1], ``"free"`` (or ``"aeronet"``); argparse error otherwise."""
    word = str(text).strip().lower()
    words = ("free", "aeronet") if allow_aeronet else ("free",)
    if word in words:
        return word
    try:
        value = float(word)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or {' / '.join(words)}") from None
    if not (0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"{text!r} is outside (0, 1]")
    return value


def number_type(kind=float, *, low=None, high=None, low_open: bool = False, what: str = "a number"):
    """An argparse ``type=`` for a finite number in a range (one-line error naming the range).

    ``low``/``high``: inclusive bounds (``low_open``: the lower bound excluded). Example:
    ``type=number_type(int, low=1)`` for a count, ``number_type(float, low=0, low_open=True)``
    for a positive width.
    """
    import math

    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        below = low is not None and (value <= low if low_open else value < low)
        if below or (high is not None and value > high):
            lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
            hi = "" if high is None else f"<= {high:g}"
            raise argparse.ArgumentTypeError(f"{text!r} is outside the allowed range ({' and '.join(filter(None, (lo, hi)))})")
        return value

    return parse


COUNT = number_type(int, low=1, what="a whole number")
POSITIVE = number_type(float, low=0.0, low_open=True)


def check_ssa(a) -> None:
    """UsageError when ``--ssa VALUE`` fixes ssa while ``--free`` names it."""
    if a.ssa is None or a.ssa == "free" or a.free is None:
        return
    names = [n.strip() for n in str(a.free).split(",")]
    if "ssa" in names or "aerosol_ssa" in names:
        raise UsageError(f"--ssa {a.ssa} fixes ssa but --free {a.free} frees it; fix: drop ssa from --free, "
                         "or give --ssa free")


def add_fit_options(p: argparse.ArgumentParser, default_free: str, aeronet_ssa: bool = False, *,
                    robust: str = "none", robust_help: str = "robust loss", sun_cone: float = 5.0,
                    sun_cone_help: str = "ignore data within DEG of the sun (default 5)") -> None:
    """Options shared by every fit: free set, ssa, model, solver, MCMC, output (``robust`` / ``sun_cone``:
    the command's defaults and their help)."""
    g = p.add_argument_group("fit")
    g.add_argument("--free", metavar="NAMES", help=f"comma-separated free parameters among c,v,K,p_n,g,ssa,albedo "
                   f"(default {default_free})")
    if aeronet_ssa:
        g.add_argument("--ssa", type=lambda t: ssa_value(t, True), metavar="VALUE|free|aeronet",
                       help="aerosol single-scattering albedo: a value in (0, 1] (fixed), free (fitted in "
                            "0.5..1), or aeronet (fixed at AERONET's own ssa440 of the matched inversion: "
                            "uses AERONET's product as an input). Default: free when a direct-sun AOD is matched "
                            "to the sequence (the measured extinction makes it identifiable), else 1 (no "
                            "absorption: the AOD is then a scattering AOD)")
    else:
        g.add_argument("--ssa", type=ssa_value, metavar="VALUE|free",
                       help="aerosol single-scattering albedo: a value in (0, 1] (fixed) or free (fitted in "
                            "0.5..1; degenerate with the exposure of uncalibrated data). Default 1")
    g.add_argument("--model", default="auto", metavar="auto|fast|accurate|JSON",
                   help="forward-model configuration (default auto)")
    g.add_argument("--solver", default="lm", choices=("lm", "dogleg", "gauss-newton", "bfgs"),
                   help="least-squares solver (default lm = Levenberg-Marquardt)")
    g.add_argument("--multistart", type=number_type(int, low=0, high=1000, what="a whole number"), default=0,
                   metavar="N", help="extra random starts from the prior box")
    g.add_argument("--robust", default=robust, choices=("none", "huber", "cauchy"), help=robust_help)
    g.add_argument("--sun-cone", type=number_type(float, low=0.0, high=60.0), default=sun_cone, metavar="DEG",
                   help=sun_cone_help)
    m = p.add_argument_group("posterior")
    m.add_argument("--mcmc", action="store_true",
                   help="sample the posterior with emcee after the fit: OUT/chain.h5 (rewritten as a whole every "
                        "~10 s, so it can be read while it runs), posterior.nc, corner.png, traces.png; Ctrl-C "
                        "saves every completed step and prints the command that resumes")
    m.add_argument("--walkers", type=int, default=None, metavar="N",
                   help="emcee walkers, >= 1 (default 32; with --resume the chain's own); raised to 2 x free "
                        "parameters + 2 (and to an even number) when smaller")
    m.add_argument("--steps", type=int, default=1000, metavar="N",
                   help="emcee steps, >= 1 (default 1000); with --resume, the steps added to the chain")
    chain = m.add_mutually_exclusive_group()
    chain.add_argument("--resume", action="store_true",
                       help="continue the chain in OUT/chain.h5 (same walkers and free parameters) by --steps "
                            "steps; reuses OUT without --force")
    chain.add_argument("--restart-chain", action="store_true",
                       help="discard the chain in OUT/chain.h5 and start a new one; reuses OUT without --force "
                            "(--force alone never deletes a chain)")
    o = p.add_argument_group("output")
    o.add_argument("--out", required=True, metavar="DIR", help="output folder")
    o.add_argument("--force", action="store_true", help="write into an existing non-empty output folder")


def fail(message: str) -> int:
    """Print the one-line error and return the bad-input exit status."""
    text = " ".join(str(message).split())
    print(f"{PROG}: error: {text}", file=sys.stderr)
    return EXIT_BAD_INPUT


def check_out_dir(out, force: bool) -> pathlib.Path:
    """The output folder; UsageError if it exists non-empty without ``--force`` (nothing is created here)."""
    path = pathlib.Path(out)
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {path} exists and is not a folder; fix: give a folder name")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UsageError(f"output folder {path} exists and is not empty; fix: give another --out, or --force "
                         "to overwrite")
    check_writable(path)
    return path


def check_writable(path: pathlib.Path) -> None:
    """UsageError unless ``path`` (a folder, existing or to be created) can be written, checked without
    creating anything: the folder itself if it exists, else its nearest existing parent."""
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise UsageError(f"--out {path}: {probe} is a file, so the folder cannot be created; fix: give another --out")
    if not os.access(probe, os.W_OK | os.X_OK):
        where = "" if probe == path else f" (its parent {probe} is not writable)"
        raise UsageError(f"cannot write the output folder {path}{where}; fix: give an --out you can write to")


def enable_float64() -> None:
    """float64 for fitting (CLI only; the library never does this) and a persistent compile cache."""
    import jax

    jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("ATMOS_JAX_CACHE", str(pathlib.Path.home() / ".cache" / "atmos-jax" / "jax"))
    if cache and cache.lower() != "none":
        try:
            pathlib.Path(cache).mkdir(parents=True, exist_ok=True)
            jax.config.update("jax_compilation_cache_dir", cache)
            # every program, also the many small ones (dozens, ~0.1 s each to compile, ms to read back)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        except (OSError, AttributeError):  # read-only home or an old jax: just no cache
            pass


def command_line(command: str, argv) -> list:
    """The command line for provenance (``sys.argv`` when run from the shell)."""
    return list(sys.argv) if argv is None else [PROG, command, *map(str, argv)]


def progress(message: str) -> None:
    """A progress line on stderr."""
    print(f"[{PROG}] {message}", file=sys.stderr, flush=True)


def run_guarded(body, argv) -> int:
    """Run ``body(argv)``; bad input -> one line + exit 2, other errors -> one line + exit 1, Ctrl-C -> one
    line (with what was saved and how to resume, when the interrupt says so) + exit 130."""
    import fitting

    try:
        return int(body(argv) or 0)
    except (UsageError, fitting.InputError) as e:
        return fail(str(e))
    except KeyboardInterrupt as e:
        said = " ".join(str(e).split())
        print(f"{PROG}: interrupted" + (f"; {said}" if said else ""), file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - an internal error: one line unless debugging
        if os.environ.get("ATMOS_FIT_DEBUG"):
            raise
        print(f"{PROG}: internal error: {type(e).__name__}: {' '.join(str(e).split())} "
              "(set ATMOS_FIT_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def write_outputs(result, out: pathlib.Path, *, force: bool, mcmc=None, chain=None, chain_flags: bool = True):
    """Write result.json, the observed-vs-fitted figure, a photo's images and the MCMC chain plots.

    Everything is written from the result alone (``result.image`` for a photo's fitted
    render and residual maps, ``result.posterior`` for the chain plots). The chain goes to
    ``out/chain.h5`` as atomic snapshots (readable while it runs); posterior.nc and the plots
    come from the whole chain, a resumed one included. Ctrl-C while sampling raises a
    ``KeyboardInterrupt`` whose one-line message says how many steps are saved and gives the
    command that resumes (:func:`run_guarded` prints it, exit 130).

    Args:
        result: a FitResult.
        mcmc: (walkers, steps) to sample the posterior first, or None.
        chain: an existing ``out/chain.h5``: ``"resume"`` (continue it by ``steps``), ``"restart"``
            (replace it), or None (an existing chain is refused: ``force`` never deletes one). The
            subcommands pass ``a.chain_mode`` (set by :func:`start_fit` from ``--resume`` / ``--restart-chain``).
        chain_flags: whether the command has ``--resume`` / ``--restart-chain`` (the refusal's fix names them).
    Returns (the result written, which carries the posterior when sampled; the written paths).
    """
    import fitting

    mode = chain
    force = force or mode is not None            # --resume / --restart-chain reuse the folder
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if mcmc is not None:
        walkers, steps = mcmc
        walkers = 32 if walkers is None else walkers
        chain_path = out / "chain.h5"
        held = check_chain(chain_path, mode, walkers, len(result.theta), chain_flags) if chain_path.exists() else 0
        progress(f"MCMC: {walkers} walkers x {steps} steps" + (f", continuing the {held} steps of {chain_path}"
                                                               if mode == "resume" and held else "") + " ...")
        try:
            result = fitting.sample_posterior(result, n_walkers=walkers, n_steps=steps, chain_path=chain_path,
                                              resume=mode == "resume", progress=True)
        except KeyboardInterrupt as e:
            raise KeyboardInterrupt(interrupted_message(e, result.provenance.get("command_line"))) from None
        written.append(chain_path)
        post = result.posterior
        for w in post.summary.get("warnings", []):
            progress(f"MCMC warning: {w}")
        written.append(fitting.plot_corner(post.samples, post.names, out / "corner.png"))
        written.append(fitting.plot_traces(post.chain, post.names, out / "traces.png"))
    if result.image is not None:
        from ._image_outputs import write_image_outputs

        progress("rendering the fitted image ...")
        written += write_image_outputs(result, out, force=force)
    written.append(fitting.plot_observed_vs_fitted(result, out / "observed_vs_fitted.png"))
    written.append(fitting.write_json(out / "result.json", result.to_dict()))
    return result, written


def start_fit(a):
    """The shared prologue of the fitting subcommands: validate ``--free``, ``--ssa``, the MCMC settings, the
    output folder and the chain in it, then float64.

    Returns the output folder (``pathlib.Path``); raises the one-line errors of
    ``parse_free`` / :func:`check_ssa` / :func:`check_mcmc_options` / :func:`check_out_dir` /
    :func:`check_chains` before anything is written or compiled. Sets ``a.chain_mode`` ("resume",
    "restart" or None) from ``--resume`` / ``--restart-chain`` for :func:`write_outputs` (both reuse the
    output folder without ``--force``) and sets ``a.walkers`` when it was not given (the chain's own with ``--resume``, else 32).
    """
    if a.free is not None:
        import fitting

        fitting.parse_free(a.free)
    check_ssa(a)
    check_mcmc_options(a)
    mode = "resume" if getattr(a, "resume", False) else "restart" if getattr(a, "restart_chain", False) else None
    check_chains(a, pathlib.Path(a.out), mode)   # first: an existing chain's message names --resume / --restart-chain
    out = check_out_dir(a.out, a.force or mode is not None)
    a.chain_mode = mode   # for write_outputs(..., chain=a.chain_mode)
    enable_float64()
    return out


def check_mcmc_options(a) -> None:
    """UsageError for ``--walkers`` / ``--steps`` below 1, or ``--resume`` / ``--restart-chain`` without ``--mcmc``."""
    if a.walkers is not None and a.walkers < 1:
        raise UsageError(f"--walkers {a.walkers} is below 1; fix: give --walkers N with N >= 1 (raised to 2 x free "
                         "parameters + 2 anyway), or leave it out (default 32)")
    if a.steps < 1:
        raise UsageError(f"--steps {a.steps} is below 1; fix: give --steps N with N >= 1 (default 1000)")
    for flag, name in (("--resume", "resume"), ("--restart-chain", "restart_chain")):
        if getattr(a, name, False) and not a.mcmc:
            raise UsageError(f"{flag} is about the MCMC chain but --mcmc is not given; fix: add --mcmc, or drop {flag}")


def check_chains(a, out: pathlib.Path, mode) -> None:
    """Check the chain(s) already in ``out`` (``chain.h5``, or ``*/chain.h5`` of an AERONET file's sequences) against
    ``--mcmc`` / ``--resume`` / ``--restart-chain`` / ``--walkers``; set ``a.walkers`` when not given."""
    chains = sorted(p for p in [out / "chain.h5", *out.glob("*/chain.h5")] if p.is_file()) if out.is_dir() else []
    if a.mcmc and mode == "resume":
        if not chains:
            raise UsageError(f"--resume but {out / 'chain.h5'} does not exist; fix: drop --resume to start a new chain")
        if a.walkers is None:
            a.walkers = chain_facts(chains[0])[0]
    for path in chains if a.mcmc else ():
        check_chain(path, mode, 32 if a.walkers is None else a.walkers)
    if a.walkers is None:
        a.walkers = 32


def chain_facts(path) -> tuple:
    """``(walkers, parameters, steps)`` of a chain file; UsageError when it is not a readable emcee chain."""
    import fitting

    try:
        return fitting.chain_shape(path)
    except fitting.InputError as e:
        raise UsageError(f"{str(e).split('; fix:')[0]}; fix: --restart-chain to discard it, or give another --out")


def check_chain(path, mode, walkers: int, n_params: int | None = None, flags: bool = True) -> int:
    """An existing chain file against the run: refused without ``--resume`` / ``--restart-chain`` (``flags``:
    the command has them, else the fix says to delete it); with ``--resume`` its walkers (and, when known,
    ``n_params``) must match. Returns the steps it holds."""
    import fitting

    if mode == "restart":
        return 0
    w, n, steps = chain_facts(path)
    if mode is None:
        fix = ("add --resume to continue it, or --restart-chain to discard it and start again" if flags else
               "delete it to start again, or give another --out")
        raise UsageError(f"{path} already holds an MCMC chain ({steps} steps, {w} walkers x {n} parameters); "
                         f"fix: {fix}")
    if mode == "resume" and steps > 0:
        n_run = n if n_params is None else n_params
        want = fitting.ensemble_size(walkers, n_run)
        if (w, n) != (want, n_run):
            raise UsageError(f"{path} holds {w} walkers x {n} parameters, not {want} x {n_run} (--walkers {walkers}"
                             f"{'' if n_params is None else ' and this fit'}); fix: resume with --walkers {w} and the "
                             "--free / --ssa of the chain's run, or --restart-chain to discard it")
    return steps


def interrupted_message(e: KeyboardInterrupt, command) -> str:
    """The one line for a Ctrl-C while sampling: the steps saved and the command that resumes (``command``: the
    provenance command line; ``--steps`` becomes the steps left, ``--resume`` is added)."""
    import shlex

    if getattr(e, "n_saved", None) is None:
        return " ".join(str(e).split())
    words, skip = [], False
    for w in list(command or [PROG, "..."])[1:]:
        w = str(w)
        if skip or w in ("--force", "--resume", "--restart-chain") or w.startswith("--steps="):
            skip = False
            continue
        if w == "--steps":
            skip = True
            continue
        words.append(w)
    left = max(e.n_requested - e.n_done, 1)
    resume = shlex.join([PROG, *words, "--steps", str(left), "--resume"])
    return (f"{e.n_saved} MCMC steps saved in {e.chain_path} ({e.n_done} of {e.n_requested} of this run, no "
            f"completed step lost); to finish: {resume}")
