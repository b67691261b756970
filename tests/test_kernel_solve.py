"""The compiled solve's entries (kinik.kernel.entries through kinik.compiled.KernelArm.solve): the result
tuple, refused targets and q0, slices of starts, timeouts; thread-safe, GIL released. (The iterates against
the Pinocchio path: tests/test_kernel_loop.py.)"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik import compiled
from kinik.compiled import kernel_arm
from kinik.kernel import records
from kinik.kernel.entries import solve as solve_entry
from kinik.kernel.rules import INFO, MESSAGES, RESIDUAL_CODES, RESULT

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


def test_a_workspace_is_reused_where_it_fits_and_answers_as_a_new_one(robots):
    """The solve entry reuses the workspace it is handed where it has the call's shapes (records.workspace), and
    makes one of its own otherwise: every answer is the one a new workspace gives, whatever the calls before
    it (targets reached or not: the seed table's ranks, random restarts; seeded and from q0; a call of other
    shapes between). Each thread has its own (KernelArm.workspace), reused from call to call."""
    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(None))
    far = robot.fk(robot.random_configuration(3)).homogeneous
    far[:3, 3] += 3.0  # out of reach: every start fails, the table's next candidates, then random ones
    targets = [robot.fk(robot.random_configuration(seed)).homogeneous for seed in range(6)]
    targets[2:2] = [far]
    for seeded in (True, False):
        shared = arm.workspace(seeded)
        assert arm.workspace(seeded) is shared
        table = arm.table() if seeded else records.no_table(robot.nq)
        for k, T in enumerate(targets + [far]):
            residual = RESIDUAL_CODES["position" if k == 4 else "pose"]  # (its residual's size: not the shared one's)
            opts = records.options(residual, 0, seeded, True, 1e-6, 50, 12, k, False)
            q0 = robot.random_configuration(100 + k)

            def answer(ws=None):
                out = records.out(robot.nq, 0, 0)
                args = records.entry_arguments(arm.arm, table, records.problem(T.copy(), np.zeros((0, 4)), q0.copy()),
                                               opts, out)
                result = solve_entry(np.zeros(8, dtype=np.int64), *args[:-1], args[-1] if ws is None else ws)
                return result, out.q.copy(), out.info.copy()

            (result, q, info), (new_result, new_q, new_info) = answer(shared), answer()
            assert result == new_result and np.array_equal(q, new_q) and np.array_equal(info, new_info)
            assert result[1] == (T is not far)
    with ThreadPoolExecutor(1) as pool:
        assert pool.submit(arm.workspace, True).result() is not arm.workspace(True)


def test_calls_of_other_shapes_keep_a_workspace_of_their_kind_in_each_thread(robots):
    """A solve with a scene (another workspace's shapes than the usual call's) keeps one for the thread's next
    such solves (KernelArm.workspace_for), at most WORKSPACES_KEPT kinds, and answers as a thread that never
    solved before (a new workspace)."""
    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(None))
    scene = kinik.Scene([kinik.Box((0.3, 0.3, 0.3), pose=pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.2])))])
    targets = [robot.fk(robot.random_configuration(seed)).homogeneous for seed in range(5)]

    def solves():
        return [kinik.solve(robot, T, scene=scene, self_collision=True) for T in targets]

    with ThreadPoolExecutor(1) as pool:
        first = pool.submit(solves).result()
        kept = pool.submit(lambda: dict(arm.workspaces.kept)).result()
        again = pool.submit(solves).result()
        assert pool.submit(lambda: arm.workspaces.kept).result() == kept  # (the same workspace, reused)
    assert len(kept) == 1
    with ThreadPoolExecutor(1) as pool:
        fresh = pool.submit(solves).result()
    for a, b, c in zip(first, again, fresh):
        assert a.backend == "compiled" and a.success == b.success == c.success
        assert np.array_equal(a.q, b.q) and np.array_equal(a.q, c.q)

    def many_scenes():
        for k in range(compiled.WORKSPACES_KEPT + 2):
            kinik.solve(robot, targets[0], scene=kinik.Scene([kinik.Sphere(0.05 + 0.01 * k, (2.0, 0.0, 0.0))]))
        return len(arm.workspaces.kept)

    with ThreadPoolExecutor(1) as pool:
        assert pool.submit(many_scenes).result() == compiled.WORKSPACES_KEPT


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
    worker.start()
    time.sleep(0.01)  # let the worker enter the kernel
    count = 0
    while not done.is_set():
        count += 1
    worker.join()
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
def test_the_entry_returns_the_info_it_stores_as_python_scalars(robots, method):
    # KernelArm.solve calls the solve entry (kernel.entries.solve) and returns (q, result, lam, path,
    # errors, timed_out, setup); result is rules.RESULT's tuple: the status, then each field the stored info
    # entry of the same name (ints as ints, converged as a bool), and IKResult carries them
    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(None))
    code, planes = METHODS.index(method), np.zeros((0, 4))
    entry = solve_entry
    for seed in range(4):
        T = robot.fk(robot.random_configuration(300 + seed)).homogeneous.copy()
        q, result, lam, path, errors, timed_out, setup, in_collision = arm.solve(
            T, True, RESIDUAL_CODES["pose"], code, planes, None, 1e-6, 3 + seed, 2, 0, False, None)
        assert len(result) == len(RESULT) and result[0] == 1 and not timed_out and lam.size == 0 and not in_collision
        # the same call on the entry itself (numba's dispatcher): the same tuple and the info it stored
        out = records.out(robot.nq, 0, 0)
        opts = records.options(RESIDUAL_CODES["pose"], code, True, True, 1e-6, 3 + seed, 2, 0, False)
        again = entry(np.zeros(8, dtype=np.int64),
                      *records.entry_arguments(arm.arm, arm.table(), records.problem(T, planes, np.zeros(robot.nq)),
                                               opts, out))
        assert again == result
        np.testing.assert_array_equal(out.q, q)
        for name, value in zip(RESULT[1:], result[1:]):
            stored = out.info[INFO[name]]
            if name == "converged":
                assert type(value) is bool and value == (stored > 0.5)
            elif isinstance(value, int):
                assert value == stored and type(value) is int
            else:
                assert type(value) is float and value == stored
        res = kinik.solve(robot, T, method=method, max_iter=3 + seed, restarts=2)
        assert (res.success, res.iterations, res.iterations_total, res.starts, res.error) == \
            (result[1], result[2], result[3], result[5], result[9])
        assert res.message.startswith(MESSAGES[result[4]])
        np.testing.assert_array_equal(res.q, q)
        assert type(res.iterations) is int and type(res.success) is bool
        # the errors are those of the returned q, by Pinocchio
        M = robot.fk(q)
        assert result[RESULT.index("position_error")] == pytest.approx(np.linalg.norm(M.translation - T[:3, 3]), abs=1e-12)
        assert result[RESULT.index("error")] == pytest.approx(
            np.linalg.norm(pin.log6(pin.SE3(T).actInv(M)).vector), abs=1e-10)


def test_refused_targets_say_why_and_solve_nothing(robots):
    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(None))
    T = robot.fk(robot.random_configuration(7)).homogeneous
    nan, last_row, stretched = T.copy(), T.copy(), T.copy()
    nan[0, 3] = np.nan
    last_row[3, 1] = 0.2
    stretched[:3, 0] *= 1.01
    for bad, code, match in ((nan, 1, "NaN or inf"), (last_row, 2, "last row"), (stretched, 3, "not a rotation")):
        out = records.out(robot.nq, 0, 0)
        out.q[:] = 7.0
        opts = records.options(1, 0, True, True, 1e-6, 10, 2, 0, False)
        result = solve_entry(np.zeros(8, dtype=np.int64),
                             *records.entry_arguments(arm.arm, arm.table(),
                                                      records.problem(bad, np.zeros((0, 4)), np.zeros(robot.nq)), opts,
                                                      out))
        assert result == (-code, False) + (0,) * (len(RESULT) - 2)  # (every field zero: nothing was solved)
        assert (out.q == 7.0).all() and not out.info.any()  # nothing solved, nothing written
        for method in ("levenberg-marquardt", "newton"):
            with pytest.raises(kinik.InvalidInputError, match=match):
                kinik.solve(robot, bad, method=method, backend="compiled")
            with pytest.raises(kinik.InvalidInputError, match=match):
                kinik.solve(robot, bad, q0=robot.neutral(), backend="compiled")


def misaligned(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 copy of a whose data starts 4 bytes past an 8-byte boundary."""
    raw = np.zeros(a.size * 8 + 8, dtype=np.uint8)
    start = (-raw.ctypes.data) % 8 + 4
    out = raw[start:start + a.size * 8].view(np.float64).reshape(a.shape)
    out[...] = a
    return out


