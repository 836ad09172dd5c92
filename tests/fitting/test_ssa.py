"""Aerosol single-scattering albedo: fixed or free, c <-> extinction AOD, schema, CLI flag."""

import functools

import numpy as np
import pytest

import atmos_jax as aj
from fitting import InputError, apply_ssa, fit_spectra, model_from_name
from fitting._io_spectra import SkySpectra
from fitting._parameters import FreeParameters, aod_per_unit_c
from fitting._scene import load_scene
from fitting.cli import main
from fitting.cli.aeronet import build_parser as aeronet_parser
from fitting.cli.spectrum import build_parser as spectrum_parser

WL = (440.0, 500.0, 675.0, 870.0)
SSA = 0.85
SUN_ZENITH = 60.0


def _truth():
    t = {"v": 3.1, "g": 0.72, "aerosol_ssa": SSA}
    # c at an extinction AOD(550) of 0.3 with ssa 0.85 (c is the scattering coefficient: scaled by ssa)
    t["c"] = 0.3 * SSA / float(aod_per_unit_c(t["v"], 0.6777))
    return t


@functools.lru_cache(maxsize=None)
def _spectra():
    """A synthetic almucantar (25) + principal plane (10) at sun zenith 60 deg, absolute units, 2 % noise.

    35 directions x 4 channels: the shapes of test_api's round trip, so the fixed-ssa fit reuses its compile.
    """
    truth = _truth()
    sc = load_scene(overrides={"sun": {"zenith_deg": SUN_ZENITH, "azimuth_deg": 180.0},
                               "radiance_units": "W m-2 sr-1 nm-1"})
    az_alm = np.linspace(0.0, 360.0, 25, endpoint=False)
    pp = np.arange(0.0, 80.0, 8.0)
    zen = np.concatenate([np.full(az_alm.size, SUN_ZENITH), pp])
    az = np.concatenate([az_alm, np.full(pp.size, 180.0)])
    model = model_from_name("fast").replace(spectral="spectrum", wavelengths_nm=WL)
    dirs = aj.direction_from_angles(np.radians(zen), np.radians(az))
    rad = np.asarray(aj.sky_radiance(dirs, aj.sun_direction(SUN_ZENITH, 180.0), aj.Params(**truth), model))
    rad = rad * aj.solar_irradiance_at(WL, 10.0)[None, :]
    rng = np.random.default_rng(11)
    sigma = 0.02 * rad
    noisy = rad + sigma * rng.standard_normal(rad.shape)
    sp = SkySpectra(np.tile(WL, zen.size), np.repeat(zen, 4), np.repeat(az, 4), noisy.ravel(), sigma.ravel())
    return sp, sc


def test_c_coordinate_is_the_extinction_aod():
    fp = FreeParameters.from_names("c,v,ssa")  # the user-facing spelling ssa is aerosol_ssa
    assert fp.names == ("c", "v", "aerosol_ssa")
    theta = fp.theta_from_values({"aod550": 0.3, "v": 3.1, "ssa": 0.8})
    vals = fp.values(theta, {"K": 0.6777})
    p = aj.Params(c=vals["c"], v=vals["v"], aerosol_ssa=vals["aerosol_ssa"])
    assert float(aj.aerosol_optical_depth(p, 550e-9)) == pytest.approx(0.3, rel=1e-6)
    assert float(vals["aerosol_ssa"]) == pytest.approx(0.8, rel=1e-6)
    # a fixed ssa enters the c <-> AOD map too; ssa = 1 leaves the old map unchanged
    fc = FreeParameters.from_names("c")
    t = fc.theta_from_values({"aod550": 0.3})
    c09 = float(fc.values(t, {"v": 3.1, "aerosol_ssa": 0.9})["c"])
    c10 = float(fc.values(t, {"v": 3.1, "aerosol_ssa": 1.0})["c"])
    assert c09 == pytest.approx(0.9 * c10, rel=1e-9)
    assert c10 == pytest.approx(0.3 / float(aod_per_unit_c(3.1, 0.6777)), rel=1e-9)


