"""Ctrl-C stops a long solve: kinik.solve and solve_many run their compiled work in slices, and Python
sees SIGINT between them (tested in a subprocess, as a user's terminal would send it). On an executor's
worker processes, which the signal does not reach, the chunks running see a stop flag between slices."""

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
    elif sys.argv[1] == "solve_many":
        kinik.solve_many(robot, np.tile(far, (4, 1)), restarts=1, max_iter=5, workers=2, chunk_size=2)
        print("ready", flush=True)
        kinik.solve_many(robot, np.tile(far, (200_000, 1)), restarts=100, workers=2, chunk_size=100_000)
    elif sys.argv[1] == "reachability":
        kinik.reachability(robot, resolution=0.3)
        print("ready", flush=True)
        kinik.reachability(robot, resolution=0.02, orientations=16)  # (about a million solves)
    elif sys.argv[1] == "solve_many on Dask":  # a cluster whose workers go on: the running tasks are told to stop
        from distributed import Client, LocalCluster
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            kinik.solve_many(robot, np.tile(far, (4, 1)), restarts=1, max_iter=5, executor=client, chunk_size=2)
            print("ready", flush=True)
            try:
                kinik.solve_many(robot, np.tile(far, (200_000, 1)), restarts=100, executor=client,
                                 chunk_size=100_000)
            finally:  # each worker's one thread is free again: the chunk it ran stopped (else hours)
                free = []
                for address in client.scheduler_info()["workers"]:
                    try:
                        free.append(client.submit(int, 1, workers=[address], pure=False).result(timeout=15))
                    except Exception:
                        free.append(0)
                print("free workers:", sum(free), file=sys.stderr, flush=True)
    else:  # solve_many on an executor's worker processes: SIGINT reaches this process alone
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(2) as pool:  # (its exit waits for the chunks still running)
            kinik.solve_many(robot, np.tile(far, (4, 1)), restarts=1, max_iter=5, executor=pool, chunk_size=2)
            print("ready", flush=True)
            kinik.solve_many(robot, np.tile(far, (200_000, 1)), restarts=100, executor=pool, chunk_size=100_000)
    print("finished", flush=True)
""")


@pytest.mark.parametrize("call", ["solve", "solve_many", "reachability", "solve_many on processes",
                                  "solve_many on Dask"])
def test_sigint_stops_a_long_solve_with_keyboard_interrupt(call, tmp_path, interruptible):
    if call.endswith("Dask"):
        pytest.importorskip("distributed")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, call], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=ROOT, **interruptible)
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
            os.killpg(proc.pid, signal.SIGKILL)  # (its group: a pool's workers too)
            proc.wait()
    out, err = proc.stdout.read(), proc.stderr.read()
    assert "finished" not in out
    assert proc.returncode != 0 and "KeyboardInterrupt" in err, err
    # the workers were told to stop (the pool's exit waited for them) and the stop flag's folder is gone
    assert not list(tmp_path.glob("kinik-stop-*"))
    if call.endswith("Dask"):
        assert "free workers: 2" in err, err