def test_arrays_laid_out_otherwise_are_refused_unread_and_the_usual_call_copies_them(robots):
    """The kernel reads a target and a q0 as numba hands them over, with their own strides: one not C-contiguous
    or not aligned on 8 bytes is refused (rules.LAYOUT) before anything is read or written, and kinik.solve
    (no keyword: the path that hands the caller's arrays to the kernel) copies it and answers as for a copy.
    (The entry is called as that path calls it, compiled for C-contiguous arrays, without numba's type
    dispatch: through the dispatcher, an array laid out otherwise would compile another version of it.)"""
    from kinik.kernel.jit import direct_call
    from kinik.kernel.rules import LAYOUT

    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(None))
    T = robot.fk(robot.random_configuration(12)).homogeneous.copy()
    q0 = robot.random_configuration(13)
    odd_targets = [np.asfortranarray(T), np.repeat(T, 2, axis=1)[:, ::2], misaligned(T)]
    odd_q0s = [np.repeat(q0, 2)[::2], misaligned(q0)]
    assert not misaligned(T).flags.aligned and misaligned(T).flags.c_contiguous
    cases = [(t, q0.copy()) for t in odd_targets] + [(T.copy(), q) for q in odd_q0s]
    options = records.options(1, 0, False, True, 1e-6, 10, 2, 0, False)

    def arguments(target, start, out):
        return (np.zeros(8, dtype=np.int64),
                *records.entry_arguments(arm.arm, records.no_table(robot.nq),
                                         records.problem(target, np.zeros((0, 4)), start), options, out))

    call = direct_call(solve_entry, arguments(T.copy(), q0.copy(), records.out(robot.nq, 0, 0)))
    for target, start in cases:
        out = records.out(robot.nq, 0, 0)
        out.q[:] = 7.0
        result = call(*arguments(target, start, out))
        assert result == (-LAYOUT, False) + (0,) * (len(RESULT) - 2)
        assert (out.q == 7.0).all() and not out.info.any()
        plain = kinik.solve(robot, np.ascontiguousarray(target), np.ascontiguousarray(start))
        res = kinik.solve(robot, target, start)
        assert res.success and res.backend == "compiled"
        np.testing.assert_array_equal(res.q, plain.q)
    for target in odd_targets:  # (seeded)
        np.testing.assert_array_equal(kinik.solve(robot, target).q, kinik.solve(robot, T.copy()).q)


