"""`kinik solve ROBOT --targets FILE --out FILE.npz`: .npy and .csv in, a bar, a summary, exit 2 on bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.cli import load_targets
from kinik.cli import main


@pytest.fixture(scope="module")
def poses():
    robot = kinik.load("kinova_j2n6s300")
    Q = robot.random_configurations(15, np.random.default_rng(31))
    return robot, [robot.fk(q) for q in Q]


def _csv(path, rows, header="x,y,z,qx,qy,qz,qw"):
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    return path


def test_npy_positions_to_npz(poses, tmp_path, capsys):
    robot, Ts = poses
    P = np.array([T.translation for T in Ts])
    np.save(tmp_path / "p.npy", P)
    code = main(["solve", "kinova_j2n6s300", "--targets", str(tmp_path / "p.npy"), "--out", str(tmp_path / "r.npz"),
                 "--workers", "2"])
    out, err = capsys.readouterr()
    assert code == 0
    assert "15 targets, 100.0 % solved" in out and "targets/s" in out and out.count("\n") == 1
    assert "15/15" in err  # the bar
    res = kinik.BatchResult.load(tmp_path / "r.npz")
    direct = kinik.solve_many(robot, P, workers=1)
    for k in kinik.BatchResult._ARRAYS:
        np.testing.assert_array_equal(getattr(res, k), getattr(direct, k))


def test_csv_quaternion_poses(poses, tmp_path, capsys):
    robot, Ts = poses
    rows = []
    for T in Ts:
        q = pin.Quaternion(T.rotation)  # pinocchio's own conversion, the independent check of ours
        rows.append([*T.translation, q.x, q.y, q.z, q.w])
    path = _csv(tmp_path / "t.csv", rows)
    got = load_targets(path)
    np.testing.assert_allclose(got, np.array([T.homogeneous for T in Ts]), atol=1e-12)
    assert main(["solve", "kinova_j2n6s300", "--targets", str(path), "--out", str(tmp_path / "r.npz")]) == 0
    res = kinik.BatchResult.load(tmp_path / "r.npz")
    assert res.success.all() and res.residual == "pose"
    for q, T in zip(res.q, Ts):
        assert np.linalg.norm(pin.log6(robot.fk(q).actInv(T)).vector) < 1e-6


def test_bad_input_exits_2_with_one_line(poses, tmp_path, capsys):
    robot, Ts = poses
    rows = [[*T.translation, 0.0, 0.0, 0.0, 1.0] for T in Ts[:4]]
    rows[2][0] = float("nan")
    cases = {
        "missing": (str(tmp_path / "none.npy"), "does not exist"),
        "nan": (str(_csv(tmp_path / "nan.csv", rows)), "row 2 has NaN"),
        "quaternion": (str(_csv(tmp_path / "q.csv", [[0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 2.0]])), "row 0's quaternion"),
        "columns": (str(_csv(tmp_path / "c.csv", [[0.1, 0.2]], header="x,y")), "expected N rows"),
        "text": (str(_csv(tmp_path / "x.csv", [], header="a,b\nc,d")), "cannot read"),
    }
    bad = np.array([T.homogeneous for T in Ts])
    bad[5, 0, 0] = 2.0
    np.save(tmp_path / "bad.npy", bad)
    cases["rigid"] = (str(tmp_path / "bad.npy"), "targets[5] is not a homogeneous transform")
    for name, (path, words) in cases.items():
        code = main(["solve", "kinova_j2n6s300", "--targets", path, "--out", str(tmp_path / "o.npz")])
        err = capsys.readouterr().err
        assert code == 2, name
        assert words in err and err.count("\n") == 1, (name, err)
    assert main(["solve", "no_such_robot", "--targets", str(tmp_path / "bad.npy"), "--out", "x.npz"]) == 2
    assert not (tmp_path / "o.npz").exists()


def test_lost_chunks_write_the_finished_rows_and_exit_2(poses, tmp_path, capsys, monkeypatch):
    """A BatchError (workers that died twice) is one line, and the finished rows are kept in --out."""
    import kinik.batch

    robot, Ts = poses
    P = np.array([T.translation for T in Ts])
    np.save(tmp_path / "p.npy", P)
    real = kinik.batch.solve_many

    def losing(arm, rows, **options):  # rows 5-14 lost, as _lost_error marks them
        res = real(arm, rows, **options)
        raise kinik.batch._lost_error(res, [(5, 15)], "BrokenProcessPool: a worker died")

    monkeypatch.setattr(kinik.batch, "solve_many", losing)
    out = tmp_path / "r.npz"
    assert main(["solve", "kinova_j2n6s300", "--targets", str(tmp_path / "p.npy"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()[-1]  # (after the bar)
    assert err.startswith("kinik: error: solve_many lost 10 of 15 rows (rows 5-14)")
    assert err.endswith(f"the 5 finished rows are in {out} (the others: success False)")
    res = kinik.BatchResult.load(out)
    assert res.success[:5].all() and not res.success[5:].any() and np.isnan(res.q[5:]).all()
    for q, p in zip(res.q[:5], P):  # against Pinocchio's FK
        assert np.linalg.norm(robot.fk(q).translation - p) < 1e-6
