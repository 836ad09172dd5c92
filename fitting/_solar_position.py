"""Sun position from time and place (NREL SPA, as implemented by pvlib).

The angles come from :func:`pvlib.spa.solar_position` (Reda & Andreas 2004,
the NREL Solar Position Algorithm, about 0.0003 deg for years -2000..6000),
called with numpy arrays -- the same computation as
``pvlib.solarposition.spa_python(..., how="numpy")`` without the pandas
DataFrame around it. pvlib (which imports pandas) is imported lazily, the
first time a position is asked for.

Angles in degrees; azimuth clockwise from north (east 90); zenith from
straight up.

Zenith convention (unchanged from the former NOAA routine)
----------------------------------------------------------
* ``refraction=False`` (the default): the *true* (geometric, topocentric)
  zenith, SPA's ``zenith`` -- what scattering models want, since the
  refraction of the direct beam is not part of a plane-parallel single-
  scattering model.
* ``refraction=True``: the *apparent* zenith, SPA's ``apparent_zenith``
  (lower by ~0.02 deg at 50 deg zenith, up to ~0.6 deg at the horizon), with
  the SPA refraction formula at the station pressure of ``altitude_m``
  (:func:`pvlib.atmosphere.alt2pres`) and 12 degC. AERONET's SZA column is
  this apparent zenith.

``altitude_m`` now enters (topocentric parallax, < 0.003 deg, and the
pressure of the refraction term); the former NOAA routine ignored it.

Example
-------
>>> z, a = solar_position("2013-05-27T15:45:00Z", 42.443449, -76.481962)
>>> round(z, 1), round(a, 1)
(26.7, 136.1)
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

from ._errors import InputError

__all__ = ["solar_position", "solar_positions", "day_of_year", "parse_time_utc"]

_TEMPERATURE_C = 12.0        # SPA / pvlib default air temperature for the refraction term
_SUNRISE_REFRACTION = 0.5667  # deg, SPA / pvlib default refraction at the horizon


def parse_time_utc(time) -> datetime:
    """Return a timezone-aware UTC datetime.

    ``time`` is a :class:`datetime` (naive ones are taken as UTC) or an
    ISO-8601 string with a zone (``"2013-05-27T15:45:00Z"`` or ``+hh:mm``).
    A string without a zone is refused (local-time mistakes are common).
    """
    if isinstance(time, datetime):
        dt = time
    elif isinstance(time, str):
        s = time.strip()
        try:
            dt = datetime.fromisoformat(s[:-1] + "+00:00" if s[-1:] in "Zz" else s)
        except ValueError:
            raise InputError(f"time {time!r} is not an ISO-8601 date-time",
                             "write it like 2013-05-27T15:45:00Z (UTC)") from None
        if dt.tzinfo is None:
            raise InputError(f"time {time!r} has no time zone",
                             "append Z for UTC (e.g. 2013-05-27T15:45:00Z) or an offset like -04:00")
    else:
        raise InputError(f"time {time!r} is neither a datetime nor an ISO-8601 string",
                         "give a string like 2013-05-27T15:45:00Z")
    if dt.tzinfo is None:
        return dt.replace(tzinfo=timezone.utc)
    return dt.astimezone(timezone.utc)


def day_of_year(time) -> int:
    """Day of the year (1 = 1 January) of ``time`` in UTC.

    >>> day_of_year("2016-10-19T11:32:02Z")
    293
    """
    return parse_time_utc(time).timetuple().tm_yday


def _spa():
    """pvlib's SPA module and its pressure-from-altitude helper (lazy: pvlib imports pandas)."""
    try:
        from pvlib import atmosphere, spa
    except ImportError as exc:  # pragma: no cover - pvlib is a base dependency
        raise InputError(f"the solar position needs pvlib, which does not import ({exc})",
                         "pip install pvlib (a base dependency of atmos-jax)") from None
    return spa, atmosphere


