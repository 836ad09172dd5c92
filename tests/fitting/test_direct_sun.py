"""Direct-sun AOD: the AERONET readers (V2 and V3 fixtures, the shared Haifa files) and the joint fit.

The joint fit: an absorbing aerosol (ssa 0.85) on an almucantar whose channels carry unknown gains
(the stand-in for a sky calibration or model error of a few %): the radiances alone fix ssa x tau
(the aerosol against the Rayleigh pattern) but not ssa, since the attenuation along the almucantar,
exp(-tau m) with one air mass m, goes into the gains (the diagnostics say so); with the direct-sun AOD
beside the radiances ssa is recovered. One small single-scattering model, two compiles.
"""

import functools
import pathlib
import shutil

import numpy as np
import pytest

import atmos_jax as aj
from fitting import InputError, find_direct_sun, fit_observation, read_direct_sun, with_direct_aod
from fitting._io_aeronet import load_aeronet_sequences
from fitting._observation import spectra_observation
from fitting._parameters import aod_per_unit_c
from fitting.cli.aeronet import build_parser as aeronet_parser

FIX = pathlib.Path(__file__).parent / "fixtures"
DIRECT = FIX / "direct_sun"
WL = (440.0, 675.0, 870.0)
SUN_ZENITH = 60.0
TRUTH = {"v": 3.1, "g": 0.72, "aerosol_ssa": 0.85}
AOD550 = 0.3


def test_v2_reader_by_column_name():
    d = read_direct_sun(DIRECT / "synthetic_site.lev15")
    assert d.version == 2 and d.level == "Level 1.5" and d.site_name == "Synthetic_Site"
    assert d.elevation_m == 230.0 and d.latitude_deg == pytest.approx(32.776)
    assert d.wavelengths_nm == (1640, 1020, 870, 675, 667, 500, 440, 380, 340)
    assert len(d.times) == 4 and np.isnan(d.aod[0, d.wavelengths_nm.index(667)])
    m = d.nearest("2017-04-22T04:19:15Z")
    assert m.offset_s == -135.0 and m.aod[440] == 0.245 and 667 not in m.aod
    assert d.nearest("2017-04-22T04:43:21Z").aod[440] == 0.247
    # the 05:30 row has no AOD at all, the others lie over 10 min away
    assert d.nearest("2017-04-22T05:30:00Z") is None
    assert d.nearest("2017-04-22T05:30:00Z", tolerance_s=3600).time.strftime("%H:%M") == "04:41"


def test_v3_reader_by_column_name():
    d = read_direct_sun(DIRECT / "synthetic_site_v3.lev20")
    assert d.version == 3 and d.level == "Level 2.0" and d.site_name == "Synthetic_Site_V3"
    assert d.elevation_m == 1449.0 and d.longitude_deg == pytest.approx(35.025)
    m = d.nearest("2017-04-22T04:30:00Z")
    assert m.aod == {1640: 0.082, 1020: 0.152, 870: 0.202, 675: 0.302, 500: 0.482, 440: 0.562, 340: 0.7}


def test_find_beside_the_sky_file_keeps_the_site(tmp_path):
    for f in DIRECT.iterdir():
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "broken.lev15").write_text("not an AERONET file\n")  # a damaged neighbour is skipped
    d = find_direct_sun(tmp_path, "synthetic_site")
    assert d.site_name == "Synthetic_Site" and len(d.times) == 4
    assert find_direct_sun(tmp_path, "Elsewhere") is None
    both = find_direct_sun([DIRECT / "synthetic_site.lev15", DIRECT / "synthetic_site_v3.lev20"])
    assert len(both.times) == 5 and set(both.wavelengths_nm) >= {440, 667}  # union of channels, times merged


@pytest.mark.parametrize("text, problem", [("just text\nno header\n", "no column header"),
                                           ("x\nDate(dd:mm:yyyy),Time(hh:mm:ss),Water(cm)\n", "no AOD column"),
                                           ("x\nDate(dd:mm:yyyy),Time(hh:mm:ss),AOT_440\nbad,row,1\n", "no data row")])
def test_bad_direct_sun_files(tmp_path, text, problem):
    p = tmp_path / "x.lev15"
    p.write_text(text)
    with pytest.raises(InputError, match=problem):
        read_direct_sun(p)
    with pytest.raises(InputError, match="does not exist"):
        read_direct_sun(tmp_path / "missing.lev15")


def test_cli_direct_options():
    a = aeronet_parser().parse_args(["x.alm", "--out", "o", "--direct", "a.lev15", "--direct", "b.lev20", "--direct-sigma", "0.02"])
    assert a.direct == ["a.lev15", "b.lev20"] and a.direct_sigma == 0.02 and not a.no_direct


def test_shared_haifa_direct_sun(shared_dir):
    folder = shared_dir / "data/external/aeronet-technion-haifa/data/aeronet/2017_09"
    d = find_direct_sun(folder, "Technion_Haifa_IL")
    assert d.elevation_m == 230.0 and d.version == 2 and 440 in d.wavelengths_nm
    m = d.nearest("2017-09-05T05:46:19Z")  # the almucantar of AERONET's inversion at 05:46:19
    assert m.time.strftime("%H:%M:%S") == "05:45:02" and m.aod[440] == pytest.approx(0.334851)
    seqs = load_aeronet_sequences(folder / "170901_170930_Technion_Haifa_IL.alm")
    assert seqs[0].site.elevation_m == 230.0  # the observer altitude fit_aeronet uses
    daily = read_direct_sun(shared_dir / "data/external/aeronet-technion-haifa/data/phase_functions/"
                                         "170422_170422_Technion_Haifa_IL.lev15")
    assert daily.nearest("2017-04-22T04:19:15Z").aod[440] == pytest.approx(0.246469)


