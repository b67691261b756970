"""The compiled kernel's kinematics (kinik.kernel.chain, kinik.kernel.kinematics) against Pinocchio:
FK, frame Jacobians and kinematic Hessians (LOCAL_WORLD_ALIGNED and LOCAL), integrate, project,
and the position / matrix residuals with their second-order terms against kinik.residuals;
Hessians also against finite differences of the kernel's own Jacobian."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.errors import InvalidInputError, KernelError, KinikError
from kinik.kernel import kinematics as kin
from kinik.kernel.chain import Chain, _check_against_pinocchio, build_chain, random_q, unsupported_reason
from kinik.residuals import MatrixResidual, PositionResidual
from kinik.robot import frame_hessian

# A chain with an unaligned continuous joint, a prismatic joint along (1, 1, 0)/sqrt 2, an unaligned
# revolute joint (1, 2, 2)/3, a fixed tool offset, and a side branch that does not move the tool.
URDF = (Path(__file__).parent / "odd_axes.urdf").read_text()

ROBOTS = ["kinova_j2n6s300", "panda", "kinova", "ur5", "urdf", "locked", "base_frame"]
N_Q = 5  # random configurations per robot and test
FD_STEP = 1e-6


@functools.lru_cache(maxsize=None)
def robot(name: str) -> kinik.Robot:
    if name == "urdf":
        return kinik.load_urdf_string(URDF, ee="tool", name="odd_axes")
    if name == "locked":
        return kinik.load("kinova_j2n6s300").lock({"joint_3": 1.3})
    if name == "base_frame":
        return kinik.load("panda", ee="panda_link0")
    return kinik.load(name)


@functools.lru_cache(maxsize=None)
def chain(name: str) -> Chain:
    r = robot(name)
    return build_chain(r.model, r.frame_id())


def configurations(name: str, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_q(chain(name), rng) for _ in range(N_Q)]


def kernel_poses(c: Chain, q: np.ndarray):
    """oMi, T from kin.fk (NaN-filled first: every entry read must have been written)."""
    oMi = np.full((c.kind.shape[0], 4, 4), np.nan)
    T = np.full((4, 4), np.nan)
    kin.fk(c.kind, c.axis, c.placement, c.iq, c.path, c.tool, q, oMi, T)
    return oMi, T


def kernel_jacobian(c: Chain, oMi, T, local: bool) -> np.ndarray:
    J = np.full((6, c.nv), np.nan)
    kin.jacobian(c.kind, c.axis, c.iv, c.path, oMi, T, local, J)
    return J


def kernel_hessian(c: Chain, q: np.ndarray, local: bool) -> np.ndarray:
    oMi, T = kernel_poses(c, q)
    J = kernel_jacobian(c, oMi, T, False)
    H = np.full((6, c.nv, c.nv), np.nan)
    kin.hessian(c.kind, c.axis, c.iv, c.path, oMi, T, J, local, H)
    return H


def pin_step(model, q, k, h):
    dq = np.zeros(model.nv)
    dq[k] = h
    return pin.integrate(model, q, dq)


# ---------------------------------------------------------------- the chain arrays
def test_chain_arrays():
    c = chain("kinova")  # continuous joints 1, 4, 6: nq 9, nv 6
    assert (c.nq, c.nv) == (9, 6)
    assert c.kind.tolist() == [kin.CONTINUOUS, kin.REVOLUTE, kin.REVOLUTE, kin.CONTINUOUS, kin.REVOLUTE, kin.CONTINUOUS]
    assert c.iq.tolist() == [0, 2, 3, 4, 6, 7] and c.iv.tolist() == [0, 1, 2, 3, 4, 5]
    assert c.path.tolist() == [0, 1, 2, 3, 4, 5]
    for a in (c.kind, c.axis, c.placement, c.iq, c.iv, c.path, c.tool, c.lower, c.upper):
        assert not a.flags.writeable and a.flags.c_contiguous
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.nq = 3
    u = chain("urdf")  # joints: j1, side_joint, j2, j3, j4 (Pinocchio's depth-first order)
    model = robot("urdf").model
    assert [model.names[int(k) + 1] for k in u.path] == ["j1", "j2", "j3", "j4"]
    assert u.kind[u.path].tolist() == [kin.CONTINUOUS, kin.PRISMATIC, kin.REVOLUTE, kin.REVOLUTE]
    np.testing.assert_allclose(u.axis[u.path[:3]], [[0, 0.6, 0.8], [2**-0.5, 2**-0.5, 0], [1 / 3, 2 / 3, 2 / 3]], atol=1e-15)
    assert chain("base_frame").path.size == 0


# ---------------------------------------------------------------- FK and Jacobians
@pytest.mark.parametrize("name", ROBOTS)
def test_fk_and_jacobians_match_pinocchio(name):
    r, c = robot(name), chain(name)
    model, data, fid = r.model, r.model.createData(), r.frame_id()
    for q in configurations(name):
        oMi, T = kernel_poses(c, q)
        pin.forwardKinematics(model, data, q)
        np.testing.assert_allclose(T, pin.updateFramePlacement(model, data, fid).homogeneous, rtol=0, atol=1e-13)
        for k in c.path:
            np.testing.assert_allclose(oMi[k], data.oMi[int(k) + 1].homogeneous, rtol=0, atol=1e-13)
        for local, rf in ((False, pin.LOCAL_WORLD_ALIGNED), (True, pin.LOCAL)):
            J = kernel_jacobian(c, oMi, T, local)
            np.testing.assert_allclose(J, pin.computeFrameJacobian(model, data, q, fid, rf), rtol=0, atol=1e-13)
        np.testing.assert_allclose(c.fk(q), T, rtol=0, atol=0)
        np.testing.assert_allclose(c.jacobian(q, local=True), kernel_jacobian(c, oMi, T, True), rtol=0, atol=0)


def test_off_path_columns_and_fixed_frame():
    c = chain("urdf")
    side = robot("urdf").model.getJointId("side_joint") - 1
    for q in configurations("urdf"):
        J = c.jacobian(q)
        assert not J[:, c.iv[side]].any() and all(J[:, c.iv[k]].any() for k in c.path)
        assert not c.hessian(q)[:, c.iv[side], :].any() and not c.hessian(q)[:, :, c.iv[side]].any()
    b, r = chain("base_frame"), robot("base_frame")
    q = configurations("base_frame")[0]
    for local in (False, True):
        assert not b.jacobian(q, local).any() and not b.hessian(q, local).any()
    np.testing.assert_allclose(b.fk(q), r.fk(q).homogeneous, atol=1e-15)


# ---------------------------------------------------------------- Hessians
@pytest.mark.parametrize("name", ROBOTS)
def test_hessians_match_pinocchio(name):
    r, c = robot(name), chain(name)
    model, data, fid = r.model, r.model.createData(), r.frame_id()
    for q in configurations(name, seed=1):
        pin.computeJointJacobians(model, data, q)
        pin.computeJointKinematicHessians(model, data)
        for local, rf in ((False, pin.LOCAL_WORLD_ALIGNED), (True, pin.LOCAL)):
            expected = frame_hessian(model, data, fid, rf)
            np.testing.assert_allclose(kernel_hessian(c, q, local), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["kinova", "urdf", "panda"])
def test_hessians_are_derivatives_of_the_kernel_jacobian(name):
    """H[:, :, k] = (J(q + h e_k) - J(q - h e_k)) / 2h along pinocchio.integrate, with the kernel's own J."""
    model, c = robot(name).model, chain(name)
    for q in configurations(name, seed=2)[:3]:
        for local in (False, True):
            H = kernel_hessian(c, q, local)
            for k in range(c.nv):
                fd = (c.jacobian(pin_step(model, q, k, FD_STEP), local) - c.jacobian(pin_step(model, q, k, -FD_STEP), local))
                np.testing.assert_allclose(H[:, :, k], fd / (2 * FD_STEP), rtol=0, atol=1e-6)


