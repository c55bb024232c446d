import os

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
# Tests that call the command line in this process must not turn on the persistent
# compilation cache for every test after them (a cache hit counts no compile, which the
# no-recompile test reads); the README's blocks (tests/test_readme.py) use the cache as a user would.
os.environ["PDJAX_CACHE"] = "off"

import pdjax  # noqa: E402


def small_sen(**kw):
    """A coarse single edge notch (eps = 10 mm, m = 4: 4,720 nodes) for fast tests."""
    args = dict(horizon=0.01, m=4)
    args.update(kw)
    return pdjax.sen(**args)


@pytest.fixture(scope="session")
def scene():
    return small_sen()


@pytest.fixture(scope="session")
def padded_scene():
    return small_sen(layout="padded")


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