def solar_position(time_utc, latitude_deg: float, longitude_deg: float,
                   altitude_m: float = 0.0, refraction: bool = False) -> tuple[float, float]:
    """Solar zenith and azimuth angles (degrees) seen from a place at a time.

    Parameters
    ----------
    time_utc : datetime or str
        UTC instant (aware datetime, naive = UTC, or ISO-8601 with a zone).
    latitude_deg, longitude_deg : float
        Geodetic latitude (north positive) and longitude (east positive), deg.
        Longitudes in (180, 360] are taken as west of Greenwich (``lon - 360``).
    altitude_m : float
        Observer altitude above sea level, m (SPA's topocentric parallax, and
        the pressure of the refraction term).
    refraction : bool
        False: true (geometric) zenith. True: apparent zenith, with SPA's
        refraction at the pressure of ``altitude_m`` and 12 degC.

    Returns
    -------
    (zenith_deg, azimuth_deg) : tuple of float
        Zenith from straight up, azimuth clockwise from north in [0, 360).

    Example
    -------
    >>> z, a = solar_position("2016-10-19T11:32:02.61Z", 32.776802, 34.994366)
    >>> round(z, 1), round(a, 1)
    (52.6, 220.7)
    """
    dt = parse_time_utc(time_utc)
    try:
        lat = float(latitude_deg)
        lon = float(longitude_deg)
        alt = float(altitude_m)
    except (TypeError, ValueError):
        raise InputError(f"latitude/longitude/altitude ({latitude_deg!r}, {longitude_deg!r}, {altitude_m!r}) "
                         "are not numbers", "give degrees and metres as numbers") from None
    if not (-90.0 <= lat <= 90.0) or not math.isfinite(lat):
        raise InputError(f"latitude {latitude_deg} deg is outside [-90, 90]",
                         "give the latitude in degrees, north positive")
    if not (-180.0 <= lon <= 360.0) or not math.isfinite(lon):
        raise InputError(f"longitude {longitude_deg} deg is outside [-180, 360]",
                         "give the longitude in degrees, east positive")
    if not math.isfinite(alt):
        raise InputError(f"altitude {altitude_m} m is not finite", "give the altitude in metres above sea level")
    if lon > 180.0:
        lon -= 360.0
    zen, az = solar_positions([dt], lat, lon, alt, refraction)
    return float(zen[0]), float(az[0])


def solar_positions(times_utc, latitude_deg: float, longitude_deg: float, altitude_m: float = 0.0,
                    refraction: bool = False):
    """:func:`solar_position` for many instants at one place in one SPA call (arrays of degrees).

    ``times_utc``: a sequence of aware datetimes (or naive = UTC); the place is taken as valid
    (:func:`solar_position` checks it). Returns (zenith_deg, azimuth_deg) numpy arrays.

    >>> z, a = solar_positions(["2016-10-19T11:32:02.61Z", "2016-10-19T12:32:02.61Z"], 32.776802, 34.994366)
    >>> [round(float(v), 1) for v in z]
    [52.6, 61.9]
    """
    import numpy as np

    dts = [parse_time_utc(t) for t in times_utc]
    spa, atmosphere = _spa()
    unixtime = np.array([dt.timestamp() for dt in dts], dtype=float)
    delta_t = np.asarray(spa.calculate_deltat(np.array([dt.year for dt in dts]), np.array([dt.month for dt in dts])),
                         float)
    pressure_mbar = float(atmosphere.alt2pres(float(altitude_m))) / 100.0
    app_zenith, zenith, _, _, azimuth, _ = spa.solar_position_numpy(
        unixtime, float(latitude_deg), float(longitude_deg), float(altitude_m), pressure_mbar, _TEMPERATURE_C,
        delta_t, _SUNRISE_REFRACTION, 1)
    zen = np.asarray(app_zenith if refraction else zenith, float).ravel()
    return zen, np.asarray(azimuth, float).ravel() % 360.0
