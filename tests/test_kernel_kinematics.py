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
from kinik.kernel.chain import (Chain, _check_against_pinocchio, build_chain, random_q, sample_range,
                               unsupported_reason)
from kinik import solvers
from kinik.kernel import residual as res
from kinik.kernel import rules
from kinik.residuals import MatrixResidual, PoseResidual, PositionResidual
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
    """zo (each path joint's world axis z and origin o), T from kin.forward (NaN-filled first: every
    entry read must have been written)."""
    n = max(len(c.path), 1)
    zo, T = np.full((n, 6), np.nan), np.full((4, 4), np.nan)
    kin.forward(c.arm(), q, np.full((n, 2), np.nan), zo, T)
    return zo, T


def kernel_jacobian(c: Chain, zo, T, local: bool) -> np.ndarray:
    J = np.full((6, c.nv), np.nan)
    kin.jacobian(c.arm(), T, zo, local, J)
    return J


def kernel_hessian(c: Chain, q: np.ndarray, local: bool) -> np.ndarray:
    zo, T = kernel_poses(c, q)
    J = kernel_jacobian(c, zo, T, False)
    H = np.full((6, c.nv, c.nv), np.nan)
    kin.hessian(c.arm(), T, J, local, H)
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
    # the kernel's Arm record: the chain's arrays, the plain-coordinate joints and the sampling ranges
    arm = c.arm()
    for f in ("kind", "axis", "placement", "iq", "iv", "path", "tool", "lower", "upper"):
        np.testing.assert_array_equal(getattr(arm, f), getattr(c, f))
        assert getattr(arm, f).flags.c_contiguous
    assert arm.nv == c.nv and type(arm.nv) is int
    assert arm.vq.tolist() == [2, 3, 6] and arm.vv.tolist() == [1, 2, 4]  # (the revolute joints 2, 3, 5)
    assert arm.vq.dtype == arm.vv.dtype == arm.iq.dtype == np.int64
    plain = c.kind != kin.CONTINUOUS  # (a continuous joint's draws are angles: its range is not read)
    np.testing.assert_array_equal(arm.sample_lower[plain], c.lower[c.iq][plain])
    np.testing.assert_array_equal(arm.sample_span[plain], (c.upper - c.lower)[c.iq][plain])
    # sample_range: [lower, upper], or [-pi, pi] where a limit is infinite or beyond 1e10
    lo, span = sample_range(np.array([-1.0, -np.inf, -2e10, 0.5]), np.array([2.0, 1.0, 3.0, np.inf]))
    np.testing.assert_array_equal(lo, [-1.0, -np.pi, -np.pi, 0.5])
    np.testing.assert_array_equal(span, [3.0, 1.0 + np.pi, 3.0 + np.pi, np.pi - 0.5])


# ---------------------------------------------------------------- FK and Jacobians
@pytest.mark.parametrize("name", ROBOTS)
def test_fk_and_jacobians_match_pinocchio(name):
    r, c = robot(name), chain(name)
    model, data, fid = r.model, r.model.createData(), r.frame_id()
    for q in configurations(name):
        zo, T = kernel_poses(c, q)
        pin.forwardKinematics(model, data, q)
        np.testing.assert_allclose(T, pin.updateFramePlacement(model, data, fid).homogeneous, rtol=0, atol=1e-13)
        for i, k in enumerate(c.path):  # zo[i] = (the joint's axis z in the world, its origin o)
            oMi = data.oMi[int(k) + 1]
            np.testing.assert_allclose(zo[i, :3], oMi.rotation @ c.axis[k], rtol=0, atol=1e-13)
            z, o = oMi.rotation @ c.axis[k], oMi.translation
            if c.kind[k] == kin.PRISMATIC:  # (the origin before the joint's own offset: o - x z; J reads only z)
                o = o - q[c.iq[k]] * z
            np.testing.assert_allclose(zo[i, 3:], o, rtol=0, atol=1e-13)
        for local, rf in ((False, pin.LOCAL_WORLD_ALIGNED), (True, pin.LOCAL)):
            J = kernel_jacobian(c, zo, T, local)
            np.testing.assert_allclose(J, pin.computeFrameJacobian(model, data, q, fid, rf), rtol=0, atol=1e-13)
        np.testing.assert_allclose(c.fk(q), T, rtol=0, atol=0)
        np.testing.assert_allclose(c.jacobian(q, local=True), kernel_jacobian(c, zo, T, True), rtol=0, atol=0)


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
        kin.integrate(c.arm(), q, dq, out)
        np.testing.assert_allclose(out, pin.integrate(model, q, dq), rtol=0, atol=1e-15)
        in_place = q.copy()
        kin.integrate(c.arm(), in_place, dq, in_place)  # out may be q
        np.testing.assert_array_equal(in_place, out)
    q = configurations(name, seed=4)[0]
    q[c.iq[c.kind == kin.CONTINUOUS]] *= 1.05  # off the unit circle: Pinocchio's renormalisation step
    dq = rng.uniform(-1.0, 1.0, c.nv)
    kin.integrate(c.arm(), q, dq, out)
    np.testing.assert_allclose(out, pin.integrate(model, q, dq), rtol=0, atol=1e-15)


