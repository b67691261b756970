"""The kernel's plain Levenberg-Marquardt loop (kinik.kernel.lm): its evaluation against kinik's Pinocchio
residuals, and its starts against the Pinocchio path's, restarts and abandonment included."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import kinik
from kinik.kernel import lm
from kinik.kernel.chain import build_chain, random_q
from kinik.kernel.rules import RESIDUAL_CODES
from kinik.residuals import RESIDUALS

# an unaligned continuous joint, a prismatic joint, an unaligned revolute joint, a tool offset and a side
# branch that does not move the tool
URDF = (Path(__file__).parent / "odd_axes.urdf").read_text()  # (tests/test_kernel_kinematics.py's robot)


@pytest.fixture(scope="module")
def robots():
    return {"kinova_j2n6s300": kinik.load("kinova_j2n6s300"), "panda": kinik.load("panda"),
            "kinova": kinik.load("kinova"), "odd_axes": kinik.load_urdf_string(URDF, ee="tool", name="odd_axes")}


@pytest.mark.parametrize("residual", list(RESIDUALS))
@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda", "kinova", "odd_axes"])
def test_evaluate_is_the_residual_and_lm_jacobian_of_kinik_residuals(robots, name, residual):
    # T = FK and J = the Pinocchio path's LM Jacobian (pose: J_local; position, matrix: dF/dq) to 1e-12;
    # F too, but log6 turns the FKs' rounding (1e-16) into up to ~2e-12 near a half turn: 1e-11 there
    robot = robots[name]
    c = build_chain(robot.model, robot.frame_id())
    rng = np.random.default_rng(4)
    n_res = {"position": 3, "pose": 6, "matrix": 12}[residual]
    for _ in range(4):
        q, q_target = random_q(c, rng), random_q(c, rng)
        target = robot.fk(q_target)
        aim = target.translation.copy() if residual == "position" else target
        F, J_ref = RESIDUALS[residual](robot, aim).evaluate(q, exact=False)
        n = max(len(c.path), 1)
        T, r, J = np.full((4, 4), np.nan), np.full(n_res, np.nan), np.zeros((n_res, c.nv))
        lm.evaluate(c.kind, c.axis, c.placement, c.iq, c.iv, c.path, c.tool, RESIDUAL_CODES[residual],
                    target.homogeneous, q, np.empty((n, 2)), np.empty((n, 6)), T, r, J)
        np.testing.assert_allclose(T, robot.fk(q).homogeneous, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r, F, rtol=0, atol=1e-11 if residual == "pose" else 1e-12)
        np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda"])
def test_default_solves_take_the_pinocchio_paths_starts(robots, name):
    # seeded, with restarts: the table's candidates, starts abandoned after two increases, shorter
    # patience while restarts remain, random starts: the same starts, iterations and answer on both paths
    robot = robots[name]
    rng = np.random.default_rng(11)
    hard = 0
    for _ in range(40):
        target = robot.fk(robot.random_configuration(rng))
        fast = kinik.solve(robot, target, backend="compiled", max_iter=30)
        ref = kinik.solve(robot, target, backend="pinocchio", max_iter=30)
        assert (fast.success, fast.starts, fast.iterations_total, fast.message) == (
            ref.success, ref.starts, ref.iterations_total, ref.message)
        np.testing.assert_allclose(fast.q, ref.q, atol=1e-9, rtol=0)
        hard += fast.starts > 1
    assert hard >= 1  # (some target needed another start: the restart rules were exercised)


def test_a_start_on_a_limit_freezes_the_joints_pushed_outward(robots):
    # a start with joints on their limits and a target beyond them: the frozen steps match the Pinocchio path's
    robot = robots["panda"]
    q0 = robot.lower.copy()
    q0[1::2] = robot.upper[1::2]
    target = robot.fk(robot.random_configuration(8))
    opts = dict(q0=q0, restarts=0, max_iter=12, record_path=True)
    fast = kinik.solve(robot, target, backend="compiled", **opts)
    ref = kinik.solve(robot, target, backend="pinocchio", **opts)
    k = min(6, len(ref.path))
    np.testing.assert_allclose(fast.path[:k], ref.path[:k], atol=1e-9, rtol=0)
    on_limit = np.isclose(fast.path[1], robot.lower) | np.isclose(fast.path[1], robot.upper)
    assert on_limit.any()  # (a joint stayed on its limit: the freeze ran)
