"""IK for real tasks: free axes and tolerances on the pose error, and a posture kept in the null space.

    kinik.solve(robot, T, weights=(1, 1, 1, 1, 1, 0))         # the tool may spin about its own z
    kinik.solve(robot, T, tolerance=(0, 0, 0, 0.05, 0.05, 0))  # 0.05 rad of play about x and y
    kinik.solve(robot, kinik.pointing(p, axis=(0, 0, -1)))     # the tool's z along -z at p (any spin)
    kinik.solve(robot, T, posture=q_home)                      # a redundant arm: as near q_home as the task allows

**Weights and tolerance.** With F the pose residual log6(T*^-1 T) (vx vy vz wx wy wz: m, rad; the target's
axes) or the position residual p - p* (m; the world's axes), e = A F the error in `axes` ("target": A = I
for the pose, R*^T for the position; "world": R* on each 3-block of the pose, I for the position), the
residual solved is

    F_w,i = w_i dz(e_i, t_i),   dz(e, t) = e - t sign(e) where |e| >= t, else 0

so a zero weight frees that axis and a component within its half-width t_i counts as zero (TRAC-IK's
bounds). Success is |F_w| < tol. Zeroing w_x, w_y of a pose leaves exactly the rotations about the
target's z free: log3(R*^T R) = theta e_z if and only if R e_z = R* e_z.

**Posture.** With the task solved, phi(q) = 1/2 sum_k (p_k (q_k - q_ref,k))^2 (revolute and prismatic
joints) is decreased in the task's null space, each step the second level of a lexicographic least
squares (at most 1 rad), then brought back within tol by Gauss-Newton steps on the task alone: every
iterate kept solves the task (`refine`: the kernel's kernel.nullspace, in numpy). With q0=None the first
start is the posture. `objective="limits"` is the posture at the middle of the limits, each joint weighed
by 1 / its half range; `objective="manipulability"` decreases 1/2 (1 / m)^2, m = sqrt(det(J J^T)) (the
frame's Jacobian), and `Orientation(R)` the frame's rotation error against R (kernel.nullspace has the
rows of each).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
import pinocchio as pin

from .clearance import Clearance
from .errors import InvalidInputError, UnknownNameError
from .kernel import records, rules
from .kernel.rules import CLEAR_HALVINGS, CLEAR_ITER, GN_RCOND, MAX_STEP, NULL_CORRECTIONS, NULL_HALVINGS, NULL_ITER, NULL_REL
from .kernel.targets import ROTATION_TOL
from .residuals import Residual
from .robot import Robot, frame_hessian

__all__ = ["AXES", "OBJECTIVES", "Posture", "Orientation", "Pointing", "Preferring", "pointing", "preferring",
           "WeightedResidual", "TaskSpec", "check_shaping", "objective_of", "seed_mask", "task_spec", "refine",
           "objective_value", "refuse_task_target", "pointing_rows"]

#: the axes weights and tolerance are given in
AXES = tuple(rules.AXES_CODES)
#: the named objectives of `solve(..., objective=...)` (or a `Posture`, an `Orientation`)
OBJECTIVES = ("limits", "manipulability")
_TOOL_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True, eq=False)
class Posture:
    """A posture objective: phi(q) = 1/2 sum_k (weights_k (q_k - reference_k))^2 (rad, m).

    Fields:
        reference: the configuration to stay near (size nq).
        weights: per joint (size nv), >= 0; None: 1 for every joint. Continuous joints are not weighed.
    """

    reference: Sequence[float] | np.ndarray
    weights: Sequence[float] | np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Orientation:
    """An orientation objective: phi(q) = 1/2 (weight |log3(R_o^T R(q))|)^2 (rad^2), the frame's rotation R(q)
    against a preferred one, decreased in the task's null space (a position target's free rotation).

    Fields:
        rotation: the preferred rotation R_o (3x3, a 4x4 pose or a pinocchio.SE3: its rotation).
        weight: > 0 (it matters beside a posture's weights).
    """

    rotation: object
    weight: float = 1.0


@dataclass(frozen=True, eq=False)
class Preferring:
    """A position target with a preferred orientation (made by `preferring`): `solve(robot, preferring(...))`
    reaches `position` and, in its null space, turns the frame as near `objective.rotation` as it can.

    Fields:
        position: the 3-vector target (m).
        objective: the Orientation.
    """

    position: np.ndarray
    objective: Orientation


def preferring(position: Sequence[float] | np.ndarray, rotation: np.ndarray | pin.SE3, *,
               weight: float = 1.0) -> Preferring:
    """A target: the frame at `position` (m), its rotation as near `rotation` (3x3, 4x4 or SE3) as the
    position allows (the position first, the orientation in its null space: kinik.tasks)."""
    return Preferring(_finite_vector(position, 3, "position", "a 3-vector (m)"), Orientation(_rotation(rotation), weight))


@dataclass(frozen=True, eq=False)
class Pointing:
    """A target with free axes (made by `pointing`): `solve(robot, pointing(...))` solves `pose` with
    `weights` in the target's axes.

    Fields:
        pose: the 4x4 target (m).
        weights: the 6 weights on (vx, vy, vz, wx, wy, wz) in the target's axes.
    """

    pose: np.ndarray
    weights: np.ndarray


def refuse_task_target(target, what: str) -> None:
    """InvalidInputError where `target` was made by kinik.pointing or kinik.preferring, which `what` does not take
    (kinik.solve does), saying what to give instead."""
    if type(target) is Pointing:
        raise InvalidInputError(f"{what} takes a full pose or a position, not a kinik.pointing target (free axes: "
                                "kinik.solve takes it); give target.pose to reach the full pose")
    if type(target) is Preferring:
        raise InvalidInputError(f"{what} takes a full pose or a position, not a kinik.preferring target (an "
                                "objective: kinik.solve takes it); give target.position to reach the position")


def pointing_rows(targets, weights, axes: str):
    """(targets, weights) for solve_many: rows made by kinik.pointing, all with the same weights, as their poses
    and those weights (what solve does with one); other targets as they are. InvalidInputError for pointing rows
    mixed with others, pointing rows with different weights or with weights= or axes=, and preferring rows."""
    if isinstance(targets, (np.ndarray, pin.SE3)):
        return targets, weights
    try:
        rows = list(targets)
    except TypeError:
        return targets, weights  # (batch_targets says what it takes)
    kinds = {type(t) for t in rows}
    if Preferring in kinds:
        raise InvalidInputError("solve_many takes no kinik.preferring targets (an objective per row): solve each with "
                                "kinik.solve, or give their positions")
    if Pointing not in kinds:
        return rows, weights
    if kinds != {Pointing}:
        raise InvalidInputError("targets mixes kinik.pointing targets with others: give every row as a pointing "
                                "target, or every row as a pose with weights=")
    if weights is not None or axes != "target":
        raise InvalidInputError("kinik.pointing targets carry their own weights (in the target's axes): give no "
                                "weights= or axes= with them")
    w = rows[0].weights
    if any(not np.array_equal(t.weights, w) for t in rows):
        raise InvalidInputError("the kinik.pointing targets have different weights: solve_many takes one set for every "
                                "row; solve each group of equal weights in its own call")
    return [t.pose for t in rows], w


def pointing(position: Sequence[float] | np.ndarray, axis: Sequence[float] | np.ndarray, *,
             tool_axis: str = "z") -> Pointing:
    """A target: the frame at `position` (m) with its `tool_axis` ("x", "y" or "z") along `axis` (a
    direction, normalised here), free to spin about it (a 5-DOF target: that rotation's weight is 0)."""
    p = _finite_vector(position, 3, "position", "a 3-vector (m)")
    a = _finite_vector(axis, 3, "axis", "a direction, 3 numbers")
    norm = float(np.linalg.norm(a))
    if norm < 1e-12:
        raise InvalidInputError(f"axis must be a non-zero direction, got {a.tolist()}")
    if tool_axis not in _TOOL_AXES:
        raise UnknownNameError("tool axis", tool_axis, tuple(_TOOL_AXES))
    k = _TOOL_AXES[tool_axis]
    z = a / norm
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]  # (the world axis least aligned with z)
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    frame = np.column_stack([x, np.cross(z, x), z])  # a right-handed frame whose third column is z
    R = np.roll(frame, k - 2, axis=1)  # (its columns rolled so that column k is z: still right-handed)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    weights = np.ones(6)
    weights[3 + k] = 0.0
    return Pointing(T, weights)


def check_shaping(residual: str, weights, tolerance, axes: str) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The weights and tolerance of a solve as 6 floats each and the axes' code (kernel.rules), or None
    when there are none (weights all 1, tolerance all 0). A position residual takes 3 numbers (or 6 with
    zero angular entries); the matrix residual takes none (it has no axes)."""
    if axes not in AXES:
        raise UnknownNameError("axes", axes, AXES)
    if weights is None and tolerance is None:
        return None
    if residual == "matrix":
        raise InvalidInputError("weights and tolerance weigh the pose or position error's axes; the 12-entry "
                                "matrix residual has none: use residual='pose' (or 'position')")
    n = 3 if residual == "position" else 6
    w = np.ones(6) if weights is None else _components(weights, n, "weights", residual)
    t = np.zeros(6) if tolerance is None else _components(tolerance, n, "tolerance", residual)
    if not (w > 0).any():
        raise InvalidInputError(f"weights must leave some axis weighed (> 0), got {w[:n].tolist()}")
    return w, t, rules.AXES_CODES[axes]


def _components(values, n: int, name: str, residual: str) -> np.ndarray:
    """6 floats >= 0 from n (or, for a position, 6 with zero angular entries)."""
    try:
        v = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be {n} numbers >= 0, got {values!r}") from None
    if n == 3 and v.size == 6:
        if (v[3:] != 0).any():
            raise InvalidInputError(f"the position residual has no orientation: give 3 {name} (x, y, z), or 6 with "
                                    f"the angular ones 0; got {v.tolist()}")
        v = v[:3]
    if v.size != n or not np.isfinite(v).all() or (v < 0).any():
        axes = "(x, y, z)" if n == 3 else "(vx, vy, vz, wx, wy, wz)"
        raise InvalidInputError(f"{name} must be {n} finite numbers >= 0 {axes} for the {residual!r} residual, "
                                f"got {np.asarray(values).tolist()}")
    out = np.zeros(6) if name == "tolerance" else np.ones(6)
    out[:n] = v
    return out


def seed_mask(weights: np.ndarray, axes: int) -> np.ndarray:
    """The seed table query's mask (16 entries, kinik.seeds: the target's flattened 4x4) for free axes: one
    free rotation (a zero among wx, wy, wz) keeps the one direction it leaves fixed, the target's column k
    (the target's axes) or its row k (the world's); two or three free keep no rotation entry; in the world's
    axes a free position axis drops its entry."""
    mask = np.ones(16)
    free = np.flatnonzero(weights[3:6] == 0)
    for i in range(3):
        for j in range(3):
            kept = len(free) == 1 and (j == free[0] if axes == rules.TARGET_AXES else i == free[0])
            if len(free) and not kept:
                mask[4 * i + j] = 0.0
        if axes == rules.WORLD_AXES and weights[i] == 0:
            mask[4 * i + 3] = 0.0
    return mask


def objective_of(robot: Robot, posture, objective) -> tuple | None:
    """(reference (nq), preference (nv), orientation (4x4, or 0 x 4), its weight, the manipulability's scale)
    of a solve's `posture` (a q) or `objective` ("limits", "manipulability", a Posture or an Orientation),
    or None for neither."""
    if posture is not None and objective is not None:
        raise InvalidInputError("give posture=q_ref or objective=..., not both (objective=kinik.Posture(q_ref, "
                                "weights) gives both a reference and weights)")
    if posture is None and objective is None:
        return None
    if isinstance(objective, Orientation):
        R = _rotation(objective.rotation)
        weight = float(objective.weight)
        if not (np.isfinite(weight) and weight > 0):
            raise InvalidInputError(f"an Orientation's weight must be a number > 0, got {objective.weight!r}")
        T = np.eye(4)
        T[:3, :3] = R
        return np.zeros(0), np.zeros(0), T, weight, 0.0
    if objective is None or isinstance(objective, Posture):
        target = Posture(posture) if objective is None else objective
        reference = np.array(robot.check_q(target.reference, "posture"), dtype=float)
        if target.weights is None:
            weights = np.ones(robot.nv)
        else:
            weights = _finite_vector(target.weights, robot.nv, "posture weights", f"{robot.nv} numbers >= 0 (one per v)")
            if (weights < 0).any():
                raise InvalidInputError(f"posture weights must be >= 0, got {weights.tolist()}")
        return reference, weights, _NO_ORIENTATION, 1.0, 0.0
    if isinstance(objective, str) and objective == "manipulability":
        return np.zeros(0), np.zeros(0), _NO_ORIENTATION, 1.0, 1.0
    if isinstance(objective, str) and objective == "limits":
        vq, vv = robot.vector_indices
        lower, upper = robot.lower[vq], robot.upper[vq]
        reference = robot.neutral().astype(float)
        weights = np.zeros(robot.nv)
        bounded = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
        reference[vq[bounded]] = 0.5 * (lower[bounded] + upper[bounded])
        weights[vv[bounded]] = 2.0 / (upper[bounded] - lower[bounded])  # 1 / the half range
        return reference, weights, _NO_ORIENTATION, 1.0, 0.0
    raise UnknownNameError("objective", objective, OBJECTIVES + ("a kinik.Posture", "a kinik.Orientation"))


_NO_ORIENTATION = np.zeros((0, 4))


def _rotation(rotation) -> np.ndarray:
    """A rotation matrix from a 3x3 array, a 4x4 pose or a pinocchio.SE3, checked (made exactly orthonormal)."""
    if isinstance(rotation, pin.SE3):
        rotation = rotation.rotation
    try:
        R = np.array(rotation, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"a rotation must be a 3x3 matrix, a 4x4 pose or a pinocchio.SE3, got {rotation!r}") from None
    if R.shape == (4, 4):
        R = R[:3, :3]
    if (R.shape != (3, 3) or not np.isfinite(R).all() or np.abs(R @ R.T - np.eye(3)).max() > ROTATION_TOL
            or np.linalg.det(R) < 0):
        raise InvalidInputError(f"a rotation must be a 3x3 rotation matrix (orthonormal within {ROTATION_TOL:g}, det +1), a 4x4 "
                                f"pose or a pinocchio.SE3; got {np.asarray(rotation).tolist()}")
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


class TaskSpec(NamedTuple):
    """What a solve's task options become (kinik.solvers): a kernel.records.Task's fields and the Task itself.

    Fields: weights, tolerance (6 each), axes (rules' code), reference (nq) and preference (nv) of a posture
    (empty: none), seed_mask (16, see `seed_mask`), orientation (4x4 preferred pose, or 0 x 4: none) and
    orientation_weight, manipulability (the scale c of its objective 1/2 (c / m)^2; 0: none), record (the
    kernel's Task of all these), answers (with an objective: how many converged starts are refined and
    compared, the lowest objective returned; 1: the first; `solve` sets rules.OBJECTIVE_ANSWERS without q0).
    """

    weights: np.ndarray
    tolerance: np.ndarray
    axes: int
    reference: np.ndarray
    preference: np.ndarray
    seed_mask: np.ndarray
    orientation: np.ndarray
    orientation_weight: float
    manipulability: float
    record: object
    answers: int = 1

    @property
    def shaped(self) -> bool:
        """Whether the error is weighed (weights or tolerance)."""
        return self.axes != rules.UNSHAPED

    @property
    def has_objective(self) -> bool:
        """Whether there is a null-space objective (a posture, an orientation)."""
        return self.reference.size > 0 or self.orientation.shape[0] > 0 or self.manipulability > 0


def task_spec(weights: np.ndarray, tolerance: np.ndarray, axes: int, goal: tuple | None) -> TaskSpec:
    """The TaskSpec of checked weights, tolerance and axes code and an `objective_of` answer (None: none)."""
    reference, preference, orientation, weight, scale = goal if goal is not None else (
        np.zeros(0), np.zeros(0), _NO_ORIENTATION, 1.0, 0.0)
    mask = seed_mask(weights, axes)
    record = records.task(weights, tolerance, axes, reference, preference, mask, orientation, weight, scale)
    return TaskSpec(weights, tolerance, axes, reference, preference, mask, orientation, weight, scale, record)


def _finite_vector(values, n: int, name: str, what: str) -> np.ndarray:
    try:
        v = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be {what}, got {values!r}") from None
    if v.size != n or not np.isfinite(v).all():
        raise InvalidInputError(f"{name} must be {what}, got {np.asarray(values).tolist()}")
    return v


class WeightedResidual(Residual):
    """F_w = w o dz(A F, t) of a position or pose residual `inner` (see the module's docstring), with
    J_w = the rows of A J, zero in the dead zone, times w; S_w = inner's S weighed by A^T (w o F_w)."""

    def __init__(self, inner: Residual, weights: np.ndarray, tolerance: np.ndarray, axes: int):
        self.inner, self.name, self.size = inner, inner.name, inner.size
        self.robot, self.model, self.data, self.frame_id = inner.robot, inner.model, inner.data, inner.frame_id
        self.target = inner.target
        n = inner.size
        self.weights, self.tolerance = weights[:n].copy(), tolerance[:n].copy()
        R = self.target.rotation if isinstance(self.target, pin.SE3) else np.eye(3)
        if inner.name == "pose":  # e = (R* v, R* w) in world axes
            self.A = np.kron(np.eye(2), R) if axes == rules.WORLD_AXES else np.eye(6)
        else:  # e = R*^T (p - p*) in the target's axes
            self.A = R.T if axes == rules.TARGET_AXES else np.eye(3)
        self.r = np.zeros(n)
        self.J = np.zeros((n, inner.J.shape[1]))

    def _evaluate(self, q, jacobian, exact=True):
        F, J = self.inner.evaluate(q, jacobian, exact)
        e = self.A @ F
        outside = np.abs(e) >= self.tolerance  # (t = 0: every component, its row J's own)
        self.r[:] = np.where(outside, self.weights * (e - self.tolerance * np.sign(e)), 0.0)  # w dz(e, t)
        if jacobian:
            self.J[:] = (np.where(outside, self.weights, 0.0)[:, None] * self.A) @ J

    def second_order(self, q, F=None):
        self._evaluate(q, False)
        return self.inner.second_order(q, self.A.T @ (self.weights * (self.r if F is None else F)))


def refine(robot: Robot, res: Residual, q: np.ndarray, tol: float, exact: bool, task: "TaskSpec | Clearance",
           rel: float = NULL_REL) -> tuple[np.ndarray, float, float]:
    """The null-space phase from a q that solves `res` within tol, until a step gains less than rel phi or
    phi is 0 (see the module's docstring and kernel.nullspace's): (the last accepted q, phi at q, phi there).
    exact: the Jacobian the method steps with. task: the TaskSpec whose objective decreases, or a
    kinik.clearance.Clearance (a start in collision steered out of it: at most CLEAR_ITER steps and
    CLEAR_HALVINGS halvings, and no step once no sphere pair is under the margin)."""
    vq, vv = robot.vector_indices
    lower, upper = robot.lower, robot.upper
    q = q.copy()
    res.evaluate(q, True, exact)
    value = phi0 = _goal_value(robot, q, task, res)
    steering = isinstance(task, Clearance)
    for _ in range(CLEAR_ITER if steering else NULL_ITER):
        F, J = (a.copy() for a in res.evaluate(q, True, exact))
        held = np.zeros(robot.nv, dtype=bool)
        dq = _null_direction(robot, res, F, J, q, task, held)
        out = (((q[vq] <= lower[vq]) & (dq[vv] < 0)) | ((q[vq] >= upper[vq]) & (dq[vv] > 0)))
        if out.any():  # joints on a limit the step pushes outward: held, the step solved again
            held[vv[out]] = True
            res.evaluate(q, True, exact)  # (q's frame Jacobian again, for the orientation's rows)
            dq = _null_direction(robot, res, F, J, q, task, held)
        alpha, accepted = min(1.0, MAX_STEP / max(float(np.abs(dq).max()), 1e-300)), None  # (at most MAX_STEP rad)
        for _ in range(CLEAR_HALVINGS if steering else NULL_HALVINGS):
            trial = _corrected(robot, res, np.clip(pin.integrate(robot.model, q, alpha * dq), lower, upper), tol,
                               exact)
            if trial is not None:
                phi = _goal_value(robot, trial, task, res)
                if phi < value:
                    accepted = trial
                    break
            alpha *= 0.5
        if accepted is None:
            break
        gain = value - phi
        q, value = accepted, phi
        if gain <= rel * value or value == 0.0:
            break
        if steering and task.clear_of_margin(q):
            break  # (the covers show every pair clear by the margin: enough)
    return q, phi0, value


def _goal_value(robot: Robot, q: np.ndarray, task, res: Residual) -> float:
    """The null-space phase's phi at q: the task's objective, or a kinik.clearance.Clearance's (res's data
    holds q's FK)."""
    if isinstance(task, Clearance):
        return task.value(q)
    return objective_value(robot, q, task, res.data.oMf[res.frame_id], res.frame_id)


def _corrected(robot: Robot, res: Residual, x: np.ndarray, tol: float, exact: bool) -> np.ndarray | None:
    """x after Gauss-Newton steps on the task alone (x <- clip(integrate(x, -J^+ F))), at most
    NULL_CORRECTIONS, until |F| < tol; None if it does not get there (res's data then holds x's FK)."""
    for _ in range(NULL_CORRECTIONS):
        F, J = res.evaluate(x, True, exact)
        if float(F @ F) < tol * tol:
            return x
        dq = np.linalg.lstsq(J, F, rcond=GN_RCOND)[0]
        x = np.clip(pin.integrate(robot.model, x, -dq), robot.lower, robot.upper)
    F = res.evaluate(x, True, exact)[0]
    return x if float(F @ F) < tol * tol else None


def objective_value(robot: Robot, q: np.ndarray, task: TaskSpec, oMf: pin.SE3, frame_id: int) -> float:
    """phi = 1/2 |G|^2 at q, whose pose of the solved frame (frame_id) is oMf (see kernel.nullspace)."""
    phi = 0.0
    if task.reference.size:
        vq, vv = robot.vector_indices
        phi += 0.5 * float(np.sum((task.preference[vv] * (q[vq] - task.reference[vq])) ** 2))
    if task.orientation.shape[0]:
        e = pin.log3(task.orientation[:3, :3].T @ oMf.rotation)  # log3(R_o^T R)
        phi += 0.5 * task.orientation_weight ** 2 * float(e @ e)
    if task.manipulability > 0:
        m = _manipulability(robot, q, frame_id)[0]
        phi += 0.5 * (task.manipulability / m) ** 2 if m > 0 else np.inf
    return phi


def _manipulability(robot: Robot, q: np.ndarray, fid: int, gradient: bool = False) -> tuple[float, np.ndarray | None]:
    """(m, d log m / dq or None): m = sqrt(det(J J^T)) of the end frame's LOCAL_WORLD_ALIGNED Jacobian (J^T J
    for nv < 6), d log m / dq_k = tr((J J^T)^-1 J H_k^T) (kernel.nullspace); m 0 at a singular q."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    A = J @ J.T if robot.nv >= 6 else J.T @ J
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return 0.0, (np.zeros(robot.nv) if gradient else None)
    m = float(np.prod(np.diag(L)))
    if not gradient:
        return m, None
    pin.computeJointKinematicHessians(model, data)
    H = frame_hessian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    X = np.linalg.solve(A, J if robot.nv >= 6 else J.T)  # A^-1 J (or A^-1 J^T)
    if robot.nv >= 6:
        return m, np.einsum("ij,ijk->k", X, H)  # tr(A^-1 J H_k^T)
    return m, np.einsum("ji,ijk->k", X, H)  # tr(A^-1 J^T H_k)


def _secondary(robot: Robot, res: Residual, q: np.ndarray, task: TaskSpec, held: np.ndarray):
    """(G, G2 = dG/dq) at q (res's data at q, its Jacobians computed), the held joints' columns zero: the
    task's objective's, or a Clearance's."""
    if isinstance(task, Clearance):
        return task.rows(q, held)
    nv = robot.nv
    rows, blocks = [], []
    if task.reference.size:
        vq, vv = robot.vector_indices
        p = np.where(held, 0.0, task.preference)
        g = np.zeros(nv)
        g[vv] = p[vv] * (q[vq] - task.reference[vq])  # G = P (q - q_ref)
        rows.append(g)
        blocks.append(np.diag(p))
    if task.orientation.shape[0]:
        M = task.orientation[:3, :3].T @ res.data.oMf[res.frame_id].rotation  # R_o^T R
        J_local = pin.getFrameJacobian(res.model, res.data, res.frame_id, pin.LOCAL)
        w = task.orientation_weight
        rows.append(w * pin.log3(M))  # G = w log3(R_o^T R)
        blocks.append(np.where(held[None, :], 0.0, w * pin.Jlog3(M) @ J_local[3:]))  # dG/dq = w Jlog3 J_local,w
    if task.manipulability > 0:
        m, grad = _manipulability(robot, q, res.frame_id, gradient=True)
        g = task.manipulability / m if m > 0 else 0.0
        rows.append(np.array([g]))  # G = c / m
        blocks.append(np.where(held, 0.0, -g * grad)[None, :])  # dG/dq = -(c / m) d log m
    return np.concatenate(rows), np.vstack(blocks)


def _null_direction(robot: Robot, res: Residual, F, J, q, task: TaskSpec, held) -> np.ndarray:
    """dq = -J^+ F + Z y, y = argmin |G + G2 (dq1 + Z y)|^2 (the minimum-norm one; the held joints' columns of
    J and G2 dropped, their dq 0)."""
    G, G2 = _secondary(robot, res, q, task, held)
    J = np.where(held[None, :], 0.0, J)
    U, s, Vt = np.linalg.svd(J)
    rank = int(np.sum(s > GN_RCOND * s[0])) if s.size else 0
    dq = -Vt[:rank].T @ ((U[:, :rank].T @ F) / s[:rank])  # dq1 = -J^+ F
    Z = Vt[rank:].T  # null(J)
    if Z.shape[1] == 0:
        return dq
    y = np.linalg.lstsq(G2 @ Z, -(G + G2 @ dq), rcond=GN_RCOND)[0]
    dq += np.where(held, 0.0, Z @ y)
    return dq
