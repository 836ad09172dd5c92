"""Rebuild ``mie_junge_table.npz``, the Junge-aerosol Mie table of ``Model(aerosol_phase="mie")``.

Run once, by hand (needs the ``mie`` extra: ``pip install "atmos-jax[mie]"``; about 1-2 minutes)::

    python atmos_jax/data/make_mie_table.py [OUT.npz] [--n REAL --k IMAG]

Defaults: ``atmos_jax/data/mie_junge_table.npz``, m = 1.45 - 0.005i, Junge dN/dr ~ r^-(v+1)
for r in 0.03-10 um, 17 Chebyshev-Lobatto points of v in 2-5, 14 wavelengths 300-1100 nm,
1500 radii, 64 Legendre moments (``atmos_jax.build_mie_table``; the method is in
``atmos_jax/_mie_build.py``).
"""

from __future__ import annotations

import argparse
import pathlib

import atmos_jax


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default=str(pathlib.Path(__file__).resolve().parent / "mie_junge_table.npz"))
    ap.add_argument("--n", type=float, default=atmos_jax.DEFAULT_REFRACTIVE_INDEX.real, help="real refractive index")
    ap.add_argument("--k", type=float, default=-atmos_jax.DEFAULT_REFRACTIVE_INDEX.imag,
                    help="imaginary refractive index k >= 0 (m = n - i k)")
    args = ap.parse_args(argv)
    table = atmos_jax.build_mie_table(args.out, refractive_index=complex(args.n, -args.k))
    print(f"wrote {args.out}: v {table['v_nodes'][0]:g}-{table['v_nodes'][-1]:g} ({table['v_nodes'].size} nodes), "
          f"{table['wavelength_nm'].size} wavelengths, {table['theta_deg'].size} angles, m = {args.n} - {args.k}i")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
