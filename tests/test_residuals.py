"""Specification tests for kinik.residuals: values from FK, exact Jacobians and Newton terms
against finite differences (along pinocchio.integrate), and target parsing."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.residuals import RESIDUALS, MatrixResidual, PoseResidual, PositionResidual, as_target, make_residual

ARMS = ["kinova_j2n6s300", "panda", "kinova"]
SEEDS = [0, 1, 2]
EPS = 1e-6


@functools.lru_cache(maxsize=None)
def robot(name: str) -> kinik.Robot:
    return kinik.load(name)


def step(r, q, k, h):
    dq = np.zeros(r.nv)
    dq[k] = h
    return pin.integrate(r.model, q, dq)


def fd(r, f, q):
    """Central finite differences of f (vector-valued) along pinocchio.integrate: columns d f / dq_k."""
    return np.stack([(f(step(r, q, k, EPS)) - f(step(r, q, k, -EPS))) / (2 * EPS) for k in range(r.nv)], axis=-1)


def problem(name, seed):
    """A robot, a configuration and a pose target a finite distance away (about 0.3 m / 0.5 rad; log6 far from pi)."""
    r = robot(name)
    rng = np.random.default_rng(1000 + seed)
    q = r.random_configuration(seed)
    twist = np.concatenate([rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.3, 0.3, 3)])
    target = r.fk(q) * pin.exp6(twist)
    return r, q, target


def make(kind, r, target):
    return RESIDUALS[kind](r, target.translation.copy() if kind == "position" else target)


# -------------------------------------------------------------------- values
@pytest.mark.parametrize("name", ARMS)
def test_values_from_forward_kinematics(name):
    r, q, target = problem(name, 0)
    T = r.fk(q)
    np.testing.assert_allclose(PositionResidual(r, target.translation).value(q), T.translation - target.translation, atol=1e-14)
    np.testing.assert_allclose(PositionResidual(r, target).value(q), T.translation - target.translation, atol=1e-14)
    np.testing.assert_allclose(PoseResidual(r, target).value(q), pin.log6(target.inverse() * T).vector, atol=1e-12)
    expected = (T.homogeneous - target.homogeneous)[:3].ravel()  # T11 T12 T13 T14 T21 ... T34
    np.testing.assert_allclose(MatrixResidual(r, target).value(q), expected, atol=1e-14)
    # the matrix residual's layout, entry by entry
    F = MatrixResidual(r, target.homogeneous).value(q)
    assert F[3] == pytest.approx(T.translation[0] - target.translation[0], abs=1e-14)
    assert F[4] == pytest.approx(T.rotation[1, 0] - target.rotation[1, 0], abs=1e-14)


@pytest.mark.parametrize("kind", sorted(RESIDUALS))
def test_residual_is_zero_at_its_target(kind):
    r = robot("panda")
    q = r.random_configuration(5)
    res = make(kind, r, r.fk(q))
    np.testing.assert_allclose(res.value(q), 0.0, atol=1e-12)
    assert res.value(q).shape == (res.size,)
    assert res.jacobian(q).shape == (res.size, r.nv)


def test_value_of_another_frame():
    r = robot("kinova_j2n6s300")
    q = r.random_configuration(2)
    target = np.array([0.1, 0.2, 0.3])
    res = PositionResidual(r, target, frame="link_3")
    np.testing.assert_allclose(res.value(q), r.fk(q, frame="link_3").translation - target, atol=1e-14)
    np.testing.assert_allclose(res.jacobian(q), r.jacobian(q, frame="link_3")[:3], atol=1e-14)


# ------------------------------------------------------------------ Jacobians
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["position", "pose", "matrix"])
@pytest.mark.parametrize("name", ARMS)
def test_jacobian_matches_finite_differences_of_value(name, kind, seed):
    r, q, target = problem(name, seed)
    res = make(kind, r, target)
    J = res.jacobian(q)
    J_fd = fd(r, res.value, q)
    assert np.abs(J).max() > 0.1
    np.testing.assert_allclose(J, J_fd, atol=1e-6, rtol=0)


def test_evaluate_returns_value_and_jacobian_together():
    r, q, target = problem("kinova", 0)
    res = MatrixResidual(r, target)
    F, J = res.evaluate(q)
    np.testing.assert_allclose(F, res.value(q), atol=0)
    np.testing.assert_allclose(J, res.jacobian(q), atol=0)
    F2, J2 = res.evaluate(q, jacobian=False)
    assert J2 is None
    np.testing.assert_allclose(F2, MatrixResidual(r, target).value(q), atol=0)


# -------------------------------------------- Levenberg-Marquardt's Jacobian
@pytest.mark.parametrize("kind", ["position", "matrix"])
@pytest.mark.parametrize("name", ARMS)
def test_the_lm_jacobian_is_the_exact_jacobian_for_position_and_matrix(name, kind):
    r, q, target = problem(name, 1)
    res = make(kind, r, target)
    F, J = res.evaluate(q, exact=False)
    np.testing.assert_allclose(F, make(kind, r, target).value(q), atol=1e-14)
    np.testing.assert_allclose(J, fd(r, make(kind, r, target).value, q), atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", ARMS)
def test_the_lm_jacobian_of_the_pose_is_the_frame_jacobian_which_is_exact_to_first_order(name):
    # LM steps with J_local = J_exact / Jlog6(M), Jlog6(M) = I + O(|F|): the gap shrinks like |F|
    r, q, target = problem(name, 2)
    twist = pin.log6(target.inverse() * r.fk(q)).vector
    gaps = []
    for scale in (1.0, 0.1, 0.01):
        aim = r.fk(q) * pin.exp6(-scale * twist)  # a target scale times as far from T(q)
        res = PoseResidual(r, aim)
        F, J = res.evaluate(q, exact=False)
        np.testing.assert_allclose(F, PoseResidual(r, aim).value(q), atol=1e-12)
        np.testing.assert_allclose(J, r.jacobian(q, reference="local"), atol=1e-14)
        gaps.append(np.abs(J - fd(r, PoseResidual(r, aim).value, q)).max())
    assert gaps[0] > 1e-3  # a real approximation far away ...
    assert gaps[1] < 0.2 * gaps[0] and gaps[2] < 0.2 * gaps[1]  # ... first-order exact near the target


# ------------------------------------------------------------- Newton terms
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["position", "pose", "matrix"])
@pytest.mark.parametrize("name", ARMS)
def test_second_order_matches_finite_differences_of_gradient(name, kind, seed):
    """Hessian of f = |F|^2 / 2 is J^T J + S: S = d(J^T F)/dq - J^T J."""
    r, q, target = problem(name, seed)
    res = make(kind, r, target)

    def gradient(x):
        return res.jacobian(x).T @ res.value(x)

    J = res.jacobian(q)
    S_fd = fd(r, gradient, q) - J.T @ J
    S = res.second_order(q)
    assert S.shape == (r.nv, r.nv)
    np.testing.assert_allclose(S, S.T, atol=1e-12)
    assert np.abs(S).max() > 1e-3  # the target is far enough that S matters
    np.testing.assert_allclose(S, S_fd, atol=1e-6, rtol=0)


@pytest.mark.parametrize("kind", ["position", "pose", "matrix"])
def test_second_order_vanishes_at_the_target(kind):
    r = robot("kinova_j2n6s300")
    q = r.random_configuration(8)
    np.testing.assert_allclose(make(kind, r, r.fk(q)).second_order(q), 0.0, atol=1e-12)


def test_a_residual_without_second_order_says_so():
    class Bare(PositionResidual):
        second_order = kinik.residuals.Residual.second_order

    r, q, target = problem("panda", 0)
    with pytest.raises(kinik.InvalidInputError, match="no exact second derivatives") as info:
        Bare(r, target.translation).second_order(q)
    assert isinstance(info.value, ValueError)


# -------------------------------------------------------------- construction
def test_make_residual_defaults_and_names():
    r, q, target = problem("panda", 1)
    assert isinstance(make_residual(r, target), PoseResidual)
    assert isinstance(make_residual(r, target.homogeneous), PoseResidual)
    assert isinstance(make_residual(r, target.translation), PositionResidual)
    assert isinstance(make_residual(r, target, "matrix"), MatrixResidual)
    assert isinstance(make_residual(r, target, "position"), PositionResidual)
    with pytest.raises(kinik.UnknownNameError, match=r"unknown residual 'quaternion'.*'position'.*'pose'.*'matrix'") as info:
        make_residual(r, target, "quaternion")
    assert isinstance(info.value, KeyError)


@pytest.mark.parametrize("cls", [PoseResidual, MatrixResidual])
def test_pose_residuals_need_a_pose_target(cls):
    r = robot("panda")
    with pytest.raises(kinik.InvalidInputError, match="needs a pose target"):
        cls(r, [0.3, 0.0, 0.5])


def test_residual_unknown_frame():
    r = robot("panda")
    with pytest.raises(kinik.UnknownNameError, match=r"unknown frame 'hand'.*'panda_hand_tcp'"):
        PositionResidual(r, [0.3, 0.0, 0.5], frame="hand")


def test_residual_value_checks_q():
    r = robot("kinova")
    res = PositionResidual(r, [0.3, 0.0, 0.5])
    with pytest.raises(kinik.InvalidInputError, match="nq = 9"):
        res.value(np.zeros(6))
    with pytest.raises(kinik.InvalidInputError, match="NaN or inf"):
        res.jacobian(np.full(9, np.nan))


# ------------------------------------------------------------ target parsing
def test_as_target_from_se3_4x4_and_position():
    T = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 1.1), np.array([0.1, -0.2, 0.3]))
    a = as_target(T)
    assert isinstance(a, pin.SE3)  # (the same object: solvers read a target, they never write it)
    np.testing.assert_array_equal(a.homogeneous, T.homogeneous)
    b = as_target(T.homogeneous)
    assert isinstance(b, pin.SE3)
    np.testing.assert_allclose(b.homogeneous, T.homogeneous, atol=1e-15)
    b2 = as_target(T.homogeneous.tolist())  # nested lists too
    np.testing.assert_allclose(b2.homogeneous, T.homogeneous, atol=1e-15)
    p = as_target([0.1, -0.2, 0.3])
    assert isinstance(p, np.ndarray) and p.shape == (3,)
    np.testing.assert_array_equal(p, [0.1, -0.2, 0.3])


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros(4), np.eye(3), np.zeros((3, 4)), np.eye(4)[None], "abc", None],
                         ids=["2", "4", "3x3", "3x4", "1x4x4", "str", "None"])
def test_as_target_wrong_shape(bad):
    with pytest.raises(kinik.InvalidInputError, match="target must be") as info:
        as_target(bad)
    assert isinstance(info.value, ValueError)


def test_as_target_not_finite():
    with pytest.raises(kinik.InvalidInputError, match="NaN or inf"):
        as_target([0.1, np.nan, 0.3])
    M = np.eye(4)
    M[0, 3] = np.inf
    with pytest.raises(kinik.InvalidInputError, match="NaN or inf"):
        as_target(M)
    T = pin.SE3.Identity()
    T.translation = np.array([np.nan, 0, 0])
    with pytest.raises(kinik.InvalidInputError, match="NaN or inf"):
        as_target(T)


@pytest.mark.parametrize("which", ["scaled", "reflection", "shear", "last_row"])
def test_as_target_rejects_non_rigid_4x4(which):
    M = np.eye(4)
    if which == "scaled":
        M[:3, :3] *= 1.1
    elif which == "reflection":
        M[2, 2] = -1.0  # orthogonal, det -1
    elif which == "shear":
        M[0, 1] = 0.2
    else:
        M[3] = [0, 0, 1, 1]
    with pytest.raises(kinik.InvalidInputError, match="not a homogeneous transform") as info:
        as_target(M)
    assert isinstance(info.value, ValueError)
    with pytest.raises(ValueError, match="not a homogeneous transform"):
        make_residual(robot("panda"), M)
