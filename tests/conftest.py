"""Test-session set-up: benchmark scans go to a fresh folder, never to the user's cache; every test starts seeded."""

import os
import random
import tempfile

import numpy as np
import pytest

try:
    import torch
except ImportError:  # torch comes with the optional train extra; without it there is nothing of it to seed
    torch = None

# Set at import, before any test imports tactile_env, so every scan the tests make is their own:
# a stale scan in ~/.cache/tactile_env can then neither hide nor fake a change of the tapping.
os.environ["TACTILE_ENV_CACHE_DIR"] = tempfile.mkdtemp(prefix="tactile_env_test_cache_")

#: The seed of Python's, numpy's global and torch's generators at the start of every test.
TEST_SEED = 0


@pytest.fixture(autouse=True)
def seeded_global_generators() -> None:
    """Seed the global generators before each test, so that its result cannot depend on the
    tests that ran before it (or on none, run alone). Tests should still seed what they use."""
    random.seed(TEST_SEED)
    np.random.seed(TEST_SEED)  # the legacy global generator, which library code may still draw from
    if torch is not None:
        torch.manual_seed(TEST_SEED)
