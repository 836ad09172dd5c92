"""The Junge-aerosol Mie table (``atmos_jax._mie``) and ``Model(aerosol_phase="mie")``.

Normalisation of the phase function actually evaluated, the table against a direct miepython
evaluation at a (v, wavelength) between its nodes, d/dv against central differences (float64),
finite values and gradients at and beyond the v box in float32 and float64, and non-negative
radiances over the dome. One compiled function per dtype keeps the compiles few: in float64 the
table's functions and a tiny model (plane-parallel, 2 view nodes, ``sos:2,4,2,4``); in float32 the
table's functions (the SOS path promotes float32 to float64 under x64, and a float32 radiance compile
would cost ~10 s more).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj

V_EDGES = (1.9, 2.0, 5.0, 5.1)  # the box is [2, 5]; beyond it v is held at the bound
GRAD_BANDS = (300.0, 550.0, 1100.0)
TINY = aj.Model(aerosol_phase="mie", geometry="plane-parallel", nodes=2, multiple_scattering="sos:2,4,2,4",
                spectral="spectrum", wavelengths_nm=(440.0, 870.0))
X_FINE = np.concatenate([[0.0], np.geomspace(1e-10, 2.0, 50_000)])  # 1 - mu, finer than the table's angles
LEGENDRE_FINE = np.polynomial.legendre.legvander(1.0 - X_FINE, 16)  # (X, 17)


def _dome(dtype):
    """(57, 3) view directions: a 7 x 8 grid of zenith 0-90 deg x azimuth, and the sun's own direction."""
    z, a = np.meshgrid(np.radians(np.linspace(0.0, 90.0, 7)), np.radians(np.arange(0.0, 360.0, 45.0)), indexing="ij")
    d = np.stack([np.sin(z) * np.cos(a), np.sin(z) * np.sin(a), np.cos(z)], -1).reshape(-1, 3)
    sun = np.asarray(aj.sun_direction(60.0, 90.0))
    return jnp.asarray(np.vstack([d, sun]), dtype), jnp.asarray(sun, dtype)


@functools.lru_cache(maxsize=None)
def _optics_and_radiance(dtype):
    """jit(v -> (values, d/dv)) in ``dtype``: phase values (6 angles from the forward peak to backscatter, 3
    bands), moments chi_0..chi_64 (3 bands), the radiance summed over the dome and its smallest value."""
    cos_t = jnp.asarray(np.cos(np.radians([0.0, 0.5, 3.0, 20.0, 90.0, 180.0])), dtype)
    dirs, sun = _dome(dtype)

    def f(v):
        optics = aj.mie_phase(cos_t, v, GRAD_BANDS), aj.mie_legendre_moments(v, GRAD_BANDS, 64)
        if dtype != jnp.float64:  # the table's functions only: a float32 radiance compile costs ~10 s here
            return optics
        c = 0.2 / aj.aerosol_optical_depth(aj.Params(c=1.0, v=v), 550e-9)  # AOD(550) 0.2 at every v
        L = aj.sky_radiance(dirs, sun, aj.Params(c=c, v=v), TINY)
        return optics + (L.sum(), L.min())

    return jax.jit(lambda v: jax.jvp(f, (v,), (jnp.ones_like(v),)))


@jax.jit
def _sphere_moments(v):
    """(B, 17) ``2 pi int P P_l dmu`` by a trapezoid on ``X_FINE`` (l = 0: the integral over the sphere)."""
    p = aj.mie_phase(1.0 - jnp.asarray(X_FINE), v, (300.0, 500.0, 1100.0))[..., None] * LEGENDRE_FINE[:, None, :]
    return 2.0 * jnp.pi * jnp.sum(0.5 * (p[1:] + p[:-1]) * np.diff(X_FINE)[:, None, None], axis=0)


def test_phase_is_normalised_over_the_sphere():
    for v in (2.0, 3.3, 5.0):
        np.testing.assert_allclose(_sphere_moments(jnp.float64(v))[:, 0], 1.0, atol=2e-5)


def test_moments_are_those_of_the_phase_function():
    chi_phase = np.asarray(_sphere_moments(jnp.float64(3.3)))
    chi = np.asarray(aj.mie_legendre_moments(3.3, (300.0, 500.0, 1100.0), 16))
    assert (chi[:, 0] == 1.0).all()
    np.testing.assert_allclose(chi, chi_phase, atol=3e-3)  # the 221-angle phase grid against the exact moments


def test_table_against_direct_miepython():
    pytest.importorskip("miepython")
    table = aj.load_mie_table()
    n, k = table.refractive_index
    v, lam = 3.3, 500.0  # between the table's v nodes and wavelengths
    direct = aj.junge_mie_optics([v], [lam], complex(n, -k), table.radius_range_um, n_moments=32, n_radii=300)
    chi = np.asarray(aj.mie_legendre_moments(v, lam, 32))
    np.testing.assert_allclose(chi, direct["moments"][0, 0], atol=1e-3)
    p = np.asarray(aj.mie_phase(np.cos(np.radians(table.theta_deg)), v, lam))
    np.testing.assert_allclose(p, direct["phase"][0, 0], rtol=1e-2)
    opt = aj.mie_optics(v, lam)
    assert abs(float(opt["ssa"]) - direct["ssa"][0, 0]) < 1e-3
    assert abs(float(opt["g"]) - direct["g"][0, 0]) < 1e-3


def test_v_gradients_match_central_differences():
    """Phase values (forward peak to backscatter), moments and the multiply scattered radiance."""
    f = _optics_and_radiance(jnp.float64)
    h = 1e-5
    for v in (2.2, 3.5, 4.8):
        _, tangents = f(jnp.float64(v))
        hi, _ = f(jnp.float64(v + h))
        lo, _ = f(jnp.float64(v - h))
        for k in range(3):
            np.testing.assert_allclose(tangents[k], (hi[k] - lo[k]) / (2 * h), rtol=1e-5, atol=1e-9)
        assert hi[3] >= 0.0


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_finite_values_and_gradients_at_the_box_edges(dtype):
    f = _optics_and_radiance(dtype)
    for v in V_EDGES + (3.0,):
        val, grad = f(jnp.asarray(v, dtype))
        assert all(np.isfinite(a).all() for a in val + grad)
        assert (val[0] > 0).all() and val[1][:, 0].min() == 1.0
        assert val[0].dtype == dtype and val[1].dtype == dtype and grad[0].dtype == dtype and grad[1].dtype == dtype
        if v in (1.9, 5.1):  # held at the bound: no derivative through the table beyond it
            assert (grad[0] == 0.0).all() and (grad[1] == 0.0).all()
        else:
            assert (grad[0] != 0.0).all() and (grad[1][:, 1:] != 0.0).all()
        if dtype == jnp.float64:
            assert val[2] > 0 and val[3] >= 0.0  # the dome's radiances are positive, none negative
            assert v in (1.9, 5.1) or grad[2] != 0.0


def test_more_moments_than_the_table_holds_is_refused():
    with pytest.raises(ValueError, match="Legendre moments up to 64"):
        aj.mie_legendre_moments(3.0, 550.0, 65)
    assert aj.Model(aerosol_phase="mie").aerosol_phase == "mie"
