"""Sun position from time and place (NOAA solar-calculator algorithm).

Accuracy about 0.01 deg for years 1800-2100 (the NOAA spreadsheet equations,
after Meeus). Angles in degrees; azimuth clockwise from north (east 90);
zenith from straight up. Refraction is off by default (the geometric sun,
which is what scattering models want); ``refraction=True`` applies NOAA's
approximate atmospheric refraction (apparent sun, higher by up to ~0.6 deg at
the horizon).

Example
-------
>>> z, a = solar_position("2013-05-27T15:45:00Z", 42.443449, -76.481962)
>>> round(z, 1), round(a, 1)
(26.6, 136.1)
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

from ._errors import InputError

__all__ = ["solar_position", "day_of_year", "parse_time_utc"]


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


def _julian_day(dt: datetime) -> float:
    # Unix epoch is JD 2440587.5
    return dt.timestamp() / 86400.0 + 2440587.5


def _refraction_deg(elevation_deg: float) -> float:
    """NOAA approximate refraction correction (degrees) for a true elevation."""
    e = elevation_deg
    if e > 85.0:
        return 0.0
    te = math.tan(math.radians(e))
    if e > 5.0:
        r = 58.1 / te - 0.07 / te**3 + 0.000086 / te**5
    elif e > -0.575:
        r = 1735.0 + e * (-518.2 + e * (103.4 + e * (-12.79 + e * 0.711)))
    else:
        r = -20.772 / te
    return r / 3600.0


def solar_position(time_utc, latitude_deg: float, longitude_deg: float,
                   altitude_m: float = 0.0, refraction: bool = False) -> tuple[float, float]:
    """Solar zenith and azimuth angles (degrees) seen from a place at a time.

    Parameters
    ----------
    time_utc : datetime or str
        UTC instant (aware datetime, naive = UTC, or ISO-8601 with a zone).
    latitude_deg, longitude_deg : float
        Geodetic latitude (north positive) and longitude (east positive), deg.
    altitude_m : float
        Observer altitude, m. Accepted for completeness; its effect (parallax,
        < 0.003 deg) is neglected.
    refraction : bool
        Apply the NOAA refraction approximation (apparent sun).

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
    lat = float(latitude_deg)
    lon = float(longitude_deg)
    if not (-90.0 <= lat <= 90.0) or not math.isfinite(lat):
        raise InputError(f"latitude {latitude_deg} deg is outside [-90, 90]",
                         "give the latitude in degrees, north positive")
    if not (-180.0 <= lon <= 360.0) or not math.isfinite(lon):
        raise InputError(f"longitude {longitude_deg} deg is outside [-180, 360]",
                         "give the longitude in degrees, east positive")
    rad, deg = math.radians, math.degrees
    jc = (_julian_day(dt) - 2451545.0) / 36525.0
    l0 = (280.46646 + jc * (36000.76983 + jc * 0.0003032)) % 360.0
    m = 357.52911 + jc * (35999.05029 - 0.0001537 * jc)
    e = 0.016708634 - jc * (0.000042037 + 0.0000001267 * jc)
    c = (math.sin(rad(m)) * (1.914602 - jc * (0.004817 + 0.000014 * jc))
         + math.sin(rad(2 * m)) * (0.019993 - 0.000101 * jc)
         + math.sin(rad(3 * m)) * 0.000289)
    true_long = l0 + c
    omega = 125.04 - 1934.136 * jc
    app_long = true_long - 0.00569 - 0.00478 * math.sin(rad(omega))
    mean_obliq = 23.0 + (26.0 + (21.448 - jc * (46.815 + jc * (0.00059 - jc * 0.001813))) / 60.0) / 60.0
    obliq = mean_obliq + 0.00256 * math.cos(rad(omega))
    decl = math.asin(math.sin(rad(obliq)) * math.sin(rad(app_long)))
    y = math.tan(rad(obliq / 2.0)) ** 2
    l0r, mr = rad(l0), rad(m)
    eot_min = 4.0 * deg(y * math.sin(2 * l0r) - 2 * e * math.sin(mr)
                        + 4 * e * y * math.sin(mr) * math.cos(2 * l0r)
                        - 0.5 * y * y * math.sin(4 * l0r) - 1.25 * e * e * math.sin(2 * mr))
    minutes = dt.hour * 60.0 + dt.minute + (dt.second + dt.microsecond * 1e-6) / 60.0
    tst = (minutes + eot_min + 4.0 * lon) % 1440.0
    ha = rad(tst / 4.0 - 180.0)
    phi = rad(lat)
    cosz = math.sin(phi) * math.sin(decl) + math.cos(phi) * math.cos(decl) * math.cos(ha)
    zen = deg(math.acos(max(-1.0, min(1.0, cosz))))
    az = (deg(math.atan2(math.sin(ha), math.cos(ha) * math.sin(phi) - math.tan(decl) * math.cos(phi)))
          + 180.0) % 360.0
    if refraction:
        zen -= _refraction_deg(90.0 - zen)
    return float(zen), float(az)
