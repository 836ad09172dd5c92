"""fitting._scene_record: the Scene's site as fixed fit values and its result.json form."""

import json
import pathlib
from datetime import datetime, timezone

from fitting._scene_record import Scene


def test_site_fixed_holds_only_what_the_scene_gives():
    assert Scene().site_fixed() == {}
    assert Scene(altitude_m=230.0).site_fixed() == {"altitude_m": 230.0}
    assert Scene(altitude_m=230, pressure_hpa=985).site_fixed() == {"altitude_m": 230.0, "pressure_hpa": 985.0}


def test_to_dict_is_json_ready_and_writes_the_time_form_in_utc():
    s = Scene(sun_zenith_deg=41.5, sun_azimuth_deg=201.0, sun_source="time",
              time_utc=datetime(2013, 5, 27, 15, 45, tzinfo=timezone.utc), latitude_deg=42.44, longitude_deg=-76.48,
              altitude_m=250.0, mask=pathlib.Path("mask.png"), radiometric_factor=(0.9, 0.85, 1.1),
              extra={"_note": "kept"})
    d = json.loads(json.dumps(s.to_dict()))
    assert d["sun"] == {"zenith_deg": 41.5, "azimuth_deg": 201.0, "source": "time", "time": "2013-05-27T15:45:00Z",
                        "latitude_deg": 42.44, "longitude_deg": -76.48, "altitude_m": 250.0}
    assert d["mask"] == "mask.png" and d["radiometric_factor"] == [0.9, 0.85, 1.1] and d["extra"] == {"_note": "kept"}
    assert d["observer"] == {"altitude_m": 250.0, "pressure_hpa": None}
    plain = Scene(sun_zenith_deg=50.0, sun_azimuth_deg=135.0, sun_source="angles").to_dict()
    assert "time" not in plain["sun"] and "extra" not in plain and plain["path"] is None
