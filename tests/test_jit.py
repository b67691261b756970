"""numba's disk cache never stops kinik (kernel.jit): no writable cache folder means compiling in memory,
and a corrupt cache entry is discarded and compiled again. Each case runs in a fresh process with its own
NUMBA_CACHE_DIR, as a user's machine would."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the seed-table sampler on 50 configurations, checked against Pinocchio's FK (prints "ok" and the warnings)
SAMPLES = textwrap.dedent("""
    import warnings
    warnings.simplefilter("always")
    import numpy as np, pinocchio as pin, kinik
    from kinik.compiled import kernel_arm
    robot = kinik.load("kinova_j2n6s300")
    Q = robot.random_configurations(50, 3)
    with warnings.catch_warnings(record=True) as seen:
        H, _ = kernel_arm(robot, robot.frame_id()).samples(Q)
    for w in seen:
        print("warning:", w.message)
    for q, h in zip(Q, H):
        assert np.allclose(h.reshape(4, 4), robot.fk(q).homogeneous, atol=1e-12)
    print("ok")
""")


def _run(script: str, cache: Path, extra: str = "") -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, "-c", extra + script], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=600)


def test_a_corrupt_cache_entry_is_discarded_and_compiled_again(tmp_path):
    first = _run(SAMPLES, tmp_path)
    assert first.returncode == 0 and "ok" in first.stdout, first.stderr
    index = [p for p in tmp_path.rglob("*.nbi") if "frame_samples" in p.name]
    assert index, sorted(p.name for p in tmp_path.rglob("*"))
    for path in index:
        path.write_bytes(path.read_bytes()[:7])  # truncated: unpickling it fails
    second = _run(SAMPLES, tmp_path)
    assert second.returncode == 0 and "ok" in second.stdout, second.stderr
    assert "could not be read" in second.stdout and "compiling again" in second.stdout
    third = _run(SAMPLES, tmp_path)  # the cache written afresh: read without a word
    assert third.returncode == 0 and "ok" in third.stdout and "warning" not in third.stdout, third.stdout


def test_a_data_file_with_flipped_bytes_is_refused_unloaded_and_compiled_again(tmp_path):
    # a flipped byte in the machine code inside a .nbc would crash the process when run: kinik's data files
    # carry their sha256, checked before numba unpickles or loads anything
    first = _run(SAMPLES, tmp_path)
    assert first.returncode == 0 and "ok" in first.stdout, first.stderr
    data = [p for p in tmp_path.rglob("*.nbc") if "frame_samples" in p.name]
    assert data, sorted(p.name for p in tmp_path.rglob("*"))
    for path in data:
        raw = bytearray(path.read_bytes())
        for k in range(len(raw) // 3, len(raw), max(1, len(raw) // 50)):
            raw[k] ^= 0x5A  # bytes flipped through the pickled library and its object code
        path.write_bytes(bytes(raw))
    second = _run(SAMPLES, tmp_path)
    assert second.returncode == 0 and "ok" in second.stdout, second.stderr
    assert "does not match its digest" in second.stdout and "compiling again" in second.stdout, second.stdout
    third = _run(SAMPLES, tmp_path)  # written afresh, with its digest: read without a word
    assert third.returncode == 0 and "ok" in third.stdout and "warning" not in third.stdout, third.stdout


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
