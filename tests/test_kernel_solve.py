"""The compiled solve kernel: the same iterates as the Pinocchio path, thread-safe, GIL released."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pinocchio as pin
import pytest

import kinik

METHODS = kinik.solvers.METHODS
RESIDUALS = ("position", "pose", "matrix")


@pytest.fixture(scope="module")
def robots():
    return {name: kinik.load(name) for name in ("kinova_j2n6s300", "panda", "kinova")}


def _target(robot, seed, residual):
    T = robot.fk(robot.random_configuration(seed))
    return T.translation.copy() if residual == "position" else T


def _start_near(robot, seed, q_target_seed):
    # a start a little away from the target's configuration: most methods converge, some hit limits
    q = robot.random_configuration(q_target_seed)
    rng = np.random.default_rng(seed)
    return np.clip(pin.integrate(robot.model, q, rng.normal(0, 0.4, robot.nv)), robot.lower, robot.upper)


@pytest.mark.parametrize("residual", RESIDUALS)
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda", "kinova"])
def test_compiled_and_pinocchio_take_the_same_iterates(robots, name, method, residual):
    # Exact Newton meets indefinite Hessians, whose eigenvalues are floored at 1e-8 max |l| (a modified
    # Newton): along those directions rounding differences (LAPACK's eigh against the kernel's Jacobi)
    # grow by up to 1e8, so its iterates agree to 1e-6; every other method's to 1e-9
    atol = 1e-6 if method == "newton" else 1e-9
    robot = robots[name]
    for i in range(4):
        target = _target(robot, 100 + i, residual)
        q0 = _start_near(robot, 200 + i, 100 + i) if i % 2 else robot.random_configuration(300 + i)
        opts = dict(q0=q0, method=method, residual=residual, restarts=0, max_iter=12, record_path=True)
        fast = kinik.solve(robot, target, backend="compiled", **opts)
        ref = kinik.solve(robot, target, backend="pinocchio", **opts)
        assert (fast.backend, ref.backend) == ("compiled", "pinocchio")
        k = min(5, len(ref.path), len(fast.path))  # (rounding grows; a long run may end one iteration apart)
        assert k >= 2
        np.testing.assert_allclose(fast.path[:k], ref.path[:k], atol=atol, rtol=0)
        np.testing.assert_allclose(fast.errors[:k], ref.errors[:k], atol=atol, rtol=1e-9)
        if len(ref.path) <= 6 and method != "newton":  # short runs end alike
            assert fast.message == ref.message and fast.success == ref.success
            np.testing.assert_allclose(fast.q, ref.q, atol=1e-9)
            assert fast.error == pytest.approx(ref.error, abs=1e-9)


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
        k = min(6, len(ref.path))
        np.testing.assert_allclose(fast.path[:k], ref.path[:k], atol=1e-6 if method == "newton" else 1e-7, rtol=0)
        assert fast.message.split(" (")[0] == ref.message.split(" (")[0]
        np.testing.assert_allclose(fast.multipliers, ref.multipliers, atol=1e-7)


def test_the_default_runs_compiled_and_says_so(robots):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(1))
    res = kinik.solve(robot, T.homogeneous)
    assert res.success and res.backend == "compiled"
    assert kinik.solve(robot, T, backend="pinocchio").backend == "pinocchio"


def test_a_python_constraint_runs_on_pinocchio_and_compiled_refuses_it(robots):
    robot = robots["kinova_j2n6s300"]
    q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])
    y = robot.fk(q0).translation[1]
    c = kinik.FunctionConstraint(lambda q: [robot.position(q)[1] - y], lambda q: robot.jacobian(q)[1:2], size=1)
    res = kinik.solve(robot, (-0.2, 0.6, 0.4), q0=q0, constraints=[c])
    assert res.backend == "pinocchio"
    with pytest.raises(kinik.KernelError, match="Pinocchio"):
        kinik.solve(robot, (-0.2, 0.6, 0.4), q0=q0, constraints=[c], backend="compiled")


def test_locked_joints_solve_in_the_kernel(robots):
    robot = robots["kinova_j2n6s300"]
    q = robot.random_configuration(3)
    T = robot.fk(q)
    res = kinik.solve(robot, T, locked={"joint_3": float(q[2])})
    assert res.backend == "compiled" and res.success and res.q[2] == q[2]
    assert robot.fk(res.q).isApprox(T, 1e-5)


# ---------------------------------------------------------------------------------- threads
def test_threads_sharing_one_robot_get_the_single_thread_answers(robots):
    robot = kinik.load("kinova_j2n6s300")  # a fresh robot: its caches are built under contention too
    targets = [robot.fk(robot.random_configuration(1000 + i)).homogeneous for i in range(100)]
    want = [kinik.solve(kinik.load("kinova_j2n6s300"), T) for T in targets[:5]]  # another robot, warm
    with ThreadPoolExecutor(4) as pool:
        runs = list(pool.map(lambda k: [kinik.solve(robot, T) for T in targets], range(4)))
    for w, got in zip(want, runs[0]):
        np.testing.assert_array_equal(w.q, got.q)
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            np.testing.assert_array_equal(a.q, b.q)
            assert a.message == b.message
    for T, res in zip(targets, runs[0]):
        assert res.success
        assert np.abs(robot.fk(res.q).homogeneous - T).max() < 1e-5  # judged from the returned q


def test_threads_with_fk_and_pinocchio_solves_agree(robots):
    robot = robots["panda"]
    qs = [robot.random_configuration(50 + i) for i in range(50)]
    want = [robot.fk(q).homogeneous for q in qs]
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda q: robot.fk(q).homogeneous, qs * 4))
    for i, T in enumerate(got):
        np.testing.assert_array_equal(T, want[i % len(qs)])
    targets = [robot.fk(q) for q in qs[:8]]
    single = [kinik.solve(robot, T, backend="pinocchio", restarts=2) for T in targets]
    with ThreadPoolExecutor(4) as pool:
        multi = list(pool.map(lambda T: kinik.solve(robot, T, backend="pinocchio", restarts=2), targets * 3))
    for i, res in enumerate(multi):
        np.testing.assert_array_equal(res.q, single[i % len(targets)].q)


def test_the_kernel_releases_the_gil(robots):
    # one long compiled solve (an unreachable target, many restarts) in a thread: if it held the GIL,
    # this thread could not run a single Python bytecode meanwhile; with the GIL released it counts on
    robot = robots["panda"]
    opts = dict(q0=robot.neutral(), restarts=20_000, max_iter=20)
    kinik.solve(robot, (5.0, 5.0, 5.0), **{**opts, "restarts": 2})  # compiled and warm
    done = threading.Event()
    worker = threading.Thread(target=lambda: (kinik.solve(robot, (5.0, 5.0, 5.0), **opts), done.set()))
    t0 = time.perf_counter()
    worker.start()
    time.sleep(0.01)  # let the worker enter the kernel
    count = 0
    while not done.is_set():
        count += 1
    worker.join()
    assert time.perf_counter() - t0 > 0.05  # (the solve was long enough to tell)
    assert count > 10_000


def test_a_model_the_kernel_cannot_take_solves_on_pinocchio_and_says_so():
    base = kinik.load("kinova_j2n6s300")
    robot = kinik.Robot(pin.buildModelFromXML(base.urdf, pin.JointModelFreeFlyer()), ee="end_effector")
    q0 = robot.neutral()
    target = robot.position(q0) + np.array([0.05, 0.0, 0.0])
    with pytest.warns(RuntimeWarning, match="Pinocchio path"):
        res = kinik.solve(robot, target, q0=q0)
    assert res.backend == "pinocchio" and res.success
    with pytest.raises(kinik.KernelError, match="FreeFlyer"):
        kinik.solve(robot, target, q0=q0, backend="compiled")


@pytest.mark.parametrize("method", METHODS)
def test_the_kernel_returns_the_info_it_stores_as_python_scalars(robots, method):
    # solve_packed returns (status, then the best start's info) named by rules.RESULT; each field is the
    # stored info entry of the same name (ints as ints, converged as a bool), and IKResult carries them
    from kinik.kernel.arm import kernel_arm
    from kinik.kernel.rules import INFO, N_INFO, RESIDUAL_CODES, RESULT
    from kinik.kernel.solve import out_size, solve_packed

    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(robot.ee))
    model_i, model_f, tab = arm.packed(True)
    planes, no_q0 = np.zeros((0, 4)), np.zeros(robot.nq)
    for seed in range(6):
        T = robot.fk(robot.random_configuration(300 + seed)).homogeneous
        out = np.empty(out_size(robot.nq, 0, 1))
        result = solve_packed(model_i, model_f, tab, T, planes, no_q0, out, RESIDUAL_CODES["pose"],
                              METHODS.index(method), True, True, 1e-6, 3 + seed, 2, 0, False, 0, 3)
        info = out[robot.nq:robot.nq + N_INFO]
        assert len(result) == len(RESULT) and result[0] == 1
        for name, value in zip(RESULT[1:], result[1:]):
            stored = info[INFO[name]]
            if name == "converged":
                assert type(value) is bool and value == (stored > 0.5)
            elif isinstance(value, int):
                assert value == stored and type(value) is int
            else:
                assert type(value) is float and value == stored
        res = kinik.solve(robot, T, method=method, max_iter=3 + seed, restarts=2)
        assert (res.success, res.iterations, res.iterations_total, res.starts, res.error) == \
            (result[1], result[2], result[3], result[5], result[9])
        assert type(res.iterations) is int and type(res.success) is bool
    bad = np.eye(4)
    bad[0, 0] = 2.0  # not a rotation: the status says so, nothing solved
    result = solve_packed(model_i, model_f, tab, bad, planes, no_q0, out, 1, 0, True, True, 1e-6, 10, 2, 0, False, 0, 3)
    assert result[0] < 0 and result[1:] == (False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0)


@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda"])
def test_the_plain_lm_kernel_answers_as_the_general_one(robots, name):
    """solve_packed_lm (the default solve's kernel, compiled without the other methods) writes the same out
    array and returns the same result as solve_packed for plain LM: seeded or from q0, recorded or not,
    every residual; it refuses another method or planes (-NOT_PLAIN_LM), solving nothing."""
    from kinik.kernel.arm import kernel_arm
    from kinik.kernel.rules import NOT_PLAIN_LM, RESIDUAL_CODES
    from kinik.kernel.solve import out_size, solve_packed, solve_packed_lm

    robot = robots[name]
    arm = kernel_arm(robot, robot.frame_id(robot.ee))
    rng = np.random.default_rng(5)
    planes = np.zeros((0, 4))
    for k in range(8):
        T = robot.fk(robot.random_configuration(rng)).homogeneous.copy()
        seeded, record = k % 2 == 0, k % 4 < 2
        q0 = np.zeros(robot.nq) if seeded else robot.random_configuration(rng)
        model_i, model_f, tab = arm.packed(seeded)
        for res in RESIDUAL_CODES.values():
            outs, results = [], []
            for kernel in (solve_packed, solve_packed_lm):
                out = np.zeros(out_size(robot.nq, 0, 31 if record else 1))
                results.append(kernel(model_i, model_f, tab, T, planes, q0, out, res, 0, seeded, True, 1e-6, 30, 3, 7,
                                      record, 0, 4))
                outs.append(out)
            assert results[0] == results[1] and results[0][0] == 1
            np.testing.assert_array_equal(outs[0], outs[1])
    model_i, model_f, tab = arm.packed(True)
    out = np.zeros(out_size(robot.nq, 1, 1))
    for method, m in ((1, 0), (0, 1)):  # Gauss-Newton; LM with a plane
        result = solve_packed_lm(model_i, model_f, tab, T, np.zeros((m, 4)), np.zeros(robot.nq), out, 1, method, True,
                                 True, 1e-6, 30, 3, 7, False, 0, 4)
        assert result[0] == -NOT_PLAIN_LM and not out.any()
