"""Test configuration: float64 for fitting and gradient checks (never on library import)."""

import os
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

SHARED = pathlib.Path(os.environ.get("ATMOS_SHARED", pathlib.Path(__file__).resolve().parents[2] / "shared"))


@pytest.fixture(scope="session")
def shared_dir():
    """Path to ../shared (third-party data); skips the test cleanly where it is absent."""
    if not (SHARED / "data").is_dir():
        pytest.skip("../shared/data is absent (third-party data not available here)")
    return SHARED
