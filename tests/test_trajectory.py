"""Trajectories (issue 5): the straight Cartesian line with warm-started IK, and joint-space interpolation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik import ConstraintError, Coordinate, FunctionConstraint, InvalidInputError, Plane

Q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])
TARGET = np.array([-0.2, 0.6, 0.4])


@pytest.fixture(scope="module")
def robot():
    return kinik.load("kinova_j2n6s300")


@pytest.fixture(scope="module")
def c(robot):
    return robot.fk(Q0).translation[1]


def on_segment(points, a, b):
    """Distance of each point from the segment a-b."""
    d = b - a
    s = np.clip((points - a) @ d / (d @ d), 0, 1)
    return np.linalg.norm(points - (a + s[:, None] * d), axis=1)


@pytest.mark.parametrize("method", ["gauss-newton", "newton", "levenberg-marquardt"])
def test_papers_line_on_the_plane(robot, c, method):
    plane = Plane(normal=(0, 1, 0), offset=c)
    traj = kinik.trajectory.line(robot, TARGET, Q0, steps=50, constraints=[plane], method=method)
    assert traj.q.shape == (51, 6) and traj.positions.shape == (51, 3) and traj.steps == 50
    assert np.array_equal(traj.q[0], Q0)  # the start is waypoint 0
    assert traj.success and traj.failed.size == 0, traj.messages
    # every waypoint obeys the constraint
    assert np.abs(traj.positions[:, 1] - c).max() < 1e-9
    assert traj.constraint_violation.max() < 1e-9
    # on the straight line from FK(q0) to the target's projection, evenly spaced
    start, end = robot.fk(Q0).translation, np.array([-0.2, c, 0.4])
    assert np.allclose(traj.positions[-1], end, atol=1e-6)
    assert on_segment(traj.positions, start, end).max() < 1e-6
    assert np.allclose(traj.targets, start + np.linspace(0, 1, 51)[:, None] * (end - start))
    assert traj.errors.max() < 1e-6
    # no jumps: each joint step is small and none far above the typical one
    assert traj.joint_steps.shape == (50,)
    assert traj.max_joint_step < 0.05
    assert traj.max_joint_step < 5 * np.median(traj.joint_steps)
    assert all(robot.within_limits(q) for q in traj.q)


def test_line_without_constraints_ends_at_the_target(robot):
    traj = kinik.trajectory.line(robot, TARGET, Q0, steps=20)
    assert traj.success and len(traj) == 21
    assert np.allclose(traj.positions[-1], TARGET, atol=1e-6)
    assert on_segment(traj.positions, robot.fk(Q0).translation, TARGET).max() < 1e-6
    assert traj.constraint_violation.max() == 0.0


def test_joint_space_interpolation_leaves_the_plane_where_the_line_does_not(robot, c):
    plane = Coordinate("y", c)
    line = kinik.trajectory.line(robot, TARGET, Q0, steps=30, constraints=[plane])
    joint = kinik.trajectory.joint(robot, Q0, line.q[-1], steps=30, constraints=[plane])
    assert joint.kind == "joint" and joint.q.shape == (31, 6)
    assert np.allclose(joint.q[0], Q0) and np.allclose(joint.q[-1], line.q[-1])
    assert np.allclose(joint.positions[[0, -1]], line.positions[[0, -1]], atol=1e-9)
    assert np.allclose(np.diff(joint.q, axis=0), (line.q[-1] - Q0) / 30)  # evenly spaced in q
    # same ends, but the joint-space path strays from the straight line and from the plane
    assert joint.deviation().max() > 0.01 and line.deviation().max() < 1e-6
    assert joint.constraint_violation.max() > 1e-3 and line.constraint_violation.max() < 1e-9


def test_unreachable_end_is_reported_not_raised(robot):
    traj = kinik.trajectory.line(robot, (-0.2, 2.5, 0.4), Q0, steps=10)  # 2.5 m away: beyond reach
    assert not traj.success
    assert traj.failed.size > 0 and traj.failed[-1] == 10
    assert 0 not in traj.failed
    good = np.setdiff1d(np.arange(11), traj.failed)
    assert traj.errors[good].max() < 1e-6  # the reachable waypoints are solved
    assert all(isinstance(m, str) and m for m in traj.messages)


def test_plane_out_of_reach_fails_every_waypoint_but_the_start_it_cannot_project(robot):
    traj = kinik.trajectory.line(robot, TARGET, Q0, steps=5, constraints=[Coordinate("y", 2.0)])
    assert not traj.success and 0 in traj.failed
    assert "infeasible" in traj.messages[0]


def test_start_off_the_plane_is_projected_first(robot, c):
    plane = Coordinate("y", c + 0.1)
    traj = kinik.trajectory.line(robot, TARGET, Q0, steps=20, constraints=[plane])
    assert traj.success, traj.messages
    assert traj.messages[0].startswith("start projected")
    assert traj.constraint_violation.max() < 1e-9
    assert np.allclose(traj.positions[0], robot.fk(Q0).translation + [0, 0.1, 0], atol=1e-6)
    assert np.allclose(traj.positions[-1], [-0.2, c + 0.1, 0.4], atol=1e-6)


def test_a_jump_larger_than_allowed_is_a_failure(robot, c):
    traj = kinik.trajectory.line(robot, TARGET, Q0, steps=10, constraints=[Coordinate("y", c)],
                                 max_joint_step=1e-3, refine=1)
    assert not traj.success
    assert any(m.startswith("jump") for m in traj.messages)
    assert np.all(traj.joint_steps[traj.failed - 1] > 1e-3)


def test_two_planes_and_a_general_constraint(robot, c):
    cons = [Coordinate("y", c), Plane(normal=(1, 0, 1), point=robot.fk(Q0).translation)]
    traj = kinik.trajectory.line(robot, TARGET, Q0, steps=20, constraints=cons)
    assert traj.success, traj.messages
    assert traj.constraint_violation.max() < 1e-9
    # a FunctionConstraint (the same plane y = c): the line's end comes from the constrained IK
    y = Coordinate("y", c).bind(robot)
    fun = FunctionConstraint(lambda q: y.value(q), lambda q: y.jacobian(q), size=1)
    traj2 = kinik.trajectory.line(robot, TARGET, Q0, steps=20, constraints=[fun])
    assert traj2.success and traj2.constraint_violation.max() < 1e-9
    assert np.allclose(traj2.positions[-1], [-0.2, c, 0.4], atol=1e-6)


def test_pose_line(robot):
    q1 = Q0 + np.array([0.2, -0.1, 0.15, 0.3, -0.2, 0.25])
    T1 = robot.fk(q1)
    traj = kinik.trajectory.line(robot, T1, Q0, steps=10, method="levenberg-marquardt")
    assert traj.success, traj.messages
    T0 = robot.fk(Q0)
    for k, q in enumerate(traj.q):
        s = k / 10
        R = T0.rotation @ pin.exp3(s * pin.log3(T0.rotation.T @ T1.rotation))
        assert np.linalg.norm(pin.log3(robot.fk(q).rotation.T @ R)) < 1e-6
    assert np.allclose(traj.positions[-1], T1.translation, atol=1e-6)


def test_bad_input(robot):
    for steps in (0, -3, 2.5, True):
        with pytest.raises(InvalidInputError, match="steps"):
            kinik.trajectory.line(robot, TARGET, Q0, steps=steps)
        with pytest.raises(InvalidInputError, match="steps"):
            kinik.trajectory.joint(robot, Q0, Q0, steps=steps)
    with pytest.raises(InvalidInputError, match="q0"):
        kinik.trajectory.line(robot, TARGET, Q0[:5])
    with pytest.raises(InvalidInputError, match="max_joint_step"):
        kinik.trajectory.line(robot, TARGET, Q0, max_joint_step=-1)
    bad = FunctionConstraint(lambda q: np.zeros(3), lambda q: np.zeros((3, 6)), size=1)
    with pytest.raises(ConstraintError, match="must return 1 value"):
        kinik.trajectory.line(robot, TARGET, Q0, constraints=[bad])


def test_the_order_before_0_2_still_works_with_a_deprecation_warning(robot):
    """line(robot, q0, target) was the order until kinik 0.1; it gives the same trajectory as
    line(robot, target, q0) for one release, with a DeprecationWarning."""
    new = kinik.trajectory.line(robot, TARGET, Q0, steps=5)
    with pytest.warns(DeprecationWarning, match=r"line\(robot, target, q0\)"):
        old = kinik.trajectory.line(robot, Q0, TARGET, steps=5)
    np.testing.assert_array_equal(old.q, new.q)
    pose = robot.fk(new.q[-1])
    with pytest.warns(DeprecationWarning, match="order"):  # a pose target is recognised too
        old_pose = kinik.trajectory.line(robot, Q0, pose, steps=3)
    np.testing.assert_array_equal(old_pose.q, kinik.trajectory.line(robot, pose, q0=Q0, steps=3).q)
    with pytest.warns(DeprecationWarning, match="passing steps by position"):  # the options, positional until 0.1
        np.testing.assert_array_equal(kinik.trajectory.line(robot, TARGET, Q0, 5).q, new.q)
    with pytest.warns(DeprecationWarning, match="passing steps by position"):
        assert kinik.trajectory.joint(robot, Q0, new.q[-1], 5).steps == 5
