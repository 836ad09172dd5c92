#!/usr/bin/env python
"""Convert a Kider et al. 2014 scan folder into the long sky-spectra CSV + a scene JSON.

Usage:
    python examples/kider_to_csv.py ../shared/data/external/kider-cornell-2013/extracted/2013-05-27___11.45.00 out/
    python examples/kider_to_csv.py FOLDER OUT --wavelengths 440,500,675,870 --half-width 2 --keep-sample0

Then fit with ``atmos-fit spectra out/<name>.csv --scene out/<name>.json``.
Azimuths are converted from the files' counter-clockwise convention to clockwise
from north, elevations to zenith angles; times are local EDT (UTC-4).
"""

import argparse
import sys

from fitting import DEFAULT_WAVELENGTHS_NM, InputError, kider_to_csv


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", help="extracted <date>___<HH.MM.SS> folder with 81 .asd.rad.txt files")
    ap.add_argument("out_dir")
    ap.add_argument("--wavelengths", default=",".join(str(w) for w in DEFAULT_WAVELENGTHS_NM),
                    help="comma-separated wavelengths in nm (default 400..700 step 20)")
    ap.add_argument("--half-width", type=float, default=2.0, help="averaging half width, nm")
    ap.add_argument("--keep-sample0", action="store_true", help="keep sample 0 (known to be wrong)")
    ap.add_argument("--utc-offset", type=float, default=-4.0, help="local - UTC of the file names, hours")
    a = ap.parse_args(argv)
    try:
        wls = [float(w) for w in a.wavelengths.split(",") if w.strip()]
        csv_path, scene_path = kider_to_csv(a.folder, a.out_dir, wavelengths_nm=wls, half_width_nm=a.half_width,
                                            keep_sample0=a.keep_sample0, utc_offset_hours=a.utc_offset)
    except (InputError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {csv_path} and {scene_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
