"""Real-data regression: one Haifa AERONET almucantar sequence with fit_aeronet's defaults (needs shared data).

The defaults (multiple scattering sos-fast, scattering angles < 10 deg masked, Cauchy loss,
440-1020 nm) were chosen on these data (benchmarks/real_data.py). Sky radiance constrains the
*scattering* optical depth (our aerosol_ssa is 1), so AOD(440) is compared with AERONET's
ssa440 x tau440.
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
    assert res.observation["channels_nm"] == [440, 500, 675, 870, 1020]
    assert res.observation["robust_loss"] == "cauchy" and res.observation["sun_cone_deg"] == 10.0
    ours = ref["ours"]
    # AERONET: alpha 1.028, tau440 0.336, ssa440 0.888 (old defaults gave alpha 0.37, AOD440 0.083)
    assert abs(ours["alpha440_870"]["value"] - ref["alpha440_870"]) < 0.3
    assert abs(ours["aod440"]["value"] - ref["ssa"][441] * ref["tau440"]) < 0.06
    assert 0.5 < res.diagnostics.values["g"] < 0.8
