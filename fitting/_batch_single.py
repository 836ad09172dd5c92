"""Batch items fitted one by one: sky spectra (``fit_spectra``) and AERONET files (``fit_aeronet``).

Their shapes differ from item to item (directions, wavelengths, suns), so they are not stacked;
within one process the compiled solver of a shape is reused by every later item of that shape.
An AERONET item without a ``time`` fits every sequence of its file (``sequences=inversion``:
only those with an AERONET inversion), each under the id ``<id>_<YYYYMMDDTHHMMSSZ>``; a damaged
sequence gets its one-line error and the others are fitted.
"""

from __future__ import annotations

from ._errors import InputError
from ._files import file_sha256

__all__ = ["run_single_item", "fit_kwargs", "sequence_id"]


def fit_kwargs(opts: dict) -> dict:
    """The keyword arguments of ``fit_spectra`` / ``fit_aeronet`` from an item's effective options."""
    from ._observation import NoiseModel

    kw = {k: opts[k] for k in ("free", "ssa", "model", "solver", "max_steps", "multiple_scattering", "robust")
          if k in opts}
    if "sun_cone" in opts:
        kw["sun_cone_deg"] = opts["sun_cone"]
    if "direct" in opts:  # AERONET: auto (files beside the sky file), none, or the files given
        word = str(opts["direct"])
        kw["direct"] = {"auto": "auto", "none": None}.get(word.lower(), word.split(";") if ";" in word else word)
    if "rel_noise" in opts or "noise" in opts:
        kw["noise"] = NoiseModel(kind=opts.get("noise", "relative"), rel=float(opts.get("rel_noise", 0.05)),
                                 floor_fraction=0.001)
    return kw


def sequence_id(item_id: str, start_iso: str) -> str:
    """``<id>_<YYYYMMDDTHHMMSSZ>``: the id of one AERONET sequence of an item."""
    stamp = start_iso.replace("-", "").replace(":", "").replace("+0000", "Z").replace("+00:00", "Z")
    return f"{item_id}_{stamp}"


def run_single_item(item, opts: dict, argv=None) -> list:
    """Fit one spectrum or AERONET item: [(id, kind, FitResult or None, error line or None)] (an AERONET
    file without a time: one entry per sequence, ids from :func:`sequence_id`)."""
    try:
        if item.kind == "spectrum":
            from ._fit_spectra import fit_spectra

            res = fit_spectra(str(item.data), str(item.scene), argv=argv, **fit_kwargs(opts))
            return [(item.id, item.kind, res, None)]
        from ._fit_aeronet import fit_aeronet

        if item.time is not None:
            return [(item.id, item.kind, fit_aeronet(str(item.data), item.time, argv=argv,
                                                     **fit_kwargs(opts))[0], None)]
        from ._io_aeronet import load_aeronet_sequences

        seqs = load_aeronet_sequences(str(item.data))
        if opts.get("sequences") == "inversion":
            seqs = [q for q in seqs if q.inversion is not None]
        out, good = [], []
        for q in seqs:  # a damaged sequence is skipped with its one line; the others are fitted
            if q.damaged_lines:
                line, problem = q.damaged_lines[0]
                out.append((sequence_id(item.id, q.start_time.isoformat()), item.kind, None,
                            f"the sequence has a damaged row (line {line}: {problem}); fix: download the file again"))
            else:
                good.append(q)
        if not good:
            return out or [(item.id, item.kind, None, "no complete sequence to fit; fix: give another file")]
        results = fit_aeronet(good, argv=argv, inputs={str(item.data): file_sha256(item.data)},
                              **fit_kwargs(opts))
        return out + [(sequence_id(item.id, r.observation["sequence_start"]), item.kind, r, None) for r in results]
    except InputError as e:
        return [(item.id, item.kind, None, str(e))]
