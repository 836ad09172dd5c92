#!/usr/bin/env python
"""Corner plot of an ``atmos-fit ... --mcmc`` chain.

Usage:
    python examples/plot_corner.py FIT_DIR [--out corner.png] [--discard N]

Reads ``FIT_DIR/chain.h5`` (emcee HDF5 backend, solver coordinates) and
``FIT_DIR/result.json`` (free names, fixed values) and plots the physical
parameters (c in its physical units).
"""

import argparse
import json
import pathlib
import sys


def physical_samples(fit_dir: pathlib.Path, discard=None, flat=True):
    """(samples, names) in physical units from a fit folder."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import emcee
    import jax.numpy as jnp
    import numpy as np

    from fitting import FreeParameters

    res = json.loads((fit_dir / "result.json").read_text())
    fp = FreeParameters.from_names(res["free"])
    fixed = {k: v["value"] for k, v in res["estimates"].items()}
    backend = emcee.backends.HDFBackend(str(fit_dir / "chain.h5"), name="mcmc", read_only=True)
    discard = backend.iteration // 4 if discard is None else discard
    chain = backend.get_chain(discard=discard, flat=flat)
    to_values = jax.vmap(lambda t: jnp.stack(list(fp.values(t, fixed).values())))
    vals = np.asarray(to_values(jnp.asarray(chain.reshape(-1, chain.shape[-1]))))
    return vals.reshape(chain.shape), list(fp.names)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fit_dir", type=pathlib.Path)
    ap.add_argument("--out", type=pathlib.Path)
    ap.add_argument("--discard", type=int)
    a = ap.parse_args(argv)
    from fitting import plot_corner

    samples, names = physical_samples(a.fit_dir, a.discard)
    print("wrote", plot_corner(samples, names, a.out or a.fit_dir / "corner.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
