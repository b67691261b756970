"""kinik.hyperdual: log6 and the derivative of Jlog6, exact, against Pinocchio, finite differences and the
compiled kernel's analytic derivative (kinik.kernel.se3), up to 1e-5 rad from a half turn."""

import functools

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik import hyperdual as hd
from kinik.kernel import se3
from kinik.residuals import PoseResidual
from kinik.robot import frame_hessian

# up to the half-turn rule's 1e-6 rad from pi; pi/2 +- 1e-9, where theta = asin(sin theta) once lost every digit
NEAR_HALF_TURN = [3.0, 3.1, np.pi - 1e-3, np.pi - 1e-4, np.pi - 1e-5]
NEAR_RIGHT_ANGLE = [np.pi / 2 - 1e-9, np.pi / 2 + 1e-9]


def pose(rng, angle):
    axis = rng.normal(size=3)
    return pin.exp6(np.r_[rng.normal(size=3) * 0.5, axis / np.linalg.norm(axis) * angle])


def hyperdual_poses(M, directions):
    """M e^(e1 A) e^(e2 B) for every direction A and unit twist B: (4, K * 6, 4, 4)."""
    A, B = hd._hat(directions.T)[:, None], hd._hat(np.eye(6))[None]
    Mh = M.homogeneous
    X = np.stack(np.broadcast_arrays(Mh + 0 * A, Mh @ A + 0 * B, Mh @ B + 0 * A, Mh @ A @ B))
    return X.reshape(4, -1, 4, 4)


def parts(M, directions):
    """log6(M e^(e1 A) e^(e2 B)) for every direction A and unit twist B: (4, K, 6 [b], 6)."""
    X = hyperdual_poses(M, directions)
    return hd.log6(X[..., :3, :3], X[..., :3, 3]).reshape(4, directions.shape[1], 6, 6)


@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.003, 0.05, 0.099, 0.101, 0.5, 1.5, 1.6, 2.5, np.pi - 1e-2]
                         + NEAR_HALF_TURN + NEAR_RIGHT_ANGLE)
def test_value_and_first_derivative_are_pinocchios(angle):
    rng = np.random.default_rng(int(angle * 1000))
    M = pose(rng, angle)
    L = parts(M, rng.normal(size=(6, 2)))
    # (up to pi - 3.5e-3 Pinocchio's log6 takes theta from acos of the trace: ~1e-14 of rounding at 3 rad)
    np.testing.assert_allclose(L[0, 0, 0], pin.log6(M).vector, atol=1e-14 if angle < 3 else 1e-13)
    # e2 part, column b: Jlog6 e_b. (Below ~0.003 rad Pinocchio's own Jlog6 loses digits, to ~1e-7)
    np.testing.assert_allclose(L[2, 0].T, pin.Jlog6(M), atol=1e-12 if angle == 0 or angle > 2e-3 else 1e-6)


