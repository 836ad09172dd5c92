"""The validated scene of a fit: its declared fields, the observer's site as fixed fit values, and its
``result.json`` form (read and checked by :func:`fitting._scene.load_scene`)."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from datetime import datetime

from ._scene_color import color_to_dict

__all__ = ["Scene"]


@dataclass
class Scene:
    """A validated scene description.

    Attributes
    ----------
    sun_zenith_deg, sun_azimuth_deg : float or None
        Sun direction (deg; azimuth clockwise from north). Both None only when
        ``airmass`` is given (direct-beam data without a sun block).
    sun_source : {"angles", "time", None}
        Which sun form the file used; with "time" the angles were computed
        (NOAA algorithm, geometric sun unless ``sun.refraction`` is true).
    time_utc : datetime or None; latitude_deg, longitude_deg : float or None
        The place and time of the "time" form.
    altitude_m, pressure_hpa : float or None
        The observer's altitude (m above sea level) and surface pressure (hPa), from the ``observer``
        block (``sun.altitude_m`` of the time form also gives the altitude); see :meth:`site_fixed`.
    camera : dict or None
        The camera block as given (``model`` checked to exist); build it with
        ``atmos_jax._camera.camera_from_dict``.
    color_space : str
        ``linear-srgb`` (default), ``srgb``, ``xyz`` or ``camera``.
    color_camera : str, atmos_jax.CameraResponse or None
        colour-science spectral-sensitivity name or measured QE curves, for ``color_space == "camera"``.
    sensor : dict or None
        Raw sensor settings (``color.cfa``, levels, ``frames``; ``fitting._scene_color``), None for RGB images.
    color_encoding : {"linear", "srgb", None}
        Transfer function of stored values; None = the reader's default
        (linear for float files, sRGB for 8/16-bit ones; ``srgb`` space -> "srgb").
    mask : pathlib.Path or None
        Mask image, resolved relative to the scene file's folder.
    calibrated : bool; radiance_units : str or None
        Absolute calibration flag and units (photos: must be given together).
    toa_spectrum : pathlib.Path, "transmittance" or None
        Direct-beam normalisation: a CSV of extraterrestrial irradiance, or the
        literal "transmittance" when the data are already normalised.
    airmass : float or None
        Relative optical air mass (>= 1) for direct-beam data.
    bandwidth_nm : float or None
        Spectral averaging width (nm) for absolute spectra (``fit_spectra``'s default 10 when None).
    extra : dict
        Comments: top-level keys starting with ``_`` (kept, not interpreted); those of the
        sun/color blocks under ``extra["sun"]`` / ``extra["color"]``. Any other unknown key
        is refused (:func:`refuse_unknown_keys`).
    path : pathlib.Path or None
        The scene file (None when built from overrides only).
    raw : dict
        The merged JSON (file + overrides), for provenance.
    """

    sun_zenith_deg: float | None = None
    sun_azimuth_deg: float | None = None
    sun_source: str | None = None
    time_utc: datetime | None = None
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    altitude_m: float | None = None
    pressure_hpa: float | None = None
    camera: dict | None = None
    color_space: str = "linear-srgb"
    color_camera: object = None
    sensor: dict | None = None
    color_encoding: str | None = None
    mask: pathlib.Path | None = None
    calibrated: bool = False
    radiance_units: str | None = None
    radiometric_factor: tuple | None = None
    toa_spectrum: pathlib.Path | str | None = None
    airmass: float | None = None
    ground_albedo: float | None = None
    bandwidth_nm: float | None = None
    extra: dict = field(default_factory=dict)
    path: pathlib.Path | None = None
    raw: dict = field(default_factory=dict)

    def site_fixed(self) -> dict:
        """The observer's site as fixed fit values: ``{"altitude_m": .., "pressure_hpa": ..}`` (only those given;
        ``fixed=`` of the fits takes them, the pressure defaulting to the standard atmosphere's)."""
        out = {}
        if self.altitude_m is not None:
            out["altitude_m"] = float(self.altitude_m)
        if self.pressure_hpa is not None:
            out["pressure_hpa"] = float(self.pressure_hpa)
        return out

    def to_dict(self) -> dict:
        """JSON-ready dict of the validated fields (for result.json)."""
        d = {
            "sun": {"zenith_deg": self.sun_zenith_deg, "azimuth_deg": self.sun_azimuth_deg,
                    "source": self.sun_source},
            "camera": self.camera,
            "color": color_to_dict(self), "sensor": self.sensor,
            "mask": str(self.mask) if self.mask is not None else None,
            "calibrated": self.calibrated, "radiance_units": self.radiance_units,
            "radiometric_factor": list(self.radiometric_factor) if self.radiometric_factor else None,
            "toa_spectrum": str(self.toa_spectrum) if self.toa_spectrum is not None else None,
            "airmass": self.airmass, "ground_albedo": self.ground_albedo, "bandwidth_nm": self.bandwidth_nm,
            "observer": {"altitude_m": self.altitude_m, "pressure_hpa": self.pressure_hpa},
            "path": str(self.path) if self.path else None,
        }
        if self.time_utc is not None:
            d["sun"].update(time=self.time_utc.isoformat().replace("+00:00", "Z"),
                            latitude_deg=self.latitude_deg, longitude_deg=self.longitude_deg,
                            altitude_m=self.altitude_m)
        if self.extra:
            d["extra"] = self.extra
        return d
