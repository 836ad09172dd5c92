"""result.json: the schema of docs/scene-format.md, strict JSON, atomic write."""

import json

import numpy as np

from fitting import NoiseModel, fit_image, write_json
from fitting._files import to_jsonable

from ._synthetic import BUDGET, fit_model, noisy_sky, scene


def test_result_dict_has_every_required_field(tmp_path):
    res = fit_image(noisy_sky("fisheye", 31), scene("fisheye"), model=fit_model(), max_pixels=BUDGET,
                    noise=NoiseModel(rel=0.02), free="c,v")
    d = res.to_dict()
    for key in ("status", "n_steps", "cost", "wall_time_s", "model", "free", "estimates", "derived",
                "diagnostics", "provenance"):
        assert key in d
    assert d["free"] == ["c", "v"]
    for name in ("c", "v", "K", "p_n"):
        assert set(d["estimates"][name]) >= {"value", "std"}
    assert d["estimates"]["K"]["fixed"] is True and "fixed" not in d["estimates"]["c"]
    der = d["derived"]
    for key in ("angstrom_exponent", "turbidity", "rayleigh_optical_depth_550nm"):
        assert set(der[key]) == {"value", "std"}
    assert set(der["aod"]) >= {"440", "550", "870"}
    diag = d["diagnostics"]
    assert np.asarray(diag["correlation"]["matrix"]).shape == (2, 2)
    assert len(diag["singular_values"]) == 2 and isinstance(diag["warnings"], list)
    assert {"command_line", "package_version", "inputs"} <= set(d["provenance"])
    assert d["model"]["spectral"] == "linear-srgb"
    path = write_json(tmp_path / "result.json", d)
    assert json.loads(path.read_text())["status"] == d["status"]
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]  # no temp file left


def test_non_finite_numbers_become_null(tmp_path):
    assert to_jsonable({"a": float("nan"), "b": np.array([1.0, np.inf])}) == {"a": None, "b": [1.0, None]}
    text = write_json(tmp_path / "x.json", {"x": np.float64("nan")}).read_text()
    assert json.loads(text) == {"x": None}
