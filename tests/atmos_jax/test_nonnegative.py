"""Radiance >= 0 and finite, values and gradients, over the fitting box, per model configuration.

Each configuration has ONE jitted, vmapped ``draw -> (radiance, grad of its sum w.r.t. Params)``
over a batch of ``BATCH`` draws; hypothesis (derandomized profile, ``tests/conftest.py``) supplies
whole batches, so nothing recompiles per example. The box is ``fitting.BOUNDS`` (AOD(550) for c);
the suns reach 85 deg in the random draws and 95 deg (below the horizon) at the corners.

Compile time is the cost here (2-core VM: value + gradient of the spherical quadrature ~14 s, of
the ``sos`` term ~25 s at XLA's default optimisation), so: ``default`` and ``plane-parallel`` are
``sky_radiance``; ``sos-fast`` and ``sos`` are their multiple-scattering term alone
(``multiple_scattering_radiance``, what ``sky_radiance`` adds to the ``default`` single
scattering: the total is >= 0 and finite when both parts are); and the functions compile with
LLVM's optimisation off (same XLA graph, about half the compile time). The full ``sky_radiance``
of every configuration, 10,000 draws in float32 and float64, is ``benchmarks/nonnegative_sweep.py``.
Also: the supported range of g (``G_MIN ... G_MAX``) in ``Params`` and ``atmos-render``.
"""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import atmos_jax as aj
from atmos_jax import cli_render
from atmos_jax import G_MAX, G_MIN, check_asymmetry

BOX = {"aod550": (1e-3, 3.0), "v": (2.0, 5.0), "K": (0.656, 0.69), "p_n": (0.0, 0.1), "g": (0.0, 0.95),
       "aerosol_ssa": (0.5, 1.0), "ground_albedo": (0.0, 0.9)}
NAMES = tuple(BOX)
BATCH = 8
CONFIGS = {
    "default": aj.Model(),
    "plane-parallel": aj.Model(geometry="plane-parallel"),
    "sos-fast": aj.Model(multiple_scattering="sos-fast"),
    "sos": aj.Model(multiple_scattering="sos"),
}
# near-horizon views toward, across and away from the sun (azimuth 180 = south), and the zenith
_EL = np.deg2rad([0.0, 0.7, 3.0, 90.0])
_AZ = np.deg2rad([180.0, 95.0, 0.0, 0.0])
VIEWS = np.stack([np.cos(_EL) * np.sin(_AZ), np.cos(_EL) * np.cos(_AZ), np.sin(_EL)], -1)


def test_box_is_the_fitting_box():
    import fitting

    assert BOX == dict(fitting.BOUNDS)
    assert G_MIN <= BOX["g"][0] and BOX["g"][1] <= G_MAX  # the box lies inside the supported g range


FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


@functools.lru_cache(maxsize=None)
def _batched(config: str):
    model = CONFIGS[config]
    ms_only = model.multiple_scattering != "none"
    wavelengths_nm = np.asarray(model.band_wavelengths_nm)

    def radiance(views, sun, p):
        if not ms_only:
            return aj.sky_radiance(views, sun, p, model)
        cos_t = jnp.clip(views @ sun, -1.0, 1.0)
        wl = jnp.asarray(wavelengths_nm * 1e-9, views.dtype)
        return aj.multiple_scattering_radiance(views[:, 2], cos_t, sun[2], p, model, wl)

    def one(x, views, sun_zenith_deg):
        dtype = views.dtype
        unit = aj.aerosol_optical_depth(aj.Params(c=1.0, v=x["v"], K=x["K"]).astype(dtype), 550e-9)
        p = aj.Params(c=x["aod550"] * x["aerosol_ssa"] / unit, v=x["v"], K=x["K"], p_n=x["p_n"], g=x["g"],
                      aerosol_ssa=x["aerosol_ssa"], ground_albedo=x["ground_albedo"]).astype(dtype)
        z = jnp.deg2rad(sun_zenith_deg)
        sun = jnp.stack([jnp.zeros_like(z), -jnp.sin(z), jnp.cos(z)])
        f = lambda q: radiance(views, sun, q)  # noqa: E731
        return f(p), jax.grad(lambda q: jnp.sum(f(q)))(p)

    return jax.jit(jax.vmap(one, in_axes=(0, None, 0)), compiler_options=FAST_COMPILE)


