"""The clearance goal (kinik.clearance, the Pinocchio path's; kernel.clearance is compared with it through
solves in test_solvers_scene.py): phi = 1/2 |G|^2 over the sphere pairs inside margin + CLEAR_EXTRA, its
rows' Jacobian G2 checked by central differences of phi (grad phi = G2^T G, phi being C^1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.kernel.rules import CLEAR_EXTRA


def _cell():
    T = np.eye(4)
    T[:3, 3] = (0.45, 0.1, 0.35)
    return kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.05, name="table"), kinik.Box((0.3, 0.4, 0.1), T, name="box"),
                        kinik.Sphere(0.12, (0.0, 0.35, 0.55), name="ball")])


@pytest.fixture(scope="module")
def goal(panda):
    model = panda._collision_model(_cell(), True)
    return model.clearance(panda.frame_id(), 0.02)


@pytest.fixture(scope="module")
def crowded(panda, goal):
    """Five configurations with several sphere pairs inside reach (the rows to check)."""
    found = []
    for q in panda.random_configurations(200, 11):
        if goal.value(q) > 0 and len(goal.rows(q, np.zeros(panda.nv, bool))[0]) >= 3:
            found.append(q)
            if len(found) == 5:
                return found
    pytest.fail("fewer than five crowded configurations")


def test_phi_is_half_the_squared_rows_and_every_row_is_inside_reach(panda, goal, crowded):
    for q in crowded:
        G, G2 = goal.rows(q, np.zeros(panda.nv, bool))
        assert G.shape == (G2.shape[0],) and G2.shape[1] == panda.nv
        assert (G > 0).all() and (G <= goal.reach + 1.0).all()
        assert goal.value(q) == pytest.approx(0.5 * float(G @ G), rel=1e-12)
        assert goal.reach == pytest.approx(0.02 + CLEAR_EXTRA)


def test_the_rows_jacobian_is_phi_s_gradient_by_finite_differences(panda, goal, crowded):
    h = 1e-6
    for q in crowded:
        G, G2 = goal.rows(q, np.zeros(panda.nv, bool))
        fd = np.array([(goal.value(pin.integrate(panda.model, q, h * e)) - goal.value(pin.integrate(panda.model, q, -h * e)))
                       / (2 * h) for e in np.eye(panda.nv)])
        np.testing.assert_allclose(G2.T @ G, fd, atol=1e-6)


def test_held_joints_have_no_column(panda, goal, crowded):
    q = crowded[0]
    held = np.zeros(panda.nv, bool)
    held[[1, 3]] = True
    G, G2 = goal.rows(q, held)
    free = goal.rows(q, np.zeros(panda.nv, bool))[1]
    assert (G2[:, held] == 0).all() and np.array_equal(G2[:, ~held], free[:, ~held]) and np.abs(free[:, held]).max() > 0


def test_clear_by_the_extra_is_phi_zero(panda):
    """Far from every obstacle and with no self pair inside reach: no row, phi 0."""
    model = panda._collision_model(kinik.Scene([kinik.Sphere(0.05, (3.0, 0.0, 0.0))]), False)
    goal = model.clearance(panda.frame_id(), 0.0)
    G, G2 = goal.rows(panda.neutral(), np.zeros(panda.nv, bool))
    assert G.size == 0 and G2.shape == (0, panda.nv) and goal.value(panda.neutral()) == 0.0


def test_the_rows_jacobian_through_odd_joints_is_phi_s_gradient(odd_arm):
    """A continuous joint (q holds its cos and sin), a prismatic one, tilted axes: central differences of phi
    along each velocity direction (pin.integrate) against G2^T G."""
    robot = odd_arm
    scene = kinik.Scene([kinik.Sphere(0.08, (0.1, 0.1, 0.5), name="ball"), kinik.HalfSpace((0, 0, 1), 0.3)])
    goal = robot._collision_model(scene, False).clearance(robot.frame_id(), 0.02)
    checked, h = 0, 1e-6
    for q in robot.random_configurations(60, 5):
        G, G2 = goal.rows(q, np.zeros(robot.nv, bool))
        if G.size == 0:
            continue
        fd = np.array([(goal.value(pin.integrate(robot.model, q, h * e)) - goal.value(pin.integrate(robot.model, q, -h * e)))
                       / (2 * h) for e in np.eye(robot.nv)])
        np.testing.assert_allclose(G2.T @ G, fd, atol=1e-6)
        checked += 1
    assert checked >= 5
