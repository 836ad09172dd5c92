"""Test configuration: float64 for fitting and gradient checks (never on library import), and
derandomized hypothesis.

* float64: the fitting package refuses float32 (``require_float64``) and the gradient checks need it,
  so the whole suite runs with ``jax_enable_x64``. The default user path (float32) is tested in a
  fresh interpreter by ``tests/atmos_jax/test_float32_path.py``.
* compiler: the suite's programs are compiled without LLVM's optimizations (``TEST_XLA_FLAG``): most of
  its time is XLA compiling, and it checks values, not speed.
* hypothesis: the ``atmos-ci`` profile (loaded by default; ``HYPOTHESIS_PROFILE=dev`` for random
  exploration) is derandomized -- the same examples on every run and machine, so a failure is
  reproducible and a pass means the same thing everywhere -- with no example database and no
  deadline (JIT compilation makes first calls slow).
"""

import os
import pathlib

#: the suite's programs compiled without LLVM's optimizations: the suite checks values, not speed, and
#: compiling is most of its time. The optimizations change values by rounding (their contractions), so
#: a result that holds only for one rounding fails here (the view nodes' k, atmos_jax._view_nodes); the
#: default flags are tested by ``tests/atmos_jax/test_float32_path.py``, which runs the user's path in a
#: fresh interpreter without them. Set before JAX creates its backend; a level the caller set is kept.
TEST_XLA_FLAG = "--xla_backend_optimization_level=0"
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAG}".strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("atmos-ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("dev", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "atmos-ci"))

SHARED = pathlib.Path(os.environ.get("ATMOS_SHARED", pathlib.Path(__file__).resolve().parents[2] / "shared"))


@pytest.fixture(autouse=True)
def _jax_cache_config_restored(monkeypatch):
    """Each test starts without a persistent compilation cache and leaves none behind: a CLI ``main``
    sets one for the process (``ATMOS_JAX_CACHE``, default ~/.cache), which would leak into later tests."""
    monkeypatch.setenv("ATMOS_JAX_CACHE", "none")
    before = jax.config.jax_compilation_cache_dir
    yield
    jax.config.update("jax_compilation_cache_dir", before)


@pytest.fixture(scope="session")
def shared_dir():
    """Path to ../shared (third-party data); skips the test cleanly where it is absent."""
    if not (SHARED / "data").is_dir():
        pytest.skip("../shared/data is absent (third-party data not available here)")
    return SHARED
