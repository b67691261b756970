"""kinik.compiled: the kernel made ready in the background. While the solve entry compiles for the first
time (over a minute on a fresh machine), `kinik.solve` answers on the Pinocchio path; once it is ready,
on the kernel. A compile is simulated here by holding the warm-up thread before its call (the entry
itself is compiled once for the whole suite)."""

from __future__ import annotations

import io
import os
import sys
import threading
from contextlib import redirect_stderr
from types import SimpleNamespace

import numpy as np
import pytest

import kinik
from kinik import compiled
from kinik.kernel import records
from kinik.kernel.entries import solve as solve_entry


@pytest.fixture(scope="module")
def robots():
    return {"panda": kinik.load("panda")}


@pytest.fixture
def held(monkeypatch):
    """A fresh warm-up whose thread says it compiles, then waits for `release` before its real call."""
    release = threading.Event()
    warm = compiled._WarmUp()
    real_run = compiled._WarmUp._run

    def run(self, *example):
        self.compiling.set()
        release.wait(60)
        real_run(self, *example)

    monkeypatch.setattr(compiled._WarmUp, "_run", run)
    monkeypatch.setattr(compiled, "_warm_up", warm)
    yield SimpleNamespace(warm=warm, release=release)
    release.set()
    warm.wait(60)


def _fresh(robots, name="panda"):
    """A robot of its own (so its KernelArm has found no call yet), and a reachable target of it."""
    robot = robots[name].with_limits()
    return robot, robot.fk(robot.random_configuration(7)).homogeneous.copy()


def _fk_error(robot, q, T):
    """The largest entry of |FK(q) - T|, inf where q leaves the joint limits."""
    if np.any(q < robot.lower - 1e-12) or np.any(q > robot.upper + 1e-12):
        return np.inf
    return np.abs(robot.fk(q).homogeneous - T).max()


def test_while_the_kernel_compiles_solves_run_on_the_pinocchio_path(robots, held):
    robot, T = _fresh(robots)
    kinik.solve(robots["panda"], T, backend="compiled")  # (the entry compiled in this process already)
    res = kinik.solve(robot, T)
    assert res.backend == "pinocchio" and res.success and _fk_error(robot, res.q, T) < 1e-5
    assert not held.warm.done.is_set()
    # the same answer the Pinocchio path gives when asked for
    same = kinik.solve(robot, T, backend="pinocchio")
    np.testing.assert_allclose(res.q, same.q, atol=1e-12)
    # a solve that asks for the kernel does not fall back
    assert kinik.solve(robot, T, backend="compiled").backend == "compiled"


def test_once_the_kernel_is_ready_solves_run_on_it(robots, held):
    robot, T = _fresh(robots)
    assert kinik.solve(robot, T).backend == "pinocchio"
    held.release.set()
    assert compiled.wait_for_kernel(60)
    res = kinik.solve(robot, T)
    assert res.backend == "compiled" and res.success and _fk_error(robot, res.q, T) < 1e-5


def test_the_wait_and_the_setup_are_not_counted_as_the_solve_s_time(robots, held):
    robot, T = _fresh(robots)
    res = kinik.solve(robot, T)  # builds the arm, starts the warm-up, reads or builds the seed table
    assert res.backend == "pinocchio" and res.setup_time > 0.0
    # a later solve has nothing to set up
    assert kinik.solve(robot, T).setup_time == 0.0


def test_a_failed_warm_up_is_raised_by_the_call_that_needs_the_kernel(robots, monkeypatch):
    warm = compiled._WarmUp()
    monkeypatch.setattr(compiled, "_warm_up", warm)

    def run(self, *example):
        try:
            raise RuntimeError("simulated compile failure")
        except RuntimeError as err:
            self.error = err
        finally:
            self.done.set()

    monkeypatch.setattr(compiled._WarmUp, "_run", run)
    robot, T = _fresh(robots)
    arm = compiled.kernel_arm(robot, robot.frame_id())
    assert arm.ready()  # (over: the caller's own call into the entry then compiles or raises)
    assert warm.error is not None
    assert kinik.solve(robot, T).backend == "compiled"  # (here the entry is compiled: it runs)


