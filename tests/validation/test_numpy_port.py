"""The NumPy port that the fitting benchmark hands to scipy is the same model as atmos_jax (to 1e-10; 2e-5 for the
default spherical kernel's fitted sun-path columns)."""

import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax as aj
from benchmarks import hemisphere_dirs, numpy_reference


@pytest.mark.parametrize("geometry", ["spherical", "plane-parallel"])
@pytest.mark.parametrize("sun_zenith", [30.0, 85.0])
def test_numpy_port_equals_the_jax_model(geometry, sun_zenith):
    views = hemisphere_dirs(12)
    sun = np.asarray(aj.sun_direction(sun_zenith, 135.0))
    p = aj.Params.from_turbidity(3.0, g=0.76)
    ours = np.asarray(aj.sky_radiance(jnp.asarray(views), jnp.asarray(sun), p, aj.Model(nodes=8, geometry=geometry)))
    port = numpy_reference.sky_radiance(views, sun, float(p.c), float(p.v), float(p.K), float(p.p_n), float(p.g),
                                        nodes=8, spherical=geometry == "spherical")
    # the port evaluates the exact Chapman sun-path columns; the default spherical kernel fits them with a
    # small Chebyshev series for suns above mu 0.2 (atmos_jax.inscattering_spherical: within 2e-5)
    np.testing.assert_allclose(port, ours, rtol=2e-5 if geometry == "spherical" else 1e-10)
