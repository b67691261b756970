"""numba's disk cache never stops kinik (kernel.jit): no writable cache folder means compiling in memory,
and a corrupt cache entry is discarded and compiled again. Each case runs in a fresh process with its own
NUMBA_CACHE_DIR, as a user's machine would."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# the target check (kinik.checks.checked_transform, a small kernel function called as kinik calls its kernels)
# on 20 rigid transforms (prints "ok" and the warnings): quick to compile in each fresh process
TARGETS = textwrap.dedent("""
    import warnings
    warnings.simplefilter("always")
    import numpy as np, pinocchio as pin
    with warnings.catch_warnings(record=True) as seen:
        import kinik
        from kinik.checks import checked_transform
        checked_transform(np.eye(4))
    for w in seen:
        print("warning:", w.message)
    for k in range(20):
        T = pin.SE3.Random().homogeneous
        assert np.allclose(checked_transform(T), T, atol=1e-12)
    print("ok")
""")


def _run(script: str, cache: Path, extra: str = "") -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, "-c", extra + script], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def written_cache(tmp_path_factory) -> Path:
    """A numba cache folder that TARGETS, run once, wrote (each test below spoils a copy of it)."""
    folder = tmp_path_factory.mktemp("written")
    first = _run(TARGETS, folder)
    assert first.returncode == 0 and "ok" in first.stdout, first.stderr
    return folder


def _spoiled_then_run(written: Path, tmp_path, suffix: str, spoil) -> str:
    """A copy of the `written` cache, every rigid_transform cache file ending in `suffix` replaced by
    spoil(its bytes), then TARGETS run twice on it: both right, the last without a warning (the cache was
    written afresh). Returns what the first of the two printed."""
    tmp_path = tmp_path / "cache"
    shutil.copytree(written, tmp_path)
    files = [p for p in tmp_path.rglob(f"*{suffix}") if "rigid_transform" in p.name]
    assert files, sorted(p.name for p in tmp_path.rglob("*"))
    for path in files:
        path.write_bytes(spoil(path.read_bytes()))
    second = _run(TARGETS, tmp_path)
    assert second.returncode == 0 and "ok" in second.stdout, second.stderr
    third = _run(TARGETS, tmp_path)
    assert third.returncode == 0 and "ok" in third.stdout and "warning" not in third.stdout, third.stdout
    return second.stdout


def test_a_corrupt_cache_entry_is_discarded_and_compiled_again(written_cache, tmp_path):
    said = _spoiled_then_run(written_cache, tmp_path, ".nbi", lambda raw: raw[:7])  # a truncated index: unpickling it fails
    assert "could not be read" in said and "compiling again" in said


def _flipped(raw: bytes) -> bytes:
    """Bytes flipped through the pickled library and its object code."""
    out = bytearray(raw)
    for k in range(len(out) // 3, len(out), max(1, len(out) // 50)):
        out[k] ^= 0x5A
    return bytes(out)


def test_a_data_file_with_flipped_bytes_is_refused_unloaded_and_compiled_again(written_cache, tmp_path):
    # a flipped byte in the machine code inside a .nbc would crash the process when run: kinik's data files
    # carry their sha256, checked before numba unpickles or loads anything
    said = _spoiled_then_run(written_cache, tmp_path, ".nbc", _flipped)
    assert "does not match its digest" in said and "compiling again" in said, said


def test_no_writable_cache_folder_compiles_in_memory_with_one_warning(tmp_path):
    # numba finds no place for its cache (as for a read-only install and a user without a home)
    no_locator = "import numba.core.caching as c; c.CacheImpl._locator_classes = []\n"
    script = textwrap.dedent("""
        import warnings
        warnings.simplefilter("always")
        with warnings.catch_warnings(record=True) as seen:
            import numpy as np, kinik
            from kinik.kernel.targets import rigid_transform
        print(len([w for w in seen if "no writable cache folder" in str(w.message)]))
        out = np.empty((4, 4))
        print(rigid_transform(np.eye(4), out), np.array_equal(out, np.eye(4)))
    """)
    run = _run(script, tmp_path, no_locator)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1", "0", "True"]
    assert not list(tmp_path.rglob("*.nbi"))  # nothing was written to disk


def test_every_kernel_cache_entry_is_stamped_with_the_kernel_s_sources(tmp_path):
    """numba stamps an entry with its own function's file; kinik adds a digest of every kernel source file,
    so that editing a function in one file (steps.py) makes the entries that call it (entries.py) stale."""
    import hashlib
    from pathlib import Path

    from kinik.kernel import jit
    from kinik.kernel.entries import solve as solve_entry

    folder = Path(jit.__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    assert jit._DIGEST == digest.hexdigest()
    stamp = solve_entry._cache._cache_file._source_stamp
    assert stamp[1] == jit._DIGEST and stamp[0] != jit._DIGEST
    # a kernel file changed: another digest, so every entry's stamp differs from the stored ones
    copy = tmp_path / "kernel"
    copy.mkdir()
    for path in folder.glob("*.py"):
        (copy / path.name).write_bytes(path.read_bytes() + (b"\n# edited\n" if path.name == "steps.py" else b""))
    edited = hashlib.sha256()
    for path in sorted(copy.glob("*.py")):
        edited.update(path.name.encode() + b"\0" + path.read_bytes())
    assert edited.hexdigest() != jit._DIGEST


def test_a_spoiled_cache_of_a_function_outside_the_kernel_is_discarded_too(tmp_path):
    """call_or_recompile on a numba function of another module (as the benchmarks' probes, compiled on the
    kernel's records: an index that pickled a record type kinik has since renamed cannot be read) discards
    that function's own cache as well as the kernel's, so the call compiles again instead of failing twice."""
    (tmp_path / "probe_module.py").write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                                             "def plus_one(x):\n    return x + 1\n")
    script = textwrap.dedent(f"""
        import sys, warnings
        sys.path.insert(0, {str(tmp_path)!r})
        warnings.simplefilter("always")
        from kinik.kernel.jit import call_or_recompile
        import probe_module
        with warnings.catch_warnings(record=True) as seen:
            print(call_or_recompile(probe_module.plus_one, 41))
        print(sum("could not be read" in str(w.message) for w in seen))
    """)
    cache = tmp_path / "cache"
    first = _run(script, cache)
    assert first.returncode == 0 and first.stdout.split() == ["42", "0"], first.stderr
    index = [p for p in cache.rglob("*.nbi") if "plus_one" in p.name]
    assert index, sorted(p.name for p in cache.rglob("*"))
    for path in index:
        path.write_bytes(path.read_bytes()[:7])  # (truncated: unpickling it fails)
    second = _run(script, cache)
    assert second.returncode == 0, second.stderr
    assert second.stdout.split() == ["42", "1"]
