"""Solar position (NOAA) against pvlib values quoted in the shared SOURCE.md files and AERONET's SZA."""

from datetime import datetime, timedelta, timezone

import pytest

from fitting._errors import InputError
from fitting._solar_position import day_of_year, parse_time_utc, solar_position


def test_kider_cornell_pvlib():
    z, a = solar_position("2013-05-27T15:45:00Z", 42.443449, -76.481962)
    assert z == pytest.approx(26.6, abs=0.06) and a == pytest.approx(136.1, abs=0.05)


def test_haifa_pvlib_apparent_and_geometric():
    t = "2016-10-19T11:32:02.61Z"
    z, a = solar_position(t, 32.776802, 34.994366, 331)
    assert z == pytest.approx(52.59, abs=0.05) and a == pytest.approx(220.73, abs=0.05)
    zr, ar = solar_position(t, 32.776802, 34.994366, 331, refraction=True)
    assert zr == pytest.approx(52.59, abs=0.01) and zr < z and ar == a  # the quoted value is refracted


def test_aeronet_sza_is_apparent():
    # AERONET .alm rows: 22:04:2017 04:19:15 SZA 74.848008; 19:10:2016 11:32:34 SZA 52.678017
    assert solar_position("2017-04-22T04:19:15Z", 32.776, 35.025, refraction=True)[0] == pytest.approx(74.848, abs=0.01)
    assert solar_position("2016-10-19T11:32:34Z", 32.776, 35.025, refraction=True)[0] == pytest.approx(52.678, abs=0.01)


def test_time_forms_agree_and_naive_string_refused():
    aware = datetime(2013, 5, 27, 11, 45, tzinfo=timezone(timedelta(hours=-4)))
    assert solar_position(aware, 42.44, -76.48) == solar_position("2013-05-27T15:45:00Z", 42.44, -76.48)
    assert solar_position(datetime(2013, 5, 27, 15, 45), 42.44, -76.48) == solar_position(
        "2013-05-27T15:45:00+00:00", 42.44, -76.48)
    with pytest.raises(InputError, match="no time zone"):
        parse_time_utc("2013-05-27T15:45:00")
    with pytest.raises(InputError, match="ISO-8601"):
        solar_position("yesterday", 0, 0)
    with pytest.raises(InputError, match="latitude"):
        solar_position("2013-05-27T15:45:00Z", 95, 0)


def test_day_of_year_and_noon():
    assert day_of_year("2016-10-19T11:32:02Z") == 293
    assert day_of_year(datetime(2020, 12, 31, tzinfo=timezone.utc)) == 366
    # equinox noon at the equator, Greenwich: sun nearly overhead
    z, _ = solar_position("2021-03-20T12:07:00Z", 0.0, 0.0)
    assert z < 0.6
