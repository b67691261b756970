"""kinik.checks and every place kinik reads a number or an array of numbers: a bool (True, False, numpy's,
a bool array, a list holding one) is refused with an InvalidInputError saying a bool was given and what
is expected; numpy would read it as 1 or 0 and kinik would answer another question than the one asked."""

import numpy as np
import pytest

import kinik
from kinik.checks import holds_bool, refuse_bool
from kinik.seeds import SeedTable
from kinik.trajectory import line


@pytest.fixture(scope="module")
def robot():
    return kinik.load("kinova_j2n6s300")


@pytest.mark.parametrize("x", [True, False, np.True_, np.array([1.0, 2.0]) > 1, [0.5, True, 0.2], (0.1, (0.2, False)),
                               [[1.0, 0.0], [0.0, np.bool_(True)]], np.array([0.5, True], dtype=object),
                               [np.zeros(3), np.ones(2, bool)]])
def test_holds_bool_finds_a_bool_at_any_depth(x):
    assert holds_bool(x)
    with pytest.raises(kinik.InvalidInputError, match=r"^x must be 3 numbers; got a bool \(.*\): True and False are not"):
        refuse_bool(x, "x", "3 numbers")


@pytest.mark.parametrize("x", [1, 0, 0.5, np.float32(1), np.int64(0), [1, 0, 1], (0.0, 1.0), np.eye(4), np.arange(3),
                               [np.zeros(3), [1, 2, 3]], None, "1", np.array([0.5, 1], dtype=object)])
def test_numbers_are_not_bools(x):
    assert not holds_bool(x)
    refuse_bool(x, "x", "3 numbers")  # (no error)


def q_bool(robot):
    return np.ones(robot.nq, bool)


BOOL_INPUTS = {  # what is called with a bool, and what the error names
    "solve: a position target of bools": (lambda r: kinik.solve(r, [True, False, True]), "target"),
    "solve: a 4x4 bool target": (lambda r: kinik.solve(r, np.eye(4, dtype=bool)), "target"),
    "solve: a target list holding a bool": (lambda r: kinik.solve(r, [0.1, 0.2, True]), "target"),
    "solve: a bool q0 array": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], q0=q_bool(r)), "q0"),
    "solve: a q0 list holding a bool": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], q0=[True] + [1.0] * (r.nq - 1)), "q0"),
    "solve on Pinocchio: a bool target": (lambda r: kinik.solve(r, [True, False, True], backend="pinocchio"), "target"),
    "solve: tol=True": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], tol=True), "tol"),
    "solve: tol=np.True_": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], tol=np.True_), "tol"),
    "solve: max_iter=True": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], max_iter=True), "max_iter"),
    "solve: restarts=True": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], restarts=True), "restarts"),
    "solve: timeout=True": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], timeout=True), "timeout"),
    "solve: rng=True": (lambda r: kinik.solve(r, [0.1, 0.2, 0.3], rng=True), "rng"),
    "fk of a bool array": (lambda r: r.fk(q_bool(r)), "q"),
    "fk of a list of bools": (lambda r: r.fk([False] * r.nq), "q"),
    "jacobian of a bool array": (lambda r: r.jacobian(q_bool(r)), "q"),
    "hessian of a bool array": (lambda r: r.hessian(q_bool(r)), "q"),
    "within_limits of a bool array": (lambda r: r.within_limits(q_bool(r)), "q"),
    "q_from_angles of bools": (lambda r: r.q_from_angles([True] * r.nv), "angles"),
    "with_limits of bools": (lambda r: r.with_limits(upper=q_bool(r)), "with_limits: upper"),
    "random_configuration(rng=True)": (lambda r: r.random_configuration(True), "rng"),
    "solve_many: bool targets": (lambda r: kinik.solve_many(r, np.ones((2, 3), bool)), "targets"),
    "solve_many: target rows holding a bool": (lambda r: kinik.solve_many(r, [[0.1, 0.2, 0.3], [0.1, True, 0.3]]),
                                               "targets"),
    "solve_many: a bool q0": (lambda r: kinik.solve_many(r, np.full((2, 3), 0.2), q0=q_bool(r)), "q0"),
    "solve_many: tol=True": (lambda r: kinik.solve_many(r, np.full((2, 3), 0.2), tol=True), "tol"),
    "line: max_joint_step=True": (lambda r: line(r, [0.1, 0.2, 0.3], r.neutral(), max_joint_step=True),
                                  "max_joint_step"),
    "line: refine=True": (lambda r: line(r, [0.1, 0.2, 0.3], r.neutral(), refine=True), "refine"),
    "line: a bool q0": (lambda r: line(r, [0.1, 0.2, 0.3], q_bool(r)), "q0"),
    "reachability: bool bounds": (lambda r: kinik.reachability(r, resolution=0.2, bounds=[[True] * 3, [1.0] * 3]),
                                  "bounds"),
    "SeedTable(n=True)": (lambda r: SeedTable(r, n=True), "n"),
}


@pytest.mark.parametrize("case", BOOL_INPUTS)
def test_a_bool_where_numbers_are_expected_is_refused(case, robot):
    call, name = BOOL_INPUTS[case]
    with pytest.raises(kinik.InvalidInputError, match=rf"^{name} must be .*; got a bool \("):
        call(robot)


def test_bools_in_constraints_and_locks_are_refused_by_their_own_errors(robot):
    with pytest.raises(kinik.ConstraintError, match=r"Plane normal must be 3 numbers.*; got a bool"):
        kinik.Plane(normal=(True, False, False))
    with pytest.raises(kinik.ConstraintError, match=r"Coordinate value must be a number \(m\); got a bool"):
        kinik.Coordinate("z", True)
    with pytest.raises(kinik.LockError, match=r"locked value for joint 'joint_1' must be a number .*got a bool"):
        robot.lock({"joint_1": True})
    with pytest.raises(kinik.LockError, match="got a bool"):
        kinik.solve(robot, [0.1, 0.2, 0.3], locked={"joint_1": np.False_})


def test_the_numbers_a_bool_would_have_been_still_work(robot):
    """The refusals are of bools alone: 1 and 0 as ints, and int arrays, are numbers."""
    q = robot.neutral()
    T = robot.fk(q)
    np.testing.assert_allclose(robot.fk(q.tolist()).homogeneous, T.homogeneous)
    res = kinik.solve(robot, T.translation.tolist(), q0=q.tolist(), tol=1, max_iter=1, restarts=0, backend="pinocchio")
    assert res.iterations <= 1
    assert SeedTable(robot, n=1, clusters=1).q.shape == (1, robot.nq)


@pytest.mark.parametrize("cls", [kinik.BatchResult, kinik.ReachabilityMap], ids=lambda c: c.__name__)
def test_a_results_file_that_is_missing_or_not_one_is_refused_saying_which(cls, tmp_path):
    (tmp_path / "text.npz").write_text("not an archive")
    np.save(tmp_path / "array.npy", np.zeros(3))
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    name = cls.__name__
    cases = {"missing.npz": "no such file", "text.npz": "not an .npz archive", "array.npy": "not an .npz archive",
             "other.npz": "it has no '"}
    for file, words in cases.items():
        with pytest.raises(kinik.InvalidInputError, match=words) as err:
            cls.load(tmp_path / file)
        assert file in str(err.value) and name in str(err.value), str(err.value)
