"""Test-session settings: the seed tables' disk cache (kinik.seeds.cache_dir) in a folder of this session's,
so that tests never read or write the user's cache (processes the tests start share it)."""

import os
import tempfile


def pytest_configure(config):
    os.environ["KINIK_CACHE_DIR"] = tempfile.mkdtemp(prefix="kinik-test-cache-")