def test_the_compile_notice_says_what_compiles_and_that_solves_go_on_meanwhile(monkeypatch):
    warm = compiled._WarmUp()
    monkeypatch.setattr(compiled, "_warm_up", warm)
    monkeypatch.setattr(compiled, "_announced", set())
    notice, err = compiled._CompileNotice(), io.StringIO()

    def start():
        with redirect_stderr(err):
            notice.on_start(SimpleNamespace(data={"dispatcher": solve_entry}))

    thread = threading.Thread(target=start, name=compiled._WARM_UP_THREAD)
    thread.start()
    thread.join()
    assert warm.compiling.is_set()
    line = err.getvalue()
    assert "compiling the IK kernel" in line and "Pinocchio path meanwhile" in line and "kinik compile" in line
    start()  # once only
    assert err.getvalue() == line
    from kinik.kernel.targets import rigid_transform

    with redirect_stderr(err):  # (a small kernel: kinik compile times it, the notice is silent)
        notice.on_start(SimpleNamespace(data={"dispatcher": rigid_transform}))
    assert err.getvalue() == line and rigid_transform in compiled._WHAT
    # a record's maker the warm-up compiles before the entry (the workspace's): solves do not wait for it either
    other = compiled._WarmUp()
    monkeypatch.setattr(compiled, "_warm_up", other)

    def start_maker():
        with redirect_stderr(err):
            notice.on_start(SimpleNamespace(data={"dispatcher": records.work}))

    thread = threading.Thread(target=start_maker, name=compiled._WARM_UP_THREAD)
    thread.start()
    thread.join()
    assert other.compiling.is_set() and err.getvalue() == line


def test_wait_for_kernel_returns_at_once_when_nothing_was_started(monkeypatch):
    monkeypatch.setattr(compiled, "_warm_up", compiled._WarmUp())
    assert compiled.wait_for_kernel(0.0)


def test_the_step_rules_are_compiled_ahead_for_the_types_the_solve_entry_hands_them(kinova):
    """compile_kernels compiles each step rule for `_step_types` (the planes' in the second process), and the
    solve entry then loads it only if its loop passes the same types: a workspace made on the robot's own
    seed table (the entry's) must have the type of the one made on an empty table (_step_types')."""
    from numba import typeof

    arm = compiled.kernel_arm_for(kinova, None)
    problem, opts, out = arm._example(seeded=True)
    ws = records.work(arm.arm, arm.table(), problem, opts, out)
    assert arm.table().q.shape[0] > 0
    assert compiled._step_types(arm)[:3] == (typeof(arm.arm), typeof(opts), typeof(ws))


def test_compile_kernels_makes_every_kernel_ready_in_one_process_or_two(monkeypatch):
    """`kinik compile`: every entry, and the helpers Python calls, compiled or loaded, whether a second process
    takes part of the work (parallel: the step rules first, each process some, then kernels besides the solve
    entry) or not; the same kernels either way. A process that has run it once starts no second process
    again (numba's disk cache holds what that one compiled)."""
    from kinik.compiled import _WHAT, compile_kernels

    here = compile_kernels(parallel=False)
    monkeypatch.setattr(compiled, "_compiled_once", [])  # (as in a fresh process)
    spawned = []
    popen = compiled.subprocess.Popen
    monkeypatch.setattr(compiled.subprocess, "Popen", lambda *a, **k: spawned.append(a) or popen(*a, **k))
    two = compile_kernels(parallel=True)
    again = compile_kernels(parallel=True)
    rules = {compiled._HERE_RULES, compiled._HELPER_RULES} if spawned else set()
    assert set(here) == set(again) == set(_WHAT.values())
    assert set(two) == set(_WHAT.values()) | rules
    assert all(s >= 0 for s in [*here.values(), *two.values(), *again.values()])
    assert len(spawned) == (1 if (os.cpu_count() or 1) > 1 else 0)


