"""Derive ``astm_g173_am0_1nm.csv`` from the ASTM G173-03 reference spectra.

Run once, by hand; the package reads only the CSV it writes::

    python atmos_jax/data/make_astm_table.py \
        /work/shared/data/external/bruneton-clear-sky-inputs/astm-g173.txt \
        atmos_jax/data/astm_g173_am0_1nm.csv

Input: the ASTM G173-03 table as shipped by ebruneton/clear-sky-models
(``input/astm-g173.txt``, commit 4df2ec6609bc0127a478bd34fff29c94352579cc,
BSD-3-Clause repository; ASTM G173 itself is a standard reference table).
Columns: wavelength (nm), extraterrestrial (AM0) W m-2 nm-1, global tilt,
direct + circumsolar. Native steps: 0.5 nm (280-400 nm), 1 nm (400-1700 nm),
5 nm (1700-4000 nm).

Procedure: the AM0 column, read as the piecewise-linear function through its
samples, is averaged exactly over 1 nm cells [k - 0.5, k + 0.5] nm for every
integer k from 280 to 4000 (the end cells are clipped to [280, 280.5] and
[3999.5, 4000]). The average is exact because a 0.05 nm trapezoid grid holds
every breakpoint of the function (all native nodes lie on 0.5 nm multiples).
The cell averages therefore integrate (sum x cell width) to exactly the
trapezoidal integral of the native table, 1347.9 W m-2 over 280-4000 nm.
Values are written with 6 significant digits.
"""

from __future__ import annotations

import sys

import numpy as np


def derive(src_path: str) -> tuple[np.ndarray, np.ndarray]:
    """Return (wavelength_nm, cell-averaged AM0 irradiance W m-2 nm-1)."""
    data = np.loadtxt(src_path)
    wl, am0 = data[:, 0], data[:, 1]
    lo, hi = wl[0], wl[-1]
    fine = np.round(np.arange(lo, hi + 1e-9, 0.05), 6)
    f = np.interp(fine, wl, am0)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(fine))])
    centres = np.arange(int(lo), int(hi) + 1, dtype=float)
    a = np.clip(centres - 0.5, lo, hi)
    b = np.clip(centres + 0.5, lo, hi)
    avg = (np.interp(b, fine, cum) - np.interp(a, fine, cum)) / (b - a)
    return centres, avg


HEADER = """\
# ASTM G173-03 extraterrestrial (AM0) solar spectral irradiance at 1 AU, 1 nm cells
# Origin: ASTM G173-03 reference spectra (a standard reference table), as shipped by
#   github.com/ebruneton/clear-sky-models input/astm-g173.txt (commit 4df2ec66, BSD-3-Clause).
# Derived by atmos_jax/data/make_astm_table.py: the AM0 column, read as the piecewise-linear
#   function through its samples, averaged exactly over [k-0.5, k+0.5] nm for integer k in
#   280..4000 (end cells clipped to the table range). Sum(value * cell width) = 1347.9 W m-2.
# Columns: wavelength_nm (cell centre), irradiance_W_m2_nm (cell average)
wavelength_nm,irradiance_W_m2_nm
"""


def main(argv: list[str]) -> None:
    src, dst = argv[1], argv[2]
    wl, avg = derive(src)
    with open(dst, "w") as fh:
        fh.write(HEADER)
        for w, v in zip(wl, avg):
            fh.write(f"{int(w)},{v:.6g}\n")


if __name__ == "__main__":
    main(sys.argv)
