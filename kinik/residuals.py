"""IK residuals F(q): what the solvers drive to zero (or minimise in least squares).

Each residual knows its value, its exact Jacobian dF/dq (nv columns, along
`pinocchio.integrate`), and — for the exact Newton method — its second-order
term S(q) = sum_i F_i d2F_i/dq2, all from Pinocchio's frame Jacobians and
kinematic Hessians. No finite differences.

| name       | size | F(q)                                            |
|------------|------|-------------------------------------------------|
| "position" | 3    | p(q) - p_target (m, world axes)                 |
| "pose"     | 6    | log6(T_target^-1 T(q)) (m and rad, frame axes)  |
| "matrix"   | 12   | upper 3x4 of T(q) - T_target, row by row (the papers') |

A residual holds a private `pinocchio.Data` and preallocated arrays: the
arrays `evaluate` returns are overwritten by the next call (copy them to keep).
"""

from __future__ import annotations

from typing import Sequence

import eigenpy
import numpy as np
import pinocchio as pin

from .errors import InvalidInputError, UnknownNameError
from .hyperdual import jlog6_derivatives
from .robot import Robot, frame_hessian

__all__ = ["Residual", "PositionResidual", "PoseResidual", "MatrixResidual", "RESIDUALS", "make_residual", "as_target"]


_ALL_16 = b"\x01" * 16  # the bytes of a 4x4 bool array that is all True


