"""solve_many on other processes: a ProcessPoolExecutor and a real Dask LocalCluster give the local answers, bit for bit;
a worker that dies costs its chunks one retry, and chunks lost twice are a kinik.BatchError with the finished rows."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import dying_workers
import numpy as np
import pinocchio as pin
import pytest

import kinik

ARRAYS = kinik.BatchResult._ARRAYS


@pytest.fixture(scope="module")
def case():
    robot = kinik.load("kinova_j2n6s300")
    Q = robot.random_configurations(120, np.random.default_rng(21))
    T = np.array([robot.fk(q).homogeneous for q in Q])
    T[::10, :3, 3] += 0.7  # some unreachable rows: their answers come from the random restarts' streams
    restarts = kinik.kernel.rules.SEED_RESTARTS + kinik.kernel.rules.PATIENT_SEEDS + 3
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
        killed, over = [], threading.Event()

        def kill_one():
            while not over.is_set():  # until a chunk is seen running (one look at a time: tasks end meanwhile)
                busy = [w for w, tasks in client.processing().items() if tasks]
                if busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)  # (the nanny starts a new worker; its tasks go elsewhere)
                    killed.append(busy[0])
                    return
                time.sleep(0.005)

        for _ in range(3):  # (a batch over before the killer saw a chunk running kills nothing: once more)
            over.clear()
            killer = threading.Thread(target=kill_one)
            killer.start()
            got = kinik.solve_many(robot, big, executor=client, chunk_size=10, **opts)
            over.set()
            killer.join()
            _same(want, got)
            if killed:
                break
        assert killed


# ----------------------------------------------------------------------------- workers that die
def _rows_match_fk(robot, T, res, rows):
    """Each solved row's q reaches its target by Pinocchio's FK (|log6(FK(q)^-1 T)| < the tolerance)."""
    for i in rows:
        if res.success[i]:
            assert np.linalg.norm(pin.log6(robot.fk(res.q[i]).actInv(pin.SE3(T[i]))).vector) < res.tol, i


def test_a_worker_that_dies_is_retried_once_on_a_fresh_pool(case, tmp_path):
    """The worker dies (os._exit) on rows 20-29; the pool is then broken for good, so the lost chunks run
    again on a fresh ProcessPoolExecutor made like it (same initializer: this time the chunk is solved)."""
    robot, T, opts, local = case
    marker = tmp_path / "died"
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), initializer=dying_workers.poison,
                             initargs=(20, str(marker))) as pool:
        got = kinik.solve_many(robot, T[:40], executor=pool, chunk_size=10, **opts)
        assert marker.exists()  # a worker did die on rows 20-29
        with pytest.raises(BrokenProcessPool):
            pool.submit(os.getpid)
    _same(kinik.solve_many(robot, T[:40], workers=1, **opts), got)
    _rows_match_fk(robot, T, got, range(40))


def test_a_chunk_lost_twice_is_a_batch_error_carrying_the_finished_rows(case):
    """The worker dies on rows 20-29 every time: one worker, so rows 0-19 finished first; 30-39 are lost with
    it (the pool ends every worker), on the first try and on the retry."""
    robot, T, opts, local = case
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), initializer=dying_workers.poison,
                             initargs=(20,)) as pool:
        with pytest.raises(kinik.BatchError) as caught:
            kinik.solve_many(robot, T[:40], executor=pool, chunk_size=10, **opts)
    err = caught.value
    assert isinstance(err, kinik.KinikError) and isinstance(err, RuntimeError)
    assert err.lost == [(20, 30), (30, 40)]
    assert err.done.tolist() == [True] * 20 + [False] * 20
    message = str(err)
    assert "lost 20 of 40 rows (rows 20-29, 30-39)" in message and "BrokenProcessPool" in message
    assert "again when retried once on a fresh ProcessPoolExecutor" in message
    part, want = err.partial, kinik.solve_many(robot, T[:20], workers=1, **opts)
    assert isinstance(part, kinik.BatchResult) and len(part) == 40
    for k in ARRAYS:  # the finished rows: the answers a local solve gives
        np.testing.assert_array_equal(getattr(part, k)[:20], getattr(want, k), err_msg=k)
    _rows_match_fk(robot, T, part, range(20))
    assert part.success[:20].sum() > 10
    assert not part.success[20:].any() and np.isnan(part.q[20:]).all() and np.isnan(part.error[20:]).all()
    assert (part.status[20:] == kinik.batch.LOST).all() and (part.starts[20:] == 0).all()
    assert part[25].message == "not solved: its chunk was lost (the worker running it died)"


def test_a_chunk_lost_on_an_executor_that_lives_on_is_run_again_there(case):
    """Dask's way (KilledWorker, the cluster still up): the chunk is resubmitted to the same executor."""
    robot, T, opts, local = case
    with dying_workers.LosesOneChunk(20) as pool:
        got = kinik.solve_many(robot, T[:40], executor=pool, chunk_size=10, **opts)
        assert pool.lost == 1
    _same(kinik.solve_many(robot, T[:40], workers=1, **opts), got)


def test_a_broken_executor_kinik_cannot_remake_is_a_batch_error_at_once(case):
    robot, T, opts, local = case
    with ThreadPoolExecutor(1, initializer=dying_workers.fail_to_start) as pool:
        with pytest.raises(kinik.BatchError, match=r"lost 30 of 30 rows \(rows 0-9, 10-19, 20-29\).*BrokenThreadPool"
                                                   r".*no executor to retry on") as caught:
            kinik.solve_many(robot, T[:30], executor=pool, chunk_size=10, **opts)
    assert caught.value.lost == [(0, 10), (10, 20), (20, 30)] and not caught.value.done.any()
    assert (caught.value.partial.status == kinik.batch.LOST).all()
