"""Equality constraints c(q) = 0 for constrained IK (`kinik.solve(..., constraints=[...])`).

    plane = kinik.Plane(normal=(0, 1, 0), offset=c)       # n . p = offset, p = the end effector's position
    y_fix = kinik.Coordinate("y", c)                       # the same plane, by its axis
    res = kinik.solve(robot, target, constraints=[plane])  # a KKT point; res.multipliers = lambda

| class                | size | c(q)                                 | A = dc/dq                        |
|----------------------|------|--------------------------------------|----------------------------------|
| `Plane`              | 1    | n . p_frame(q) - offset, |n| = 1     | n^T J_lin (LOCAL_WORLD_ALIGNED)  |
| `Coordinate`         | 1    | p_axis(q) - value                    | row `axis` of J_lin              |
| `FunctionConstraint` | m    | fun(q) (the user's)                  | jac(q) (the user's, m x nv)      |

The constraint protocol the solver uses (any object with these works):

- `size`: the number m of scalar equations;
- `evaluate(q, jacobian=True) -> (c, A)`: c of shape (m,), A of shape (m, nv) (None when
  jacobian=False); A is the derivative along `pinocchio.integrate(q, dq)`;
- `second_order(q, lam) -> (nv, nv)`: sum_i lam_i d2c_i/dq2 (used by method="newton");
- `bind(robot) -> constraint`: the constraint evaluated on that robot (`Plane(...)` holds no
  robot until `solve` binds it; binding returns a new object, the original stays unbound);
- `rebind(robot) -> constraint`: the same constraint on a robot made by `parent.lock(...)`
  (frames are found again by name; a `FunctionConstraint`'s functions, written for the
  parent's q, are called on `robot.expand(q)` and their Jacobian's columns reduced).

The Lagrangian's sign convention is L = f + lambda^T c: at a KKT point
grad f + A^T lambda = 0 (see `kinik.solvers`). All values and derivatives are
Pinocchio's analytic ones (frame Jacobians, kinematic Hessians); no finite differences.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import pinocchio as pin

from .checks import holds_bool
from .errors import ConstraintError, KinikError
from .robot import Robot, frame_hessian

__all__ = ["Constraint", "Plane", "Coordinate", "FunctionConstraint", "AXES", "bind_constraints", "rebind_constraints"]

#: axis names accepted by `Coordinate`
AXES = {"x": 0, "y": 1, "z": 2}


def _vector3(value, what: str, example: str) -> np.ndarray:
    if holds_bool(value):
        raise ConstraintError(f"{what} must be 3 numbers, e.g. {example}; got a bool ({value!r})")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConstraintError(f"{what} must be 3 numbers, e.g. {example}; got {value!r}") from None
    if arr.shape != (3,):
        raise ConstraintError(f"{what} must be 3 numbers (shape (3,)), e.g. {example}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConstraintError(f"{what} must be finite, e.g. {example}; got {arr.tolist()}")
    return arr


def _scalar(value, what: str) -> float:
    if holds_bool(value):
        raise ConstraintError(f"{what} must be a number (m); got a bool ({value!r})")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConstraintError(f"{what} must be a number (m), got {value!r}") from None
    if not np.isfinite(x):
        raise ConstraintError(f"{what} must be finite, got {x}")
    return x


class Constraint:
    """Base class of kinik's constraints: `size` equations c(q) = 0 on a robot.

    Subclasses implement `_bound_copy(robot)` and `_evaluate(q, jacobian)`; `second_order`
    is optional (the default raises: the constraint then has no exact Newton term).
    """

    size = 0

    def __init__(self):
        self.robot: Robot | None = None

    # -------------------------------------------------------------- binding
    def bind(self, robot: Robot) -> "Constraint":
        """This constraint evaluated on `robot`: self if already bound to it, else a bound copy."""
        if not isinstance(robot, Robot):
            raise ConstraintError(f"a constraint binds to a kinik.Robot, got {type(robot).__name__}")
        if self.robot is robot:
            return self
        return self._bound_copy(robot)

    def rebind(self, robot: Robot) -> "Constraint":
        """The same constraint on a locked robot (`robot.parent` the robot it was written for)."""
        return self._bound_copy(robot)

    def _bound_copy(self, robot: Robot) -> "Constraint":  # pragma: no cover - abstract
        raise NotImplementedError

    def _require_robot(self) -> Robot:
        if self.robot is None:
            raise ConstraintError(f"{self!r} is not bound to a robot: use constraint.bind(robot) "
                                  "(kinik.solve does this for you)")
        return self.robot

    # ----------------------------------------------------------- evaluation
    def evaluate(self, q: np.ndarray, jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(c(q), A(q) = dc/dq) as new arrays, shapes (size,) and (size, nv); A is None if not jacobian."""
        self._require_robot()
        return self._evaluate(np.asarray(q, dtype=float), jacobian)

    def value(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """c(q) (size,), with q checked."""
        robot = self._require_robot()
        return self.evaluate(robot.check_q(q), jacobian=False)[0]

    def jacobian(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """A(q) = dc/dq (size x nv), with q checked."""
        robot = self._require_robot()
        return self.evaluate(robot.check_q(q))[1]

    def second_order(self, q: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """sum_i lam_i d2c_i/dq2 (nv x nv): the constraint's part of the Lagrangian's Hessian."""
        raise ConstraintError(f"{type(self).__name__} has no exact second derivatives")

    def _evaluate(self, q, jacobian):  # pragma: no cover - abstract
        raise NotImplementedError


class Plane(Constraint):
    """The frame's origin stays on the plane n . p = offset (world axes, m).

    c(q) = n . p(q) - offset with n normalised: the plane is the one written,
    `normal` and `offset` are stored divided by |normal|, so c is the signed
    distance (m) of the frame's origin from the plane.
    A = n^T J_lin (the LOCAL_WORLD_ALIGNED linear rows), and
    second_order(q, lam) = lam * sum_i n_i H[i] (the kinematic Hessian): exact.

    Args:
        normal: the plane's normal (3 numbers, not all zero).
        offset: the right-hand side of n . p = offset (m); default 0.
        point: instead of `offset`, a point of the plane (3 numbers, m).
        frame: the constrained frame (name or index; default the robot's end effector).

    The second paper's plane A x + B y + D = 0 is `Plane.from_equation(A, B, 0, D)`;
    its y = c is `Plane(normal=(0, 1, 0), offset=c)` or `Coordinate("y", c)`.
    """

    size = 1

    def __init__(self, normal: Sequence[float] | np.ndarray = (0.0, 1.0, 0.0), offset: float | None = None,
                 point: Sequence[float] | np.ndarray | None = None, frame: str | int | None = None):
        super().__init__()
        n = _vector3(normal, "Plane normal", "normal=(0, 1, 0)")
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ConstraintError(f"Plane normal must be nonzero, e.g. normal=(0, 1, 0); got {n.tolist()}")
        if offset is not None and point is not None:
            raise ConstraintError("give the Plane either offset= (n . p = offset) or point= (a point of the plane), not both")
        if point is not None:
            off = float(n @ _vector3(point, "Plane point", "point=(0.1, -0.2, 0.5)"))
        else:
            off = 0.0 if offset is None else _scalar(offset, "Plane offset")
        self.normal = n / norm
        self.offset = off / norm
        if isinstance(frame, bool) or not (frame is None or isinstance(frame, (str, int, np.integer))):
            raise ConstraintError(f"frame must be a frame name or index (or None: the end effector), got {frame!r}")
        self.frame = frame
        self.frame_id: int | None = None

    @classmethod
    def from_equation(cls, a: float, b: float, c: float, d: float, frame: str | int | None = None) -> "Plane":
        """The plane a x + b y + c z + d = 0 (m)."""
        return cls(normal=(a, b, c), offset=-_scalar(d, "plane coefficient d"), frame=frame)

    def project(self, p: Sequence[float] | np.ndarray) -> np.ndarray:
        """The orthogonal projection of a point p (m) onto the plane."""
        p = _vector3(p, "point", "(0.1, 0.2, 0.3)")
        return p - (self.normal @ p - self.offset) * self.normal

    def _bound_copy(self, robot: Robot, parent: Robot | None = None) -> "Plane":
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        frame = self.frame
        if self.robot is not None and self.frame_id is not None:
            frame = self.robot.frame_name(self.frame_id)  # move by name (indices change in a reduced model)
        elif isinstance(frame, (int, np.integer)) and parent is not None:
            frame = parent.frame_name(frame)
        try:
            new.frame_id = robot.frame_id(frame)
        except KinikError as err:
            raise ConstraintError(f"{type(self).__name__}: {err}") from None
        new.frame = robot.frame_name(new.frame_id)
        new.robot = robot
        new._data = robot.model.createData()
        return new

    def rebind(self, robot: Robot) -> "Plane":
        return self._bound_copy(robot, parent=robot.parent)

    def _evaluate(self, q, jacobian):
        model, data, fid = self.robot.model, self._data, self.frame_id
        if jacobian:
            pin.computeJointJacobians(model, data, q)
        else:
            pin.forwardKinematics(model, data, q)
        p = pin.updateFramePlacement(model, data, fid).translation
        c = np.array([self.normal @ p - self.offset])
        if not jacobian:
            return c, None
        Jv = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED).reshape(6, model.nv)[:3]  # ((6,) when nv = 1)
        return c, (self.normal @ Jv)[None, :]

    def second_order(self, q, lam):
        model, data = self.robot.model, self._data
        lam = np.asarray(lam, dtype=float).reshape(-1)
        if lam.shape != (1,):
            raise ConstraintError(f"{type(self).__name__}.second_order takes 1 multiplier, got shape {lam.shape}")
        pin.computeJointJacobians(model, data, q)
        pin.computeJointKinematicHessians(model, data)
        H = frame_hessian(model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        S = lam[0] * np.einsum("i,ijk->jk", self.normal, H[:3])
        return 0.5 * (S + S.T)

    def __repr__(self) -> str:
        n = ", ".join(f"{x:.6g}" for x in self.normal)
        where = f", frame={self.frame!r}" if self.frame is not None else ""
        return f"{type(self).__name__}(normal=({n}), offset={self.offset:.6g}{where})"


class Coordinate(Plane):
    """One coordinate of the frame's origin is fixed: p_axis(q) = value (m, world axes).

    `Coordinate("y", c)` is `Plane(normal=(0, 1, 0), offset=c)`: the second paper's y = c.
    """

    def __init__(self, axis: str | int = "y", value: float = 0.0, frame: str | int | None = None):
        if isinstance(axis, str) and axis.lower() in AXES:
            k = AXES[axis.lower()]
        elif isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < 3:
            k = int(axis)
        else:
            raise ConstraintError(f"Coordinate axis must be 'x', 'y' or 'z' (or 0, 1, 2), got {axis!r}")
        normal = np.zeros(3)
        normal[k] = 1.0
        super().__init__(normal=normal, offset=_scalar(value, "Coordinate value"), frame=frame)
        self.axis = "xyz"[k]

    def __repr__(self) -> str:
        where = f", frame={self.frame!r}" if self.frame is not None else ""
        return f"Coordinate({self.axis!r}, {self.offset:.6g}{where})"


class FunctionConstraint(Constraint):
    """A general constraint c(q) = 0 from the user's functions of q.

    Args:
        fun: q -> c(q), `size` numbers.
        jac: q -> dc/dq, size x nv (the derivative along `pinocchio.integrate`; for a robot
            with only revolute/prismatic joints, the ordinary derivative).
        size: the number of equations m.
        hess: optional (q, lam) -> sum_i lam_i d2c_i/dq2 (nv x nv), for method="newton";
            without it Newton leaves the constraint's curvature out of its Hessian (exact only
            for a constraint linear in q).
        name: a label for messages.

    Shapes are checked at every evaluation; a wrong shape raises ConstraintError saying what
    was expected.
    """

    def __init__(self, fun: Callable, jac: Callable, size: int, hess: Callable | None = None, name: str = ""):
        super().__init__()
        if not callable(fun) or not callable(jac):
            raise ConstraintError("FunctionConstraint(fun, jac, size) needs fun(q) -> c (size,) and "
                                  "jac(q) -> A (size x nv), both callables")
        if hess is not None and not callable(hess):
            raise ConstraintError("FunctionConstraint hess must be a callable (q, lam) -> nv x nv, or None")
        if not isinstance(size, (int, np.integer)) or isinstance(size, bool) or size < 1:
            raise ConstraintError(f"FunctionConstraint size must be a positive integer (the number of equations), got {size!r}")
        self.fun, self.jac, self.hess = fun, jac, hess
        self.size = int(size)
        self.name = name or getattr(fun, "__name__", "function")
        self._expand: Callable | None = None  # q_reduced -> q_full (after rebind)
        self._columns: np.ndarray | None = None  # the full robot's v columns kept
        self._nv_full: int | None = None  # the full robot's nv (after rebind)

    def _bound_copy(self, robot: Robot) -> "FunctionConstraint":
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.robot = robot
        return new

    def rebind(self, robot: Robot) -> "FunctionConstraint":
        parent = robot.parent
        if parent is None:
            return self.bind(robot)
        if self._expand is not None:
            raise ConstraintError(f"FunctionConstraint {self.name!r} is already rebound to a locked robot")
        new = self._bound_copy(robot)
        new._expand = robot.expand
        cols = []
        for j in range(1, robot.model.njoints):
            joint = parent.model.joints[parent.model.getJointId(robot.model.names[j])]
            cols.extend(range(joint.idx_v, joint.idx_v + joint.nv))
        new._columns = np.array(cols, dtype=int)
        new._nv_full = parent.nv
        return new

    def _call(self, what: str, f: Callable, *args) -> np.ndarray:
        try:
            out = f(*args)
        except KinikError:
            raise
        except Exception as err:
            raise ConstraintError(f"FunctionConstraint {self.name!r}: {what} raised {type(err).__name__}: {err}") from err
        try:
            return np.array(out, dtype=float)
        except (TypeError, ValueError):
            raise ConstraintError(f"FunctionConstraint {self.name!r}: {what} must return numbers, got {out!r}") from None

    def _evaluate(self, q, jacobian):
        nv = self.robot.nv if self._nv_full is None else self._nv_full
        q_full = q if self._expand is None else self._expand(q)
        c = self._call("fun(q)", self.fun, q_full)
        if c.ndim == 0 and self.size == 1:
            c = c.reshape(1)
        if c.shape != (self.size,):
            raise ConstraintError(f"FunctionConstraint {self.name!r}: fun(q) must return {self.size} value(s) "
                                  f"(shape ({self.size},), as size={self.size} says), got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ConstraintError(f"FunctionConstraint {self.name!r}: fun(q) returned NaN or inf: {c}")
        if not jacobian:
            return c, None
        A = self._call("jac(q)", self.jac, q_full)
        if A.ndim == 1 and self.size == 1 and A.shape == (nv,):
            A = A.reshape(1, nv)
        if A.shape != (self.size, nv):
            raise ConstraintError(f"FunctionConstraint {self.name!r}: jac(q) must return a {self.size} x {nv} array "
                                  f"(size x nv: one row per equation, one column per joint velocity), got shape {A.shape}")
        if not np.all(np.isfinite(A)):
            raise ConstraintError(f"FunctionConstraint {self.name!r}: jac(q) returned NaN or inf")
        if self._columns is not None:
            A = A[:, self._columns]
        return c, A

    def second_order(self, q, lam):
        nv_own = self.robot.nv
        if self.hess is None:
            return np.zeros((nv_own, nv_own))
        nv = nv_own if self._nv_full is None else self._nv_full
        q_full = q if self._expand is None else self._expand(q)
        W = self._call("hess(q, lam)", self.hess, q_full, np.asarray(lam, dtype=float).reshape(self.size))
        if W.shape != (nv, nv):
            raise ConstraintError(f"FunctionConstraint {self.name!r}: hess(q, lam) must return an nv x nv "
                                  f"({nv} x {nv}) array, got shape {W.shape}")
        if self._columns is not None:
            W = W[np.ix_(self._columns, self._columns)]
        return 0.5 * (W + W.T)

    def __repr__(self) -> str:
        return f"FunctionConstraint({self.name!r}, size={self.size})"


def bind_constraints(constraints, robot: Robot, q0: np.ndarray) -> list:
    """The constraints bound to `robot` (c.bind(robot)) and checked once at q0: shapes (size,), (size, nv)."""
    if constraints is None:
        return []
    if hasattr(constraints, "evaluate"):  # one constraint, not in a list
        constraints = [constraints]
    cons = []
    for c in constraints:
        if not hasattr(c, "evaluate") or not hasattr(c, "size"):
            raise ConstraintError(f"constraint {c!r} is not a kinik constraint: pass kinik.Plane, kinik.Coordinate, "
                                  "kinik.FunctionConstraint, or an object with size and evaluate(q) -> (c, A)")
        c = c.bind(robot) if hasattr(c, "bind") else c
        value, A = c.evaluate(q0)
        value, A = np.asarray(value, dtype=float), np.asarray(A, dtype=float)
        if value.shape != (c.size,) or A.shape != (c.size, robot.nv):
            raise ConstraintError(f"constraint {c!r}: evaluate(q) must return c of shape ({c.size},) and A of shape "
                                  f"({c.size}, {robot.nv}) (size x nv), got {value.shape} and {A.shape}")
        cons.append(c)
    return cons


def rebind_constraints(constraints, arm: Robot):
    """Constraints built on the full robot, rebuilt on the locked one (by frame name)."""
    if not constraints:
        return constraints
    if hasattr(constraints, "evaluate"):
        constraints = [constraints]
    return [c.rebind(arm) if hasattr(c, "rebind") else c for c in constraints]
