"""kinik.kernel.se3 against Pinocchio (act_inv, log3, log6, Jlog6), PoseResidual (the residual and its
Newton term), kinik.hyperdual and finite differences of Pinocchio's Jlog6 (the derivative of Jlog6)."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest
from numba import njit
from numba.core.runtime import _nrt_python as _nrt
from numba.core.runtime import rtsys

import kinik
from kinik import hyperdual as hd
from kinik.kernel import se3
from kinik.residuals import PoseResidual
from kinik.robot import frame_hessian

# rotation angles (rad): the two ends of Pinocchio's series (eps^(1/4) ~ 1.2e-4 and
# eps^(1/3) ~ 6e-6 in cos), the kernel's own series switch (theta^2 = 0.5), and both ends of [0, pi]
ANGLES = [0.0, 1e-9, 1e-5, 1e-4, 2e-4, 1e-3, 0.1, 0.7071, 0.7072, 1.0, 2.0, 3.0, 3.13, 3.14,
          np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-9, np.pi]


def pose(rng: np.random.Generator, angle: float, noise: float = 0.0) -> np.ndarray:
    """A 4x4 pose exp6([v; angle axis]) for a random axis and v ~ N(0, 1) (m), its rotation block
    optionally perturbed by `noise` (a slightly non-orthonormal R, as products of poses give)."""
    axis = rng.normal(size=3)
    M = pin.exp6(np.r_[rng.normal(size=3), angle * axis / np.linalg.norm(axis)]).homogeneous
    M[:3, :3] += noise * rng.normal(size=(3, 3))
    return M


def poses(angle: float, noises=(0.0, 1e-15, 1e-15, 1e-13)):
    """Poses of this rotation angle, one per noise level of their rotation block."""
    rng = np.random.default_rng(int(angle * 1e6) % 2**32)
    return [pose(rng, angle, noise) for noise in noises]


# -------------------------------------------------------------------- act_inv, log3, log6, Jlog6

def test_act_inv_is_pinocchios():
    rng = np.random.default_rng(0)
    out = np.empty((4, 4))
    for _ in range(20):
        A, B = pose(rng, rng.uniform(0, np.pi)), pose(rng, rng.uniform(0, np.pi))
        se3.act_inv(A, B, out)
        np.testing.assert_allclose(out, pin.SE3(A).actInv(pin.SE3(B)).homogeneous, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out, np.linalg.inv(A) @ B, rtol=0, atol=1e-14)


@pytest.mark.parametrize("angle", ANGLES)
def test_log3_log6_jlog6_are_pinocchios(angle):
    out3, out6, J = np.empty(3), np.empty(6), np.empty((6, 6))
    for M in poses(angle):
        se3.log3(np.ascontiguousarray(M[:3, :3]), out3)
        np.testing.assert_allclose(out3, pin.log3(M[:3, :3]), rtol=0, atol=1e-12)
        se3.log6(M, out6)
        np.testing.assert_allclose(out6, pin.log6(pin.SE3(M)).vector, rtol=0, atol=1e-12)
        se3.jlog6(M, J)
        np.testing.assert_allclose(J, pin.Jlog6(pin.SE3(M)), rtol=0, atol=1e-12)


def test_random_poses_are_pinocchios():
    rng = np.random.default_rng(5)
    out6, J = np.empty(6), np.empty((6, 6))
    for _ in range(300):
        M = pose(rng, rng.uniform(0, np.pi), 1e-15)
        se3.log6(M, out6)
        se3.jlog6(M, J)
        np.testing.assert_allclose(out6, pin.log6(pin.SE3(M)).vector, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, pin.Jlog6(pin.SE3(M)), rtol=0, atol=1e-12)


def test_exact_identity_and_half_turns():
    out6, J = np.empty(6), np.empty((6, 6))
    half_turns = [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]),
                  pin.exp3(np.array([1.0, 2.0, -2.0]) / 3 * np.pi)]
    for R in [np.eye(3)] + half_turns:
        M = pin.SE3(R, np.array([0.3, -0.2, 0.1])).homogeneous
        se3.log6(M, out6)
        np.testing.assert_allclose(out6, pin.log6(pin.SE3(M)).vector, rtol=0, atol=1e-12)
        se3.jlog6(M, J)
        np.testing.assert_allclose(J, pin.Jlog6(pin.SE3(M)), rtol=0, atol=1e-12)
    # a half turn: |w| = pi and exp6 maps the log back
    assert abs(np.linalg.norm(out6[3:]) - np.pi) < 1e-15
    np.testing.assert_allclose(pin.exp6(out6).homogeneous, M, atol=1e-15)


# -------------------------------------------------------------------- the pose residual

@functools.cache
def robot(name: str) -> kinik.Robot:
    return kinik.load(name)


def frame_terms(r: kinik.Robot, q: np.ndarray):
    """T (4x4), J_local (6 x nv) and H_local (6 x nv x nv, H[:, :, k] = dJ/dq_k) of the robot's frame, by Pinocchio."""
    data, fid = r.model.createData(), r.frame_id()
    pin.computeJointJacobians(r.model, data, q)
    pin.computeJointKinematicHessians(r.model, data)
    T = pin.updateFramePlacement(r.model, data, fid).homogeneous.copy()
    J = pin.getFrameJacobian(r.model, data, fid, pin.LOCAL).copy()
    return T, J, frame_hessian(r.model, data, fid, pin.LOCAL)


