"""Shared pieces of the ``atmos-fit`` subcommands: parser, errors, float64, outputs.

Bad input ends every subcommand the same way: ONE line on stderr,
``atmos-fit: error: <problem>; fix: <remedy>``, exit status 2, no traceback and
nothing written. Outputs go to ``--out DIR``; an existing non-empty folder is
only reused with ``--force``. Heavy modules (jax, numpy, OpenImageIO) are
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
                            "uses AERONET's product as an input). Default 1 (no absorption: the AOD is then "
                            "a scattering AOD)")
    else:
        g.add_argument("--ssa", type=ssa_value, metavar="VALUE|free",
                       help="aerosol single-scattering albedo: a value in (0, 1] (fixed) or free (fitted in "
                            "0.5..1; degenerate with the exposure of uncalibrated data). Default 1")
    g.add_argument("--model", default="auto", metavar="auto|fast|accurate|JSON",
                   help="forward-model configuration (default auto)")
    g.add_argument("--solver", default="lm", choices=("lm", "dogleg", "gauss-newton", "bfgs"),
                   help="least-squares solver (default lm = Levenberg-Marquardt)")
    g.add_argument("--multistart", type=int, default=0, metavar="N", help="extra random starts from the prior box")
    g.add_argument("--robust", default=robust, choices=("none", "huber", "cauchy"), help=robust_help)
    g.add_argument("--sun-cone", type=float, default=sun_cone, metavar="DEG", help=sun_cone_help)
    m = p.add_argument_group("posterior")
    m.add_argument("--mcmc", action="store_true", help="sample the posterior with emcee after the fit")
    m.add_argument("--walkers", type=int, default=32, metavar="N", help="emcee walkers (default 32)")
    m.add_argument("--steps", type=int, default=1000, metavar="N", help="emcee steps (default 1000)")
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
    return path


def enable_float64() -> None:
    """float64 for fitting (CLI only; the library never does this) and a persistent compile cache."""
    import jax

    jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("ATMOS_JAX_CACHE", str(pathlib.Path.home() / ".cache" / "atmos-jax" / "jax"))
    if cache and cache.lower() != "none":
        try:
            pathlib.Path(cache).mkdir(parents=True, exist_ok=True)
            jax.config.update("jax_compilation_cache_dir", cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
        except (OSError, AttributeError):  # read-only home or an old jax: just no cache
            pass


def command_line(command: str, argv) -> list:
    """The command line for provenance (``sys.argv`` when run from the shell)."""
    return list(sys.argv) if argv is None else [PROG, command, *map(str, argv)]


def progress(message: str) -> None:
    """A progress line on stderr."""
    print(f"[{PROG}] {message}", file=sys.stderr, flush=True)


def run_guarded(body, argv) -> int:
    """Run ``body(argv)``; bad input -> one line + exit 2, other errors -> one line + exit 1."""
    import fitting

    try:
        return int(body(argv) or 0)
    except (UsageError, fitting.InputError) as e:
        return fail(str(e))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - an internal error: one line unless debugging
        if os.environ.get("ATMOS_FIT_DEBUG"):
            raise
        print(f"{PROG}: internal error: {type(e).__name__}: {' '.join(str(e).split())} "
              "(set ATMOS_FIT_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def write_outputs(result, out: pathlib.Path, *, force: bool, mcmc=None):
    """Write result.json, the observed-vs-fitted figure, a photo's images and the MCMC chain plots.

    Everything is written from the result alone (``result.image`` for a photo's fitted
    render and residual maps, ``result.posterior`` for the chain plots).

    Args:
        result: a FitResult.
        mcmc: (walkers, steps) to sample the posterior first, or None.
    Returns (the result written, which carries the posterior when sampled; the written paths).
    """
    import fitting

    out.mkdir(parents=True, exist_ok=True)
    written = []
    if mcmc is not None:
        walkers, steps = mcmc
        chain_path = out / "chain.h5"
        if chain_path.exists() and force:
            chain_path.unlink()
        progress(f"MCMC: {walkers} walkers x {steps} steps ...")
        result = fitting.sample_posterior(result, n_walkers=walkers, n_steps=steps, chain_path=chain_path,
                                          progress=True)
        written.append(chain_path)
        post = result.posterior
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
    """The shared prologue of the fitting subcommands: validate ``--free``, ``--ssa`` and the output folder,
    then float64.

    Returns the output folder (``pathlib.Path``); raises the one-line errors of
    ``parse_free`` / :func:`check_ssa` / :func:`check_out_dir` before anything is written.
    """
    if a.free is not None:
        import fitting

        fitting.parse_free(a.free)
    check_ssa(a)
    out = check_out_dir(a.out, a.force)
    enable_float64()
    return out
