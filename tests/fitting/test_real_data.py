"""Real-data regression: one Haifa AERONET almucantar sequence with fit_aeronet's defaults (needs shared data).

The defaults (multiple scattering chosen, scattering angles < 10 deg masked, Cauchy loss,
440-1020 nm, observer at the header's 230 m, the direct-sun AOD of the .lev15 file beside the .alm
fitted with the radiances and ssa then free) were chosen on these data (benchmarks/real_data.py).
With the direct-sun AOD our AOD(440) is the extinction AOD, compared with AERONET's tau440, and our
ssa with AERONET's ssa440.
"""

import jax
import pytest

from ..conftest import SHARED

jax.config.update("jax_enable_x64", True)

ALM = SHARED / "data" / "external" / "aeronet-technion-haifa/data/aeronet/2017_09/170901_170930_Technion_Haifa_IL.alm"
pytestmark = pytest.mark.skipif(not ALM.is_file(), reason="shared AERONET data not available")


def test_aeronet_defaults_parse():
    from fitting.cli.aeronet import _channels, build_parser

    a = build_parser().parse_args([str(ALM), "--out", "x"])
    assert a.robust == "cauchy" and a.sun_cone == 10.0 and a.multiple_scattering == "auto"
    assert _channels(a.channels) == (440, 500, 675, 870, 1020) and _channels("all") is None


def test_haifa_sequence_matches_aeronet():
    from fitting import fit_aeronet

    (res,) = fit_aeronet(ALM, "2017-09-05T05:46:19Z")
    ref = res.reference
    assert res.success, res.status
    assert res.model["multiple_scattering"] != "none"  # chosen against the all-physics reference
    assert res.model_choice["multiple_scattering"] == res.model["multiple_scattering"]
    assert "rechecked_at_estimates" in res.model_choice  # judged again at this sequence's estimates
    assert res.observation["channels_nm"] == [440, 500, 675, 870, 1020]
    assert res.observation["robust_loss"] == "cauchy" and res.observation["sun_cone_deg"] == 10.0
    ours = ref["ours"]
    assert res.observation["altitude_m"] == 230.0
    assert res.observation["direct_sun"]["offset_s"] == -77.0  # the .lev15 measurement at 05:45:02
    assert "aerosol_ssa" in res.free
    # AERONET: alpha 1.028, tau440 0.336, ssa440 0.888 (old defaults gave alpha 0.37, AOD440 0.083; sky
    # only, ssa 1: alpha 1.22, scattering AOD440 0.257); measured here: alpha 1.31, AOD440 0.335, ssa 0.878
    assert abs(ours["alpha440_870"]["value"] - ref["alpha440_870"]) < 0.35
    assert abs(ours["aod440"]["value"] - ref["tau440"]) < 0.03
    assert abs(ours["ssa440"]["value"] - ref["ssa440"]) < 0.05
    assert 0.5 < res.diagnostics.values["g"] < 0.85
