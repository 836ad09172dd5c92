"""The multiple-scattering field at views (atmos_jax._sos_views): the azimuth series summed per view, to 3e-4."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from atmos_jax._sos_tables import sos_config, sos_tables
from atmos_jax._sos_views import field_at_views, horizon_factor


def _series_per_view(modes, tau, mu_v, cos_raz, cfg):
    """NumPy: linear in elevation, the azimuth series summed at each view, the horizon factor, clamped at 0."""
    t = sos_tables(cfg)
    modes, tau = np.asarray(modes), np.asarray(tau)
    f = lambda mu: -np.expm1(-np.maximum(tau, 1e-12)[:, None] / np.maximum(mu, 1e-4)[None, :])  # noqa: E731
    scaled = modes / f(np.asarray(t["mu_out"]))[:, None, :]
    elev = np.arcsin(np.clip(mu_v, 0.0, 1.0)) / t["d_elev"]
    i0 = np.clip(np.floor(elev), 0, cfg.n_out - 2).astype(int)
    fr = np.clip(elev - i0, 0.0, 1.0)
    at_view = scaled[:, :, i0] * (1 - fr) + scaled[:, :, i0 + 1] * fr  # (B, M, P)
    phi = np.arccos(np.clip(cos_raz, -1.0, 1.0))
    series = np.einsum("bmp,mp->bp", at_view, np.cos(np.arange(cfg.n_modes)[:, None] * phi[None, :]))
    return np.maximum(series * f(np.clip(mu_v, 0.0, 1.0)), 0.0).T


@pytest.mark.parametrize("ms, polarization, spectral, sun_zenith, turbidity", [
    ("sos", "rayleigh", "rgb", 60.0, 3.0), ("sos", "rayleigh", "linear-srgb", 80.0, 6.0),
    ("sos-fast", "none", "rgb", 30.0, 2.0)])
def test_bilinear_table_matches_the_series_summed_per_view(ms, polarization, spectral, sun_zenith, turbidity):
    model = aj.Model(nodes=4, multiple_scattering=ms, polarization=polarization, spectral=spectral)
    field = aj.solve_multiple_scattering(jnp.asarray(aj.sun_direction(sun_zenith, 135.0)),
                                         aj.Params.from_turbidity(turbidity), model).diffuse
    cfg = sos_config(ms)
    rng = np.random.default_rng(3)
    mu_v = np.concatenate([rng.random(3000), 0.05 * rng.random(500), [0.0, 1.0]])
    cos_raz = np.concatenate([2.0 * rng.random(3500) - 1.0, [1.0, -1.0]])
    got = np.asarray(field_at_views(field.modes, field.tau_total, jnp.asarray(mu_v), jnp.asarray(cos_raz), cfg))
    want = _series_per_view(field.modes, field.tau_total, mu_v, cos_raz, cfg)
    assert got.shape == want.shape and (got >= 0).all()
    assert np.abs(got - want).max() <= 3e-4 * np.abs(want).max()


def test_gradients_are_finite_and_match_finite_differences():
    model = aj.Model(nodes=4, multiple_scattering="sos-fast")
    field = aj.solve_multiple_scattering(jnp.asarray(aj.sun_direction(50.0, 0.0)), aj.Params(), model).diffuse
    cfg = sos_config("sos-fast")
    mu_v = jnp.asarray([0.0, 0.02, 0.3, 0.7, 1.0])
    cos_raz = jnp.asarray([-1.0, 0.2, 0.5, 1.0, 0.0])

    def total(scale):
        return jnp.sum(field_at_views(field.modes * scale, field.tau_total * scale, mu_v, cos_raz, cfg))

    g = float(jax.grad(total)(1.0))
    step = 1e-6
    assert np.isfinite(g)
    np.testing.assert_allclose(g, (float(total(1.0 + step)) - float(total(1.0 - step))) / (2 * step), rtol=1e-6)
    assert np.isfinite(np.asarray(horizon_factor(jnp.asarray([0.0, 0.1]), jnp.asarray([0.0, 1.0])))).all()