@pytest.mark.parametrize("angle", [0.01, 0.05, 0.099, 0.101, 0.5, 1.5, 1.6, 2.5, 3.0])
def test_second_derivative_matches_finite_differences_of_jlog6(angle):
    rng = np.random.default_rng(int(angle * 1000) + 1)
    M, D = pose(rng, angle), rng.normal(size=(6, 3))
    dJ = hd.jlog6_derivatives(M, D)
    eps = 1e-6
    for k in range(3):
        fd = (pin.Jlog6(M * pin.exp6(eps * D[:, k])) - pin.Jlog6(M * pin.exp6(-eps * D[:, k]))) / (2 * eps)
        np.testing.assert_allclose(dJ[k], fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("angle", [0.0, 1e-6, 1e-3, 0.0099, 0.0101])
def test_small_angles_use_series_without_losing_digits(angle):
    # near the identity, compare with finite differences of the hyper-dual first derivative itself
    rng = np.random.default_rng(7)
    M, D = pose(rng, angle), rng.normal(size=(6, 2))
    dJ = hd.jlog6_derivatives(M, D)
    eps = 1e-6
    for k in range(2):
        Jp = parts(M * pin.exp6(eps * D[:, k]), D)[2, 0].T
        Jm = parts(M * pin.exp6(-eps * D[:, k]), D)[2, 0].T
        np.testing.assert_allclose(dJ[k], (Jp - Jm) / (2 * eps), atol=1e-7)


def test_poses_of_different_branches_in_one_call():
    # log6 of N poses at once, each through its own branch (series, acute, the three quaternion axes; g's series
    # and closed form), equals log6 of each alone
    rng = np.random.default_rng(9)
    Ms = [pose(rng, angle) for angle in [1e-3, 0.5, 1.0, 2.5, 3.0, np.pi - 1e-4]]
    Ms += [pin.SE3(pin.exp3(np.pi * 0.99 * e), rng.normal(size=3)) for e in np.eye(3)]  # largest diagonal 0, 1, 2
    D = rng.normal(size=(6, 1))
    X = np.concatenate([hyperdual_poses(M, D) for M in Ms], axis=1)
    together = hd.log6(X[..., :3, :3], X[..., :3, 3]).reshape(4, len(Ms), 6, 6)
    for n, M in enumerate(Ms):
        np.testing.assert_allclose(together[:, n], parts(M, D)[:, 0], rtol=0, atol=1e-15)


def test_a_half_turn_is_reported():
    M = pin.SE3(pin.exp3(np.array([np.pi, 0, 0])), np.array([0.1, 0.2, 0.3]))
    assert hd.jlog6_derivatives(M, np.eye(6)[:, :2]) is None


@pytest.mark.parametrize("angle", [0.5, 2.5] + NEAR_HALF_TURN + NEAR_RIGHT_ANGLE)
def test_second_derivative_is_the_kernels(angle):
    # kinik.kernel.se3.jlog6_derivative: the chain rule on Pinocchio's log3 and closed forms, an independent route
    # (a 60-digit reference puts both within 1e-13 here: this one 2e-15, the kernel 7e-14 at 3.1 rad).
    # The 1e-15 noise: a rotation block slightly off SO(3), as products of poses give (the two log3s read it
    # differently by ~noise / (pi - angle))
    rng = np.random.default_rng(int(angle * 1e6) + 11)
    out = np.empty((6, 6))
    for noise in (0.0, 0.0, 1e-15, 1e-15):
        Mh = pose(rng, angle).homogeneous
        Mh[:3, :3] += noise * rng.normal(size=(3, 3))
        X = rng.normal(size=(6, 3))
        dJ = hd.jlog6_derivatives(pin.SE3(Mh), X)
        for k in range(3):
            assert se3.jlog6_derivative(Mh, X[:, k].copy(), out)
            np.testing.assert_allclose(dJ[k], out, rtol=0, atol=1e-10)


@pytest.mark.parametrize("angle", [0.5, 2.5] + NEAR_HALF_TURN + NEAR_RIGHT_ANGLE)
def test_second_derivative_near_a_half_turn_matches_finite_differences_of_jlog6(angle):
    # central differences of Pinocchio's Jlog6 along unit twists, step h = 1e-6, a tenth of the distance to pi
    # or less: the step never crosses the half turn, where log6 jumps. (At 3.0 and 3.1 rad Pinocchio's Jlog6,
    # from acos of the trace, carries ~1e-13 of rounding: up to 6e-8 in the differences)
    rng = np.random.default_rng(int(angle * 1e6) + 12)
    h = 1e-6
    assert h <= (np.pi - angle) / 10
    for _ in range(2):
        M = pose(rng, angle)
        X = rng.normal(size=(6, 3))
        X /= np.linalg.norm(X, axis=0)
        dJ = hd.jlog6_derivatives(M, X)
        for k in range(3):
            fd = (pin.Jlog6(M * pin.exp6(h * X[:, k])) - pin.Jlog6(M * pin.exp6(-h * X[:, k]))) / (2 * h)
            np.testing.assert_allclose(dJ[k], fd, rtol=0, atol=3e-7 * max(1.0, np.abs(fd).max()))


@functools.cache
def kinova() -> kinik.Robot:
    return kinik.load("kinova_j2n6s300")


@pytest.mark.parametrize("angle", [3.05, np.pi - 1e-3, np.pi - 1e-5])
def test_pose_second_order_near_a_half_turn_is_the_kernels(angle):
    # PoseResidual.second_order (hyper-dual D_k) against kinik.kernel.se3.pose_second_order (analytic D_k) at
    # targets whose orientation error M = T*^-1 T(q) turns by `angle` about a random axis
    r = kinova()
    rng = np.random.default_rng(int(angle * 1e6) + 13)
    data, fid = r.model.createData(), r.frame_id()
    M, F, S = np.empty((4, 4)), np.empty(6), np.empty((r.nv, r.nv))
    for _ in range(2):
        q = r.random_configuration(rng)
        pin.computeJointJacobians(r.model, data, q)
        pin.computeJointKinematicHessians(r.model, data)
        T = pin.updateFramePlacement(r.model, data, fid).homogeneous.copy()
        J = pin.getFrameJacobian(r.model, data, fid, pin.LOCAL).copy()
        H = frame_hessian(r.model, data, fid, pin.LOCAL)
        target = pin.SE3(T) * pose(rng, angle).inverse()  # T*^-1 T = pose(rng, angle)
        se3.act_inv(target.homogeneous, T, M)
        se3.log6(M, F)
        assert abs(np.linalg.norm(F[3:]) - angle) < 1e-9  # (the orientation error is `angle` rad)
        assert se3.pose_second_order(M, F, J, H, S)
        np.testing.assert_allclose(PoseResidual(r, target).second_order(q), S, rtol=0, atol=1e-10)
