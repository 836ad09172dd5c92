"""Solar position (pvlib's SPA) against pvlib directly, the former NOAA routine's results, the
pvlib values quoted in the shared SOURCE.md files, and AERONET's SZA."""

import math
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from fitting._errors import InputError
from fitting._solar_position import day_of_year, parse_time_utc, solar_position

# (time, lat, lon, alt_m) -> (true zenith, azimuth, apparent zenith) from the hand-written NOAA routine
# this module used before it called pvlib (NOAA spreadsheet equations, ~0.01 deg).
NOAA = [
    (("2013-05-27T15:45:00Z", 42.443449, -76.481962, 0.0), (26.653688, 136.059691, 26.645590)),
    (("2016-10-19T11:32:02.61Z", 32.776802, 34.994366, 331.0), (52.613070, 220.727227, 52.591995)),
    (("2017-04-22T04:19:15Z", 32.776, 35.025, 0.0), (74.905373, 84.970554, 74.846511)),
    (("2024-06-21T06:00:00Z", 69.65, 18.96, 0.0), (61.697172, 98.788535, 61.667326)),
    (("2021-12-21T20:00:00Z", -77.85, 166.67, 0.0), (63.540963, 78.418884, 63.508692)),
]


def _unit(zen, az):
    z, a = math.radians(zen), math.radians(az)
    return np.array([math.sin(z) * math.sin(a), math.sin(z) * math.cos(a), math.cos(z)])


def _angle_deg(z1, a1, z2, a2):
    return math.degrees(math.acos(min(1.0, float(_unit(z1, a1) @ _unit(z2, a2)))))


@pytest.mark.parametrize("case", NOAA, ids=[c[0][0] for c in NOAA])
def test_matches_former_noaa_within_0p01_deg(case):
    (t, lat, lon, alt), (z_noaa, a_noaa, zr_noaa) = case
    z, a = solar_position(t, lat, lon, alt)
    zr, ar = solar_position(t, lat, lon, alt, refraction=True)
    assert z == pytest.approx(z_noaa, abs=0.01)
    assert zr == pytest.approx(zr_noaa, abs=0.01)
    assert ar == a
    # azimuth is ill-conditioned near the zenith: compare the sun directions (great-circle angle)
    assert _angle_deg(z, a, z_noaa, a_noaa) < 0.01


@pytest.mark.parametrize("case", NOAA, ids=[c[0][0] for c in NOAA])
def test_matches_pvlib_spa_python(case):
    import pandas as pd   # pvlib's own dependency: a missing one must fail, not skip
    import pvlib

    (t, lat, lon, alt), _ = case
    for pressure in (101325.0, float(pvlib.atmosphere.alt2pres(alt))):
        df = pvlib.solarposition.spa_python(pd.DatetimeIndex([parse_time_utc(t)]), lat, lon, altitude=alt,
                                            pressure=pressure, temperature=12.0, delta_t=None)
        z, a = solar_position(t, lat, lon, alt)
        assert z == pytest.approx(float(df["zenith"].iloc[0]), abs=1e-9)
        assert a == pytest.approx(float(df["azimuth"].iloc[0]), abs=1e-9)
    # the apparent zenith uses the pressure of the altitude (the last pressure above)
    zr, _ = solar_position(t, lat, lon, alt, refraction=True)
    assert zr == pytest.approx(float(df["apparent_zenith"].iloc[0]), abs=1e-9)


def test_zenith_is_true_by_default_and_apparent_with_refraction():
    t = "2017-04-22T04:19:15Z"
    z, _ = solar_position(t, 32.776, 35.025)
    zr, _ = solar_position(t, 32.776, 35.025, refraction=True)
    # refraction lifts the sun by ~0.06 deg at 15 deg elevation; never lowers it
    assert 0.04 < z - zr < 0.08
    # high altitude: lower pressure, less refraction
    zr_high, _ = solar_position(t, 32.776, 35.025, 3000.0, refraction=True)
    z_high, _ = solar_position(t, 32.776, 35.025, 3000.0)
    assert 0.0 < z_high - zr_high < z - zr


def test_kider_cornell_pvlib():
    z, a = solar_position("2013-05-27T15:45:00Z", 42.443449, -76.481962)
    assert z == pytest.approx(26.65, abs=0.01) and a == pytest.approx(136.08, abs=0.01)


def test_haifa_pvlib_apparent_and_geometric():
    t = "2016-10-19T11:32:02.61Z"
    z, a = solar_position(t, 32.776802, 34.994366, 331)
    assert z == pytest.approx(52.612, abs=0.002) and a == pytest.approx(220.73, abs=0.01)
    zr, ar = solar_position(t, 32.776802, 34.994366, 331, refraction=True)
    assert zr == pytest.approx(52.59, abs=0.005) and zr < z and ar == a  # the quoted value is refracted


def test_aeronet_sza_is_apparent():
    # AERONET .alm rows: 22:04:2017 04:19:15 SZA 74.848008; 19:10:2016 11:32:34 SZA 52.678017
    assert solar_position("2017-04-22T04:19:15Z", 32.776, 35.025, refraction=True)[0] == pytest.approx(74.848, abs=0.01)
    assert solar_position("2016-10-19T11:32:34Z", 32.776, 35.025, refraction=True)[0] == pytest.approx(52.678, abs=0.01)


def test_time_forms_agree_and_bad_input_is_one_line_input_error():
    aware = datetime(2013, 5, 27, 11, 45, tzinfo=timezone(timedelta(hours=-4)))
    assert solar_position(aware, 42.44, -76.48) == solar_position("2013-05-27T15:45:00Z", 42.44, -76.48)
    assert solar_position(datetime(2013, 5, 27, 15, 45), 42.44, -76.48) == solar_position(
        "2013-05-27T15:45:00+00:00", 42.44, -76.48)
    # east-positive longitudes past 180 are the same place as the negative ones
    assert solar_position("2013-05-27T15:45:00Z", 42.44, 360 - 76.48) == pytest.approx(
        solar_position("2013-05-27T15:45:00Z", 42.44, -76.48), abs=1e-9)
    bad = [
        (lambda: parse_time_utc("2013-05-27T15:45:00"), "no time zone"),
        (lambda: solar_position("yesterday", 0, 0), "ISO-8601"),
        (lambda: solar_position(12345, 0, 0), "ISO-8601"),
        (lambda: solar_position("2013-05-27T15:45:00Z", 95, 0), "latitude"),
        (lambda: solar_position("2013-05-27T15:45:00Z", float("nan"), 0), "latitude"),
        (lambda: solar_position("2013-05-27T15:45:00Z", 0, -200), "longitude"),
        (lambda: solar_position("2013-05-27T15:45:00Z", 0, 400), "longitude"),
        (lambda: solar_position("2013-05-27T15:45:00Z", "north", 0), "not numbers"),
    ]
    for call, match in bad:
        with pytest.raises(InputError, match=match) as info:
            call()
        assert "\n" not in str(info.value) and "fix:" in str(info.value)


def test_day_of_year_and_noon():
    assert day_of_year("2016-10-19T11:32:02Z") == 293
    assert day_of_year(datetime(2020, 12, 31, tzinfo=timezone.utc)) == 366
    # equinox noon at the equator, Greenwich: sun nearly overhead
    z, _ = solar_position("2021-03-20T12:07:00Z", 0.0, 0.0)
    assert z < 0.6
