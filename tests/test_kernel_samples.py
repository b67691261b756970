"""The seed table's compiled pieces: kinik.kernel.samples.frame_samples (FK samples and their log
manipulability) against Pinocchio, and the kernel's column scoring of a query against numpy's argmax."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.kernel.chain import build_chain
from kinik.kernel.samples import frame_samples
from kinik.kernel.starts import _scores, best_column, query


@pytest.mark.parametrize("name, ee", [("kinova_j2n6s300", None), ("panda", None), ("kinova", None),
                                      ("panda", "panda_link4")])  # (a 4-DOF frame: J J^T singular)
def test_frame_samples_match_pinocchio(name, ee):
    robot = kinik.load(name, ee=ee) if ee else kinik.load(name)
    fid = robot.frame_id()
    c = build_chain(robot.model, fid)
    Q = robot.random_configurations(50, np.random.default_rng(3))
    H, log_m = np.full((50, 16), np.nan), np.full(50, np.nan)
    frame_samples(c.arm(), Q, H, log_m)
    data = robot.model.createData()
    for s, q in enumerate(Q):
        pin.computeJointJacobians(robot.model, data, q)
        np.testing.assert_allclose(H[s], pin.updateFramePlacement(robot.model, data, fid).homogeneous.ravel(),
                                   rtol=0, atol=1e-12)
        J = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL).reshape(6, robot.nv)
        sign, logdet = np.linalg.slogdet(J @ J.T)
        if sign > 0 and logdet > -60:  # (well conditioned: the compiled Cholesky and numpy's LU agree)
            assert log_m[s] == pytest.approx(0.5 * logdet, abs=1e-9)
        else:
            assert log_m[s] == -np.inf or log_m[s] < -25


def test_seed_table_rows_are_the_poses_of_its_samples():
    """kinik.seeds.SeedTable (built with frame_samples for a robot the kernel takes): each row's pose and log
    manipulability are those of its q by Pinocchio, to the table's float32 rounding."""
    from kinik.seeds import SeedTable

    robot = kinik.load("kinova_j2n6s300")
    table = SeedTable(robot, n=500, clusters=8)
    data, fid = robot.model.createData(), robot.frame_id()
    for q, p, R, log_m in zip(table.q, table.positions, table.rotations, table.log_manipulability):
        pin.computeJointJacobians(robot.model, data, q)
        M = pin.updateFramePlacement(robot.model, data, fid)
        np.testing.assert_allclose(p, M.translation, atol=1e-6)
        np.testing.assert_allclose(R, M.rotation, atol=1e-6)
        J = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL)
        assert log_m == pytest.approx(0.5 * np.linalg.slogdet(J @ J.T)[1], abs=1e-9)


def _sequential(rows: np.ndarray, v: np.ndarray) -> np.ndarray:
    """rows . v in float32, summed in the order j = 0..15 (each sum rounded, as the kernel's)."""
    s = rows[:, 0] * v[0]
    for j in range(1, 16):
        s = s + rows[:, j] * v[j]
    return s


def test_column_scores_are_the_full_sums_bit_for_bit_and_best_column_the_first_best():
    """_scores reads the rows a query can hold (a pose's 0..12 and 15, a position's 3, 7, 11 and 15) and gives
    the full 16-entry sum, summed in order, bit for bit: the entries it skips are zeros of the table's rows
    (13 and 14) or of the query's; best_column is its first argmax."""
    rng = np.random.default_rng(0)
    rows = rng.standard_normal((700, 16)).astype(np.float32)  # 700 samples, stored block by block
    rows[:, 13:15] = 0.0  # (as in every seed table: no pose entry there)
    rows[250] = rows[120]  # a tie for the best, later in the block
    blocks = [(0, 100), (100, 400), (400, 401), (401, 700)]
    tab = np.concatenate([rows[a:b].T.ravel() for a, b in blocks])
    pose = rng.standard_normal(16).astype(np.float32)
    pose[12:] = (1.0, 0.0, 0.0, 1.0)  # (a pose query's last row: kernel.starts.query)
    position = np.zeros(16, dtype=np.float32)
    position[[3, 7, 11, 15]] = (*rng.standard_normal(3), 1.0)
    rows[120, 12] = 50.0  # (the tie scores best for the pose query)
    rows[250, 12] = 50.0
    tab = np.concatenate([rows[a:b].T.ravel() for a, b in blocks])
    buffer = np.full(300, np.nan, dtype=np.float32)
    for v, is_position in ((pose, False), (position, True)):
        scores = np.full(300, np.nan, dtype=np.float32)
        _scores(tab, 100, 400, v, scores, is_position)
        np.testing.assert_array_equal(scores, _sequential(rows[100:400], v))
        want = int(np.argmax(_sequential(rows[100:400], v)))
        assert best_column(tab, 100, 400, v, is_position, buffer) == want
        assert best_column(tab, 400, 401, v, is_position, buffer) == 0  # a one-sample block
    assert best_column(tab, 100, 400, pose, False, buffer) == 20  # the first of the tie (rows 120 and 250)


def test_the_query_vector():
    T = np.arange(16, dtype=float).reshape(4, 4)
    v = np.full(16, np.nan, dtype=np.float32)
    query(1, T, v)  # a pose: the 4x4 flattened, v[12] = 1
    want = T.ravel().astype(np.float32)
    want[12] = 1.0
    np.testing.assert_array_equal(v, want)
    query(0, T, v)  # a position: its translation entries and v[15] = 1
    want = np.zeros(16, dtype=np.float32)
    want[[3, 7, 11]] = T[:3, 3]
    want[15] = 1.0
    np.testing.assert_array_equal(v, want)