def as_target(target) -> pin.SE3 | np.ndarray:
    """A pose (`pinocchio.SE3`) from an SE3 or a 4x4 array, or a position (3-vector, m).

    Raises InvalidInputError for any other shape, NaN/inf, or a 4x4 whose
    rotation block is not a rotation.
    """
    if isinstance(target, pin.SE3):
        if np.isfinite(target.homogeneous).tobytes() != _ALL_16:  # (cheaper than .all(): solve's hot path)
            raise InvalidInputError("target pose has NaN or inf entries")
        return target  # (read, never written: no copy)
    try:
        arr = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"target must be a pinocchio.SE3, a 4x4 array or a 3-vector, got {target!r}") from None
    if arr.shape not in ((3,), (4, 4)):
        raise InvalidInputError(
            f"target must be a pinocchio.SE3, a 4x4 homogeneous matrix or a 3-vector position (m); got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"target has NaN or inf entries: {arr.tolist()}")
    if arr.shape == (3,):
        return arr.copy()
    R = arr[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0 or not np.allclose(arr[3], [0, 0, 0, 1]):
        raise InvalidInputError("target 4x4 matrix is not a homogeneous transform (its 3x3 block must be a rotation, last row 0 0 0 1)")
    return pin.SE3(pin.Quaternion(R).normalized().matrix(), arr[:3, 3].copy())


def _pose_target(target, residual: str) -> pin.SE3:
    target = as_target(target)
    if not isinstance(target, pin.SE3):
        raise InvalidInputError(f"the {residual!r} residual needs a pose target (SE3 or 4x4), got a 3-vector "
                                "position; use residual='position'")
    return target


class Residual:
    """Base class: F(q) of `size` entries for one frame of one robot.

    Subclasses implement `_evaluate(q, jacobian)` (fill self.r, self.J) and
    `second_order(q)` (S = sum_i F_i d2F_i/dq2, nv x nv); `_parse` checks a target
    and `retarget` stores it (solve re-aims one residual object per robot and frame).
    """

    name = ""
    size = 0

    def __init__(self, robot: Robot, target, frame: str | int | None = None):
        self.robot = robot
        self.model = robot.model
        self.data = robot.ik_data  # the robot's second Data: robot.data stays the user's
        self.frame_id = robot.frame_id(frame)
        # one buffer [J | F]: the solver gets J^T J, J^T F and |F|^2 from a single product Jr^T Jr
        self.Jr = np.zeros((self.size, robot.nv + 1))
        self.J = self.Jr[:, :-1]
        self.r = self.Jr[:, -1]
        # ... and a buffer for that product; kinik.fast_lm's lm_buffers: the arrays, views of G's blocks
        # M = G[:nv, :nv], g = G[:nv, nv] and diagonal, gram(Jr, out=G) = Jr^T Jr (the ndarray method: half
        # the cost of np.matmul's dispatch), one Cholesky object refactored in place (half the cost of a
        # new one), and the flat index of G[nv, nv] = |F|^2
        nv = robot.nv
        self.G = np.empty((nv + 1, nv + 1))
        self.llt = eigenpy.LLT(np.eye(nv))
        self.lm_buffers = (self.Jr, self.G, self.G[:nv, :nv], self.G[:nv, nv], self.G.ravel()[: nv * (nv + 2) : nv + 2],
                           self.Jr.T.dot, self.llt, nv * (nv + 2))
        self._lm_evaluators: dict = {}  # sign -> lm_evaluator(sign)
        self.retarget(self._parse(target))

    def evaluate(self, q: np.ndarray, jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(F(q), dF/dq) — arrays owned by the residual, overwritten next call."""
        self._evaluate(q, jacobian)
        return self.r, (self.J if jacobian else None)

    def retarget(self, target) -> None:
        """Aim at another target (already parsed by `as_target`), keeping the buffers."""
        self.target = target

    def _parse(self, target):
        """The target this residual accepts, checked (`as_target`)."""
        return as_target(target)

    def value(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """F(q), a copy."""
        return self.evaluate(self.robot.check_q(q), jacobian=False)[0].copy()

    def jacobian(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """dF/dq (size x nv), a copy."""
        return self.evaluate(self.robot.check_q(q))[1].copy()

    def second_order(self, q: np.ndarray) -> np.ndarray:
        """S(q) = sum_i F_i(q) d2F_i/dq2 (nv x nv): the exact Newton term beyond J^T J."""
        raise InvalidInputError(f"the {self.name!r} residual has no exact second derivatives")

    def lm_evaluator(self, sign: float = 1.0):
        """A function of q that fills self.r = sign * F(q) and self.J = J_lm(q), for the current target.

        J_lm is the Jacobian Levenberg-Marquardt steps with: the exact dF/dq, except for the pose
        residual's (see PoseResidual). sign = -1 lets the lean loop solve for the step itself:
        with r = -F, J^T r = -g. Made once per sign and kept: it reads the target at each call,
        so it follows `retarget`. In two parts for a caller that may not need J: its attributes
        `error(q)` (fills self.r) and then `jacobian()` (fills self.J at that q) do the same.
        """
        if sign != 1.0 and sign != -1.0:
            _check_sign(sign)  # raises
        evaluate = self._lm_evaluators.get(sign)
        if evaluate is None:
            evaluate = self._lm_evaluators[sign] = self._make_lm_evaluator(sign)
        return evaluate

    def _make_lm_evaluator(self, sign: float):
        evaluate, r = self._evaluate, self.r

        def lm_evaluate(q):
            evaluate(q, True)
            if sign == -1.0:
                np.multiply(r, -1.0, out=r)  # (not np.negative(r, out=r): numpy 2.4.6 gets it wrong on strided views)

        lm_evaluate.error, lm_evaluate.jacobian = lm_evaluate, _nothing  # (here error fills J too)
        return lm_evaluate

    def _placement(self, q: np.ndarray, jacobian: bool) -> pin.SE3:
        """The frame's pose after FK (with the joint Jacobians, for getFrameJacobian, if asked)."""
        if jacobian:
            pin.computeJointJacobians(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id)

    def _frame_hessian(self, q: np.ndarray, rf) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.computeJointKinematicHessians(self.model, self.data)
        return frame_hessian(self.model, self.data, self.frame_id, rf)

    def _evaluate(self, q, jacobian):  # pragma: no cover - abstract
        raise NotImplementedError


class PositionResidual(Residual):
    """F(q) = p(q) - p_target (3, m). J = the linear rows of the LOCAL_WORLD_ALIGNED frame Jacobian."""

    name, size = "position", 3

    def retarget(self, target) -> None:
        """Aim at another (already parsed: `as_target`) target, keeping the buffers."""
        self.target = target
        self.p_target = target.translation.copy() if isinstance(target, pin.SE3) else target

    def _evaluate(self, q, jacobian):
        oMf = self._placement(q, jacobian)
        np.subtract(oMf.translation, self.p_target, out=self.r)  # F = p(q) - p*
        if jacobian:
            self.J[:] = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]  # dp/dq

    def second_order(self, q):
        self._evaluate(q, False)
        H = self._frame_hessian(q, pin.LOCAL_WORLD_ALIGNED)
        return np.einsum("i,ijk->jk", self.r, H[:3])  # S = sum_i F_i d2p_i/dq2

    def _make_lm_evaluator(self, sign: float):
        model, data, fid, r, J = self.model, self.data, self.frame_id, self.r, self.J
        jacobians, placement, frame_jacobian, LWA = (pin.computeJointJacobians, pin.updateFramePlacement,
                                                     pin.getFrameJacobian, pin.LOCAL_WORLD_ALIGNED)

        def error(q):
            jacobians(model, data, q)  # (FK and the joint Jacobians: `jacobian` reads them)
            p = placement(model, data, fid).translation
            if sign == 1.0:
                np.subtract(p, self.p_target, out=r)  # F = p(q) - p*
            else:
                np.subtract(self.p_target, p, out=r)  # -F

        def jacobian():
            J[...] = frame_jacobian(model, data, fid, LWA)[:3]  # dp/dq

        def lm_evaluate(q):
            error(q)
            J[...] = frame_jacobian(model, data, fid, LWA)[:3]  # (jacobian() inlined: one call fewer an iteration)

        lm_evaluate.error, lm_evaluate.jacobian = error, jacobian
        return lm_evaluate


class PoseResidual(Residual):
    """F(q) = log6(T_target^-1 T(q)) (6: m then rad). J = Jlog6(M) J_local, M = T_target^-1 T(q).

    Levenberg-Marquardt (unconstrained) steps with J_lm = J_local, the frame Jacobian alone,
    as Robotics Toolbox, TRAC-IK and pink do: Jlog6(M) = I + O(|F|), so the step differs from
    the exact one by O(|F|^2) and the rate near the solution stays quadratic, while the loop
    saves the Jlog6 call and a product (`lm_evaluator`). The solution F = 0 is the same.

    Newton term: S[:, k] = (dJ/dq_k)^T F with dJ/dq_k = D_k J_local + Jlog6(M) H_local[:, :, k],
    H_local the kinematic Hessian and D_k the derivative of Jlog6 along the twist J_local e_k,
    which Pinocchio lacks: `kinik.hyperdual` gives it exactly. (Within 1e-6 rad of a half-turn
    orientation error, where log6 is not differentiable, the D_k term is left out.)
    """

    name, size = "pose", 6

    def _parse(self, target):
        return _pose_target(target, self.name)

    def retarget(self, target) -> None:
        """Aim at another (already parsed: `as_target`) pose, keeping the buffers."""
        self.target = self.T_target = target

    def _evaluate(self, q, jacobian):
        M = self.T_target.actInv(self._placement(q, jacobian))  # M = T*^-1 T(q)
        self.r[:] = pin.log6(M).vector  # F = log6(M)
        if jacobian:
            J_local = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL)
            np.matmul(pin.Jlog6(M), J_local, out=self.J)  # dF/dq = Jlog6(M) J_local

    def _make_lm_evaluator(self, sign: float):
        model, data, fid, r, J = self.model, self.data, self.frame_id, self.r, self.J
        jacobians, placement, frame_jacobian, log6, LOCAL = (pin.computeJointJacobians, pin.updateFramePlacement,
                                                             pin.getFrameJacobian, pin.log6, pin.LOCAL)

        if sign == 1.0:
            def error(q):
                jacobians(model, data, q)  # (FK and the joint Jacobians: `jacobian` reads them)
                r[...] = log6(self.T_target.actInv(placement(model, data, fid))).vector  # F = log6(T*^-1 T(q))
        else:
            def error(q):  # -F = log6(T(q)^-1 T*)  (log6(M^-1) = -log6(M))
                jacobians(model, data, q)
                r[...] = log6(placement(model, data, fid).actInv(self.T_target)).vector  # ([...] =: cheaper than [:] =)

        def jacobian():
            J[...] = frame_jacobian(model, data, fid, LOCAL)  # J_lm = J_local (Jlog6 = I + O(|F|))

        def lm_evaluate(q):
            error(q)
            J[...] = frame_jacobian(model, data, fid, LOCAL)  # (jacobian() inlined: one call fewer an iteration)

        lm_evaluate.error, lm_evaluate.jacobian = error, jacobian
        return lm_evaluate

    def second_order(self, q):
        M = self.T_target.actInv(self._placement(q, True))
        F = pin.log6(M).vector
        J_local = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL).copy()
        H = self._frame_hessian(q, pin.LOCAL)
        S = np.einsum("a,ajk->jk", pin.Jlog6(M).T @ F, H)  # sum_k H[:, :, k]^T Jlog6^T F
        D = jlog6_derivatives(M, J_local)  # D[k] = d Jlog6 / dq_k
        if D is not None:
            S += J_local.T @ np.einsum("a,kab->bk", F, D)  # S[:, k] += J_local^T D_k^T F
        return 0.5 * (S + S.T)


