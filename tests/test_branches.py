"""`kinik.solve_all`: every branch found reaches the pose (checked by Pinocchio's FK here), lies within the
limits, is distinct from the others modulo whole turns, and (on the UR5, where EAIK solves analytically)
the search finds every branch EAIK finds within the limits."""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.branches import branch_distance, turned_joints

SLOW = dict(timeout=60.0, patience=96)  # (patience decides, not the clock: the same answer on any machine, even
# while the kernel compiles in the background and every start is slow)


@pytest.fixture(scope="module")
def ur5():
    return kinik.load("ur5")


def pose_error(robot, q, T) -> float:
    return float(np.linalg.norm(pin.log6(robot.fk(q).inverse() * pin.SE3(T)).vector))


def wrapped(a, b) -> float:
    """The largest joint difference, every angle modulo 2 pi (the UR5's joints are all revolute)."""
    d = (np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi
    return float(np.abs(d).max())


@pytest.mark.parametrize("seed", range(6))
def test_every_branch_reaches_the_pose_within_the_limits_and_differs_from_the_others(ur5, seed):
    q_true = ur5.random_configuration(seed)
    T = ur5.fk(q_true).homogeneous
    sols = kinik.solve_all(ur5, T, **SLOW)
    assert 1 <= len(sols) <= 8  # (a 6R arm of this kind has at most 8)
    for i, q in enumerate(sols.q):
        assert pose_error(ur5, q, T) < 1e-5 and ur5.within_limits(q)
        assert sols[i].success and np.array_equal(sols[i].q, q)
        for other in sols.q[:i]:
            assert wrapped(q, other) > 1e-3
    assert min(wrapped(q_true, q) for q in sols.q) < 1e-5  # (the configuration the pose came from is found)


def test_each_branch_is_the_copy_nearest_q0_and_the_nearest_comes_first(ur5):
    T = ur5.fk(ur5.random_configuration(11)).homogeneous
    q0 = ur5.random_configuration(12)
    sols = kinik.solve_all(ur5, T, q0=q0, **SLOW)
    distances = [np.abs(q - q0).max() for q in sols.q]
    assert distances == sorted(distances)
    for q in sols.q:
        for j in range(ur5.nq):  # no whole-turn shift of one angle within the limits is nearer q0
            for k in (-1, 1):
                a = q[j] + k * 2 * math.pi
                if ur5.lower[j] <= a <= ur5.upper[j]:
                    assert abs(a - q0[j]) >= abs(q[j] - q0[j]) - 1e-12


def test_turns_lists_every_copy_within_the_limits(ur5):
    T = ur5.fk(ur5.random_configuration(13)).homogeneous
    one = kinik.solve_all(ur5, T, **SLOW)
    every = kinik.solve_all(ur5, T, turns=True, **SLOW)
    assert len(every) > len(one)
    for q in every.q:
        assert ur5.within_limits(q) and pose_error(ur5, q, T) < 1e-5
        assert min(wrapped(q, p) for p in one.q) < 1e-9  # (a copy of a branch found)
    # each branch's copies: every angle's shifts by 2 pi within the limits (+-2 pi joints: 2 copies each,
    # the elbow's +-pi: 1), so 2^5 per branch where no angle sits exactly on +-pi
    assert len(every) <= 32 * len(one)


def test_max_solutions_stops_the_search(ur5):
    T = ur5.fk(ur5.random_configuration(14)).homogeneous
    assert len(kinik.solve_all(ur5, T, max_solutions=2, **SLOW)) == 2


def test_the_papers_arm_has_several_branches_though_its_wrist_is_not_spherical():
    robot = kinik.load("kinova_j2n6s300")
    T = robot.fk(robot.random_configuration(3)).homogeneous
    sols = kinik.solve_all(robot, T, **SLOW)
    assert len(sols) >= 2
    turn = turned_joints(robot)
    for i, q in enumerate(sols.q):
        assert pose_error(robot, q, T) < 1e-5 and robot.within_limits(q)
        assert i == 0 or branch_distance(robot, q, sols.q[:i], turn).min() > 1e-3


@pytest.mark.parametrize("seed", range(10))
def test_every_branch_eaik_finds_within_the_limits_is_found(ur5, seed):
    eaik = pytest.importorskip("eaik.IK_URDF")
    from bench.branches import eaik_urdf_robot
    from kinik.loading import ERD_ROBOTS, erd_share_dir

    bot = eaik_urdf_robot(eaik.UrdfRobot, erd_share_dir(), ERD_ROBOTS["ur5"].urdf)
    q = ur5.random_configuration(1000 + seed)
    offset = np.linalg.inv(bot.fwdKin(q)) @ ur5.fk(q).homogeneous  # (EAIK's end frame is not tool0)
    T = ur5.fk(q).homogeneous
    theirs = [x for x in bot.IK(T @ np.linalg.inv(offset)).Q
              if ur5.within_limits(x) and pose_error(ur5, x, T) < 1e-6]
    ours = kinik.solve_all(ur5, T, **SLOW)
    assert theirs
    for x in theirs:
        assert min(wrapped(x, y) for y in ours.q) < 1e-3  # (the separation: near a singularity a pose within
        #                                                      tol leaves the angles less well pinned)


def test_q0_by_position_and_no_timeout_search_as_by_keyword_and_patience_alone_ends_it(ur5):
    """solve_all(robot, T, q0) as solve(robot, T, q0); timeout=None: no clock, the patience ends the search."""
    T = ur5.fk(ur5.random_configuration(11)).homogeneous
    q0 = ur5.random_configuration(12)
    options = {k: v for k, v in SLOW.items() if k != "timeout"}
    by_position = kinik.solve_all(ur5, T, q0, timeout=None, **options)
    by_keyword = kinik.solve_all(ur5, T, q0=q0, timeout=None, **options)
    assert len(by_position) >= 1
    np.testing.assert_array_equal(by_position.q, by_keyword.q)
    for q in by_position.q:
        assert pose_error(ur5, q, T) < 1e-5 and ur5.within_limits(q)


@pytest.mark.parametrize("bad, match", [
    (dict(timeout=-1.0), "timeout"), (dict(separation=0.0), "separation"), (dict(max_solutions=0), "max_solutions"),
    (dict(turns="yes"), "turns"), (dict(patience=True), "patience"), (dict(q0=[0.0] * 3), "q0"),
    (dict(rng="seven"), "rng"),
])
def test_bad_options_are_refused(ur5, bad, match):
    with pytest.raises(kinik.KinikError, match=match):
        kinik.solve_all(ur5, ur5.fk(ur5.neutral()).homogeneous, **bad)


def test_a_position_target_is_refused_saying_why(ur5):
    with pytest.raises(kinik.InvalidInputError, match="continuum"):
        kinik.solve_all(ur5, (0.3, 0.1, 0.4))


def test_the_first_search_on_a_robot_is_not_cut_short_by_its_seed_table():
    """The seed table is built (or read) before the clock starts, as solve's timeout does."""
    robot = kinik.load("ur5").with_limits()  # (a new Robot: its own seed table)
    T = robot.fk(robot.random_configuration(21)).homogeneous
    sols = kinik.solve_all(robot, T, timeout=0.5)
    assert len(sols) >= 1 and sols.starts >= 1


# ----------------------------------------------------------------------------- solve(..., prefer="nearest")
def test_prefer_nearest_returns_the_branch_nearest_the_current_configuration(ur5):
    rng = np.random.default_rng(21)
    for _ in range(4):
        q_now = ur5.random_configuration(rng)
        T = ur5.fk(ur5.random_configuration(rng)).homogeneous  # (another branch's pose: q_now is far from it)
        res = kinik.solve(ur5, T, q0=q_now, prefer="nearest", timeout=60.0)
        sols = kinik.solve_all(ur5, T, q0=q_now, **SLOW)
        assert res.success and pose_error(ur5, res.q, T) < 1e-6 and ur5.within_limits(res.q)
        nearest = min(float(np.abs(q - q_now).max()) for q in sols.q)
        assert float(np.abs(res.q - q_now).max()) <= nearest + 1e-6
        assert res.starts > 1


def test_prefer_nearest_follows_a_small_move(ur5):
    rng = np.random.default_rng(22)
    q_now = ur5.random_configuration(rng)
    T = ur5.fk(q_now + rng.normal(0.0, 0.02, ur5.nq)).homogeneous
    res = kinik.solve(ur5, T, q0=q_now, prefer="nearest")
    assert res.success and float(np.abs(res.q - q_now).max()) < 0.2


@pytest.mark.parametrize("options, words", [
    (dict(), "give q0"),
    (dict(q0=np.zeros(6), prefer="closest"), "nearest"),
    (dict(q0=np.zeros(6), weights=(1, 1, 1, 1, 1, 0)), "does not take weights"),
    (dict(q0=np.zeros(6), method="newton"), "method='newton'"),
])
def test_prefer_nearest_refuses_what_it_cannot_search(ur5, options, words):
    T = ur5.fk(ur5.random_configuration(23)).homogeneous
    options = {"prefer": "nearest", **options}
    with pytest.raises(kinik.KinikError, match=words):
        kinik.solve(ur5, T, **options)
    with pytest.raises(kinik.InvalidInputError, match="needs a pose"):
        kinik.solve(ur5, T[:3, 3], q0=np.zeros(6), prefer="nearest")


def test_prefer_nearest_skips_the_branches_in_collision(ur5):
    rng = np.random.default_rng(24)
    q_now = ur5.random_configuration(rng)
    T = ur5.fk(ur5.random_configuration(rng)).homogeneous
    free = kinik.solve(ur5, T, q0=q_now, prefer="nearest", timeout=60.0)
    # a ball on the nearest branch's elbow: that branch is now in collision
    scene = kinik.Scene([kinik.Sphere(0.05, ur5.fk(free.q, frame="forearm_link").translation)])
    assert ur5.in_collision(free.q, scene)
    res = kinik.solve(ur5, T, q0=q_now, prefer="nearest", timeout=60.0, scene=scene)
    assert not res.success or not ur5.in_collision(res.q, scene)
    assert float(np.abs(res.q - free.q).max()) > 1e-3


def test_solve_all_many_gives_each_pose_solve_all_s_answer(ur5):
    rng = np.random.default_rng(25)
    poses = np.array([ur5.fk(ur5.random_configuration(rng)).homogeneous for _ in range(5)])
    q_now = ur5.random_configuration(rng)
    many = kinik.solve_all_many(ur5, poses, q0=q_now, workers=2, **SLOW)
    assert len(many) == len(poses)
    for sols, T in zip(many, poses):
        alone = kinik.solve_all(ur5, T, q0=q_now, **SLOW)
        np.testing.assert_array_equal(sols.q, alone.q)
        assert all(pose_error(ur5, q, T) < 1e-6 for q in sols.q)
    with pytest.raises(kinik.InvalidInputError, match="needs poses"):
        kinik.solve_all_many(ur5, poses[:, :3, 3])
    with pytest.raises(kinik.InvalidInputError, match="q0"):
        kinik.solve_all_many(ur5, poses, q0=np.zeros((2, 6)))


def test_the_compiled_gap_is_the_smallest_branch_distance(ur5):
    from kinik.kernel.turns import nearest_gap

    rng = np.random.default_rng(26)
    turn = turned_joints(ur5)
    wrapped = np.zeros(ur5.nv, dtype=np.bool_)
    wrapped[turn[:, 0]] = True
    for k in (1, 3, 8):
        found = rng.uniform(-8, 8, (10, ur5.nq))
        q = rng.uniform(-8, 8, ur5.nq)
        assert nearest_gap(q, found, k, wrapped) == pytest.approx(branch_distance(ur5, q, found[:k], turn).min(), abs=1e-12)


def test_the_copy_kept_is_the_one_nearest_the_reference_within_the_limits(ur5):
    """nearest_copy against every whole-turn shift of each angle (brute force, -3..3 turns): the same angle
    modulo 2 pi, within the limits, and no shift within the limits nearer the reference."""
    from kinik.branches import nearest_copy

    rng = np.random.default_rng(4)
    turn = turned_joints(ur5)
    for _ in range(200):
        q = ur5.random_configuration(rng)
        q[turn[:, 1]] += 2 * math.pi * rng.integers(-1, 2, len(turn))  # (some outside the limits: +-2 pi)
        reference = ur5.random_configuration(rng)
        got = nearest_copy(ur5, q, reference, turn)
        assert wrapped(got, q) < 1e-12
        for iq in turn[:, 1]:
            lo, hi = ur5.lower[iq], ur5.upper[iq]
            copies = [q[iq] + k * 2 * math.pi for k in range(-3, 4)]
            inside = [a for a in copies if lo - 1e-12 <= a <= hi + 1e-12]
            assert lo <= got[iq] <= hi
            assert abs(got[iq] - reference[iq]) <= min(abs(a - reference[iq]) for a in inside) + 1e-12


@pytest.mark.parametrize("name, n, options", [
    ("ur5", 40, dict(patience=48)),
    ("ur5", 10, dict(patience=8, max_solutions=3)),
    ("kinova_j2n6s300", 10, dict(patience=24)),
    ("panda", 3, dict(patience=3)),  # (a redundant arm: dozens of answers, past the first rows kept for them)
    ("ur5", 2, dict(patience=400, rng=None)),  # (past the 256 clusters: random starts, seed 0's by default)
])
def test_the_kernel_search_takes_the_python_search_s_starts_and_finds_the_same_branches(name, n, options):
    """kernel.entries.search_branches against branches.search with the kernel's single starts: the same starts
    in the same order (reflections, clusters, random draws), so the same branches bit for bit, and as many starts."""
    from kinik.branches import compiled_search, kernel_single_start, search

    robot = kinik.load(name)
    kinik.solve(robot, robot.fk(robot.neutral()).homogeneous, backend="compiled")  # (the kernel ready)
    rng = np.random.default_rng(12)
    reference = 0.5 * (robot.lower + robot.upper)
    options = {"rng": 5, **options}
    for _ in range(n):
        T = robot.fk(robot.random_configuration(rng)).homogeneous
        single = kernel_single_start(robot, T, 1e-6, None)
        kernel = compiled_search(robot, T, 1e-6, reference, timeout=60.0, separation=1e-3, **options)
        python = search(robot, T, single, reference, timeout=60.0, separation=1e-3, **options)
        assert kernel is not None and kernel[1] == python[1] and len(kernel[0]) == len(python[0]) == len(kernel[2])
        if options["patience"] > robot.seed_table().n_clusters:
            assert kernel[1] > robot.seed_table().n_clusters  # (the random starts were reached)
        for a, b in zip(kernel[0], python[0]):
            np.testing.assert_array_equal(a, b)


def test_the_kernel_s_copies_and_reflections_are_the_python_ones(ur5):
    """kernel.turns.nearest_copy and reflections against kinik.branches' (angles on the limits and at -pi/2,
    where a half turn is the negation, included)."""
    from kinik.branches import _reflections, nearest_copy
    from kinik.kernel import turns

    rng = np.random.default_rng(8)
    turn = turned_joints(ur5)
    iq = np.ascontiguousarray(turn[:, 1], np.int64)
    for k in range(300):
        q = ur5.random_configuration(rng)
        if k % 3 == 0:
            q[rng.integers(0, ur5.nq)] = rng.choice([ur5.lower[0], ur5.upper[0], -math.pi / 2, 3 * math.pi / 2])
        reference = ur5.random_configuration(rng)
        out = np.empty(ur5.nq)
        turns.nearest_copy(q, reference, iq, ur5.lower, ur5.upper, out)
        np.testing.assert_array_equal(out, nearest_copy(ur5, q, reference, turn))
        queue = np.zeros((4 * len(iq), ur5.nq))
        tail = turns.reflections(q, iq, ur5.lower, ur5.upper, queue, 1)  # (appended after a row already there)
        expected = _reflections(ur5, q, turn)
        assert tail == 1 + len(expected)
        np.testing.assert_array_equal(queue[1:tail], np.array(expected).reshape(-1, ur5.nq))


def test_each_branch_s_result_states_its_own_errors(ur5):
    """The IKResult of each branch (the kernel's, of the start that found it) against Pinocchio at its q: the
    position error (m), the orientation error (rad) and |log6| within 1e-9; converged, within tol."""
    rng = np.random.default_rng(21)
    for _ in range(10):
        T = ur5.fk(ur5.random_configuration(rng))
        sols = kinik.solve_all(ur5, T, **SLOW)
        for res, q in zip(sols, sols.q):
            np.testing.assert_array_equal(res.q, q)
            M = ur5.fk(q)
            assert res.success and res.backend == "compiled" and res.error < 1e-6
            assert res.position_error == pytest.approx(np.linalg.norm(M.translation - T.translation), abs=1e-9)
            assert res.orientation_error == pytest.approx(np.linalg.norm(pin.log3(M.rotation.T @ T.rotation)), abs=1e-9)
            assert res.error == pytest.approx(pose_error(ur5, q, T.homogeneous), abs=1e-9)


def test_loading_the_search_s_kernel_is_not_on_the_search_s_clock(ur5, monkeypatch):
    """A process's first solve_all finds (or loads) the kernel search's entry before its timeout starts: a slow
    load (here 0.75 s, more than the call's 0.5 s timeout) leaves the answer that of a later call. (A timeout
    the search never reaches, busy as the machine may be: it ends by its patience, as the later call does.)"""
    from kinik import compiled

    T = ur5.fk(ur5.random_configuration(3)).homogeneous
    kinik.solve_all(ur5, T, timeout=0.5)
    later = kinik.solve_all(ur5, T, timeout=0.5)  # (the entry found: what any later call gives)
    fresh = kinik.load("ur5")  # (its own caches: the entry found again for it)
    kinik.solve(fresh, T, backend="compiled")
    direct = compiled.direct_call

    def slow(*args):
        time.sleep(0.75)
        return direct(*args)
    monkeypatch.setattr(compiled, "direct_call", slow)
    first = kinik.solve_all(fresh, T, timeout=0.5)
    assert first.starts == later.starts and len(first) == len(later)
    np.testing.assert_array_equal(first.q, later.q)