def test_refused_q0s_raise_invalid_input(robots):
    robot = robots["kinova"]  # continuous joints: (cos, sin) pairs in q
    T = robot.fk(robot.random_configuration(3))
    q = robot.random_configuration(4)
    nan, off = q.copy(), q.copy()
    nan[2] = np.nan
    i = robot.model.joints[1].idx_q  # the first joint is continuous
    assert robot.model.joints[1].nq == 2
    off[i:i + 2] = (0.9, 0.0)
    arm = kernel_arm(robot, robot.frame_id(None))
    for bad, match in ((nan, "NaN or inf"), (off, "not a unit")):
        result = solve_entry(np.zeros(8, dtype=np.int64),
                             *records.entry_arguments(arm.arm, records.no_table(robot.nq),
                                                      records.problem(T.homogeneous.copy(), np.zeros((0, 4)), bad),
                                                      records.options(1, 0, False, True, 1e-6, 10, 2, 0, False),
                                                      records.out(robot.nq, 0, 0)))
        assert result[0] == -4  # rules.BAD_Q0
        for method in METHODS:
            with pytest.raises(kinik.InvalidInputError, match=match):
                kinik.solve(robot, T, q0=bad, method=method, backend="compiled")
        with pytest.raises(kinik.InvalidInputError, match=match):  # (the plane entry checks it too)
            kinik.solve(robot, T.translation, q0=bad, backend="compiled",
                        constraints=[kinik.Plane(normal=(0, 0, 1), offset=0.3)])
    near = q.copy()
    near[i:i + 2] *= 1 + 1e-8  # within UNIT_TOL: taken
    assert kinik.solve(robot, T, q0=near, backend="compiled").backend == "compiled"


