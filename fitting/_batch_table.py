"""The batch's tidy table: one row per item from its ``result.json`` object, written as Parquet and CSV,
and the time-series figure (alpha, AOD(550), ssa with error bars against time).

Columns: ``id``, ``kind``, ``time``, ``status``, ``error`` (the one-line problem of an item that
could not be fitted), ``n_warnings``, ``<parameter>`` and ``<parameter>_std`` for every
parameter (std 0 where fixed) plus ``<parameter>_free``, every derived quantity and its std
(``angstrom_exponent``, ``angstrom_exponent_440_870``, ``aod_440``, ``aod_550``, ``aod_870``,
``turbidity``, ``rayleigh_optical_depth_550nm``, ``scattering_aod_440``, ``junge_v_minus_2`` where the
result has it), ``reduced_chi2``,
``n_steps``, ``model_geometry``, ``model_nodes``, ``multiple_scattering``, ``model_choice``
(the batch's rule in words, empty for a model given), ``wall_time_s`` and, for AERONET items,
AERONET's own ``aeronet_alpha440_870``, ``aeronet_tau440``, ``aeronet_ssa440``.

Example:
    >>> row = table_row("frame-001", "image", result.to_dict(), time="2024-05-01T10:00:00Z")   # doctest: +SKIP
"""

from __future__ import annotations

import pathlib

import numpy as np

from ._files import atomic_path
from ._parameters import PARAMETER_ORDER

__all__ = ["table_row", "error_row", "table_frame", "write_table", "plot_time_series", "DERIVED_COLUMNS"]

DERIVED_COLUMNS = ("angstrom_exponent", "angstrom_exponent_440_870", "aod_440", "aod_550", "aod_870", "turbidity",
                   "rayleigh_optical_depth_550nm", "scattering_aod_440", "junge_v_minus_2")


def _derived(d: dict) -> dict:
    flat = {k: d.get(k) for k in DERIVED_COLUMNS if not k.startswith("aod_")}
    for w, pair in (d.get("aod") or {}).items():
        flat[f"aod_{w}"] = pair
    return flat


def table_row(item_id: str, kind: str, result: dict, *, time: str | None = None, wall_time_s: float | None = None,
              batch: dict | None = None) -> dict:
    """One row of the table from a ``result.json`` object (``FitResult.to_dict()``)."""
    row = {"id": item_id, "kind": kind, "time": time, "status": result.get("status"), "error": None,
           "n_warnings": len(result.get("diagnostics", {}).get("warnings", []))}
    est = result.get("estimates", {})
    for name in PARAMETER_ORDER:
        e = est.get(name, {})
        row[name] = e.get("value")
        row[f"{name}_std"] = e.get("std")
        row[f"{name}_free"] = not e.get("fixed", False)
    derived = _derived(result.get("derived", {}))
    for name in DERIVED_COLUMNS:
        pair = derived.get(name) or {}
        row[name] = pair.get("value")
        row[f"{name}_std"] = pair.get("std")
    diag = result.get("diagnostics", {})
    row["reduced_chi2"] = diag.get("reduced_chi2")
    row["n_steps"] = result.get("n_steps")
    model = result.get("model", {})
    row["model_geometry"] = model.get("geometry")
    row["model_nodes"] = model.get("nodes")
    row["multiple_scattering"] = model.get("multiple_scattering")
    choice = result.get("observation", {}).get("model_choice") or {}
    row["model_choice"] = choice.get("batch_rule", choice.get("rule", ""))
    row["wall_time_s"] = result.get("wall_time_s") if wall_time_s is None else wall_time_s
    ref = result.get("reference") or {}
    if ref:
        row["aeronet_alpha440_870"] = ref.get("alpha440_870")
        row["aeronet_tau440"] = ref.get("tau440")
        ssa = ref.get("ssa")
        row["aeronet_ssa440"] = _ssa440(ssa)
    if batch:
        row["batch_group"] = batch.get("group")
    return row


def _ssa440(ssa):
    """AERONET's ssa at the channel nearest 440 nm from the inversion's {wavelength: ssa} (or a number)."""
    if isinstance(ssa, dict) and ssa:
        keys = sorted(ssa, key=lambda k: abs(float(k) - 440.0))
        return float(ssa[keys[0]])
    if isinstance(ssa, (int, float)):
        return float(ssa)
    return None


def error_row(item_id: str, kind: str, message: str, *, time: str | None = None) -> dict:
    """The row of an item that could not be fitted: its one-line problem in ``error``."""
    return {"id": item_id, "kind": kind, "time": time, "status": "error", "error": " ".join(str(message).split()),
            "n_warnings": 0}


def table_frame(rows: list[dict]):
    """The pandas DataFrame of the rows, the identifying columns first."""
    import pandas as pd

    table = pd.DataFrame(rows)
    first = ["id", "kind", "time", "status", "error", "n_warnings"]
    cols = [c for c in first if c in table.columns] + [c for c in table.columns if c not in first]
    return table[cols] if len(table.columns) else table


def write_table(table, out: pathlib.Path) -> list:
    """Write the table (:func:`table_frame`) as ``out/results.parquet`` (pyarrow) and ``out/results.csv``,
    atomically; returns the written paths."""
    written = []
    with atomic_path(out / "results.csv") as tmp:
        table.to_csv(tmp, index=False)
    written.append(out / "results.csv")
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return written  # the CLI refuses up front without pyarrow; the API writes the CSV then
    with atomic_path(out / "results.parquet") as tmp:
        table.to_parquet(tmp, index=False, engine="pyarrow")
    written.append(out / "results.parquet")
    return written


def plot_time_series(table, path: pathlib.Path):
    """alpha(440/870), AOD(550) and ssa with 1-sigma error bars against time (rows with a time and a fit);
    None when no row has both."""
    import pandas as pd

    if "time" not in table.columns or "aod_550" not in table.columns:
        return None
    t = pd.to_datetime(table["time"], utc=True, errors="coerce")
    ok = t.notna() & table["aod_550"].notna()
    if not ok.any():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sub, t = table[ok], t[ok]
    panels = [("angstrom_exponent_440_870", "alpha (440/870)", "aeronet_alpha440_870"),
              ("aod_550", "AOD (550 nm)", None), ("aerosol_ssa", "ssa", "aeronet_ssa440")]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 7), sharex=True)
    for ax, (col, label, ref) in zip(axes, panels):
        ax.errorbar(t, sub[col].astype(float), yerr=np.nan_to_num(sub[f"{col}_std"].astype(float)), fmt="o", ms=3,
                    capsize=2, label="atmos-fit")
        if ref and ref in sub.columns and sub[ref].notna().any():
            ax.plot(t, sub[ref].astype(float), "kx", label="AERONET inversion")
            ax.legend(fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (UTC)")
    fig.autofmt_xdate()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
