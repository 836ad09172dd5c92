"""fitting._residual_structure: the binning and the significance and pattern thresholds on synthetic residual
arrays (seeded)."""

import numpy as np
import pytest

import atmos_jax as aj
from fitting._residual_structure import REL_LIMIT, Z_LIMIT, bin_table, residual_structure


def _directions(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    zen = np.degrees(np.arccos(rng.uniform(0.02, 1.0, n)))
    az = rng.uniform(0.0, 360.0, n)
    view = np.asarray(aj.direction_from_angles(np.radians(zen), np.radians(az)))
    sun = np.broadcast_to(np.asarray(aj.sun_direction(50.0, 135.0)), (n, 3))
    return view, sun


def _angles(view, sun):
    scat = np.degrees(np.arccos(np.clip(np.sum(view * sun, 1), -1, 1)))
    daz = np.degrees(np.arctan2(view[:, 0], view[:, 1]) - np.arctan2(sun[:, 0], sun[:, 1]))
    return scat, (daz + 180.0) % 360.0 - 180.0


def test_bin_table_counts_and_z():
    rng = np.random.default_rng(1)
    coord = rng.uniform(0, 90, 500)
    r = rng.standard_normal((500, 2))
    r[coord >= 75, 1] += 2.0
    t = bin_table(r, 0.02 * r, np.ones_like(r, bool), coord, (0, 30, 60, 75, 90), ("a", "b"))
    assert t["n"].sum(axis=0).tolist() == [500, 500]  # every row in exactly one bin (last edge included)
    assert t["z"].shape == (4, 2)
    n_last = int(t["n"][3, 1])
    assert t["z"][3, 1] == pytest.approx(np.sqrt(n_last) * t["mean"][3, 1] / max(1.0, r[coord >= 75, 1].std(ddof=1)))
    assert abs(t["z"][3, 1]) > 10 and np.all(np.abs(t["z"][:3]) < 4)


def test_structure_thresholds_on_synthetic_residuals():
    view, sun = _directions()
    scat, daz = _angles(view, sun)
    rng = np.random.default_rng(2)
    noise = rng.standard_normal((view.shape[0], 3))
    used = np.ones_like(noise, bool)

    def structure(q, rel_sigma):
        return residual_structure(q / rel_sigma, q, used, view, sun, ("R", "G", "B"))

    # pure noise, 2 % relative sigma: quiet
    quiet = structure(0.02 * noise, 0.02)
    assert quiet["significant"] == [] and quiet["asymmetry"] == [] and quiet["pattern"] is None
    # a 6 % excess at 10-20 deg scattering angle in every channel: significant there, z of the bin mean
    bump = 0.02 * noise + 0.06 * ((scat >= 10) & (scat < 20))[:, None]
    st = structure(bump, 0.02)
    hits = {(s["axis"], tuple(s["bin"])) for s in st["significant"]}
    assert ("scattering_angle", (10.0, 20.0)) in hits
    top = [s for s in st["significant"] if s["axis"] == "scattering_angle"][0]
    assert top["z"] > Z_LIMIT and top["rel"] == pytest.approx(0.06, abs=0.01)
    assert st["pattern"] == "angular"  # all channels alike, symmetric: no single cause
    # the same 1.5 % excess with tiny noise: z huge but the misfit immaterial (< REL_LIMIT): quiet
    tiny = structure(1e-4 * noise + 0.015 * ((scat >= 10) & (scat < 20))[:, None], 1e-4)
    assert max(abs(s) for s in tiny["tables"]["scattering_angle"]["z"].ravel()) > 100
    assert tiny["significant"] == [] and tiny["pattern"] is None and 0.015 < REL_LIMIT
    # channels disagreeing in the same places (R up, B down): colour
    colour = structure(0.02 * noise + np.array([0.06, 0.0, -0.06])[None, :] * (scat < 70)[:, None], 0.02)
    assert colour["pattern"] == "colour" and colour["channel_share"] > 0.5
    # one side of the solar meridian brighter: asymmetry -> geometry
    side = structure(0.02 * noise + 0.08 * ((daz > 0) & (daz < 90))[:, None], 0.02)
    assert side["pattern"] == "geometry" and side["asymmetry"]
    assert side["asymmetry"][0]["z"] > Z_LIMIT
