"""The ``Model`` configuration: which physics a computation pays for (static, hashable).

A ``Model`` names the physics a scene pays for: density profile, geometry,
integration and its node counts, phase functions, Rayleigh constants, and the
spectral sampling. It is hashable and passed to ``jax.jit`` as a static
argument; ``Params`` (the pytree) carries everything one may differentiate.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import numpy as np

from ._constants import PHYSICAL, SEED, rgb_wavelengths
from ._colorimetry import color_weights
from ._spectral import band_wavelengths

__all__ = ["Model", "SPECTRAL_MODES"]

SPECTRAL_MODES = ("rgb", "spectrum", "xyz", "linear-srgb", "camera")
_CHOICES = {
    "rayleigh": ("physical", "seed"),
    "rayleigh_phase": ("depolarized", "seed"),
    "aerosol_phase": ("hg", "cornette-shanks", "mie"),
    "density": ("exponential", "constant"),
    "geometry": ("spherical", "plane-parallel"),
    "integration": ("quadrature", "closed-form"),
    "sun_path": ("chapman", "quadrature"),
    "spectral": SPECTRAL_MODES,
    "solar": ("flat", "astm-g173"),
    "polarization": ("none", "rayleigh"),
}


@dataclasses.dataclass(frozen=True)
class Model:
    """Which physics to compute (hashable; a static argument to ``jax.jit``).

    Attributes:
        rayleigh: ``"physical"`` (Bodhaine et al. 1999) or ``"seed"`` constants (eq. 7).
        rayleigh_phase: ``"depolarized"`` (p_n shapes the phase) or ``"seed"`` (eq. 1).
        aerosol_phase: ``"hg"`` (eq. 2), ``"cornette-shanks"`` (both shaped by ``Params.g``) or
            ``"mie"``: the Junge aerosol's Mie phase function and Legendre moments from the shipped
            table (``atmos_jax._mie``; r = 0.03-10 um, m = 1.45 - 0.005i), interpolated in
            ``Params.v``, so v shapes the aureole as well as the spectral slope and ``g`` is unused.
            Only the phase function changes: extinction stays eq. (12) with K(lambda) and ``c``,
            and the albedo ``Params.aerosol_ssa``, so ``c``, AOD(lambda) and alpha mean the same
            in every mode. Single scattering takes the phase at one wavelength for all bands
            (their geometric mean, ``representative_wavelength_nm``), the SOS each band's moments.
        density: ``"exponential"`` profiles or ``"constant"`` layers (the seed's eq. 15 world).
        geometry: ``"spherical"`` shell (Earth radius) or ``"plane-parallel"``.
        integration: ``"quadrature"`` along the view ray, or ``"closed-form"``
            (constant density, plane-parallel: exact).
        nodes: Gauss-Legendre nodes along each view ray (static).
        sun_path: ``"chapman"`` (analytic optical length toward the sun and of the
            view segment) or ``"quadrature"`` (nested quadrature, the reference).
        sun_nodes: nodes of the nested quadrature (``sun_path="quadrature"``).
        spectral: ``"rgb"`` (the seed's 700/530/400 nm, eqs. 9-11, returned as
            R, G, B), ``"spectrum"`` (one channel per wavelength of
            ``wavelengths_nm``), or ``"xyz"`` / ``"linear-srgb"`` / ``"camera"``
            (``n_bands`` bands integrated with colour-science's CMFs or the
            named ``camera`` sensitivities).
        wavelengths_nm: wavelengths for ``"spectrum"`` (nm, a tuple).
        n_bands: number of bands for the colour outputs.
        camera: colour-science camera sensitivity name for ``"camera"``.
        solar: ``"flat"`` (radiance per unit extraterrestrial irradiance, 1/sr)
            or ``"astm-g173"`` (absolute W m-2 sr-1 nm-1 at 1 AU for
            ``"spectrum"``; solar-weighted colours otherwise).
        multiple_scattering: ``"none"`` or a multiple-scattering approximation
            (see ``atmos_jax._multiple``).
        polarization: ``"rayleigh"`` (default) or ``"none"`` (scalar orders >= 2). ``"rayleigh"``: the SOS carries the
            Stokes ``Q, U`` of the Rayleigh phase matrix (modes m = 0-2; aerosol and ground do not
            polarize; ``atmos_jax._sos_vector``) and returns ``I``. Only multiple scattering changes
            (single scattering of unpolarized sunlight is exact either way): against the
            Coulson/Natraj tables 0.18 % RMS instead of 2.8 % (tau 0.1) and 0.19 % instead of 4.9 % (tau 0.25)
            with ``"sos"``. No effect with ``multiple_scattering="none"``. The default because the scalar
            kernel misses the polarized reference by 1.0 % RMS (``choose_model`` of a 400/550/700 nm sky,
            sun zenith 50 deg: above the whole 1 % tolerance of a fit at every solver size); it costs
            1.7x the forward time of a 64-band ``sos`` spectrum and +30 % compile of its gradient
            (``benchmarks/bench_polarization.py``).
        ozone: absorb in the Chappuis band with ``Params.ozone_du``.
        differentiate_nodes: ``True`` (default): derivatives are exact for the
            computed value, including the motion of the view nodes with the
            extinction. ``False``: the node placement is held fixed under
            differentiation (same values; derivatives are the quadrature of the
            integrand's derivative, within the quadrature error of the exact
            ones, about 6x cheaper). The fitting package uses ``False``.

    Example:
        >>> m = Model(geometry="plane-parallel", nodes=8)
        >>> m.n_channels
        3
    """

    rayleigh: Literal["physical", "seed"] = "physical"
    rayleigh_phase: Literal["depolarized", "seed"] = "depolarized"
    aerosol_phase: Literal["hg", "cornette-shanks", "mie"] = "hg"
    density: Literal["exponential", "constant"] = "exponential"
    geometry: Literal["spherical", "plane-parallel"] = "spherical"
    integration: Literal["quadrature", "closed-form"] = "quadrature"
    nodes: int = 8
    sun_path: Literal["chapman", "quadrature"] = "chapman"
    sun_nodes: int = 16
    spectral: Literal["rgb", "spectrum", "xyz", "linear-srgb", "camera"] = "rgb"
    wavelengths_nm: tuple[float, ...] | None = None
    n_bands: int = 16
    camera: str | None = None
    solar: Literal["flat", "astm-g173"] = "flat"
    multiple_scattering: str = "none"
    polarization: Literal["none", "rayleigh"] = "rayleigh"
    ozone: bool = False
    differentiate_nodes: bool = True

    def __post_init__(self):
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"Model.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not isinstance(self.nodes, int) or self.nodes < 1:
            raise ValueError(f"Model.nodes must be a positive int, got {self.nodes!r}")
        if not isinstance(self.sun_nodes, int) or self.sun_nodes < 1:
            raise ValueError(f"Model.sun_nodes must be a positive int, got {self.sun_nodes!r}")
        if self.wavelengths_nm is not None:
            object.__setattr__(self, "wavelengths_nm", tuple(float(w) for w in self.wavelengths_nm))
        if self.spectral == "spectrum" and not self.wavelengths_nm:
            raise ValueError("Model(spectral='spectrum') needs wavelengths_nm=(...) in nm")
        if self.spectral == "camera" and not self.camera:
            raise ValueError("Model(spectral='camera') needs camera=<colour-science camera name>")
        if self.density == "constant" and self.integration != "closed-form":
            raise ValueError("density='constant' is integrated in closed form: use integration='closed-form'")
        if self.integration == "closed-form" and (self.density != "constant" or self.geometry != "plane-parallel"):
            raise ValueError("integration='closed-form' needs density='constant' and geometry='plane-parallel'")

    def replace(self, **changes) -> "Model":
        """A copy with the given fields changed."""
        return dataclasses.replace(self, **changes)

    @property
    def constants(self):
        """The Rayleigh constant set (``SEED`` or ``PHYSICAL``)."""
        return SEED if self.rayleigh == "seed" else PHYSICAL

    @property
    def band_wavelengths_nm(self) -> tuple[float, ...]:
        """Wavelengths (nm) at which the spectrum is computed."""
        if self.spectral == "rgb":
            return tuple(w * 1e9 for w in rgb_wavelengths())
        if self.spectral == "spectrum":
            return self.wavelengths_nm
        if self.wavelengths_nm:
            return self.wavelengths_nm
        return band_wavelengths(self.n_bands)

    @property
    def n_channels(self) -> int:
        """Number of output channels (3 for colours, one per wavelength for spectra)."""
        return len(self.wavelengths_nm) if self.spectral == "spectrum" else 3

    def channel_weights(self) -> np.ndarray | None:
        """(3, n_bands) map from spectral samples to channels, or None (rgb / spectrum)."""
        return _channel_weights(self)

    def describe(self) -> dict:
        """A JSON-able description of the configuration (for provenance)."""
        return dataclasses.asdict(self)


@functools.lru_cache(maxsize=64)
def _channel_weights(model: Model):
    if model.spectral in ("rgb", "spectrum"):
        return None
    return color_weights(model.band_wavelengths_nm, model.spectral, model.camera, model.solar)