def test_fit_with_ssa_fixed_at_truth_recovers_c_v_and_schema():
    sp, sc = _spectra()
    truth = _truth()
    res = fit_spectra(sp, sc, model=model_from_name("fast"), ssa=SSA)
    assert res.status == "converged" and res.free == ("c", "v", "g")
    for name in ("c", "v"):
        v, s = res.diagnostics.values[name], res.diagnostics.std[name]
        assert abs(v - truth[name]) < 3.5 * s, (name, v, s, truth[name])
    d = res.to_dict()
    assert d["estimates"]["aerosol_ssa"]["fixed"] is True
    assert d["estimates"]["aerosol_ssa"]["value"] == pytest.approx(SSA)
    for name in ("c", "v", "K", "p_n", "g", "aerosol_ssa"):
        assert {"value", "std"} <= set(d["estimates"][name])
    aod550 = d["derived"]["aod"]["550"]
    assert aod550["value"] == pytest.approx(0.3, abs=3.5 * aod550["std"] + 1e-3)  # extinction AOD
    sca = d["derived"]["scattering_aod_440"]["value"]
    assert sca == pytest.approx(SSA * d["derived"]["aod"]["440"]["value"], rel=1e-9)


def test_fit_with_ssa_free_recovers_ssa_within_its_error():
    sp, sc = _spectra()
    res = fit_spectra(sp, sc, model=model_from_name("fast"), free="c,v,g,ssa")
    assert res.status == "converged" and res.free == ("c", "v", "g", "aerosol_ssa")
    v, s = res.diagnostics.values["aerosol_ssa"], res.diagnostics.std["aerosol_ssa"]
    assert 0.0 < s < 0.2 and abs(v - SSA) < 3.0 * s, (v, s)
    assert "fixed" not in res.to_dict()["estimates"]["aerosol_ssa"]
    assert any("ssa and the AOD are both free" in w and "correlation" in w for w in res.diagnostics.warnings)


def test_apply_ssa_option():
    assert apply_ssa(None, ("c", "v"), None) == (("c", "v"), None, None)
    free, fixed, _ = apply_ssa("free", ("c", "v"), None)
    assert free == ("c", "v", "aerosol_ssa") and fixed is None
    free, fixed, _ = apply_ssa(0.9, ("c", "v"), {"g": 0.7})
    assert free == ("c", "v") and fixed == {"g": 0.7, "aerosol_ssa": 0.9}
    for bad in ("bogus", 1.5, 0.0, "aeronet"):
        with pytest.raises(InputError):
            apply_ssa(bad, ("c", "v"), None)
    with pytest.raises(InputError):
        apply_ssa(0.9, ("c", "v", "ssa"), None)


def test_cli_ssa_flag_parses():
    a = spectrum_parser().parse_args(["x.csv", "--scene", "s.json", "--out", "o", "--ssa", "0.9"])
    assert a.ssa == 0.9
    assert spectrum_parser().parse_args(["x.csv", "--scene", "s.json", "--out", "o", "--ssa", "free"]).ssa == "free"
    assert aeronet_parser().parse_args(["f.alm", "--out", "o", "--ssa", "aeronet"]).ssa == "aeronet"
    assert aeronet_parser().parse_args(["f.alm", "--out", "o"]).ssa is None


@pytest.mark.parametrize("argv", [
    ["spectrum", "x.csv", "--scene", "s.json", "--ssa", "bogus"],
    ["spectrum", "x.csv", "--scene", "s.json", "--ssa", "aeronet"],
    ["aeronet", "f.alm", "--ssa", "1.5"],
    ["aeronet", "f.alm", "--ssa", "0.9", "--free", "c,v,ssa"],
    ["image", "sky.exr", "--ssa", "-0.1"],
])
def test_cli_bad_ssa_is_one_line_exit_2(argv, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("atmos-fit: error:") and "ssa" in err[0], err
    assert not out.exists()
