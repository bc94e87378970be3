"""Test-session set-up: benchmark scans go to a fresh folder, never to the user's cache."""

import os
import tempfile

# Set at import, before any test imports tactile_env, so every scan the tests make is their own:
# a stale scan in ~/.cache/tactile_env can then neither hide nor fake a change of the tapping.
os.environ["TACTILE_ENV_CACHE_DIR"] = tempfile.mkdtemp(prefix="tactile_env_test_cache_")