def _check(config, rows, dtype=jnp.float64):
    """rows: BATCH tuples (aod550, v, K, p_n, g, ssa, albedo, sun zenith deg)."""
    arr = np.asarray(rows, np.float64)
    assert arr.shape == (BATCH, len(NAMES) + 1)
    x = {n: jnp.asarray(arr[:, i], dtype) for i, n in enumerate(NAMES)}
    val, grad = _batched(config)(x, jnp.asarray(VIEWS, dtype), jnp.asarray(arr[:, -1], dtype))
    val = np.asarray(val)
    assert val.dtype == dtype
    where = f"{config} {np.dtype(dtype).name}: worst row {rows[int(np.argmin(np.nan_to_num(val, nan=-1.0).min(axis=(1, 2))))]}"
    assert np.all(np.isfinite(val)), where
    assert np.all(val >= 0), where
    for name, leaf in zip(("c", "v", "K", "p_n", "g", "aerosol_ssa", "ground_albedo"),
                          (grad.c, grad.v, grad.K, grad.p_n, grad.g, grad.aerosol_ssa, grad.ground_albedo)):
        assert np.all(np.isfinite(np.asarray(leaf))), (name, where)
    return val


def _in_box(name):
    lo, hi = BOX[name]
    if name == "aod550":  # log-uniform AOD, as the fitting coordinate
        return st.floats(np.log(lo), np.log(hi)).map(np.exp)
    return st.floats(lo, hi)


_DRAW = st.tuples(*[_in_box(n) for n in NAMES], st.floats(0.0, 85.0))
_BATCHES = st.lists(_DRAW, min_size=BATCH, max_size=BATCH)


@pytest.mark.parametrize("config", list(CONFIGS))
@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                               HealthCheck.function_scoped_fixture])
@given(rows=_BATCHES)
def test_random_draws_non_negative_and_finite(config, rows):
    _check(config, rows)


def _corner_rows():
    """The 2^7 = 128 box corners, each with two suns: 0, 60 or 90 deg (cycling) and 85 or 95 deg."""
    corners = list(itertools.product(*[BOX[n] for n in NAMES]))
    return [c + (s,) for i, c in enumerate(corners) for s in ((0.0, 60.0, 90.0)[i % 3], (85.0, 95.0)[i % 2])]


def _batches(rows):
    """``rows`` in batches of ``BATCH``, the last one padded with the first rows."""
    rows = rows + rows[:-len(rows) % BATCH]
    return [rows[i:i + BATCH] for i in range(0, len(rows), BATCH)]


CORNER_STRIDE = {"sos": 5}  # sos (the slowest solve): every 5th corner row, 52 of 256 (every sun, both g bounds)


@pytest.mark.parametrize("config", list(CONFIGS))
def test_box_corners_with_suns_to_95_deg(config):
    rows = _corner_rows()[::CORNER_STRIDE.get(config, 1)]
    assert {r[-1] for r in rows} == {0.0, 60.0, 85.0, 90.0, 95.0}
    assert {r[NAMES.index("g")] for r in rows} == set(BOX["g"]) and {r[0] for r in rows} == set(BOX["aod550"])
    for batch in _batches(rows):
        val = _check(config, batch)
        if CONFIGS[config].multiple_scattering != "none":  # the sun 5 deg below the horizon: no multiple scattering
            assert np.all(val[np.asarray([r[-1] for r in batch]) > 91.2] == 0)


def test_float32_corners():
    for batch in _batches(_corner_rows()[::3]):
        _check("plane-parallel", batch, jnp.float32)


