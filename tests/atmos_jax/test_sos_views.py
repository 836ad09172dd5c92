"""The multiple-scattering field at views (atmos_jax._sos_views): the azimuth series summed per view, to 3e-4."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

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


def _smooth_modes(cfg, n_bands, seed):
    """Modes like an SOS solution's: smooth in elevation, falling with m (I^m ~ 0.5^m), (B, M, O)."""
    rng = np.random.default_rng(seed)
    e = np.linspace(0.0, 0.5 * np.pi, cfg.n_out)
    m = np.arange(cfg.n_modes)[None, :, None]
    amp = rng.uniform(0.5, 1.5, (n_bands, cfg.n_modes, 1)) * 0.5 ** m * 0.05
    shape = 1.0 + rng.uniform(-0.5, 0.5, (n_bands, cfg.n_modes, 1)) * np.cos(e)[None, None, :] ** 2
    return amp * shape, rng.uniform(0.05, 1.0, n_bands)


@pytest.mark.parametrize("ms, n_bands", [("sos", 3), ("sos", 16), ("sos-fast", 3), ("sos:12,24,24,24,61", 3)])
def test_bilinear_table_matches_the_series_summed_per_view(ms, n_bands):
    cfg = sos_config(ms)
    modes, tau = _smooth_modes(cfg, n_bands, seed=n_bands)
    rng = np.random.default_rng(3)
    mu_v = np.concatenate([rng.random(3000), 0.05 * rng.random(500), [0.0, 1.0]])
    cos_raz = np.concatenate([2.0 * rng.random(3500) - 1.0, [1.0, -1.0]])
    got = np.asarray(field_at_views(jnp.asarray(modes), jnp.asarray(tau), jnp.asarray(mu_v), jnp.asarray(cos_raz), cfg))
    want = _series_per_view(modes, tau, mu_v, cos_raz, cfg)
    assert got.shape == want.shape == (mu_v.size, n_bands) and (got >= 0).all()
    assert np.abs(got - want).max() <= 3e-4 * np.abs(want).max()


def test_gradients_are_finite_and_match_finite_differences():
    cfg = sos_config("sos-fast")
    modes, tau = (jnp.asarray(x) for x in _smooth_modes(cfg, 3, seed=0))
    mu_v = jnp.asarray([0.0, 0.02, 0.3, 0.7, 1.0])
    cos_raz = jnp.asarray([-1.0, 0.2, 0.5, 1.0, 0.0])

    @jax.jit
    def total(scale):
        return jnp.sum(field_at_views(modes * scale, tau * scale, mu_v, cos_raz, cfg))

    g = float(jax.grad(total)(1.0))
    step = 1e-6
    assert np.isfinite(g)
    np.testing.assert_allclose(g, (float(total(1.0 + step)) - float(total(1.0 - step))) / (2 * step), rtol=1e-6)
    assert np.isfinite(np.asarray(horizon_factor(jnp.asarray([0.0, 0.1]), jnp.asarray([0.0, 1.0])))).all()
