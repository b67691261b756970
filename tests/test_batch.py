"""kinik.solve_many: every row as kinik.solve solves it, the same for any workers / chunks, checked inputs."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.kernel import rules
from kinik.kernel.starts import row_seed


def row_seed_py(seed: int, index: int) -> int:
    """Row `index`'s stream seed as a Python int: kinik.solve(..., rng=row_seed_py(seed, i)) solves row i
    of a batch exactly as solve_many(..., rng=seed) does."""
    return int(row_seed(np.uint64(seed), index))


def _row_seed_formula(seed: int, index: int) -> int:
    """splitmix64 of seed + (index + 1) * golden (mod 2^64), its top 63 bits, in plain Python ints."""
    mask = 2**64 - 1
    z = (seed + (index + 1) * 0x9E3779B97F4A7C15) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    return (z ^ (z >> 31)) >> 1

ARRAYS = kinik.BatchResult._ARRAYS


def _poses(robot, n, seed):
    Q = robot.random_configurations(n, np.random.default_rng(seed))
    return np.array([robot.fk(q).homogeneous for q in Q])


def _same(a, b):
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def _pose_error(robot, q, T):
    """||log6(T(q)^-1 T*)|| by Pinocchio (independent of the kernel)."""
    M = robot.fk(q)
    return float(np.linalg.norm(pin.log6(M.actInv(pin.SE3(T))).vector))


def test_row_seed_python_and_compiled_agree():
    for seed in (0, 1, 2**40 + 3, 2**64 - 1):
        for i in (0, 1, 999_999):
            assert row_seed_py(seed, i) == _row_seed_formula(seed, i) < 2**63
    assert len({row_seed_py(0, i) for i in range(1000)}) == 1000


@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda", "kinova"])  # kinova: continuous joints (nq 9)
def test_rows_equal_kinik_solve(name):
    robot = kinik.load(name)
    T = _poses(robot, 24, 3)
    res = kinik.solve_many(robot, T, rng=5, workers=2, chunk_size=5)
    assert len(res) == 24 and res.q.shape == (24, robot.nq)
    assert res.success.all()
    for i in (0, 7, 23):
        one = kinik.solve(robot, T[i], rng=row_seed_py(5, i))
        np.testing.assert_array_equal(res.q[i], one.q)
        assert (res.iterations[i], res.starts[i], res.error[i]) == (one.iterations, one.starts, one.error)
    for i in range(24):  # an independent check of every answer: Pinocchio's FK, and the limits
        assert _pose_error(robot, res.q[i], T[i]) < 1e-6
        assert robot.within_limits(res.q[i])
        assert res.error[i] == pytest.approx(_pose_error(robot, res.q[i], T[i]), abs=1e-12)


def test_positions_q0_and_residuals_equal_kinik_solve(kinova):
    T = _poses(kinova, 12, 4)
    P = T[:, :3, 3].copy()
    q0 = kinova.random_configurations(12, np.random.default_rng(9))
    cases = [
        (P, {}, lambda i: {}),  # positions: the position residual
        (P, {"q0": q0}, lambda i: {"q0": q0[i]}),  # one start per target
        (T, {"q0": q0[0]}, lambda i: {"q0": q0[0]}),  # one start for all
        (T, {"residual": "matrix", "method": "gauss-newton"}, lambda i: {"residual": "matrix", "method": "gauss-newton"}),
        (T, {"residual": "position"}, lambda i: {"residual": "position"}),
    ]
    for targets, kw, one_kw in cases:
        res = kinik.solve_many(kinova, targets, rng=11, workers=1, **kw)
        for i in (0, 5, 11):
            one = kinik.solve(kinova, targets[i], rng=row_seed_py(11, i), **one_kw(i))
            np.testing.assert_array_equal(res.q[i], one.q)
            assert res.success[i] == one.success and res.orientation_error[i] == one.orientation_error
        ok = res.success
        assert ok.mean() > 0.9
        d = np.array([np.linalg.norm(kinova.fk(q).translation - p) for q, p in zip(res.q, targets[:, :3, 3]
                                                                                     if targets.ndim == 3 else targets)])
        np.testing.assert_allclose(res.position_error, d, atol=1e-12)
        assert (d[ok] < 1e-6).all()


def test_locked_joints_equal_kinik_solve(kinova):
    locked = {"joint_3": 1.2}
    arm = kinova.lock(locked)
    Q = arm.random_configurations(6, np.random.default_rng(2))
    T = np.array([arm.fk(q).homogeneous for q in Q])
    res = kinik.solve_many(kinova, T, locked=locked, workers=1)
    assert res.q.shape == (6, kinova.nq) and res.success.all()
    j = kinova.model.joints[kinova.model.getJointId("joint_3")].idx_q
    assert (res.q[:, j] == 1.2).all()
    for i in (0, 5):
        one = kinik.solve(kinova, T[i], locked=locked, rng=row_seed_py(0, i))
        # (kinik.solve with locked= checks, hence orthonormalises, the target twice: rounding apart)
        np.testing.assert_allclose(res.q[i], one.q, rtol=0, atol=1e-12)
        assert (res.iterations[i], res.starts[i]) == (one.iterations, one.starts)
        assert _pose_error(kinova, res.q[i], T[i]) < 1e-6


def test_identical_for_any_workers_and_chunks(kinova):
    T = _poses(kinova, 300, 6)
    T[::7, :3, 3] += 0.6  # some out of reach: rows that spend every restart, the last ones on the random streams
    restarts = rules.SEED_RESTARTS + rules.PATIENT_SEEDS + 5  # (5 random starts)
    runs = [kinik.solve_many(kinova, T, rng=3, workers=w, chunk_size=c, restarts=restarts)
            for w, c in [(1, None), (2, None), (2, 1), (2, 37), (1, 300)]]
    assert 0 < runs[0].success.sum() < 300 and runs[0].starts.max() == restarts + 1
    for r in runs[1:]:
        _same(runs[0], r)
    other = kinik.solve_many(kinova, T, rng=4, workers=2, restarts=restarts)  # another seed: other random restarts
    assert not np.array_equal(other.q[~runs[0].success], runs[0].q[~runs[0].success])
    g = kinik.solve_many(kinova, T[:20], rng=np.random.default_rng(1), workers=1)
    assert g.success.mean() > 0.8


def test_se3_sequence_and_failed_rows(kinova):
    T = _poses(kinova, 8, 7)
    far = T.copy()
    far[3, :3, 3] = [3.0, 0.0, 0.0]  # unreachable: best effort, no error
    a = kinik.solve_many(kinova, far, workers=1, restarts=3)
    b = kinik.solve_many(kinova, [pin.SE3(M) for M in far], workers=1, restarts=3)
    _same(a, b)
    assert not a.success[3] and a.success[np.arange(8) != 3].all()
    assert kinova.within_limits(a.q[3]) and a.starts[3] == 4 and a.position_error[3] > 1.0
    r = a[3]
    assert isinstance(r, kinik.IKResult) and not r.success and "best of 4 starts" in r.message
    assert a[-1].success and np.array_equal(a[-1].q, a.q[7])
    with pytest.raises(IndexError):
        a[8]


def test_bad_rows_are_named_before_any_work(kinova):
    T = _poses(kinova, 10, 8)
    bad = T.copy()
    bad[6, 1, 2] = np.nan
    with pytest.raises(kinik.InvalidInputError, match=r"targets\[6\] has NaN"):
        kinik.solve_many(kinova, bad)
    bad = T.copy()
    bad[4, :3, :3] *= 1.01  # not a rotation
    with pytest.raises(kinik.InvalidInputError, match=r"targets\[4\] is not a homogeneous transform"):
        kinik.solve_many(kinova, bad)
    bad = T.copy()
    bad[2, 3, 0] = 1.0
    with pytest.raises(kinik.InvalidInputError, match=r"targets\[2\].*last row"):
        kinik.solve_many(kinova, bad)
    P = T[:, :3, 3].copy()
    P[9, 0] = np.inf
    with pytest.raises(kinik.InvalidInputError, match=r"targets\[9\] has NaN or inf"):
        kinik.solve_many(kinova, P)
    rows = [list(p) for p in T[:5, :3, 3]]
    rows[3] = [0.1, 0.2]
    with pytest.raises(kinik.InvalidInputError, match=r"targets\[3\] has shape \(2,\)"):
        kinik.solve_many(kinova, rows)
    se3s = [pin.SE3(M) for M in T[:3]] + [T[3]]
    with pytest.raises(kinik.InvalidInputError, match=r"targets\[3\]"):
        kinik.solve_many(kinova, se3s)
    for wrong in (T[0], T[:, :3, :], np.zeros((4, 5))):
        with pytest.raises(kinik.InvalidInputError, match="targets"):
            kinik.solve_many(kinova, wrong)
    with pytest.raises(kinik.InvalidInputError, match="one pinocchio.SE3"):
        kinik.solve_many(kinova, pin.SE3(T[0]))
    q0 = np.zeros((10, kinova.nq))
    q0[5, 2] = np.nan
    with pytest.raises(kinik.InvalidInputError, match=r"q0\[5\]"):
        kinik.solve_many(kinova, T, q0=q0)
    with pytest.raises(kinik.InvalidInputError, match="q0 must have shape"):
        kinik.solve_many(kinova, T, q0=np.zeros((3, kinova.nq)))
    with pytest.raises(kinik.InvalidInputError, match="needs pose targets"):
        kinik.solve_many(kinova, P[:3], residual="pose")
    for kw in ({"method": "nope"}, {"tol": -1}, {"workers": 0}, {"chunk_size": 0}, {"timeout": 0},
               {"rng": "x"}, {"progress": "yes"}, {"executor": object()}, {"residual": "nope"}):
        with pytest.raises(kinik.KinikError):
            kinik.solve_many(kinova, T, **kw)
    assert len(kinik.solve_many(kinova, np.zeros((0, 4, 4)))) == 0


def test_timeout_ends_unreachable_rows(kinova):
    T = _poses(kinova, 40, 9)
    T[::4, :3, 3] = [3.0, 0.0, 0.0]  # 10 unreachable rows
    res = kinik.solve_many(kinova, T, timeout=5e-3, restarts=100_000, workers=1)
    far = np.zeros(40, bool)
    far[::4] = True
    assert res.success[~far].all() and not res.success[far].any()
    assert (res.status[far] == rules.MESSAGES.index("timeout")).all()
    assert (res.starts[far] < 100_001).all()  # cut short by the clock, not by the restart count
    assert res[0].message == f"timeout (the best of {res.starts[0]} starts)"  # (as kinik.solve words it)
    # reachable rows that converge within the time are the rows of an untimed run
    free = kinik.solve_many(kinova, T, restarts=1000, workers=1)
    np.testing.assert_array_equal(free.q[~far], res.q[~far])


def test_the_first_batch_on_a_robot_counts_its_setup_apart():
    """A robot's first solve_many builds its seed table (and this process's batch entry may load): that goes to
    setup_time, not time, as for kinik.solve; the next call has none, and its rows' times add up to time."""
    robot = kinik.load("kinova_j2n6s300")  # (a robot of its own: nothing built on it yet)
    T = _poses(robot, 4, 3)
    first = kinik.solve_many(robot, T, workers=1)
    assert first.success.all() and first.setup_time > 0.0 and first.time > 0.0
    again = kinik.solve_many(robot, T, workers=1)
    assert again.setup_time == 0.0 and again.time > 0.0
    assert sum(again[i].time for i in range(len(again))) == pytest.approx(again.time)
    np.testing.assert_array_equal(first.q, again.q)