# ----------------------------------------------------------------------------- joint fit

@functools.lru_cache(maxsize=None)
def _model():
    return aj.Model(spectral="spectrum", wavelengths_nm=WL, geometry="plane-parallel", nodes=3)


@functools.lru_cache(maxsize=None)
def _observation():
    """An almucantar (20 points), per-channel unknown gains, 2 % noise (seeded)."""
    truth = dict(TRUTH, c=AOD550 * TRUTH["aerosol_ssa"] / float(aod_per_unit_c(TRUTH["v"], 0.6777)))
    az = np.linspace(10.0, 350.0, 20)
    zen = np.full(az.size, SUN_ZENITH)
    dirs = np.asarray(aj.direction_from_angles(np.radians(zen), np.radians(az)))
    sun = np.asarray(aj.sun_direction(SUN_ZENITH, 0.0))
    p = aj.Params(**truth)
    rad = np.asarray(aj.sky_radiance(dirs, sun, p, _model()))
    rng = np.random.default_rng(5)
    sigma = 0.02 * rad
    noisy = (rad + sigma * rng.standard_normal(rad.shape)) * np.array([1.03, 0.97, 1.05])[None, :]
    sigma = sigma * np.array([1.03, 0.97, 1.05])[None, :]
    n = dirs.shape[0]
    k = len(WL)
    obs, info = spectra_observation(np.tile(WL, n), np.repeat(dirs, k, 0), np.broadcast_to(sun, (k * n, 3)),
                                    noisy.ravel(), sigma=sigma.ravel(), sun_cone_deg=3.0, exposure="per-channel")
    tau = np.asarray(aj.aerosol_optical_depth(p, np.asarray(WL) * 1e-9))
    tau_measured = tau + 0.01 * rng.standard_normal(tau.shape)
    return obs, info, tau_measured


def _fit(obs, info):
    return fit_observation(obs, info, free=("c", "v", "aerosol_ssa"), model=_model(),
                           fixed={"g": TRUTH["g"]}, start={"aod550": 0.2, "v": 3.5, "aerosol_ssa": 0.95})


def test_ssa_recovered_with_the_direct_sun_aod_and_not_without():
    obs, info, tau = _observation()
    sky_only = _fit(obs, info)
    joint = _fit(with_direct_aod(obs, WL, tau, 0.01), info)
    s_sky, s_joint = sky_only.diagnostics.std["aerosol_ssa"], joint.diagnostics.std["aerosol_ssa"]
    ssa = joint.diagnostics.values["aerosol_ssa"]
    assert joint.status.startswith("converged")
    assert abs(ssa - TRUTH["aerosol_ssa"]) < max(3.0 * s_joint, 0.01) and s_joint < 0.03
    assert joint.diagnostics.derived["aod_550"][0] == pytest.approx(AOD550, abs=0.02)
    # the direct-sun block adds its K rows to the degrees of freedom
    assert joint.diagnostics.dof == sky_only.diagnostics.dof + len(WL)
    # sky radiances alone: ssa is poorly determined and the diagnostics say why
    # (the exact degeneracy of a single-scattered almucantar: the data give ssa no gradient, so it stays at
    # its start, drifts to a bound or gets a huge std; the warnings above say why)
    at_bound = "aerosol_ssa" in sky_only.fit_args.free.at_bound(sky_only.theta)
    stuck = abs(sky_only.diagnostics.values["aerosol_ssa"] - 0.95) < 1e-3
    assert stuck or at_bound or s_sky > 0.1, (sky_only.diagnostics.values, s_sky)
    assert abs(sky_only.diagnostics.values["aerosol_ssa"] - TRUTH["aerosol_ssa"]) > 0.05
    assert any("ssa and the AOD are both free" in w for w in sky_only.diagnostics.warnings)
    assert any("ssa is free but the data are uncalibrated" in w for w in sky_only.diagnostics.warnings)
    assert not any("ssa" in w for w in joint.diagnostics.warnings)


def test_with_direct_aod_checks():
    obs, _, tau = _observation()
    assert with_direct_aod(obs, [440.0], [float("nan")]) is obs  # nothing finite: no block
    with pytest.raises(InputError, match="not positive"):
        with_direct_aod(obs, WL, -tau)
    with pytest.raises(InputError, match="not positive"):
        with_direct_aod(obs, WL, tau, 0.0)


def test_step_limit_is_recognised():
    import optimistix as optx

    from fitting._fit_quality import stopped_at_step_limit

    assert stopped_at_step_limit(optx.RESULTS.nonlinear_max_steps_reached)  # what optx.least_squares reports
    assert stopped_at_step_limit(optx.RESULTS.max_steps_reached)
    assert not stopped_at_step_limit(optx.RESULTS.successful) and not stopped_at_step_limit(None)
