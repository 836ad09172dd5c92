"""render_rows: a grid whose rows share a view zenith, from 3 Chebyshev points in q per row."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax import render_rows

SUN = jnp.asarray(aj.sun_direction(60.0, 135.0), jnp.float32)
# rows: zenith 0 (one direction repeated), the sun's zenith, near the horizon, below it; azimuths through the sun
Z, A = np.meshgrid(np.deg2rad([0.0, 30.0, 59.0, 60.0, 75.0, 89.0, 90.0, 100.0]),
                   np.deg2rad(np.r_[np.arange(0.0, 360.0, 30.0), 134.0, 135.0, 136.0]), indexing="ij")
GRID = jnp.asarray(np.asarray(aj.direction_from_angles(Z, A)), jnp.float32)


# RGB (each channel on its own plane) and a 12-band spectrum (more than render_rows unrolls: one vectorised chain)
@pytest.mark.parametrize("model", [aj.Model(), aj.Model(spectral="spectrum", wavelengths_nm=tuple(np.linspace(400, 700, 12)))],
                         ids=["rgb", "spectrum-12"])
def test_rows_match_the_direct_model_and_the_horizon_is_dark(model):
    p = aj.Params.from_turbidity(3.0).astype(jnp.float32)
    rows = np.asarray(render_rows(GRID, SUN, p, model))
    direct = np.asarray(aj.render_directions(GRID, SUN, p, model))  # the same model: the same answer
    above = np.asarray(GRID[..., 2]) >= 0
    assert rows.shape == direct.shape and (rows >= 0).all()
    np.testing.assert_array_equal(rows[~above], 0.0)
    rel = np.abs(rows[above] / direct[above] - 1.0)
    assert rel.max() < 2e-5, rel.max()  # measured 1.0e-6 (float32), the quadratic in q adds nothing visible


def test_gradient_is_finite():
    grid = GRID[:3, :4]
    g = jax.grad(lambda c: render_rows(grid, SUN, aj.Params(c=c).astype(jnp.float32), aj.Model(),
                                       row_nodes=4).sum())(jnp.float32(1.3e-16))
    assert np.isfinite(float(g)) and float(g) > 0


def test_multiple_scattering_is_added_as_the_direct_model_adds_it():
    model = aj.Model(nodes=4, multiple_scattering="sos-fast")
    p = aj.Params.from_turbidity(3.0).astype(jnp.float32)
    rows = np.asarray(render_rows(GRID, SUN, p, model))
    direct = np.asarray(aj.render_directions(GRID, SUN, p, model))
    single = np.asarray(render_rows(GRID, SUN, p, model.replace(multiple_scattering="none")))
    above = np.asarray(GRID[..., 2]) >= 0
    np.testing.assert_array_equal(rows[~above], 0.0)
    assert (rows[above] - single[above] > 0.05 * single[above]).any()  # the multiple-scattered part is there
    assert np.abs(rows[above] / direct[above] - 1.0).max() < 2e-5
