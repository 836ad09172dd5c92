"""A camera's measured spectral response (per-channel QE curves) as a hashable, static model field.

``Model(spectral="camera", camera=...)`` takes either a colour-science
sensitivity name or a :class:`CameraResponse`: three tabulated curves
(wavelength in nm, relative response) for the red, green and blue channels of
a sensor, each on its own wavelength grid (digitised datasheet curves rarely
share one). The curves are stored as tuples of Python floats, so the object is
hashable and its ``repr`` names every value: it is a valid ``jax.jit`` static
argument and a valid key of the persistent compilation cache (two responses
with the same values share their compiled programs; any changed value is a
new program).

The colour weights (``atmos_jax.color_weights``, output ``"camera"``) integrate
``L(lambda) E_sun(lambda) s_k(lambda)`` on the 1 nm grid of 360-830 nm, with
``s_k`` the curve linearly interpolated and zero outside its table; response
beyond 830 nm (a sensor without an IR-cut filter) is not integrated:
:meth:`CameraResponse.fraction_outside` says how much of each curve that is.
The overall scale of the curves (QE in percent or as a fraction) does not
matter: camera weights are normalised by the green channel's integral.

>>> r = CameraResponse("toy", ((400.0, 700.0),) * 3, ((0.0, 1.0), (1.0, 1.0), (1.0, 0.0)))
>>> r.on_grid((400.0, 550.0, 700.0)).round(2).tolist()
[[0.0, 0.5, 1.0], [1.0, 1.0, 1.0], [1.0, 0.5, 0.0]]
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["CameraResponse", "CHANNEL_NAMES"]

#: channel order of a :class:`CameraResponse` (and of every camera-space image)
CHANNEL_NAMES = ("red", "green", "blue")


def _trapezoid(y, x) -> float:
    y, x = np.asarray(y, float), np.asarray(x, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


@dataclasses.dataclass(frozen=True)
class CameraResponse:
    """Per-channel spectral response curves of a camera (hashable; a static ``Model.camera``).

    Attributes:
        name: a label for provenance (e.g. the sensor's name); part of the hash.
        wavelengths_nm: three strictly increasing wavelength tuples (nm), one per channel
            (red, green, blue), at least 2 samples each.
        response: three tuples of the same lengths: the relative response (QE, any scale,
            finite and non-negative; not all zero) at those wavelengths.
        sources: where the curves came from (file names; not part of the hash or repr).

    Raises:
        ValueError: a one-line message naming the channel and the problem.
    """

    name: str
    wavelengths_nm: tuple[tuple[float, ...], ...]
    response: tuple[tuple[float, ...], ...]
    sources: tuple[str, ...] = dataclasses.field(default=(), compare=False, repr=False)

    def __post_init__(self):
        wl = tuple(tuple(float(w) for w in ch) for ch in self.wavelengths_nm)
        rs = tuple(tuple(float(v) for v in ch) for ch in self.response)
        if len(wl) != 3 or len(rs) != 3:
            raise ValueError(f"a camera response needs 3 channels (red, green, blue), got {len(wl)} wavelength "
                             f"and {len(rs)} response lists")
        for name, w, r in zip(CHANNEL_NAMES, wl, rs):
            if len(w) != len(r):
                raise ValueError(f"{name} channel: {len(w)} wavelengths but {len(r)} response values")
            if len(w) < 2:
                raise ValueError(f"{name} channel: at least 2 samples are needed, got {len(w)}")
            if not all(math.isfinite(x) and x > 0 for x in w):
                raise ValueError(f"{name} channel: wavelengths must be finite and positive (nm)")
            bad = [i for i in range(1, len(w)) if w[i] <= w[i - 1]]
            if bad:
                i = bad[0]
                raise ValueError(f"{name} channel: wavelengths are not strictly increasing "
                                 f"({w[i - 1]:g} nm then {w[i]:g} nm at sample {i + 1})")
            if not all(math.isfinite(x) for x in r):
                raise ValueError(f"{name} channel: a response value is not a finite number")
            neg = [x for x in r if x < 0]
            if neg:
                raise ValueError(f"{name} channel: response values must be non-negative, got {neg[0]:g}")
            if not any(x > 0 for x in r):
                raise ValueError(f"{name} channel: the response is zero everywhere")
        object.__setattr__(self, "wavelengths_nm", wl)
        object.__setattr__(self, "response", rs)
        object.__setattr__(self, "sources", tuple(str(s) for s in self.sources))

    def on_grid(self, grid_nm) -> np.ndarray:
        """The three curves linearly interpolated at ``grid_nm`` (nm), zero outside each table: (3, n)."""
        g = np.asarray(grid_nm, dtype=float)
        return np.stack([np.interp(g, w, r, left=0.0, right=0.0) for w, r in zip(self.wavelengths_nm, self.response)])

    def fraction_outside(self, lo_nm: float = 360.0, hi_nm: float = 830.0) -> tuple[float, ...]:
        """Per channel, the share of the curve's integral (trapezoid, in nm) outside ``[lo_nm, hi_nm]``.

        The colour weights integrate 360-830 nm only, so this is the response a model ignores.
        """
        out = []
        for w, r in zip(self.wavelengths_nm, self.response):
            w, r = np.asarray(w), np.asarray(r)
            total = _trapezoid(r, w)
            fine = np.linspace(max(lo_nm, w[0]), min(hi_nm, w[-1]), 2001)
            part = _trapezoid(np.interp(fine, w, r), fine) if fine[-1] > fine[0] else 0.0
            out.append(max(0.0, 1.0 - part / total) if total > 0 else 0.0)
        return tuple(out)

    def describe(self) -> dict:
        """A JSON-able summary: name, sources, per-channel wavelength range, peak and share beyond 360-830 nm."""
        outside = self.fraction_outside()
        return {"name": self.name, "sources": list(self.sources),
                "channels": {n: {"wavelength_range_nm": [w[0], w[-1]], "n_samples": len(w),
                                 "peak_nm": w[int(np.argmax(r))], "fraction_outside_360_830nm": f}
                             for n, w, r, f in zip(CHANNEL_NAMES, self.wavelengths_nm, self.response, outside)}}
