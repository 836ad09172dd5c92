"""fitting._io_aeronet_inversion: AERONET V2 inversion files (.ssa, .pfn) read, and their products."""

from datetime import datetime, timezone

import numpy as np
import pytest

from fitting._io_aeronet_inversion import AeronetInversion, read_aeronet_inversion

HAIFA = "data/external/aeronet-technion-haifa/data"


def test_haifa_inversions(shared_dir):
    invs = read_aeronet_inversion(shared_dir / HAIFA / "phase_functions/170422_170422_Technion_Haifa_IL.ssa")
    assert len(invs) == 8
    v = invs[0]
    assert v.time.strftime("%H:%M:%S") == "04:19:15" and v.ssa == {441: 0.8797, 674: 0.9247, 871: 0.9302, 1020: 0.9372}
    assert v.alpha440_870 == pytest.approx(0.233677) and v.tau440_measured == pytest.approx(0.238476)
    assert v.sza_deg == pytest.approx(74.848008) and v.level == "Level_1.5"
    pf = read_aeronet_inversion(shared_dir / HAIFA / "aeronet/2017_05/170519_170519_Technion_Haifa_IL.pfn")
    assert len(pf) == 3 and pf[0].phase_angles_deg.shape == (83,) and sorted(pf[0].phase_function) == [441, 674, 871, 1020]  # the file says 1020 (SOURCE.md: 1018)
    assert pf[0].phase_angles_deg[0] == 0.0 and pf[0].phase_angles_deg[-1] == 180.0 and pf[0].alpha440_870 is not None
    # (1/4pi) int P dOmega = 1
    th = np.radians(pf[0].phase_angles_deg)
    y = pf[0].phase_function[441] * np.sin(th)
    assert 0.5 * np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(th)) == pytest.approx(1.0, abs=0.05)


def test_ssa440_is_the_channel_nearest_440_whatever_the_site_calls_it():
    t = datetime(2020, 1, 1, tzinfo=timezone.utc)
    assert AeronetInversion(time=t, ssa={439: 0.894, 675: 0.93}).ssa440 == pytest.approx(0.894)
    assert AeronetInversion(time=t, ssa={441: 0.88, 439: 0.9}).ssa440 in (0.88, 0.9)
    assert AeronetInversion(time=t, ssa={500: 0.9}).ssa440 is None
