"""The compiled loop (kinik.kernel.loop, kinik.kernel.steps) against the Pinocchio path (kinik.solvers):
its evaluation against kinik's residuals, and whole solves through kinik.solve on both backends, for every
method and residual, seeded and from q0, with restarts, limits, planes and recorded paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.kernel import records, starts, steps
from kinik.kernel.chain import build_chain, random_q
from kinik.kernel.rules import METHOD_CODES, RESIDUAL_CODES
from kinik.residuals import RESIDUALS

METHODS = kinik.solvers.METHODS
# an unaligned continuous joint, a prismatic joint, an unaligned revolute joint, a tool offset and a side
# branch that does not move the tool
URDF = (Path(__file__).parent / "odd_axes.urdf").read_text()  # (tests/test_kernel_kinematics.py's robot)
NAMES = ["kinova_j2n6s300", "panda", "kinova", "odd_axes"]


@pytest.fixture(scope="module")
def robots():
    return {"kinova_j2n6s300": kinik.load("kinova_j2n6s300"), "panda": kinik.load("panda"),
            "kinova": kinik.load("kinova"), "odd_axes": kinik.load_urdf_string(URDF, ee="tool", name="odd_axes")}


def _aim(robot, T, residual):
    return T.translation.copy() if residual == "position" else T


# ----------------------------------------------------------------------------- evaluate
@pytest.mark.parametrize("residual", list(RESIDUALS))
@pytest.mark.parametrize("name", NAMES)
def test_evaluate_is_the_residual_and_jacobian_of_kinik_residuals(robots, name, residual):
    # T = FK, F and J = dF/dq (LM unconstrained: the Pinocchio path's LM Jacobian, pose: J_local; every other
    # method: exact) to 1e-12; F too, but log6 turns the FKs' rounding (1e-16) into up to ~2e-12 near a half
    # turn: 1e-11 there
    robot = robots[name]
    c = build_chain(robot.model, robot.frame_id())
    arm = c.arm()
    rng = np.random.default_rng(4)
    n_res = {"position": 3, "pose": 6, "matrix": 12}[residual]
    for _ in range(4):
        q, q_target = random_q(c, rng), random_q(c, rng)
        target = robot.fk(q_target)
        for method, exact in (("levenberg-marquardt", False), ("gauss-newton", True), ("newton", True)):
            F, J_ref = RESIDUALS[residual](robot, _aim(robot, target, residual)).evaluate(q, exact=exact)
            opts = records.options(RESIDUAL_CODES[residual], METHOD_CODES[method], False, residual != "position",
                                   1e-6, 5, 0, 0, False)
            problem = records.problem(target.homogeneous.copy(), np.zeros((0, 4)), q.copy())
            ws = records.work(arm, records.no_table(c.nq), problem, opts, records.out(c.nq, 0, 0))
            ws.target[:] = target.homogeneous  # (solve's rigid_transform writes it)
            T, r, J = np.full((4, 4), np.nan), np.full(n_res, np.nan), np.full((n_res, c.nv), np.nan)
            steps.evaluate(arm, opts, ws, q, T, r, J)
            np.testing.assert_allclose(T, robot.fk(q).homogeneous, rtol=0, atol=1e-12)
            np.testing.assert_allclose(r, F, rtol=0, atol=1e-11 if residual == "pose" else 1e-12)
            np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-12 if residual != "pose" or not exact else 1e-10)
            r2, T2 = np.full(n_res, np.nan), np.full((4, 4), np.nan)
            steps.evaluate_value(arm, opts, ws, q, T2, r2)  # the value alone: the same numbers
            np.testing.assert_array_equal(r2, r)
            np.testing.assert_array_equal(T2, T)
            assert steps.half_sq(r) == pytest.approx(0.5 * float(F @ F), rel=1e-10, abs=1e-24)


# ----------------------------------------------------------------------------- iterates from q0
def _start_near(robot, seed, q_target_seed):
    # a start a little away from the target's configuration: most methods converge, some hit limits
    q = robot.random_configuration(q_target_seed)
    rng = np.random.default_rng(seed)
    return np.clip(pin.integrate(robot.model, q, rng.normal(0, 0.4, robot.nv)), robot.lower, robot.upper)


def _same_run(fast, ref, atol, compare_q=True):
    """The same solve: success, starts, iterations, message, and q and the errors to atol."""
    assert (fast.backend, ref.backend) == ("compiled", "pinocchio")
    assert (fast.success, fast.starts, fast.iterations, fast.iterations_total, fast.message) == (
        ref.success, ref.starts, ref.iterations, ref.iterations_total, ref.message)
    if compare_q:
        np.testing.assert_allclose(fast.q, ref.q, atol=atol, rtol=0)
    assert fast.error == pytest.approx(ref.error, abs=atol)
    assert fast.position_error == pytest.approx(ref.position_error, abs=atol)
    assert fast.orientation_error == pytest.approx(ref.orientation_error, abs=max(atol, 1e-9))


@pytest.mark.parametrize("residual", list(RESIDUALS))
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda", "kinova"])
def test_compiled_and_pinocchio_take_the_same_iterates(robots, name, method, residual):
    # Exact Newton meets indefinite Hessians, whose eigenvalues are floored at 1e-8 max |l| (a modified
    # Newton): along those directions rounding differences (LAPACK's eigh against the kernel's Jacobi)
    # grow by up to 1e8, so its iterates agree to 1e-6; every other method's to 1e-9
    atol = 1e-6 if method == "newton" else 1e-9
    robot = robots[name]
    for i in range(4):
        target = _aim(robot, robot.fk(robot.random_configuration(100 + i)), residual)
        q0 = _start_near(robot, 200 + i, 100 + i) if i % 2 else robot.random_configuration(300 + i)
        opts = dict(q0=q0, method=method, residual=residual, restarts=0, max_iter=12, record_path=True)
        fast = kinik.solve(robot, target, backend="compiled", **opts)
        ref = kinik.solve(robot, target, backend="pinocchio", **opts)
        assert (fast.backend, ref.backend) == ("compiled", "pinocchio")
        k = min(5, len(ref.path), len(fast.path))  # (rounding grows; a long run may end one iteration apart)
        assert k >= 2
        np.testing.assert_allclose(fast.path[:k], ref.path[:k], atol=atol, rtol=0)
        np.testing.assert_allclose(fast.errors[:k], ref.errors[:k], atol=atol, rtol=1e-9)
        np.testing.assert_array_equal(fast.path[0], np.clip(q0, robot.lower, robot.upper))
        if len(ref.path) <= 6 and method != "newton":  # short runs end alike
            _same_run(fast, ref, 1e-9)
            assert len(fast.path) == len(ref.path) == fast.iterations + 1


# ----------------------------------------------------------------------------- seeded, with restarts
@pytest.mark.parametrize("residual", list(RESIDUALS))
@pytest.mark.parametrize("method", METHODS)
def test_seeded_solves_with_restarts_take_the_pinocchio_paths_starts(robots, method, residual):
    # seeded, with restarts: the table's candidates, starts abandoned (LM) after two increases, shorter
    # patience while restarts remain, random starts: the same starts, iterations and answer on both paths
    robot = robots["kinova_j2n6s300"]
    atol = 1e-6 if method == "newton" else 1e-9
    rng = np.random.default_rng(12)
    for _ in range(3):
        target = _aim(robot, robot.fk(robot.random_configuration(rng)), residual)
        opts = dict(method=method, residual=residual, max_iter=8, restarts=5, rng=3)
        fast = kinik.solve(robot, target, backend="compiled", **opts)
        ref = kinik.solve(robot, target, backend="pinocchio", **opts)
        # (exact Newton on a position, 6 joints for 3 equations: the floored eigenvalues' directions are the
        # arm's self-motion, along which rounding differences grow over 8 iterations to ~1e-2 rad of q that
        # do not move the frame; its errors still agree to 1e-6)
        _same_run(fast, ref, atol, compare_q=not (method == "newton" and residual == "position"))


@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda"])
def test_default_solves_take_the_pinocchio_paths_starts(robots, name):
    # the default solve (LM, pose, seeded, 20 restarts), with max_iter 30: some targets need another start
    robot = robots[name]
    rng = np.random.default_rng(11)
    hard = 0
    for _ in range(25):
        target = robot.fk(robot.random_configuration(rng))
        fast = kinik.solve(robot, target, backend="compiled", max_iter=30)
        ref = kinik.solve(robot, target, backend="pinocchio", max_iter=30)
        _same_run(fast, ref, 1e-9)
        hard += fast.starts > 1
    assert hard >= 1  # (some target needed another start: the restart rules were exercised)


@pytest.mark.parametrize("method", METHODS)
def test_random_restarts_come_from_the_seeds_stream(robots, method):
    # an unreachable point from q0: every start fails. The kernel's random starts are its own splitmix64
    # stream (kernel.starts.random_configuration(arm, seed, start)), not numpy's (the Pinocchio path's): the
    # best start begins at one of them, a run from that configuration is the Pinocchio path's run from it,
    # the same seed gives the same answer and another seed another
    robot = robots["panda"]
    arm = build_chain(robot.model, robot.frame_id()).arm()
    atol = 1e-6 if method == "newton" else 1e-9
    far = np.array([1.5, 0.3, 0.6])
    opts = dict(q0=robot.neutral(), method=method, max_iter=10, restarts=4, record_path=True)
    runs = {}
    for seed in (1, 2):
        fast = kinik.solve(robot, far, backend="compiled", rng=seed, **opts)
        again = kinik.solve(robot, far, backend="compiled", rng=seed, **opts)
        assert not fast.success and fast.starts == 5
        np.testing.assert_array_equal(fast.q, again.q)
        assert (fast.iterations_total, fast.message) == (again.iterations_total, again.message)
        draws = [np.full(robot.nq, np.nan) for _ in range(5)]
        for s in range(1, 5):
            starts.random_configuration(arm, seed, s, draws[s])
            assert robot.within_limits(draws[s])
        draws[0] = robot.neutral()
        begun = [s for s in range(5) if np.array_equal(fast.path[0], draws[s])]
        assert len(begun) == 1
        q0 = draws[begun[0]]
        one = dict(opts, q0=q0, restarts=0)
        single = kinik.solve(robot, far, backend="compiled", **one)
        np.testing.assert_array_equal(single.path, fast.path)
        # (exact Newton on a 7-joint arm: the self-motion's floored eigenvalues let rounding grow in q, not in F)
        _same_run(single, kinik.solve(robot, far, backend="pinocchio", **one), atol, compare_q=method != "newton")
        runs[seed] = fast
    assert not np.array_equal(runs[1].q, runs[2].q)  # (other random starts)


# ----------------------------------------------------------------------------- limits
@pytest.mark.parametrize("method", METHODS)
def test_a_start_on_a_limit_freezes_the_joints_pushed_outward(robots, method):
    # a start with joints on their limits and a target beyond them: the frozen steps match the Pinocchio path's
    robot = robots["panda"]
    atol = 1e-6 if method == "newton" else 1e-9
    q0 = robot.lower.copy()
    q0[1::2] = robot.upper[1::2]
    target = robot.fk(robot.random_configuration(8))
    opts = dict(q0=q0, method=method, restarts=0, max_iter=12, record_path=True)
    fast = kinik.solve(robot, target, backend="compiled", **opts)
    ref = kinik.solve(robot, target, backend="pinocchio", **opts)
    k = min(6, len(ref.path), len(fast.path))
    assert k >= 2
    np.testing.assert_allclose(fast.path[:k], ref.path[:k], atol=atol, rtol=0)
    on_limit = (fast.path[1] == robot.lower) | (fast.path[1] == robot.upper)
    assert on_limit.any()  # (a joint stayed on its limit: the freeze ran)
    assert robot.within_limits(fast.q)


def test_a_q0_outside_the_limits_starts_from_its_projection(robots):
    robot = robots["panda"]
    target = robot.fk(robot.random_configuration(9))
    q0 = robot.random_configuration(10) * 3.0  # mostly outside the limits
    fast = kinik.solve(robot, target, backend="compiled", q0=q0, restarts=0, max_iter=10, record_path=True)
    ref = kinik.solve(robot, target, backend="pinocchio", q0=q0, restarts=0, max_iter=10, record_path=True)
    np.testing.assert_array_equal(fast.path[0], np.clip(q0, robot.lower, robot.upper))
    np.testing.assert_allclose(fast.path, ref.path, atol=1e-9, rtol=0)
    _same_run(fast, ref, 1e-9)


# ----------------------------------------------------------------------------- planes
@pytest.mark.parametrize("method", METHODS)
def test_compiled_and_pinocchio_take_the_same_iterates_on_the_papers_plane(robots, method):
    # a position residual on a 6-joint arm: J^T J has rank 3, so the KKT systems are conditioned by the
    # small damping and regularisation (1e-9 to 1e-2): rounding differences grow to ~1e-7
    robot = robots["kinova_j2n6s300"]
    q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])
    plane = kinik.Plane(normal=(0, 1, 0), offset=robot.fk(q0).translation[1])
    for target in ((-0.2, 0.6, 0.4), (-0.3, -0.3, 0.5)):
        opts = dict(q0=q0, method=method, residual="position", restarts=0, max_iter=15, record_path=True,
                    constraints=[plane])
        fast = kinik.solve(robot, target, backend="compiled", **opts)
        ref = kinik.solve(robot, target, backend="pinocchio", **opts)
        assert (fast.backend, ref.backend) == ("compiled", "pinocchio")
        k = min(6, len(ref.path))
        assert k >= 2
        np.testing.assert_allclose(fast.path[:k], ref.path[:k], atol=1e-6 if method == "newton" else 1e-7, rtol=0)
        assert fast.message.split(" (")[0].split(";")[0] == ref.message.split(" (")[0].split(";")[0]
        assert fast.success == ref.success
        np.testing.assert_allclose(fast.multipliers, ref.multipliers, atol=1e-7)
        assert fast.constraint_violation == pytest.approx(ref.constraint_violation, abs=1e-9)
