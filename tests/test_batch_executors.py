"""solve_many on other processes: a ProcessPoolExecutor and a real Dask LocalCluster give the local answers, bit for bit."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import kinik

ARRAYS = kinik.BatchResult._ARRAYS


@pytest.fixture(scope="module")
def case():
    robot = kinik.load("kinova_j2n6s300")
    Q = robot.random_configurations(120, np.random.default_rng(21))
    T = np.array([robot.fk(q).homogeneous for q in Q])
    T[::10, :3, 3] += 0.7  # some unreachable rows: their answers come from the random restarts' streams
    restarts = kinik.kernel.solve.SEED_RESTARTS + kinik.kernel.solve.PATIENT_SEEDS + 3
    opts = dict(rng=8, restarts=restarts)
    local = kinik.solve_many(robot, T, workers=2, **opts)
    assert 0 < local.success.sum() < len(T)
    return robot, T, opts, local


def _same(a, b):
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def test_process_pool_equals_local(case):
    robot, T, opts, local = case
    # spawned, as on a cluster: nothing inherited, the robot rebuilt from its pickle in each worker
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        remote = kinik.solve_many(robot, T, executor=pool, chunk_size=25, **opts)
        # a locked robot travels as its URDF and locks (q0 given: no seed table to build for it over there)
        q0 = robot.random_configuration(3)
        locked = kinik.solve_many(robot, T[:10], q0, executor=pool, locked={"joint_2": 3.0}, chunk_size=4)
    _same(local, remote)
    _same(kinik.solve_many(robot, T[:10], q0, locked={"joint_2": 3.0}, workers=1), locked)


def test_dask_local_cluster_equals_local(case):
    distributed = pytest.importorskip("distributed", reason="pip install 'kinik[dask]'")
    robot, T, opts, local = case
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = kinik.solve_many(robot, T, executor=client, chunk_size=30, **opts)
        _same(local, remote)
        # a worker lost mid-batch: Dask runs its chunks again on the other, and no row is lost
        big = np.concatenate([T] * 12)
        want = kinik.solve_many(robot, big, workers=2, **opts)
        pids = client.run(os.getpid)  # {worker address: its process id}
        killed = []

        def kill_one():
            while not any(client.processing().values()):  # the batch's first chunks are running
                time.sleep(0.005)
            busy = next(w for w, tasks in client.processing().items() if tasks)
            os.kill(pids[busy], signal.SIGKILL)  # (the nanny starts a new worker; its tasks go elsewhere)
            killed.append(busy)

        killer = threading.Thread(target=kill_one)
        killer.start()
        got = kinik.solve_many(robot, big, executor=client, chunk_size=10, **opts)
        killer.join()
        assert killed
        _same(want, got)