# ---------------------------------------------------------------- integrate and project
@pytest.mark.parametrize("name", ["kinova", "urdf", "panda", "locked"])
def test_integrate_matches_pinocchio(name):
    model, c = robot(name).model, chain(name)
    rng = np.random.default_rng(3)
    for q in configurations(name, seed=3):
        dq = rng.uniform(-2.0, 2.0, c.nv)
        out = np.full(c.nq, np.nan)
        kin.integrate(c.kind, c.iq, c.iv, q, dq, out)
        np.testing.assert_allclose(out, pin.integrate(model, q, dq), rtol=0, atol=1e-15)
        in_place = q.copy()
        kin.integrate(c.kind, c.iq, c.iv, in_place, dq, in_place)  # out may be q
        np.testing.assert_array_equal(in_place, out)
    q = configurations(name, seed=4)[0]
    q[c.iq[c.kind == kin.CONTINUOUS]] *= 1.05  # off the unit circle: Pinocchio's renormalisation step
    dq = rng.uniform(-1.0, 1.0, c.nv)
    kin.integrate(c.kind, c.iq, c.iv, q, dq, out)
    np.testing.assert_allclose(out, pin.integrate(model, q, dq), rtol=0, atol=1e-15)


def test_project():
    c = chain("panda")
    lower, upper = c.lower, c.upper
    inside = 0.5 * (lower + upper)
    q = inside.copy()
    assert kin.project(lower, upper, q) is False
    np.testing.assert_array_equal(q, inside)
    q = inside + np.where(np.arange(c.nq) % 2 == 0, 10.0, -10.0)  # every entry far outside, alternately
    assert kin.project(lower, upper, q) is True
    np.testing.assert_array_equal(q, np.clip(inside + np.where(np.arange(c.nq) % 2 == 0, 10.0, -10.0), lower, upper))
    q = inside.copy()
    q[3] = upper[3]  # exactly on a limit counts
    assert kin.project(lower, upper, q) is True
    # continuous joints: Pinocchio's limits on (cos, sin) are never reached by a unit pair
    k = chain("kinova")
    cont = np.concatenate([[i, i + 1] for i in k.iq[k.kind == kin.CONTINUOUS]])
    assert np.all(k.lower[cont] < -1.0) and np.all(k.upper[cont] > 1.0)
    for q in configurations("kinova"):
        q[k.iq[k.kind == kin.REVOLUTE]] = 0.5 * (k.lower + k.upper)[k.iq[k.kind == kin.REVOLUTE]]
        before = q.copy()
        assert kin.project(k.lower, k.upper, q) is False
        np.testing.assert_array_equal(q, before)


