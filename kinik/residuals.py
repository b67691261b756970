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

A residual holds its own `pinocchio.Data` and arrays (make one per thread): the arrays
`evaluate` returns are overwritten by the next call (copy them to keep).
"""

from __future__ import annotations

from typing import Sequence, Union

import numpy as np
import pinocchio as pin

from .checks import checked_transform as _checked_transform, refuse_bool, transform_error
from .errors import InvalidInputError, UnknownNameError
from .hyperdual import jlog6_derivatives
from .robot import Robot, frame_hessian

__all__ = ["Residual", "PositionResidual", "PoseResidual", "MatrixResidual", "RESIDUALS", "make_residual", "as_target",
           "target_matrix", "transform_error", "Target"]

#: what a target may be: a pose (a `pinocchio.SE3` or a 4x4 array) or a position (a 3-vector, m)
Target = Union[pin.SE3, np.ndarray, Sequence[float]]


def as_target(target: Target) -> pin.SE3 | np.ndarray:
    """A pose (`pinocchio.SE3`) from an SE3 or a 4x4 array, or a position (3-vector, m).

    A 4x4 array must be a rigid transform: last row 0 0 0 1, rotation block within 1e-6 of a
    rotation (max |R R^T - I|), which is then made exactly orthonormal. Raises InvalidInputError
    for any other shape, NaN/inf, or a 4x4 that is not a rigid transform.
    """
    if isinstance(target, pin.SE3):
        return pin.SE3(_checked_transform(target.homogeneous))
    arr = _as_array(target)
    if arr.shape == (3,):
        return arr.copy()
    return pin.SE3(_checked_transform(arr))


def target_matrix(target: Target, check: bool = True) -> tuple[str, np.ndarray]:
    """("pose", 4x4 float array) for an SE3 or a 4x4 array; ("position", 3-vector) for a point (m).
    The same checks as `as_target`, without building an SE3 (what the compiled path needs).
    check=False leaves a pose's rigid-transform check (`kernel.targets.rigid_transform`) to the caller:
    a writable C-contiguous float64 4x4 array comes back as it is, an SE3 as its homogeneous matrix (the
    compiled solve checks its target itself, with the same function); anything else is checked as usual
    (which returns a new array)."""
    if not check:
        if type(target) is np.ndarray and target.dtype is _FLOAT64 and target.shape == (4, 4) and target.flags.carray:
            return "pose", target  # (the usual case: read, never written; writable C-contiguous, as the kernel is compiled for)
        if type(target) is pin.SE3:
            return "pose", target.homogeneous  # (a new C-contiguous float64 array)
    if isinstance(target, pin.SE3):  # (a subclass, whose `homogeneous` may be anything: the SE3 it holds)
        return "pose", _checked_transform((target if type(target) is pin.SE3 else pin.SE3(target)).homogeneous)
    arr = _as_array(target)
    if arr.shape == (3,):
        return "position", arr.copy()
    return "pose", _checked_transform(arr)


_FLOAT64 = np.dtype(np.float64)  # (a singleton: `dtype is _FLOAT64` is the cheap test)


def _as_array(target) -> np.ndarray:
    if type(target) is np.ndarray and target.dtype is _FLOAT64 and target.shape == (4, 4):
        return target  # (the usual case: read, never written)
    refuse_bool(target, "target", "a pinocchio.SE3, a 4x4 array or a 3-vector of numbers (m)")
    try:
        if np.iscomplexobj(target):
            raise TypeError
        arr = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"target must be a pinocchio.SE3, a 4x4 array or a 3-vector, got {target!r}") from None
    if arr.shape not in ((3,), (4, 4)):
        raise InvalidInputError(
            f"target must be a pinocchio.SE3, a 4x4 homogeneous matrix or a 3-vector position (m); got shape {arr.shape}"
        )
    if arr.shape == (3,) and not np.isfinite(arr).all():
        raise InvalidInputError(f"target has NaN or inf entries: {arr.tolist()}")
    return arr


def _pose_target(target, residual: str) -> pin.SE3:
    target = as_target(target)
    if not isinstance(target, pin.SE3):
        raise InvalidInputError(f"the {residual!r} residual needs a pose target (SE3 or 4x4), got a 3-vector "
                                "position; use residual='position'")
    return target


class Residual:
    """Base class: F(q) of `size` entries for one frame of one robot, aimed at one target.

    Subclasses implement `_evaluate(q, jacobian, exact)` (fill self.r, self.J) and
    `second_order(q)` (S = sum_i F_i d2F_i/dq2, nv x nv); `_parse` checks a target.
    """

    name = ""
    size = 0

    def __init__(self, robot: Robot, target, frame: str | int | None = None):
        if not isinstance(robot, Robot):
            raise InvalidInputError(f"a residual needs a kinik.Robot, got {type(robot).__name__}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()  # its own: a residual is a per-call (per-thread) workspace
        self.frame_id = robot.frame_id(frame)
        self.r = np.zeros(self.size)
        self.J = np.zeros((self.size, robot.nv))
        self.target = self._parse(target)
        self._aim(self.target)

    def evaluate(self, q: np.ndarray, jacobian: bool = True, exact: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(F(q), dF/dq) — arrays owned by the residual, overwritten next call.

        exact=False gives the Jacobian Levenberg-Marquardt steps with: the same as exact,
        except for the pose residual (see PoseResidual)."""
        self._evaluate(q, jacobian, exact)
        return self.r, (self.J if jacobian else None)

    def _parse(self, target):
        """The target this residual accepts, checked (`as_target`)."""
        return as_target(target)

    def _aim(self, target) -> None:
        """Precompute what evaluations need from the (parsed) target."""

    def value(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """F(q), a copy."""
        return self.evaluate(self.robot.check_q(q), jacobian=False)[0].copy()

    def jacobian(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """dF/dq (size x nv), a copy."""
        return self.evaluate(self.robot.check_q(q))[1].copy()

    def second_order(self, q: np.ndarray, F: np.ndarray | None = None) -> np.ndarray:
        """S(q) = sum_i F_i(q) d2F_i/dq2 (nv x nv): the exact Newton term beyond J^T J (F given: sum_i F_i
        d2F_i/dq2 with those weights, what a weighted residual's term is made of)."""
        raise InvalidInputError(f"the {self.name!r} residual has no exact second derivatives")

    def _placement(self, q: np.ndarray, jacobian: bool) -> pin.SE3:
        """The frame's pose after FK (with the joint Jacobians, for getFrameJacobian, if asked)."""
        if jacobian:
            pin.computeJointJacobians(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id)

    def _frame_jacobian(self, rf) -> np.ndarray:
        """The frame Jacobian (6 x nv) after `_placement(q, True)`."""
        return pin.getFrameJacobian(self.model, self.data, self.frame_id, rf).reshape(6, self.model.nv)

    def _frame_hessian(self, q: np.ndarray, rf) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.computeJointKinematicHessians(self.model, self.data)
        return frame_hessian(self.model, self.data, self.frame_id, rf)

    def _evaluate(self, q, jacobian, exact):  # pragma: no cover - abstract
        raise NotImplementedError


class PositionResidual(Residual):
    """F(q) = p(q) - p_target (3, m). J = the linear rows of the LOCAL_WORLD_ALIGNED frame Jacobian."""

    name, size = "position", 3

    def _aim(self, target) -> None:
        self.p_target = target.translation.copy() if isinstance(target, pin.SE3) else target

    def _evaluate(self, q, jacobian, exact=True):
        oMf = self._placement(q, jacobian)
        self.r[:] = oMf.translation - self.p_target  # F = p(q) - p*
        if jacobian:
            self.J[:] = self._frame_jacobian(pin.LOCAL_WORLD_ALIGNED)[:3]  # dp/dq

    def second_order(self, q, F=None):
        self._evaluate(q, False)
        F = self.r if F is None else F
        H = self._frame_hessian(q, pin.LOCAL_WORLD_ALIGNED)
        return np.einsum("i,ijk->jk", F, H[:3])  # S = sum_i F_i d2p_i/dq2


class PoseResidual(Residual):
    """F(q) = log6(T_target^-1 T(q)) (6: m then rad). J = Jlog6(M) J_local, M = T_target^-1 T(q).

    Levenberg-Marquardt (unconstrained) steps with J_lm = J_local, the frame Jacobian alone
    (`evaluate(q, exact=False)`), as Robotics Toolbox, TRAC-IK and pink do: Jlog6(M) = I + O(|F|),
    so the step differs from the exact one by O(|F|^2) and the rate near the solution stays
    quadratic, for one call and one product fewer. The solution F = 0 is the same.

    Newton term: S[:, k] = (dJ/dq_k)^T F with dJ/dq_k = D_k J_local + Jlog6(M) H_local[:, :, k],
    H_local the kinematic Hessian and D_k the derivative of Jlog6 along the twist J_local e_k,
    which Pinocchio lacks: `kinik.hyperdual` gives it exactly. (Within 1e-6 rad of a half-turn
    orientation error, where log6 is not differentiable, the D_k term is left out.)
    """

    name, size = "pose", 6

    def _parse(self, target):
        return _pose_target(target, self.name)

    def _aim(self, target) -> None:
        self.T_target = target

    def _evaluate(self, q, jacobian, exact=True):
        M = self.T_target.actInv(self._placement(q, jacobian))  # M = T*^-1 T(q)
        self.r[:] = pin.log6(M).vector  # F = log6(M)
        if jacobian:
            J_local = self._frame_jacobian(pin.LOCAL)
            self.J[:] = pin.Jlog6(M) @ J_local if exact else J_local  # dF/dq = Jlog6(M) J_local

    def second_order(self, q, F=None):
        M = self.T_target.actInv(self._placement(q, True))
        F = pin.log6(M).vector if F is None else F
        J_local = self._frame_jacobian(pin.LOCAL).copy()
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

    def _aim(self, target) -> None:
        self.T_target = target
        self._target34 = target.homogeneous[:3].copy()

    def _evaluate(self, q, jacobian, exact=True):
        oMf = self._placement(q, jacobian)
        E = oMf.homogeneous[:3] - self._target34  # 3x4: T(q) - T*
        self.r[:] = E.ravel()
        if jacobian:
            J = self._frame_jacobian(pin.LOCAL_WORLD_ALIGNED)
            R, V, W = oMf.rotation, J[:3], J[3:]
            dR = np.cross(W.T[:, None, :], R.T[None, :, :])  # dR[j, c] = w_j x R[:, c]  (nv x 3 x 3)
            dT = np.empty((3, 4, self.model.nv))
            dT[:, :3, :] = dR.transpose(2, 1, 0)  # dT[a, c, j] = dR_ac/dq_j
            dT[:, 3, :] = V  # dp/dq_j
            self.J[:] = dT.reshape(12, -1)

    def second_order(self, q, F=None):
        self._evaluate(q, False)
        H = self._frame_hessian(q, pin.LOCAL_WORLD_ALIGNED)
        J = self._frame_jacobian(pin.LOCAL_WORLD_ALIGNED)
        E = (self.r if F is None else F).reshape(3, 4)
        R = self.data.oMf[self.frame_id].rotation
        G = E[:, :3] @ R.T  # <E_R, X R> = <G, X> for any 3x3 X
        w = np.array([G[2, 1] - G[1, 2], G[0, 2] - G[2, 0], G[1, 0] - G[0, 1]])  # <G, [a]x> = w . a
        W = J[3:]
        S = np.einsum("l,ljk->jk", w, H[3:])  # sum <E_R, [dw_j/dq_k]x R>
        S += W.T @ G.T @ W - np.trace(G) * (W.T @ W)  # sum <E_R, [w_j]x [w_k]x R>, using [a]x[b]x = b a^T - (a.b) I
        S += np.einsum("i,ijk->jk", E[:, 3], H[:3])  # sum e_p . d2p/dq_j dq_k
        return 0.5 * (S + S.T)


#: residual names and their classes
RESIDUALS = {"position": PositionResidual, "pose": PoseResidual, "matrix": MatrixResidual}


def make_residual(robot: Robot, target: Target, residual: str | None = None, frame: str | int | None = None) -> Residual:
    """The residual of the given name (default: "pose" for a pose target, "position" for a 3-vector),
    aimed at `target`, with its own workspace (one per thread)."""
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
