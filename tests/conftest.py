"""Test-session settings: the seed tables' disk cache (kinik.seeds.cache_dir) in a folder of this session's,
so that tests never read or write the user's cache (processes the tests start share it); every kernel
compiled, or loaded from numba's disk cache, once, before any test runs; the robots most tests use.

The kernels are compiled first, in the main process (not in each pytest-xdist worker), because tests start
fresh processes (Ctrl-C, the viewer's server, the examples) that load the kernels from the disk cache: one
started while the cache is still being written would compile a kernel itself, in the background, and its
compile would hold the interpreter past the test's bounds. Tests of the cold start fake the compile.
"""

import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path

import pytest


def pytest_configure(config):
    if hasattr(config, "workerinput"):  # an xdist worker: it shares the main process's folder and kernels
        return
    os.environ["KINIK_CACHE_DIR"] = tempfile.mkdtemp(prefix="kinik-test-cache-")
    from kinik.compiled import compile_kernels

    compile_kernels(report=lambda what, seconds: print(f"kinik: {what} ready in {seconds:.1f} s", file=sys.stderr)
                    if seconds > 1.0 else None)


def pytest_unconfigure(config):
    # (the seed tables the tests wrote: runs that left them behind would fill the temporary folder)
    if not hasattr(config, "workerinput"):
        shutil.rmtree(os.environ.pop("KINIK_CACHE_DIR", ""), ignore_errors=True)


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


@pytest.fixture(scope="module")
def odd_arm():
    """tests/odd_axes.urdf (a continuous joint, a prismatic one, tilted axes, a joint off the chain) with
    balls on its links and a tip off the last joint's axis: a position target leaves one joint to spare."""
    import kinik

    src = (Path(__file__).parent / "odd_axes.urdf").read_text()

    def ball(r, xyz):
        return f'<collision><origin xyz="{xyz}"/><geometry><sphere radius="{r}"/></geometry></collision>'
    src = src.replace('<link name="l2"/>', f'<link name="l2">{ball(0.04, "0 0 0.1")}</link>')
    src = src.replace('<link name="l3"/>', f'<link name="l3">{ball(0.035, "0 0.05 0.1")}</link>')
    src = src.replace('<link name="tool"/>', f'<link name="tool">{ball(0.02, "0 0 0")}</link>')
    src = src.replace("</robot>", '<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="tool"/>'
                                  '<child link="tip"/><origin xyz="0.12 0 0.05"/></joint></robot>')
    return kinik.load_urdf_string(src, ee="tip", name="odd_axes_balls")


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def interruptible():
    """Popen's keywords for a child that Ctrl-C (SIGINT) interrupts, however pytest was started: a shell
    starts a background job with SIGINT ignored, and an ignored signal stays ignored across exec (Python
    then installs no KeyboardInterrupt handler). The child's own session keeps its children in one
    process group, which the test kills if it fails (a pool's workers too)."""
    return {"preexec_fn": _sigint_default, "start_new_session": True}