def targets(r: kinik.Robot, q: np.ndarray, rng: np.random.Generator):
    """Targets near T(q) (small F), a finite distance away (rotation up to 2.5 rad) and a random reachable one."""
    T = r.fk(q)
    out = [T * pin.exp6(1e-4 * rng.normal(size=6)), T * pin.exp6(1e-9 * rng.normal(size=6))]
    for angle in [0.5, 1.5, 2.5]:
        axis = rng.normal(size=3)
        out.append(T * pin.exp6(np.r_[rng.uniform(-0.3, 0.3, 3), angle * axis / np.linalg.norm(axis)]))
    return out


@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda"])
def test_pose_residual_is_pose_residual_evaluate(name):
    r = robot(name)
    rng = np.random.default_rng(1)
    r_, Jr = np.empty(6), np.empty((6, r.nv))
    for _ in range(3):
        q = r.random_configuration(rng)
        T, J, _ = frame_terms(r, q)
        for target in targets(r, q, rng) + [r.fk(r.random_configuration(rng))]:
            F, Jref = PoseResidual(r, target).evaluate(q)
            se3.pose_residual(T, target.homogeneous, J, True, r_, Jr)
            np.testing.assert_allclose(r_, F, rtol=0, atol=1e-12)
            np.testing.assert_allclose(Jr, Jref, rtol=0, atol=1e-12)
            se3.pose_residual(T, target.homogeneous, J, False, r_, Jr)  # J_lm = J_local
            np.testing.assert_allclose(r_, F, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(Jr, J)


# -------------------------------------------------------------------- the derivative of Jlog6

def central_difference(M: np.ndarray, xi: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """(Jlog6(M exp(h xi)) - Jlog6(M exp(-h xi))) / 2h, by Pinocchio."""
    M = pin.SE3(M)
    return (pin.Jlog6(M * pin.exp6(h * xi)) - pin.Jlog6(M * pin.exp6(-h * xi))) / (2 * h)


# Pinocchio's own Jlog6 loses digits between ~1.2e-4 and ~3e-3 rad (its closed forms cancel there:
# test_hyperdual), so no finite differences of it at 1e-4 .. 1e-3; kinik.hyperdual loses digits near a
# half turn (measured against a 60-digit reference: 1e-11 at 3.1 rad, 2e-4 at pi - 1e-3), so no
# comparison with it beyond 3 rad. The step h = 1e-5: near pi Pinocchio's Jlog6 carries ~1e-12 of
# rounding (its acos), which h = 1e-6 would turn into 1e-6.
@pytest.mark.parametrize("angle", [a for a in ANGLES if a < np.pi - 1e-6])
def test_jlog6_derivative_is_hyperduals_and_finite_differences(angle):
    rng = np.random.default_rng(2)
    D = np.empty((6, 6))
    for M in poses(angle, (0.0, 1e-15, 1e-15)):  # (near pi a noisier R moves log3 by noise / (pi - angle))
        X = rng.normal(size=(6, 3))
        ref = hd.jlog6_derivatives(pin.SE3(M), X)
        for k in range(3):
            assert se3.jlog6_derivative(M, X[:, k].copy(), D)
            if angle <= 3.0:
                np.testing.assert_allclose(D, ref[k], rtol=0, atol=1e-10)
            if not 5e-5 < angle < 3e-3:
                h = min(1e-5, (np.pi - angle) / 10)  # (a step that crosses pi crosses the jump of log6)
                np.testing.assert_allclose(D, central_difference(M, X[:, k], h), rtol=0, atol=1e-6)


@pytest.mark.parametrize("angle", [np.pi - 1e-7, np.pi - 1e-9, np.pi])
def test_jlog6_derivative_reports_a_half_turn(angle):
    D = np.full((6, 6), np.nan)
    for M in poses(angle, (0.0, 1e-15)):
        assert hd.jlog6_derivatives(pin.SE3(M), np.eye(6)) is None
        assert not se3.jlog6_derivative(M, np.ones(6), D)
        np.testing.assert_array_equal(D, 0.0)


# -------------------------------------------------------------------- the Newton term

@pytest.mark.parametrize("name", ["kinova_j2n6s300", "panda"])
def test_pose_second_order_is_pose_residual_second_order(name):
    r = robot(name)
    rng = np.random.default_rng(3)
    M, F, S = np.empty((4, 4)), np.empty(6), np.empty((r.nv, r.nv))
    for _ in range(3):
        q = r.random_configuration(rng)
        T, J, H = frame_terms(r, q)
        for target in targets(r, q, rng):
            Sref = PoseResidual(r, target).second_order(q)
            se3.act_inv(target.homogeneous, T, M)
            se3.log6(M, F)
            assert se3.pose_second_order(M, F, J, H, S)
            np.testing.assert_allclose(S, Sref, rtol=0, atol=1e-10)
            np.testing.assert_array_equal(S, S.T)
    # a half-turn orientation error: the D term is left out by both
    target = r.fk(q) * pin.SE3(pin.exp3(np.array([0.0, 0.0, np.pi])), np.array([0.1, 0.0, 0.0]))
    se3.act_inv(target.homogeneous, T, M)
    se3.log6(M, F)
    assert not se3.pose_second_order(M, F, J, H, S)
    np.testing.assert_allclose(S, PoseResidual(r, target).second_order(q), rtol=0, atol=1e-10)


# -------------------------------------------------------------------- no allocations on the hot path

@njit(cache=True)
def _call_n(n, which, A, B, M, R, J, H, out3, out6, J66, r, Jr, S):
    """Call one kernel function n times from compiled code (no boxing of arrays in between)."""
    for _ in range(n):
        if which == 0:
            se3.act_inv(A, B, M)
        elif which == 1:
            se3.log3(R, out3)
        elif which == 2:
            se3.log6(A, out6)
        elif which == 3:
            se3.jlog6(A, J66)
        elif which == 4:
            se3.pose_residual(A, B, J, True, r, Jr)
        elif which == 5:
            se3.pose_residual(A, B, J, False, r, Jr)
        elif which == 6:
            se3.jlog6_derivative(A, out6, J66)
        else:
            se3.pose_second_order(A, out6, J, H, S)


def test_the_kernel_allocates_nothing():
    # NRT allocation counts of 1 call and of 50 calls from one compiled loop: equal if a call allocates nothing
    rng = np.random.default_rng(4)
    A, B = pose(rng, 1.0), pose(rng, 2.0)
    args = (A, B, np.empty((4, 4)), np.ascontiguousarray(A[:3, :3]), rng.normal(size=(6, 7)),
            rng.normal(size=(6, 7, 7)), np.empty(3), np.ones(6), np.empty((6, 6)), np.empty(6), np.empty((6, 7)),
            np.empty((7, 7)))
    _nrt.memsys_enable_stats()
    try:
        for which in range(8):
            counts = []
            for n in (1, 50):
                _call_n(n, which, *args)  # (compiled at the first call)
                before = rtsys.get_allocation_stats().alloc
                _call_n(n, which, *args)
                counts.append(rtsys.get_allocation_stats().alloc - before)
            assert counts[0] == counts[1], (which, counts)
    finally:
        _nrt.memsys_disable_stats()