class MatrixResidual(Residual):
    """F(q) = the 12 upper entries of T(q) - T_target, row by row (T11 T12 T13 T14 T21 ... T34), as in the papers.

    With w_j, v_j the angular and linear columns of the LOCAL_WORLD_ALIGNED
    Jacobian: dR/dq_j = [w_j]x R, dp/dq_j = v_j; second derivatives
    d2R/dq_j dq_k = [dw_j/dq_k]x R + [w_j]x [w_k]x R, d2p/dq_j dq_k = dv_j/dq_k.
    """

    name, size = "matrix", 12

    def _parse(self, target):
        return _pose_target(target, self.name)

    def retarget(self, target) -> None:
        """Aim at another (already parsed: `as_target`) pose, keeping the buffers."""
        self.target = self.T_target = target
        self._target34 = target.homogeneous[:3].copy()

    def _evaluate(self, q, jacobian):
        oMf = self._placement(q, jacobian)
        E = oMf.homogeneous[:3] - self._target34  # 3x4: T(q) - T*
        self.r[:] = E.ravel()
        if jacobian:
            J = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
            R, V, W = oMf.rotation, J[:3], J[3:]
            dR = np.cross(W.T[:, None, :], R.T[None, :, :])  # dR[j, c] = w_j x R[:, c]  (nv x 3 x 3)
            dT = np.empty((3, 4, self.model.nv))
            dT[:, :3, :] = dR.transpose(2, 1, 0)  # dT[a, c, j] = dR_ac/dq_j
            dT[:, 3, :] = V  # dp/dq_j
            self.J[:] = dT.reshape(12, -1)

    def second_order(self, q):
        self._evaluate(q, False)
        H = self._frame_hessian(q, pin.LOCAL_WORLD_ALIGNED)
        J = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        E = self.r.reshape(3, 4)
        R = self.data.oMf[self.frame_id].rotation
        G = E[:, :3] @ R.T  # <E_R, X R> = <G, X> for any 3x3 X
        w = np.array([G[2, 1] - G[1, 2], G[0, 2] - G[2, 0], G[1, 0] - G[0, 1]])  # <G, [a]x> = w . a
        W = J[3:]
        S = np.einsum("l,ljk->jk", w, H[3:])  # sum <E_R, [dw_j/dq_k]x R>
        S += W.T @ G.T @ W - np.trace(G) * (W.T @ W)  # sum <E_R, [w_j]x [w_k]x R>, using [a]x[b]x = b a^T - (a.b) I
        S += np.einsum("i,ijk->jk", E[:, 3], H[:3])  # sum e_p . d2p/dq_j dq_k
        return 0.5 * (S + S.T)


