"""Ctrl-C stops a long solve: kinik.solve and solve_many run their compiled work in slices, and Python
sees SIGINT between them (tested in a subprocess, as a user's terminal would send it)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# An unreachable position (m) and restarts without end: the solve would run for days.
SCRIPT = textwrap.dedent("""
    import sys, numpy as np, kinik
    robot = kinik.load("kinova_j2n6s300")
    far = np.array([5.0, 5.0, 5.0])
    if sys.argv[1] == "solve":
        kinik.solve(robot, far, restarts=1, max_iter=5)  # (the kernel compiled, or loaded, before "ready")
        print("ready", flush=True)
        kinik.solve(robot, far, restarts=10**9)
    else:
        kinik.solve_many(robot, np.tile(far, (4, 1)), restarts=1, max_iter=5, workers=2, chunk_size=2)
        print("ready", flush=True)
        kinik.solve_many(robot, np.tile(far, (200_000, 1)), restarts=100, workers=2, chunk_size=100_000)
    print("finished", flush=True)
""")


@pytest.mark.parametrize("call", ["solve", "solve_many"])
def test_sigint_stops_a_long_solve_with_keyboard_interrupt(call):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, call], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == "ready"  # (the kernel may compile first: no bound here)
        try:  # the long call is under way; a second one now would take hours
            proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass
        assert proc.poll() is None, proc.stderr.read()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)  # (far more than a slice; without the slices it would not end for hours)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out, err = proc.stdout.read(), proc.stderr.read()
    assert "finished" not in out
    assert proc.returncode != 0 and "KeyboardInterrupt" in err, err