def test_backward_g_gives_a_bounded_field():
    """Delta-M truncates only a forward peak: chi_l = (-0.95)^l gave |chi'_1| > 1 and radiance -1e2 ... -1e9."""
    cfg = aj.sos_config("sos:2,4,2,6,4")
    L = 2 * cfg.n_streams
    tr = jnp.full((1, cfg.n_layers), 0.1 / cfg.n_layers)
    ta = jnp.full((1, cfg.n_layers), 1.0 / cfg.n_layers)
    mu_v = jnp.asarray([0.0, 0.05, 0.5, 1.0, 0.05, 0.5])
    cos_raz = jnp.asarray([1.0, 1.0, 1.0, 1.0, -1.0, -1.0])
    f = jax.jit(jax.vmap(lambda g: aj.diffuse_radiance_layered(
        tr, ta, jnp.ones(1), jnp.cumprod(jnp.full((1, L + 1), g).at[:, 0].set(1.0), axis=1), 0.5, mu_v, cos_raz,
        config=cfg)))
    iso, *back = np.asarray(f(jnp.asarray([0.0, -0.95, G_MIN])))
    for val in back:
        assert np.all(np.isfinite(val)) and np.all(val >= 0) and np.all(val < 3 * iso.max()), (val, iso)


def test_traced_g_below_range_reaches_the_sos_clipped():
    row = tuple(np.mean(BOX[n]) for n in NAMES) + (50.0,)
    i = NAMES.index("g")
    rows = [row[:i] + (g,) + row[i + 1:] for g in (-0.99, -0.95, G_MIN, 0.0, 0.5, G_MAX, 0.97, 0.999)]
    val = _check("sos-fast", rows)  # the multiple-scattering term alone
    np.testing.assert_allclose(val[0], val[2], rtol=1e-12)
    np.testing.assert_allclose(val[1], val[2], rtol=1e-12)
    np.testing.assert_allclose(val[6], val[5], rtol=1e-12)


def test_hg_moments_and_their_derivative_at_g_zero():
    """chi_l = g^l as a running product: d chi_1 / dg = 1 also at g = 0 (the box's lower corner; was 0)."""
    from atmos_jax._multiple import _aerosol_moments

    ell = np.arange(5)
    f = lambda g: _aerosol_moments(aj.Params(g=g), aj.Model(), 4, jnp.float64)  # noqa: E731
    gs = np.asarray([0.0, 0.5, G_MAX, 0.99])
    want = np.where(ell > 0, ell * np.minimum(gs, G_MAX)[:, None] ** np.maximum(ell - 1, 0), 0.0)
    want[-1] = 0.0  # traced g above G_MAX: clipped, zero derivative
    np.testing.assert_allclose(jax.jit(jax.vmap(f))(gs), np.minimum(gs, G_MAX)[:, None] ** ell, rtol=1e-14)
    for jac in (jax.jacfwd, jax.jacrev):
        np.testing.assert_allclose(jax.jit(jax.vmap(jac(f)))(gs), want, rtol=1e-14, atol=1e-300)


@pytest.mark.parametrize("g", [-0.95, 0.96, float("nan")])
def test_params_rejects_unsupported_g(g):
    with pytest.raises(ValueError, match="supported range"):
        aj.Params(g=g)
    with pytest.raises(ValueError, match="supported range"):
        aj.Params().replace(g=g)
    with pytest.raises(ValueError, match="supported range"):
        aj.Params.from_turbidity(3.0, g=g)


def test_params_accepts_the_range_and_traced_values():
    for g in (G_MIN, G_MAX, np.float32(G_MIN), np.array([0.0, 0.5]), 0):
        check_asymmetry(g)
        aj.Params(g=g)
    assert float(jax.jit(lambda g: aj.Params(g=g).g)(2.0)) == 2.0  # traced: not checkable, passes


def test_render_rejects_g_outside_range(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli_render.main(["sky", "--out", str(out), "--g", "-0.95", "--width", "4", "--height", "4"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("atmos-render: error: --g -0.95") and "-0.8 ... 0.95" in err and "fix:" in err
    assert "\n" not in err and not out.exists()
    assert cli_render.main(["sky", "--help"]) == 0
    assert f"{G_MIN:g} ... {G_MAX:g}" in " ".join(capsys.readouterr().out.split())
