"""AERONET Version 2 inversions (.ssa, .pfn, ...): one :class:`AeronetInversion` per retrieval row, and the
rows of several files for the same retrieval merged into one."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from datetime import datetime

import numpy as np

from ._aeronet_text import read_aeronet_lines, row_time
from ._errors import InputError

__all__ = ["AeronetInversion", "read_aeronet_inversion", "merge_inversions"]


@dataclass
class AeronetInversion:
    """One AERONET V2 almucantar retrieval (merged from .ssa and .pfn when both exist).

    time : datetime UTC (= start of the 1020 nm scan); alpha440_870; tau440_measured;
    ssa : {nm: SSA} from SSA441-T...; sza_deg (solar_zenith_angle_for_1020nm_scan);
    average_sza_deg; sky_error_pct; sun_error; sphericity_pct; level;
    phase_function : {nm: ndarray} with phase_angles_deg (.pfn; (1/4pi) int P dOmega = 1);
    products : every product column by name -> float; sources : files read.
    """

    time: datetime
    alpha440_870: float | None = None
    tau440_measured: float | None = None
    ssa: dict = field(default_factory=dict)
    sza_deg: float | None = None
    average_sza_deg: float | None = None
    sky_error_pct: float | None = None
    sun_error: float | None = None
    sphericity_pct: float | None = None
    level: str | None = None
    phase_angles_deg: np.ndarray | None = None
    phase_function: dict = field(default_factory=dict)
    products: dict = field(default_factory=dict)
    sources: list = field(default_factory=list)

    @property
    def ssa440(self) -> float | None:
        """The single-scattering albedo of the channel nearest 440 nm (``SSA441-T`` at one site,
        ``SSA439-T`` at another; within 15 nm), or None."""
        near = [nm for nm in self.ssa if abs(nm - 440) <= 15 and self.ssa[nm] == self.ssa[nm]]
        return float(self.ssa[min(near, key=lambda nm: abs(nm - 440))]) if near else None


def _num(s: str):
    try:
        return float(s)
    except ValueError:
        return s.strip()


def read_aeronet_inversion(path) -> list[AeronetInversion]:
    """Read an AERONET V2 inversion file (.ssa, .pfn, .siz, ...): one entry per retrieval row.

    Column names come from line 4; the trailer columns (from
    ``last_processing_date`` on) are read by name. ``.ssa`` fills ``ssa``
    ({441: .., 674: .., 871: .., 1020: ..}); ``.pfn`` fills ``phase_function``
    ({441: array(83), ...}) and ``phase_angles_deg``.
    """
    p, lines = read_aeronet_lines(path, "AERONET inversion")
    head = [h.strip() for h in lines[3].split(",")]
    if len(head) < 4 or not head[0].lower().startswith("date"):
        raise InputError(f"AERONET inversion file {p.name} line 4 is not the column header",
                         "give an unmodified AERONET V2 inversion download")
    trailer = next((i for i, h in enumerate(head) if h.lower().startswith("last_processing_date")), len(head))
    out = []
    for lineno, line in enumerate(lines[4:], start=5):
        if not line.strip():
            continue
        cells = [c.strip() for c in line.split(",")]
        if len(cells) < trailer:
            raise InputError(f"AERONET inversion file {p.name} line {lineno} has {len(cells)} cells, the header "
                             f"{len(head)}", "download the file again")
        inv = AeronetInversion(time=row_time(cells[0], cells[1], p, lineno), sources=[p])
        prod = {h: _num(c) for h, c in zip(head[3:trailer], cells[3:trailer])}
        tr = {h.split("(")[0].lower(): _num(c) for h, c in zip(head[trailer:], cells[trailer:])}
        inv.products = prod
        for h, v in prod.items():
            m = re.fullmatch(r"SSA(\d+)-T", h)
            if m:
                inv.ssa[int(m.group(1))] = float(v)
        pf = [(float(m.group(1)), int(m.group(2)), float(v)) for h, v in prod.items()
              for m in [re.fullmatch(r"([\d.]+)\[(\d+)nm\]", h)] if m]
        if pf:
            wls = sorted({w for _, w, _ in pf})
            inv.phase_angles_deg = np.array([a for a, w, _ in pf if w == wls[0]])
            inv.phase_function = {w: np.array([v for _, ww, v in pf if ww == w]) for w in wls}

        def g(key):
            v = tr.get(key)
            return float(v) if isinstance(v, float) else None
        inv.alpha440_870 = g("alpha440-870")
        inv.tau440_measured = g("tau440")
        inv.sza_deg = g("solar_zenith_angle_for_1020nm_scan")
        inv.average_sza_deg = g("average sza") if "average sza" in tr else None
        inv.sky_error_pct = g("sky_error")
        inv.sun_error = g("sun_error")
        inv.sphericity_pct = g("%sphericity")
        lv = cells[-1] if cells and cells[-1].lower().startswith("level") else None
        inv.level = lv
        if inv.average_sza_deg is None and len(cells) >= 2 and lv is not None:
            v = _num(cells[-2])
            inv.average_sza_deg = v if isinstance(v, float) else None
        out.append(inv)
    return out


def merge_inversions(invs: list) -> list:
    """The inversions of the same time (from the .ssa and the .pfn of one retrieval) merged into one, sorted by time."""
    by_time: dict = {}
    for v in invs:
        cur = by_time.get(v.time)
        if cur is None:
            by_time[v.time] = v
            continue
        cur.ssa.update(v.ssa)
        if v.phase_function and not cur.phase_function:
            cur.phase_function, cur.phase_angles_deg = v.phase_function, v.phase_angles_deg
        cur.products.update(v.products)
        cur.sources += v.sources
        for k in ("alpha440_870", "tau440_measured", "sza_deg", "average_sza_deg", "sky_error_pct",
                  "sun_error", "sphericity_pct", "level"):
            if getattr(cur, k) is None:
                setattr(cur, k, getattr(v, k))
    return sorted(by_time.values(), key=lambda v: v.time)
