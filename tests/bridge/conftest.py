import pytest

from tests.helpers.paths import SMALL_PARAMS


@pytest.fixture(scope="session")
def small_built():
    """small_suspension built and form-found from its parameters (about 2 s)."""
    from taichi_flutter.bridge.builder import build_from_file

    return build_from_file(SMALL_PARAMS)
