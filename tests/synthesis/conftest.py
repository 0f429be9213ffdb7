import pytest
from synthesis_fixtures import sphere_object


@pytest.fixture
def sphere():
    return sphere_object()