def test_compile_kernels_does_the_helper_s_part_itself_when_the_helper_dies(monkeypatch):
    """A second process that ends at once (it crashed, or printed nothing of ours) leaves compile_kernels to
    make every kernel ready itself: the same kernels, none reported twice."""
    from kinik.compiled import _WHAT, compile_kernels

    monkeypatch.setattr(compiled, "_compiled_once", [])  # (as in a fresh process)
    popen = compiled.subprocess.Popen
    monkeypatch.setattr(compiled.subprocess, "Popen",
                        lambda args, **k: popen([sys.executable, "-c", "print('not json')"], **k))
    reported = []
    times = compile_kernels(parallel=True, report=lambda what, seconds: reported.append(what))
    assert set(_WHAT.values()) <= set(times)
    assert compiled._HELPER_RULES not in times  # (the helper compiled nothing)
    assert len(reported) == len(set(reported)) == len(times)


def test_a_start_s_info_reads_as_the_result_the_entry_returns():
    """compiled.info_result(out.info) is the tuple the solve entry returned for the same call (rules.RESULT)."""
    from kinik.kernel import records

    robot = kinik.load("panda")
    kinik.solve(robot, robot.fk(robot.neutral()).homogeneous, backend="compiled")
    arm = compiled.kernel_arm(robot, robot.frame_id())
    for seed in range(5):
        T = robot.fk(robot.random_configuration(seed)).homogeneous
        q0 = robot.random_configuration(seed + 10)
        _, problem, opts, out = arm._single_start(T, 1e-6, 3 + seed)  # (some converge, some stop at max_iter)
        problem.q0[:] = q0
        result = arm.call(solve_entry)(compiled.BATON,
                                       *records.entry_arguments(arm.arm, arm._no_table, problem, opts, out))
        assert compiled.info_result(out.info) == result
        assert [type(v) for v in compiled.info_result(out.info)] == [type(v) for v in result]


def _kernel_dispatchers() -> dict:
    """Every compiled function of kinik.kernel, by its qualified name."""
    from numba.core.registry import CPUDispatcher

    found = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("kinik.kernel."):
            for attr, obj in vars(module).items():
                if isinstance(obj, CPUDispatcher):
                    found[f"{obj.py_func.__module__}.{obj.py_func.__qualname__}"] = obj
    return found


def test_the_calls_users_make_run_the_versions_kinik_compile_made(panda):
    """numba compiles a function once per argument types: the kernels `kinik compile` makes ready (on the
    Kinova) are the ones the usual calls run on another robot (the Panda), with its read-only limits and seed
    table, every method and residual, planes, locked joints, a batch, every branch, a scene, an objective and
    a target laid out otherwise; none compiles a version of its own."""
    compiled.compile_kernels(parallel=False)
    before = {name: set(d.overloads) for name, d in _kernel_dispatchers().items()}
    rng = np.random.default_rng(3)
    Q = np.array([panda.random_configuration(rng) for _ in range(3)])
    T = panda.fk(Q[0]).homogeneous
    answers = [kinik.solve(panda, T), kinik.solve(panda, T, Q[1]), kinik.solve(panda, np.asfortranarray(T)),
               kinik.solve(panda, T, constraints=[kinik.Plane(normal=(0, 0, 1), offset=float(T[2, 3]))]),
               kinik.solve(panda, T, locked={"panda_joint7": float(Q[0][6])}),
               kinik.solve(panda, T, objective="limits"),
               kinik.solve(panda, T, scene=kinik.Scene([kinik.Sphere(0.05, (2.0, 0.0, 0.0))]), self_collision=True)]
    answers += [kinik.solve(panda, T if residual != "position" else T[:3, 3], method=method, residual=residual)
                for method in kinik.solvers.METHODS for residual in ("position", "pose", "matrix")]
    batch = kinik.solve_many(panda, np.array([panda.fk(q).homogeneous for q in Q]), workers=1)
    branches = kinik.solve_all(panda, T, timeout=0.05)
    assert all(res.success for res in answers) and batch.success.all() and len(branches) >= 1
    assert {res.backend for res in answers} == {"compiled"}
    added = {name: [str(s) for s in set(d.overloads) - before.get(name, set())]
             for name, d in _kernel_dispatchers().items()}
    assert not {name: sigs for name, sigs in added.items() if sigs}
