"""kinik.kernel.handoff: the baton that lets a solving thread take the GIL back without a sleep.

The baton is a hint: these tests check what each step does to it, that the spin is bounded and
ends as soon as another thread enters a kernel call, and that solving through it changes nothing.
"""

import threading

import numpy as np
import pytest

import kinik
from kinik.kernel.arm import kernel_arm
from kinik.kernel.handoff import BATON, SPIN, enter, leave, solve_handing_off
from kinik.kernel.solve import out_size, solve_packed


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


def test_solving_through_the_baton_gives_solve_packed_s_answer(panda_arm):
    robot, arm = panda_arm
    model_i, model_f, tab = arm.packed(True)
    T = robot.fk(robot.neutral() + 0.3).homogeneous
    planes, q0 = np.zeros((0, 4)), np.zeros(robot.nq)
    outs, results = [], []
    for call in (lambda *a: solve_handing_off(fresh_baton(), SPIN, *a), solve_packed):
        out = np.full(out_size(robot.nq, 0, 1), np.nan)
        results.append(call(model_i, model_f, tab, T, planes, q0, out, 1, 0, True, True, 1e-6, 100, 20, 0, False, 0,
                            21))
        outs.append(out)
    assert results[0] == results[1] and results[0][1]  # converged, the same info
    assert np.array_equal(outs[0], outs[1], equal_nan=True)


def test_kinik_solve_hands_the_baton_back_when_done(panda_arm):
    robot, _ = panda_arm
    kinik.solve(robot, robot.fk(robot.neutral() + 0.2))
    assert BATON[0] == 1 and BATON[1] == 0  # left "in Python", nobody spinning