def _nothing() -> None:
    pass


def _check_sign(sign) -> None:
    if sign not in (1.0, -1.0):
        raise ValueError(f"lm_evaluator's sign must be 1 or -1, got {sign!r}")


#: residual names and their classes
RESIDUALS = {"position": PositionResidual, "pose": PoseResidual, "matrix": MatrixResidual}


def solver_residual(robot: Robot, target, residual: str | None = None, frame=None) -> Residual:
    """The residual `solve` uses: one object per (kind, frame) kept on the robot and re-aimed
    at each target (its buffers are reused). `target` is already parsed by `as_target`."""
    if residual is None:
        residual = "pose" if isinstance(target, pin.SE3) else "position"
    key = (residual, robot.frame_id(frame))
    res = robot._residuals.get(key)
    if res is None:
        res = robot._residuals[key] = make_residual(robot, target, residual, frame)
    elif residual != "position" and not isinstance(target, pin.SE3):
        _pose_target(target, residual)  # raises: this residual needs a pose
    else:
        res.retarget(target)
    return res


def make_residual(robot: Robot, target, residual: str | None = None, frame=None) -> Residual:
    """The residual of the given name (default: "pose" for a pose target, "position" for a 3-vector)."""
    if isinstance(residual, Residual):
        return residual
    if residual is None:
        target = as_target(target)
        residual = "pose" if type(target) is pin.SE3 else "position"
    try:
        cls = RESIDUALS[residual]
    except (KeyError, TypeError):
        raise UnknownNameError("residual", residual, RESIDUALS) from None
    return cls(robot, target, frame)
