"""Constrained IK (issue 5): constraint objects, the KKT solver, the second paper's case."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.optimize import minimize

import kinik
from kinik import ConstraintError, Coordinate, FunctionConstraint, Plane

# these tests read every iterate: record the path (off by default)
solve = functools.partial(kinik.solve, record_path=True)

Q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])
FK_Q0 = np.array([-0.269895400271165, -0.232693755610215, 0.619562132325957])
TARGET = np.array([-0.2, 0.6, 0.4])
C = FK_Q0[1]
METHODS = ("newton", "gauss-newton", "levenberg-marquardt")


@pytest.fixture(scope="module")
def robot():
    return kinik.load("kinova_j2n6s300")


def kkt_gradient(robot, q, target, cons, lam, free=None):
    """g + A^T lambda from the robot's own Jacobian (independent of the solver's arrays)."""
    r = robot.fk(q).translation - target
    g = robot.jacobian(q)[:3].T @ r
    A = np.vstack([c.bind(robot).jacobian(q) for c in cons])
    grad = g + A.T @ lam
    return grad if free is None else grad[free]


def free_joints(robot, q):
    return ~((q <= robot.lower + 1e-12) | (q >= robot.upper - 1e-12))


# ----------------------------------------------------------------- constraint objects
def test_fk_of_the_papers_start(robot):
    assert np.allclose(robot.fk(Q0).translation, FK_Q0, atol=1e-12)


@pytest.mark.parametrize("make", [
    lambda: Plane(normal=(0.3, -1.0, 2.0), offset=0.1),
    lambda: Coordinate("z", 0.4),
    lambda: Plane(normal=(1, 1, 0), point=(0.1, 0.2, 0.3), frame="link_4"),
])
def test_value_and_exact_jacobian_and_hessian_against_finite_differences(robot, make):
    con = make().bind(robot)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = robot.random_configuration(rng)
        c, A = con.evaluate(q)
        frame = con.frame_id
        p = robot.fk(q, frame).translation
        assert np.allclose(c, [con.normal @ p - con.offset], atol=1e-14)
        eps = 1e-6
        A_fd = np.array([(con.value(q + eps * e) - con.value(q - eps * e)) / (2 * eps) for e in np.eye(6)]).T
        assert np.allclose(A, A_fd, atol=1e-8)
        lam = np.array([0.7])
        W = con.second_order(q, lam)
        W_fd = np.array([(lam @ con.jacobian(q + eps * e) - lam @ con.jacobian(q - eps * e)) / (2 * eps)
                         for e in np.eye(6)])
        assert np.allclose(W, W_fd, atol=1e-7)
        assert np.allclose(W, W.T)


def test_plane_is_the_plane_written_and_c_is_a_signed_distance(robot):
    plane = Plane(normal=(0, 2, 0), offset=0.2)  # 2 y = 0.2: y = 0.1
    assert np.allclose(plane.normal, [0, 1, 0]) and plane.offset == pytest.approx(0.1)
    bound = plane.bind(robot)
    assert bound.value(Q0)[0] == pytest.approx(C - 0.1)
    eq = Plane.from_equation(0, 1, 0, -C)  # the paper's A x + B y + D = 0 with y = c
    assert eq.bind(robot).value(Q0)[0] == pytest.approx(0.0, abs=1e-15)
    assert np.allclose(plane.project([1.0, 5.0, 2.0]), [1.0, 0.1, 2.0])
    assert plane.robot is None and bound.robot is robot  # binding does not change the original


@pytest.mark.parametrize("kwargs, words", [
    (dict(normal=(0, 1)), "shape (3,)"),
    (dict(normal=(0, 0, 0)), "nonzero"),
    (dict(normal=(0, np.nan, 1)), "finite"),
    (dict(normal="up"), "3 numbers"),
    (dict(normal=(0, 1, 0), offset="a"), "number"),
    (dict(normal=(0, 1, 0), offset=1.0, point=(0, 0, 0)), "not both"),
    (dict(normal=(0, 1, 0), point=(0, 0)), "shape (3,)"),
])
def test_bad_plane_says_what_to_pass(kwargs, words):
    with pytest.raises(ConstraintError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Plane(**kwargs)


def test_bad_coordinate_and_unbound_use():
    with pytest.raises(ConstraintError, match="'x', 'y' or 'z'"):
        Coordinate("w", 0.0)
    with pytest.raises(ConstraintError, match="not bound"):
        Coordinate("y", 0.0).value(Q0)
    with pytest.raises(kinik.KinikError, match="frame"):
        Plane(frame="no_such_frame").bind(kinik.load("kinova_j2n6s300"))


def test_wrong_shapes_get_a_clear_error(robot):
    wrong_c = FunctionConstraint(lambda q: np.zeros(2), lambda q: np.zeros((1, 6)), size=1, name="wrong_c")
    with pytest.raises(ConstraintError, match=r"fun\(q\) must return 1 value"):
        solve(robot, TARGET, q0=Q0, residual="position", constraints=[wrong_c])
    wrong_A = FunctionConstraint(lambda q: np.zeros(1), lambda q: np.zeros((6, 1)), size=1)
    with pytest.raises(ConstraintError, match=r"1 x 6 array \(size x nv"):
        solve(robot, TARGET, q0=Q0, residual="position", constraints=[wrong_A])
    with pytest.raises(ConstraintError, match="size must be a positive integer"):
        FunctionConstraint(lambda q: 0, lambda q: 0, size=0)
    with pytest.raises(ConstraintError, match="not a kinik constraint"):
        solve(robot, TARGET, q0=Q0, residual="position", constraints=[(0, 1, 0)])

    class Bad:  # the protocol without kinik's base class: solve() checks its shapes too
        size = 2

        def evaluate(self, q, jacobian=True):
            return np.zeros(1), np.zeros((1, 6))

    with pytest.raises(ConstraintError, match=r"shape \(2,\)"):
        solve(robot, TARGET, q0=Q0, residual="position", constraints=[Bad()])


# ------------------------------------------------------------------------ the paper's case
@pytest.mark.parametrize("method", METHODS + ("newton-raphson",))
def test_papers_case_reaches_the_projection_of_the_target(robot, method):
    plane = Plane(normal=(0, 1, 0), offset=C)
    res = solve(robot, TARGET, q0=Q0, method=method, residual="position", constraints=[plane])
    p = robot.fk(res.q).translation
    assert res.success, res.message
    assert abs(p[1] - C) < 1e-9 and res.constraint_violation < 1e-9
    assert np.allclose(p, [-0.2, C, 0.4], atol=1e-7)  # the target projected onto y = c
    assert res.position_error == pytest.approx(0.6 - C, abs=1e-7)  # reported, not zero
    # L = f + lambda c: at the solution J^T (r + lambda n) = 0, so lambda = n . (p* - p) = 0.6 - c
    assert res.multipliers.shape == (1,) and res.multipliers[0] == pytest.approx(0.6 - C, abs=1e-7)
    assert np.abs(kkt_gradient(robot, res.q, TARGET, [plane], res.multipliers)).max() < 1e-7
    assert robot.within_limits(res.q)
    assert res.iterations <= 10


def test_newton_converges_quadratically_on_the_papers_case(robot):
    plane = Plane(normal=(0, 1, 0), offset=C)
    res = solve(robot, TARGET, q0=Q0, method="newton", residual="position", constraints=[plane])
    solution = np.array([-0.2, C, 0.4])
    e = np.array([np.linalg.norm(robot.fk(q).translation - solution) for q in res.path])
    pairs = [(a, b) for a, b in zip(e[:-1], e[1:]) if 1e-10 < a < 1e-2 and b > 1e-14]  # (b above rounding)
    assert len(pairs) >= 2
    for a, b in pairs:  # e_{k+1} <= K e_k^2 (K ~ 10 measured; linear convergence would give b ~ a)
        assert b <= 100 * a * a, (a, b)
    assert e[-1] < 1e-10


def test_target_on_the_plane_gives_the_unconstrained_answer(robot):
    on_plane = np.array([-0.2, C, 0.4])
    for method in METHODS:
        res_c = solve(robot, on_plane, q0=Q0, method=method, residual="position", constraints=[Coordinate("y", C)])
        res_u = solve(robot, on_plane, q0=Q0, method=method, residual="position")
        assert res_c.success and res_u.success
        assert np.allclose(robot.fk(res_c.q).translation, robot.fk(res_u.q).translation, atol=2e-6)
        assert res_c.position_error < 1e-6 and res_c.constraint_violation < 1e-9
        assert np.abs(res_c.multipliers).max() < 1e-6


def test_one_constraint_need_not_be_in_a_list(robot):
    res = solve(robot, TARGET, q0=Q0, method="gauss-newton", residual="position", constraints=Coordinate("y", C))
    assert res.success and res.constraint_violation < 1e-9


# --------------------------------------------------------------- several constraints, failures
@pytest.mark.parametrize("method", METHODS)
def test_two_planes_hold_and_the_kkt_conditions_too(robot, method):
    cons = [Coordinate("y", C), Plane(normal=(1, 0, 1), offset=0.25)]
    res = solve(robot, TARGET, q0=Q0, method=method, residual="position", constraints=cons)
    p = robot.fk(res.q).translation
    assert res.success, res.message
    assert abs(p[1] - C) < 1e-9 and abs(p[0] + p[2] - 0.25) < 1e-9
    assert res.multipliers.shape == (2,)
    assert np.abs(kkt_gradient(robot, res.q, TARGET, cons, res.multipliers)).max() < 1e-7
    # the constrained optimum of |p - p*| on the line y = c, x + z = 0.25: the projection onto it
    d = np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    base = np.array([0.125, C, 0.125])
    assert np.allclose(p, base + ((TARGET - base) @ d) * d, atol=1e-7)


def test_the_same_plane_twice_is_redundant_not_contradictory(robot):
    cons = [Coordinate("y", C), Plane(normal=(0, 2, 0), offset=2 * C)]
    res = solve(robot, TARGET, q0=Q0, method="gauss-newton", residual="position", constraints=cons)
    assert res.success and res.constraint_violation < 1e-9
    assert np.allclose(robot.fk(res.q).translation, [-0.2, C, 0.4], atol=1e-7)


@pytest.mark.parametrize("method", METHODS)
def test_plane_out_of_reach_fails_with_a_message(robot, method):
    res = solve(robot, TARGET, q0=Q0, method=method, residual="position", constraints=[Coordinate("y", 2.0)])
    assert not res.success
    assert "infeasible" in res.message and "out of reach" in res.message
    assert res.constraint_violation > 1.0  # reported: the arm reaches y = 0.91 at most
    assert robot.within_limits(res.q) and res.iterations < 40


@pytest.mark.parametrize("method", METHODS)
def test_contradictory_constraints_fail_with_a_message(robot, method):
    cons = [Coordinate("y", 0.0), Plane(normal=(0, -1, 0), offset=-0.1)]  # y = 0 and y = 0.1
    res = solve(robot, TARGET, q0=Q0, method=method, residual="position", constraints=cons)
    assert not res.success
    assert "contradictory" in res.message
    assert res.constraint_violation > 0.04


# ---------------------------------------------------------------- other residuals, robots, locks
def test_pose_target_with_a_plane_newton_on_the_matrix_residual(robot):
    T = robot.fk(robot.random_configuration(11))
    plane = Coordinate("z", T.translation[2] + 0.05)  # the pose itself is off the plane
    for method in ("newton", "gauss-newton"):
        res = solve(robot, T, q0=Q0, method=method, residual="matrix", constraints=[plane])
        assert res.success, res.message
        assert abs(robot.fk(res.q).translation[2] - plane.offset) < 1e-9


def test_a_plane_on_another_frame(robot):
    frame = "link_4"
    plane = Coordinate("z", 0.5, frame=frame)
    res = solve(robot, TARGET, q0=Q0, method="gauss-newton", residual="position", constraints=[plane])
    assert res.success, res.message
    assert abs(robot.fk(res.q, frame).translation[2] - 0.5) < 1e-9


@pytest.mark.parametrize("locking", ["reduced", "overwrite", "zero-column"])
def test_locked_joint_with_a_plane(robot, locking):
    locked = {robot.joint_names[0]: 0.1}
    plane = Coordinate("y", C)
    res = solve(robot, TARGET, q0=Q0, method="gauss-newton", residual="position", constraints=[plane],
                      locked=locked, locking=locking)
    assert res.success, res.message
    assert res.q[0] == pytest.approx(0.1)
    assert abs(robot.fk(res.q).translation[1] - C) < 1e-9


def test_function_constraint_equals_the_plane_and_works_when_locked(robot):
    plane = Coordinate("y", C).bind(robot)
    fun = FunctionConstraint(lambda q: plane.value(q), lambda q: plane.jacobian(q), size=1,
                             hess=lambda q, lam: plane.second_order(q, lam), name="y")
    for method in ("newton", "gauss-newton"):
        a = solve(robot, TARGET, q0=Q0, method=method, residual="position", constraints=[fun])
        b = solve(robot, TARGET, q0=Q0, method=method, residual="position", constraints=[plane])
        assert a.success and np.allclose(a.q, b.q, atol=1e-9) and np.allclose(a.multipliers, b.multipliers)
    res = solve(robot, TARGET, q0=Q0, method="gauss-newton", residual="position", constraints=[fun],
                      locked={robot.joint_names[5]: 0.0})
    assert res.success and abs(robot.fk(res.q).translation[1] - C) < 1e-9


def test_joint_space_function_constraint(panda):
    # q1 = q3 (a coupling of two joints), on the Panda (7 joints)
    con = FunctionConstraint(lambda q: np.array([q[0] - q[2]]), lambda q: np.eye(7)[0:1] - np.eye(7)[2:3], size=1)
    rng = np.random.default_rng(2)
    target = panda.fk(panda.random_configuration(rng)).translation
    res = solve(panda, target, q0=panda.neutral(), method="gauss-newton", residual="position", constraints=[con])
    assert res.success, res.message
    assert abs(res.q[0] - res.q[2]) < 1e-9
    assert panda.within_limits(res.q)


def test_joint_limits_hold_with_constraints(panda):
    rng = np.random.default_rng(5)
    for _ in range(4):
        q0 = panda.random_configuration(rng)
        p0 = panda.fk(q0).translation
        target = panda.fk(panda.random_configuration(rng)).translation
        plane = Plane(normal=rng.normal(size=3), point=p0)
        for method in METHODS:
            res = solve(panda, target, q0=q0, method=method, residual="position", constraints=[plane])
            assert panda.within_limits(res.q, tol=0.0)
            assert np.all(np.array([panda.within_limits(q, tol=0.0) for q in res.path]))
            if res.success:
                assert res.constraint_violation < 1e-9
                free = free_joints(panda, res.q)
                assert np.abs(kkt_gradient(panda, res.q, target, [plane], res.multipliers, free)).max() < 1e-6


# ---------------------------------------------------------------- brute force: SLSQP
def _slsqp(robot, target, con, q0):
    def fun(q):
        r = robot.fk(q).translation - target
        return 0.5 * float(r @ r)

    def jac(q):
        r = robot.fk(q).translation - target
        return robot.jacobian(q)[:3].T @ r

    out = minimize(fun, q0, jac=jac, method="SLSQP", bounds=list(zip(robot.lower, robot.upper)),
                   constraints=[{"type": "eq", "fun": lambda q: con.value(q), "jac": lambda q: con.jacobian(q)}],
                   options={"maxiter": 500, "ftol": 1e-14})
    return out, fun


@pytest.mark.parametrize("method", METHODS)
def test_agrees_with_slsqp_on_random_cases(robot, method):
    """Random planes through a reachable point, targets 5-20 cm off them: the optimum is known
    (d^2 / 2, the target's distance to the plane, where the projection is reachable). From the same
    start, ours is never worse than SLSQP's answer but in rare cases where the two reach different
    local minima (at most one of six here); there, ours must be a local minimum SLSQP cannot improve."""
    rng = np.random.default_rng(1)
    agree = 0
    n_cases = 6
    for _ in range(n_cases):
        q0, qb = robot.random_configuration(rng), robot.random_configuration(rng)
        pb = robot.fk(qb).translation
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        d = rng.uniform(0.05, 0.2)
        target = pb + d * n
        plane = Plane(normal=n, point=pb)
        con = plane.bind(robot)
        res = solve(robot, target, q0=q0, method=method, residual="position", constraints=[plane])
        assert res.success, res.message
        assert res.constraint_violation < 1e-9
        ref, fun = _slsqp(robot, target, con, q0)
        assert abs(con.value(ref.x)[0]) < 1e-8
        ours = fun(res.q)
        assert ours >= d * d / 2 - 1e-9  # nobody beats the known optimum
        if ours <= fun(ref.x) + 1e-9:
            agree += 1
        else:  # a different local minimum: SLSQP started from ours finds nothing better
            again, _ = _slsqp(robot, target, con, res.q)
            assert fun(again.x) >= ours - 1e-9
    assert agree >= n_cases - 1
