"""Test configuration: float64 on (the library never flips it at import), shared fixtures."""

import jax
import pytest

from jifem.config import enable_x64

enable_x64()


@pytest.fixture
def key():
    return jax.random.key(0)