@pytest.mark.parametrize("method", ["levenberg-marquardt", "gauss-newton"])
def test_a_solve_in_slices_of_starts_is_the_solve_in_one_call(robots, monkeypatch, method):
    # KernelArm.solve calls the entry for at most SLICE_ITERATIONS // max_iter starts at a time (Ctrl-C and
    # the clock between calls): the starts of each call continue the last's, so the answer is the same
    robot = robots["panda"]
    far = np.array([1.5, 0.3, 0.6])  # unreachable: every start runs
    target = robot.fk(robot.random_configuration(21))
    for aim, kw in ((far, dict(q0=robot.neutral())), (target, {}), (far, {})):
        opts = dict(method=method, max_iter=10, restarts=7, rng=5, record_path=True, **kw)
        whole = kinik.solve(robot, aim, backend="compiled", **opts)
        for per_call in (1, 3):
            monkeypatch.setattr(compiled, "SLICE_ITERATIONS", per_call * 10)
            sliced = kinik.solve(robot, aim, backend="compiled", **opts)
            monkeypatch.undo()
            assert (sliced.success, sliced.starts, sliced.iterations, sliced.iterations_total, sliced.message) == \
                (whole.success, whole.starts, whole.iterations, whole.iterations_total, whole.message)
            np.testing.assert_array_equal(sliced.q, whole.q)
            np.testing.assert_array_equal(sliced.path, whole.path)
            assert sliced.error == whole.error
        if aim is far:
            assert whole.starts == 8


def test_a_timeout_stops_between_starts_and_says_so(robots):
    # an unreachable point, restarts without end: the timeout stops the solve after some start (checked between
    # starts), the message says so, and the answer is the best of the starts run, as a solve of that many
    # starts (the same stream) gives it
    robot = robots["panda"]
    far = np.array([1.5, 0.3, 0.6])
    res = kinik.solve(robot, far, q0=robot.neutral(), restarts=10**9, max_iter=20, timeout=0.05, backend="compiled")
    assert not res.success and "timeout" in res.message and 1 <= res.starts < 10**9
    same = kinik.solve(robot, far, q0=robot.neutral(), restarts=res.starts - 1, max_iter=20, backend="compiled")
    assert same.starts == res.starts and same.iterations_total == res.iterations_total
    np.testing.assert_array_equal(same.q, res.q)
    reachable = robot.fk(robot.random_configuration(22))  # a solve that converges is not cut short
    ok = kinik.solve(robot, reachable, timeout=10.0, backend="compiled")
    assert ok.success and "timeout" not in ok.message


@pytest.mark.parametrize("where, status", [((0.0, 0.0, 0.0), "CHECK"), ((5.0, 0.0, 0.0), "over")],
                         ids=["an obstacle at the answer", "an obstacle far away"])
def test_a_converged_start_the_covers_cannot_clear_goes_back_for_the_exact_check(where, status):
    """With a Clear, a converged start is handed back (status CHECK, out.bound the covers' bounds) unless
    the covers prove every pair clear by the margin; then the solve is over as without one."""
    from kinik.kernel.rules import CHECK

    robot = kinik.load("panda")
    arm = kernel_arm(robot, robot.frame_id(None))
    T = robot.fk(robot.neutral()).homogeneous.copy()
    centre = T[:3, 3] + np.array(where)
    scene = kinik.Scene([kinik.Sphere(0.05, centre)])
    model = robot._collision_model(scene, False)
    clear, _ = model.kernel_clear(arm.chain.path)
    out = records.out(robot.nq, 0, 0, len(model.pairs))
    result = solve_entry(np.zeros(8, dtype=np.int64),
                         *records.entry_arguments(arm.arm, arm.table(),
                                                  records.problem(T, np.zeros((0, 4)), np.zeros(robot.nq), clear, 0.01),
                                                  records.options(RESIDUAL_CODES["pose"], 0, True, True, 1e-6, 50, 5, 0,
                                                                  False), out))
    assert result[1]  # (the start converged)
    exact = min(robot.distance(out.q, scene, self_collision=False).distance, np.inf)
    if status == "CHECK":
        assert result[0] == CHECK and out.bound.min() < 0.01 and exact < 0.01
        assert out.bound.min() <= exact + 1e-9  # (the least bound: below the smallest exact distance)
    else:
        assert result[0] == 1 and out.bound.min() >= 0.01 and exact >= 0.01
