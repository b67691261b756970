"""kinik.kernel.handoff: the baton that lets a solving thread take the GIL back without a sleep.

The baton is a hint: these tests check what each step does to it, that the spin is bounded and
ends as soon as another thread enters a kernel call, and that solving through it changes nothing.
"""

import threading

import numpy as np
import pytest

import kinik
from concurrent.futures import ThreadPoolExecutor

from kinik.compiled import kernel_arm
from kinik.kernel import records
from kinik.kernel.entries import solve as solve_entry
from kinik.kernel.handoff import BATON, SPIN, enter, leave


def fresh_baton():
    return np.zeros(8, dtype=np.int64)


def test_enter_clears_the_baton_and_leave_sets_it():
    b = fresh_baton()
    b[0] = 1
    enter(b)
    assert b[0] == 0
    leave(b, SPIN)  # nobody in Python: no spin
    assert b[0] == 1 and b[1] == 0


def test_a_spin_is_bounded_and_leaves_no_spinner_behind():
    b = fresh_baton()
    b[0] = 1  # another thread "in Python" that never comes back
    t = threading.Thread(target=leave, args=(b, 1000), daemon=True)  # (daemon: a regression fails, not hangs)
    t.start()
    t.join(10)
    assert not t.is_alive()
    assert b[0] == 1 and b[1] == 0


def test_only_one_thread_spins_at_a_time():
    b = fresh_baton()
    b[0], b[1] = 1, 1  # someone already spins: this call must not wait (a bound of 10^15 loads would hang)
    t = threading.Thread(target=leave, args=(b, 10**15), daemon=True)  # (daemon: a regression fails, not hangs)
    t.start()
    t.join(10)
    assert not t.is_alive()
    assert b[0] == 1 and b[1] == 1  # (the other spinner's flag is left to it)


def test_a_spinning_thread_goes_on_once_another_enters_a_kernel_call():
    b = fresh_baton()
    b[0] = 1
    t = threading.Thread(target=leave, args=(b, 10**15), daemon=True)  # (only the baton can end this spin)
    t.start()
    t.join(0.2)
    assert t.is_alive()  # still spinning: the baton is re-read every load, not once
    enter(b)
    t.join(10)
    assert not t.is_alive()
    assert b[0] == 1 and b[1] == 0


@pytest.fixture(scope="module")
def panda_arm():
    robot = kinik.load("panda")
    return robot, kernel_arm(robot, robot.frame_id(None))


def test_solving_through_any_baton_gives_the_same_answer(panda_arm):
    # the entry's answer does not depend on the baton it is handed (fresh, "another thread in Python" with a
    # spinner already waiting, or the process's): the same result tuple and the same Out, bit for bit
    robot, arm = panda_arm
    T = robot.fk(robot.neutral() + 0.3).homogeneous.copy()
    problem = records.problem(T, np.zeros((0, 4)), np.zeros(robot.nq))
    opts = records.options(1, 0, True, True, 1e-6, 100, 20, 0, False)
    busy = fresh_baton()
    busy[0], busy[1] = 1, 1  # (someone spins already: this call does not wait)
    outs, results = [], []
    for baton in (fresh_baton(), busy, BATON):
        out = records.out(robot.nq, 0, 0)
        out.q[:] = np.nan
        results.append(solve_entry(baton, *records.entry_arguments(arm.arm, arm.table(), problem, opts, out)))
        outs.append(out)
        assert baton[0] == 1  # left "in Python"
    assert results[0] == results[1] == results[2] and results[0][1]  # converged, the same info
    for out in outs[1:]:
        np.testing.assert_array_equal(out.q, outs[0].q)
        np.testing.assert_array_equal(out.info, outs[0].info)
    np.testing.assert_allclose(robot.fk(outs[0].q).homogeneous, T, atol=1e-5)


def test_threads_through_the_baton_get_the_one_thread_answers(panda_arm):
    # four threads solving at once hand the baton around: each target's answer is the one-thread answer
    robot, _ = panda_arm
    targets = [robot.fk(robot.random_configuration(600 + i)) for i in range(24)]
    one = [kinik.solve(robot, T) for T in targets]
    with ThreadPoolExecutor(4) as pool:
        many = list(pool.map(lambda T: kinik.solve(robot, T), targets * 3))
    for i, res in enumerate(many):
        ref = one[i % len(targets)]
        assert res.backend == "compiled" and (res.success, res.starts, res.message) == (ref.success, ref.starts, ref.message)
        np.testing.assert_array_equal(res.q, ref.q)
    assert BATON[1] == 0  # nobody left spinning


def test_kinik_solve_hands_the_baton_back_when_done(panda_arm):
    robot, _ = panda_arm
    kinik.solve(robot, robot.fk(robot.neutral() + 0.2))
    assert BATON[0] == 1 and BATON[1] == 0  # left "in Python", nobody spinning
