"""``atmos-fit``: estimate aerosol (c, v, K) and Rayleigh depolarization from skies.

Subcommands (one module each, ``main(argv=None) -> int``):

- ``image PATH``: a sky photograph (uncalibrated: exposure fitted);
- ``spectrum PATH --scene FILE``: sky radiance spectra (CSV);
- ``aeronet PATH [--time ISO]``: AERONET almucantar / principal-plane sequences;
- ``demo [--out DIR]``: fit the bundled synthetic sky and compare with the truth.

Bad input: one line ``atmos-fit: error: ...; fix: ...`` on stderr, exit status 2.

Example:
    $ atmos-fit demo --out demo-fit
"""

from __future__ import annotations

import sys

COMMANDS = {
    "image": ("fitting.cli.image", "fit a sky photograph (EXR/PNG/...)"),
    "spectrum": ("fitting.cli.spectrum", "fit sky radiance spectra (long CSV + scene)"),
    "aeronet": ("fitting.cli.aeronet", "fit AERONET almucantar / principal-plane sequences"),
    "batch": ("fitting.cli.batch", "fit many skies (manifest CSV or case folders): one compile per shape, Dask"),
    "demo": ("fitting.cli.demo", "fit the bundled synthetic sky image and compare with its truth"),
}
USAGE = "usage: atmos-fit {image,spectrum,aeronet,demo} ... [-h]"


def _help() -> str:
    lines = [USAGE, "", __doc__.split("\n\n")[0], "", "subcommands:"]
    lines += [f"  {name:10s} {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["", "Run 'atmos-fit COMMAND --help' for a command's options."]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Dispatch ``atmos-fit COMMAND ...`` to the subcommand's ``main``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_help())
        return 0 if args else 2
    if args[0] == "--version":
        from importlib.metadata import version

        print(f"atmos-fit {version('atmos-jax')}")
        return 0
    name = args[0]
    if name not in COMMANDS:
        print(f"atmos-fit: error: unknown command {name!r}; fix: use one of {', '.join(COMMANDS)} "
              "(atmos-fit --help)", file=sys.stderr)
        return 2
    import importlib

    module = importlib.import_module(COMMANDS[name][0])
    return module.main(args[1:])


if __name__ == "__main__":
    sys.exit(main())