def test_each_row_s_message_is_solve_s_for_its_target(kinova):
    """A row's IKResult words its end as kinik.solve does: a stall with its window, the starts tried."""
    points = np.array([[0.41088506, -0.69063986, -1.37707943],  # (out of reach: stalled, no progress)
                       [2.0, 0.0, 0.5], [-0.2, 0.6, 0.4]])     # (out of reach: rose; within reach)
    for restarts in (0, 3):
        batch = kinik.solve_many(kinova, points, restarts=restarts)
        for i, p in enumerate(points):
            alone = kinik.solve(kinova, p, restarts=restarts)
            np.testing.assert_array_equal(batch.q[i], alone.q)
            assert batch[i].message == alone.message, (i, restarts)
    assert "no progress in " in kinik.solve(kinova, points[0], restarts=0).message  # (the case this checks)
    poses = _poses(kinova, 3, 4)
    weighted = kinik.solve_many(kinova, poses, weights=[1, 1, 1, 1, 1, 0])  # (success on the weighted error)
    for i, T in enumerate(poses):
        assert weighted[i].message == kinik.solve(kinova, T, weights=[1, 1, 1, 1, 1, 0]).message
    assert weighted.shaped and weighted[0].message.endswith("(the weighted, tolerated error)")


def test_batch_result_save_load_repr(kinova, tmp_path):
    res = kinik.solve_many(kinova, _poses(kinova, 5, 10), workers=1)
    path = res.save(tmp_path / "out")
    assert path.name == "out.npz"
    back = kinik.BatchResult.load(path)
    _same(res, back)
    assert (back.time, back.method, back.residual, back.robot, back.tol, back.seed, back.setup_time) == (
        res.time, res.method, res.residual, res.robot, res.tol, res.seed, res.setup_time)
    text = repr(res)
    assert "\n" not in text and "N=5" in text and "success=100.0 %" in text
    with pytest.raises(kinik.InvalidInputError):
        kinik.BatchResult.load(tmp_path / "missing.npz")
    with np.load(path) as f:  # a file of kinik before `patience` (and `setup_time`) were kept: still read
        np.savez(tmp_path / "older.npz", **{k: f[k] for k in f.files if k not in ("patience", "setup_time", "shaped")})
    older = kinik.BatchResult.load(tmp_path / "older.npz")
    np.testing.assert_array_equal(older.q, res.q)
    assert (older.patience == 0).all() and older.setup_time == 0.0 and not older.shaped
    assert older[0].message == res[0].message