# ---------------------------------------------------------------- residuals
def residual_problem(name: str, q: np.ndarray, rng):
    """A target pose: FK at another random q (so the residual is far from zero)."""
    r = robot(name)
    return r.fk(random_q(chain(name), rng))


@pytest.mark.parametrize("name", ["kinova_j2n6s300", "kinova", "urdf", "locked"])
def test_residuals_and_second_orders_match_kinik_residuals(name):
    r, c = robot(name), chain(name)
    rng = np.random.default_rng(5)
    nv = c.nv
    for q in configurations(name, seed=5)[:3]:
        target = residual_problem(name, q, rng)
        oMi, T = kernel_poses(c, q)
        J = kernel_jacobian(c, oMi, T, False)
        H = kernel_hessian(c, q, False)
        # position
        ref = PositionResidual(r, target.translation.copy())
        F, JF = ref.evaluate(q)
        rv, Jr, S = np.full(3, np.nan), np.full((3, nv), np.nan), np.full((nv, nv), np.nan)
        kin.position_residual(T, target.translation.copy(), J, rv, Jr)
        np.testing.assert_allclose(rv, F, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Jr, JF, rtol=0, atol=1e-13)
        kin.position_second_order(rv, H, S)
        np.testing.assert_allclose(S, ref.second_order(q), rtol=0, atol=1e-12)
        # matrix
        ref = MatrixResidual(r, target)
        F, JF = ref.evaluate(q)
        rv, Jr, S = np.full(12, np.nan), np.full((12, nv), np.nan), np.full((nv, nv), np.nan)
        kin.matrix_residual(T, target.homogeneous, J, rv, Jr)
        np.testing.assert_allclose(rv, F, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Jr, JF, rtol=0, atol=1e-13)
        kin.matrix_second_order(rv, T, J, H, S)
        np.testing.assert_allclose(S, ref.second_order(q), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(S, S.T)


# ---------------------------------------------------------------- what the kernel refuses
def test_unsupported_free_flyer():
    model = pin.buildModelFromUrdf(robot("panda").source, pin.JointModelFreeFlyer())
    reason = unsupported_reason(model)
    assert reason is not None and "root_joint" in reason and "JointModelFreeFlyer" in reason
    with pytest.raises(KernelError, match="JointModelFreeFlyer") as err:
        build_chain(model, model.getFrameId("panda_link7"))
    assert isinstance(err.value, KinikError)


def test_unsupported_spherical_joint():
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "turn")
    model.addJoint(j, pin.JointModelSpherical(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])), "ball")
    reason = unsupported_reason(model)
    assert "'ball'" in reason and "JointModelSpherical" in reason and "turn" not in reason
    assert unsupported_reason(robot("kinova").model) is None and unsupported_reason(robot("urdf").model) is None


def test_build_check_catches_a_wrong_chain():
    r, c = robot("urdf"), chain("urdf")
    _check_against_pinocchio(c, r.model, r.frame_id())  # the right chain passes
    axis = c.axis.copy()
    axis[c.path[2]] = [0.0, 0.0, 1.0]  # the unaligned revolute axis replaced by z
    with pytest.raises(KernelError, match="off Pinocchio's by"):
        _check_against_pinocchio(dataclasses.replace(c, axis=axis), r.model, r.frame_id())
    tool = c.tool.copy()
    tool[0, 3] += 1e-9  # a nanometre off
    with pytest.raises(KernelError, match="pose"):
        _check_against_pinocchio(dataclasses.replace(c, tool=tool), r.model, r.frame_id())


def test_bad_arguments():
    model = robot("panda").model
    for bad in (-1, model.nframes, 1.5, "panda_hand", True):
        with pytest.raises(InvalidInputError, match="frame_id"):
            build_chain(model, bad)
    with pytest.raises(InvalidInputError, match="model"):
        build_chain("panda", 3)
    with pytest.raises(InvalidInputError, match="nq = 7"):
        chain("panda").fk(np.zeros(6))