def test_project_and_on_a_limit():
    c = chain("panda")
    arm, lower, upper = c.arm(), c.lower, c.upper
    inside = 0.5 * (lower + upper)
    q = inside.copy()
    assert kin.project(arm, q) is False and kin.on_a_limit(arm, q) is False
    np.testing.assert_array_equal(q, inside)
    far = inside + np.where(np.arange(c.nq) % 2 == 0, 10.0, -10.0)  # every entry far outside, alternately
    q = far.copy()
    assert kin.on_a_limit(arm, q) is True
    assert kin.project(arm, q) is True
    np.testing.assert_array_equal(q, np.clip(far, lower, upper))
    assert kin.on_a_limit(arm, q) is True  # (on the limits now)
    for i in (0, 3, c.nq - 1):
        for bound in (lower, upper):
            q = inside.copy()
            q[i] = bound[i]  # exactly on a limit counts
            assert kin.on_a_limit(arm, q) is True
            assert kin.project(arm, q) is True
            np.testing.assert_array_equal(q[i], bound[i])
            q[i] = np.nextafter(bound[i], inside[i])  # just inside does not
            assert kin.on_a_limit(arm, q) is False and kin.project(arm, q) is False
    # continuous joints: Pinocchio's limits on (cos, sin) are never reached by a unit pair
    k = chain("kinova")
    ka = k.arm()
    cont = np.concatenate([[i, i + 1] for i in k.iq[k.kind == kin.CONTINUOUS]])
    assert np.all(k.lower[cont] < -1.0) and np.all(k.upper[cont] > 1.0)
    for q in configurations("kinova"):
        q[k.iq[k.kind == kin.REVOLUTE]] = 0.5 * (k.lower + k.upper)[k.iq[k.kind == kin.REVOLUTE]]
        before = q.copy()
        assert kin.project(ka, q) is False and kin.on_a_limit(ka, q) is False
        np.testing.assert_array_equal(q, before)


@pytest.mark.parametrize("name", ["panda", "kinova", "urdf"])
def test_pushed_out_is_solvers(name):
    """kin.pushed_out marks the plain-coordinate joints on a limit that dq pushes outward: the joints
    kinik.solvers._pushed_out finds (by Robot.vector_indices), and no other."""
    r, c = robot(name), chain(name)
    arm = c.arm()
    np.testing.assert_array_equal(arm.vq, r.vector_indices[0])
    np.testing.assert_array_equal(arm.vv, r.vector_indices[1])
    rng = np.random.default_rng(6)
    found = 0
    for q in configurations(name, seed=6):
        vq = r.vector_indices[0]
        pick = rng.random(vq.size) < 0.5
        q[vq[pick]] = np.where(rng.random(pick.sum()) < 0.5, r.lower[vq[pick]], r.upper[vq[pick]])
        for _ in range(3):
            dq = rng.uniform(-1.0, 1.0, c.nv)
            mask = np.zeros(c.nv, dtype=bool)
            hit = kin.pushed_out(arm, q, dq, mask)
            ref = solvers._pushed_out(q, dq, r.lower, r.upper, r)
            want = np.zeros(c.nv, dtype=bool)
            if ref is not None:
                want[ref] = True
            assert hit == (ref is not None)
            np.testing.assert_array_equal(mask, want)
            found += int(hit)
    assert found > 0  # (some joint was pushed out)
    mask = np.zeros(c.nv, dtype=bool)
    mask[0] = True  # marks are only added: a joint already marked stays so
    assert kin.pushed_out(arm, 0.5 * (r.lower + r.upper), np.ones(c.nv), mask) is False and mask[0]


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
        zo, T = kernel_poses(c, q)
        J = kernel_jacobian(c, zo, T, False)
        H = kernel_hessian(c, q, False)
        # position (a 4x4 target: its translation alone is read)
        ref = PositionResidual(r, target.translation.copy())
        F, JF = ref.evaluate(q)
        rv, Jr, S = np.full(3, np.nan), np.full((3, nv), np.nan), np.full((nv, nv), np.nan)
        res.residual(rules.POSITION, T, target.homogeneous, J, True, rv, Jr)
        np.testing.assert_allclose(rv, F, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Jr, JF, rtol=0, atol=1e-13)
        res.position_second_order(rv, H, S)
        np.testing.assert_allclose(S, ref.second_order(q), rtol=0, atol=1e-12)
        # matrix
        ref = MatrixResidual(r, target)
        F, JF = ref.evaluate(q)
        rv, Jr, S = np.full(12, np.nan), np.full((12, nv), np.nan), np.full((nv, nv), np.nan)
        res.residual(rules.MATRIX, T, target.homogeneous, J, True, rv, Jr)
        np.testing.assert_allclose(rv, F, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Jr, JF, rtol=0, atol=1e-13)
        res.matrix_second_order(rv, T, J, H, S)
        np.testing.assert_allclose(S, ref.second_order(q), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(S, S.T)
        # pose: from the LOCAL Jacobian; exact (Jlog6 J_local) and LM's (J_local)
        assert res.local_axes(rules.POSE) and not res.local_axes(rules.MATRIX)
        J_local = kernel_jacobian(c, zo, T, True)
        ref = PoseResidual(r, target)
        for exact in (True, False):
            F, JF = ref.evaluate(q, exact=exact)
            rv, Jr = np.full(6, np.nan), np.full((6, nv), np.nan)
            res.residual(rules.POSE, T, target.homogeneous, J_local, exact, rv, Jr)
            np.testing.assert_allclose(rv, F, rtol=0, atol=1e-11)  # (log6 near a half turn: see test_kernel_loop)
            np.testing.assert_allclose(Jr, JF, rtol=0, atol=1e-10)
        for code, n in ((rules.POSITION, 3), (rules.POSE, 6), (rules.MATRIX, 12)):
            assert res.size(code) == n
            rv = np.full(n, np.nan)
            res.value(code, T, target.homogeneous, rv)  # the value alone: the same numbers
            full, Jr = np.full(n, np.nan), np.full((n, nv), np.nan)
            res.residual(code, T, target.homogeneous, J_local if code == rules.POSE else J, True, full, Jr)
            np.testing.assert_array_equal(rv, full)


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
