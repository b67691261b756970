"""Test-session settings: the seed tables' disk cache (kinik.seeds.cache_dir) in a folder of this session's,
so that tests never read or write the user's cache (processes the tests start share it); and every kernel
compiled, or loaded from numba's disk cache, once, before any test runs.

The kernels are compiled first, in the main process (not in each pytest-xdist worker), because tests start
fresh processes (Ctrl-C, the viewer's server, the examples) that load the kernels from the disk cache: one
started while the cache is still being written would compile a kernel itself, in the background, and its
compile would hold the interpreter past the test's bounds. Tests of the cold start fake the compile.
"""

import os
import sys
import tempfile


def pytest_configure(config):
    os.environ["KINIK_CACHE_DIR"] = tempfile.mkdtemp(prefix="kinik-test-cache-")
    if hasattr(config, "workerinput"):  # (an xdist worker: the main process compiled them already)
        return
    from kinik.compiled import compile_kernels

    compile_kernels(report=lambda what, seconds: print(f"kinik: {what} ready in {seconds:.1f} s", file=sys.stderr)
                    if seconds > 1.0 else None)
