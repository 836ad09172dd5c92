"""Free-parameter parsing, box transforms and the MCMC prior's Jacobian."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fitting._errors import InputError
from fitting._parameters import BOUNDS, FreeParameters, aod_per_unit_c, parse_free


def test_parse_free_canonical_order_and_errors():
    assert parse_free("v, c") == ("c", "v")
    assert parse_free(["g", "K", "p_n"]) == ("K", "p_n", "g")
    with pytest.raises(InputError, match="unknown parameter name 'tau'.*c, v, K, p_n, g"):
        parse_free("c,tau")
    with pytest.raises(InputError, match="repeated"):
        parse_free("c,c")
    with pytest.raises(InputError):
        parse_free("")


def test_round_trip_values_and_c_is_aod_scaled():
    fp = FreeParameters.from_names("c,v,g")
    vals = {"c": 3e-13, "v": 3.2, "g": 0.7}
    theta = fp.theta_from_values(vals)
    back = fp.values(theta)
    for k, v in vals.items():
        assert float(back[k]) == pytest.approx(v, rel=1e-9)
    # the c coordinate is log AOD(550): the same AOD at another v keeps theta_c
    aod = 3e-13 * float(aod_per_unit_c(3.2, 0.6777))
    t2 = fp.theta_from_values({"aod550": aod, "v": 4.0, "g": 0.7})
    assert float(t2[0]) == pytest.approx(float(theta[0]))


def test_values_stay_inside_the_box_for_any_theta():
    fp = FreeParameters.from_names("v,K,p_n,g")
    for t in (-50.0, 0.0, 50.0):
        vals = fp.values(jnp.full(4, t))
        for name, x in vals.items():
            lo, hi = BOUNDS[name]
            assert lo <= float(x) <= hi


def test_log_prior_is_uniform_in_the_box_coordinate():
    """Sampling theta from exp(log_prior) must give u uniform in the box: check by the density integral."""
    fp = FreeParameters.from_names("v")
    t = jnp.linspace(-30, 30, 20001)
    dens = jnp.exp(jax.vmap(lambda x: fp.log_prior(x[None]))(t))
    assert float(jnp.trapezoid(dens, t)) == pytest.approx(1.0, rel=1e-4)
    u = np.asarray(fp.coordinates(t[:, None]))[:, 0]
    cdf = np.cumsum(np.asarray(dens)) * float(t[1] - t[0])
    mid = np.argmin(np.abs(u - 3.5))  # halfway through v's box 2..5
    assert cdf[mid] == pytest.approx(0.5, abs=1e-3)


def test_random_starts_inside_the_central_box():
    fp = FreeParameters.from_names("c,v")
    starts = fp.random_starts(5, seed=3)
    assert starts.shape == (5, 2)
    assert np.all(np.abs(starts) < 5)
    assert fp.at_bound(jnp.array([20.0, 0.0])) == ["c"]


def test_parameter_names_are_the_params_fields():
    """One name per quantity: fitting's names are atmos_jax's PARAMETER_NAMES plus aerosol_ssa (alias ssa)."""
    import atmos_jax

    from fitting._parameters import PARAMETER_ORDER

    assert PARAMETER_ORDER == (*atmos_jax.PARAMETER_NAMES, "aerosol_ssa", "ground_albedo")
    assert parse_free("c,ssa") == ("c", "aerosol_ssa")