def test_progress_bar_on_stderr(kinova, capsys):
    kinik.solve_many(kinova, _poses(kinova, 30, 11), workers=2, chunk_size=10, progress=True)
    err = capsys.readouterr().err
    assert "kinik.solve_many" in err and "30/30" in err
    kinik.solve_many(kinova, _poses(kinova, 30, 11), workers=1, progress=None)  # stderr is not a terminal here
    assert capsys.readouterr().err == ""


def test_no_per_target_python_objects(kinova):
    """Memory grows by the arrays alone: ~ (3 input + 6 q + 3 errors) floats + 4 ints + 2 bytes a target."""
    P = np.array([kinova.fk(q).translation for q in kinova.random_configurations(200, np.random.default_rng(12))])
    kinik.solve_many(kinova, P[:10], workers=2)  # (compile, seed table: before measuring)
    per_target = 8 * (3 + kinova.nq + 3) + 4 * 3 + 2

    def peak(n):
        targets = np.tile(P, (n // len(P), 1))
        tracemalloc.start()
        tracemalloc.reset_peak()
        res = kinik.solve_many(kinova, targets, workers=2)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert res.success.all()
        return top

    small, large = peak(2_000), peak(20_000)
    growth = (large - small) / 18_000
    assert growth < 1.3 * per_target, (growth, per_target)  # a Python object per target would cost >= 100 bytes
