#!/usr/bin/env python
"""Walker traces of an ``atmos-fit ... --mcmc`` chain (physical units), to judge burn-in and mixing.

Usage:
    python examples/plot_traces.py FIT_DIR [--out traces.png]
"""

import argparse
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fit_dir", type=pathlib.Path)
    ap.add_argument("--out", type=pathlib.Path)
    a = ap.parse_args(argv)
    from plot_corner import physical_samples

    from fitting import plot_traces

    chain, names = physical_samples(a.fit_dir, discard=0, flat=False)
    print("wrote", plot_traces(chain, names, a.out or a.fit_dir / "traces.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
