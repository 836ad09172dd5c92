"""The default user path runs in float32: no x64 flag, default ``Model()`` and ``Params()``.

The test suite enables float64 (tests/conftest.py), so the float32 run happens in a fresh interpreter
with ``JAX_ENABLE_X64`` removed from its environment, and with the compiler's default optimizations
(the suite turns LLVM's off, ``tests/conftest.py``); this process computes the float64 reference.
Checked: dtype float32, finite, non-negative, and agreement with float64 to 1e-4 relative (plus an
absolute floor of 1e-6 of the image's maximum for the darkest pixels). Measured on CPU: at most
4e-6 relative (image and sky_radiance), so the tolerance has a 25x margin.
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np

import atmos_jax as aj
from tests.conftest import TEST_XLA_FLAG

RTOL = 1e-4
ATOL_OF_MAX = 1e-6
SUN = (40.0, 135.0)
ZENITH_DEG = [0.0, 20.0, 45.0, 70.0, 85.0, 89.0, 95.0]
AZIMUTH_DEG = [0.0, 90.0, 135.0, 200.0, 315.0]

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    import jax
    import atmos_jax as aj

    sun_zen, sun_az, zen, azi, out = json.loads(sys.argv[1])
    cam = aj.FisheyeEquidistantCamera(24, 24, 12.0, 12.0, 12.0)
    sun = aj.sun_direction(sun_zen, sun_az)
    image = aj.render(cam, sun, aj.Params(), aj.Model())
    z, a = np.meshgrid(np.radians(zen), np.radians(azi), indexing="ij")
    dirs = aj.direction_from_angles(z, a)
    radiance = aj.sky_radiance(dirs, sun, aj.Params(), aj.Model())
    np.savez(out, image=np.asarray(image), radiance=np.asarray(radiance), mask=np.asarray(cam.valid_mask()),
             x64=bool(jax.config.jax_enable_x64), dirs_dtype=str(dirs.dtype))
""")


def _float64_reference():
    assert jax.config.jax_enable_x64, "tests/conftest.py enables float64 for the reference"
    cam = aj.FisheyeEquidistantCamera(24, 24, 12.0, 12.0, 12.0)
    sun = aj.sun_direction(*SUN)
    image = np.asarray(aj.render(cam, sun, aj.Params(), aj.Model()))
    z, a = np.meshgrid(np.radians(ZENITH_DEG), np.radians(AZIMUTH_DEG), indexing="ij")
    radiance = np.asarray(aj.sky_radiance(aj.direction_from_angles(z, a), sun, aj.Params(), aj.Model()))
    assert image.dtype == np.float64 and radiance.dtype == np.float64
    return image, radiance


def test_default_path_is_float32_and_matches_float64(tmp_path):
    out = tmp_path / "f32.npz"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_ENABLE_X64")}
    env["JAX_PLATFORMS"] = env.get("JAX_PLATFORMS", "cpu")
    # the user's compiler settings: without the suite's optimization level (tests/conftest.py), or one the
    # caller set for the suite
    level = TEST_XLA_FLAG.split("=")[0]
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split() if not f.startswith(level))
    assert "xla_backend_optimization_level" not in env["XLA_FLAGS"]
    arg = json.dumps([*SUN, ZENITH_DEG, AZIMUTH_DEG, str(out)])
    proc = subprocess.run([sys.executable, "-c", SCRIPT, arg], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = np.load(out)
    assert not bool(got["x64"]) and str(got["dirs_dtype"]) == "float32"
    image32, radiance32 = got["image"], got["radiance"]
    assert image32.dtype == np.float32 and radiance32.dtype == np.float32
    assert image32.shape == (24, 24, aj.Model().n_channels)
    assert radiance32.shape == (len(ZENITH_DEG), len(AZIMUTH_DEG), aj.Model().n_channels)
    for a in (image32, radiance32):
        assert np.isfinite(a).all() and (a >= 0).all()
    inside = got["mask"].astype(bool)
    assert inside.sum() > 300 and image32[inside].max() > 0
    assert (radiance32[np.array(ZENITH_DEG) > 90] == 0).all()          # below the horizon: dark

    image64, radiance64 = _float64_reference()
    np.testing.assert_allclose(image32, image64, rtol=RTOL, atol=ATOL_OF_MAX * image64.max())
    np.testing.assert_allclose(radiance32, radiance64, rtol=RTOL, atol=ATOL_OF_MAX * radiance64.max())
