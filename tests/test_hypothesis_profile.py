"""The suite-wide hypothesis profile (tests/conftest.py) is derandomized, also under a per-test @settings."""

from hypothesis import given, settings
from hypothesis import strategies as st

SEEN = []


def test_loaded_profile_is_derandomized():
    assert settings.default.derandomize is True
    assert settings.default.database is None


@settings(max_examples=5)
@given(st.integers())
def _draw(x):
    SEEN.append(x)


def test_per_test_settings_inherit_derandomize_and_repeat():
    SEEN.clear()
    _draw()
    first = list(SEEN)
    SEEN.clear()
    _draw()
    assert first == SEEN and len(first) == 5
