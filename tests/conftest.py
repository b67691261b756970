"""Test-session settings: the seed tables' disk cache (kinik.seeds.cache_dir) in a folder of this session's,
so that tests never read or write the user's cache (processes the tests start share it); every kernel
compiled, or loaded from numba's disk cache, once, before any test runs; the robots most tests use.

The kernels are compiled first, in the main process (not in each pytest-xdist worker), because tests start
fresh processes (Ctrl-C, the viewer's server, the examples) that load the kernels from the disk cache: one
started while the cache is still being written would compile a kernel itself, in the background, and its
compile would hold the interpreter past the test's bounds. Tests of the cold start fake the compile.
"""

import os
import sys
import tempfile

import pytest


def pytest_configure(config):
    os.environ["KINIK_CACHE_DIR"] = tempfile.mkdtemp(prefix="kinik-test-cache-")
    if hasattr(config, "workerinput"):  # (an xdist worker: the main process compiled them already)
        return
    from kinik.compiled import compile_kernels

    compile_kernels(report=lambda what, seconds: print(f"kinik: {what} ready in {seconds:.1f} s", file=sys.stderr)
                    if seconds > 1.0 else None)


@pytest.fixture(scope="module")
def panda():
    """example-robot-data's Panda (one per test module: a robot's caches fill as its tests run)."""
    import kinik

    return kinik.load("panda")


@pytest.fixture(scope="module")
def kinova():
    """The papers' Kinova j2n6s300 (one per test module)."""
    import kinik

    return kinik.load("kinova_j2n6s300")
