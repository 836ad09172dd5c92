"""How a data set's radiance unit relates to the model's radiance per unit TOA irradiance.

``W m-2 sr-1 nm-1``: the model is multiplied by the ASTM G173 solar irradiance
averaged over the filter width and by the Earth-Sun distance factor of the date
(:func:`fractional_day_of_year`); ``per_toa_irradiance``: nothing; anything else
(``relative``, missing): an overall scale is profiled out.

Example:
    >>> fractional_day_of_year(datetime(2017, 9, 5, 6, 0))     # doctest: +SKIP
    248.25
"""

from __future__ import annotations

__all__ = ["fractional_day_of_year", "unit_scale", "ABSOLUTE_UNITS", "distance_factor", "NO_DATE_NOTE"]

ABSOLUTE_UNITS = "W m-2 sr-1 nm-1"


def fractional_day_of_year(t) -> float | None:
    """Day of the year with the time of day as a fraction (1.0 = 1 January 00:00); None for None.

    (``fitting.solar_position``'s ``day_of_year`` is the whole day number.)
    """
    if t is None:
        return None
    tt = t.timetuple()
    return tt.tm_yday + (tt.tm_hour + tt.tm_min / 60.0) / 24.0


#: the note of a fit whose data have no date, so the Earth-Sun distance is not known
NO_DATE_NOTE = "no date: the Earth-Sun distance factor is taken as 1 (error up to 3.5 %)"


def distance_factor(day_of_year: float | None, notes: list) -> float:
    """``atmos_jax.earth_sun_distance_factor`` of a (fractional) day of the year; without a date 1, and
    :data:`NO_DATE_NOTE` appended to ``notes``."""
    from atmos_jax import earth_sun_distance_factor

    if day_of_year is None:
        notes.append(NO_DATE_NOTE)
        return 1.0
    return float(earth_sun_distance_factor(day_of_year))


def unit_scale(units: str | None, day_of_year: float | None, bandwidth_nm: float, notes: list):
    """(scale_per_nm callable or None, exposure mode) for a radiance unit; appends a note on what was done."""
    from atmos_jax import solar_irradiance_at

    if units == ABSOLUTE_UNITS:
        esd = distance_factor(day_of_year, notes)
        notes.append(f"absolute radiances compared via ASTM G173 irradiance averaged over {bandwidth_nm:g} nm "
                     f"x Earth-Sun factor {esd:.4f}")
        return (lambda wl_nm: float(solar_irradiance_at((wl_nm,), bandwidth_nm)[0]) * esd), "fixed"
    if units == "per_toa_irradiance":
        return None, "fixed"
    notes.append("relative radiances: an overall scale is profiled out")
    return None, "global"
