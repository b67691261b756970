"""Trajectories: the end effector along a straight Cartesian line, or a straight line in joint space.

    traj = kinik.trajectory.line(robot, (-0.2, 0.6, 0.4), q0, steps=50, constraints=[plane])
    traj.q, traj.positions, traj.success, traj.failed     # (51 x nq), (51 x 3), bool, indices
    jt = kinik.trajectory.joint(robot, q0, traj.q[-1], steps=50)   # for comparison

`line` puts waypoints p_k = p_0 + (k / steps) (p_end - p_0), k = 0 ... steps, on the
segment from the start FK(q0) to the target (with constraints: to the target's projection
onto them, so that the whole line can obey them), and solves IK at each one, warm-started
from the previous waypoint's answer (`kinik.solve`, constraints included). The start is
waypoint 0. A waypoint whose solve fails, or whose joints move more than `max_joint_step`
from the previous waypoint (a jump: another IK branch), is retried through intermediate
targets (up to `refine` halvings); if it still fails it is listed in `failed` and the path
goes on from it.

A pose target (SE3 / 4x4) moves the position along the same line and the rotation along the
geodesic R_0 exp(s log(R_0^T R_target)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pinocchio as pin

from ._compat import keyword_only, warn_deprecated
from .constraints import Plane, bind_constraints
from .checks import check_margin, collisions_asked, refuse_bool
from .errors import InvalidInputError, known_options
from .residuals import Target, as_target
from .robot import Robot
from .scene import Scene
from .solvers import IKResult, solve
from .tasks import refuse_task_target

__all__ = ["Trajectory", "line", "joint"]


@dataclass
class Trajectory:
    """A sampled path: waypoint k is q[k] (steps + 1 of them, the start included).

    Attributes:
        q: joint configurations (steps+1 x nq).
        positions: FK positions of the frame at each waypoint (steps+1 x 3, m).
        targets: the waypoints' targets on the straight line (steps+1 x 3, m); for `joint`, the
            points of the straight Cartesian segment between the end positions, for comparison.
        success: every waypoint solved (and within `max_joint_step` of the previous one).
        failed: indices of the failed waypoints (empty when success).
        errors: distance of each waypoint's position from its target (m).
        constraint_violation: max |c_i| at each waypoint (zeros without constraints).
        joint_steps: max |dq| between consecutive waypoints (steps; rad or m).
        messages: the solver's message per waypoint ("start" for waypoint 0).
        results: the `IKResult` of each waypoint (None for a waypoint that needed no solve).
        frame: the frame that follows the line.
        kind: "line" or "joint".
    """

    q: np.ndarray
    positions: np.ndarray
    targets: np.ndarray
    success: bool
    failed: np.ndarray
    errors: np.ndarray
    constraint_violation: np.ndarray
    joint_steps: np.ndarray
    messages: list = field(default_factory=list)
    results: list = field(default_factory=list)
    frame: str = ""
    kind: str = "line"

    @property
    def steps(self) -> int:
        """The number of segments (len(q) - 1)."""
        return len(self.q) - 1

    @property
    def max_joint_step(self) -> float:
        """The largest joint move between two consecutive waypoints (rad or m)."""
        return float(self.joint_steps.max(initial=0.0))

    def deviation(self) -> np.ndarray:
        """Distance of each position from the straight segment positions[0] -> positions[-1] (m)."""
        a, b = self.positions[0], self.positions[-1]
        d = b - a
        L2 = float(d @ d)
        s = np.clip(((self.positions - a) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(self.positions))
        return np.linalg.norm(self.positions - (a + s[:, None] * d), axis=1)

    def __len__(self) -> int:
        return len(self.q)

    def __repr__(self) -> str:
        return (f"Trajectory(kind={self.kind!r}, waypoints={len(self.q)}, success={self.success}, "
                f"failed={self.failed.tolist()}, max_error={self.errors.max(initial=0.0):.3g} m, "
                f"max_joint_step={self.max_joint_step:.3g})")


def _check_steps(steps) -> int:
    if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 1:
        raise InvalidInputError(f"steps must be a positive integer (the number of segments), got {steps!r}")
    return int(steps)


def _project(cons_raw, p: np.ndarray, frame_name: str, robot: Robot) -> np.ndarray | None:
    """The orthogonal projection of p onto the intersection of the Plane constraints, if every
    constraint is a Plane on `frame_name`; None otherwise."""
    planes = []
    for c in cons_raw:
        if not isinstance(c, Plane):
            return None
        fname = robot.frame_name(c.frame) if c.robot is None else c.robot.frame_name(c.frame_id)
        if fname != frame_name:
            return None
        planes.append(c)
    if not planes:
        return p.copy()
    N = np.array([c.normal for c in planes])
    d = np.array([c.offset for c in planes])
    return p - np.linalg.pinv(N, rcond=1e-10) @ (N @ p - d)


@known_options("kinik.trajectory.line option")
@keyword_only("steps", "constraints", "method", "residual", "tol", "frame", "max_joint_step", "refine", "max_iter")
def line(
    robot: Robot,
    target: Target,
    q0: Sequence[float] | np.ndarray,
    *,
    steps: int = 50,
    constraints: Sequence | None = None,
    method: str = "gauss-newton",
    residual: str | None = None,
    tol: float = 1e-6,
    frame: str | int | None = None,
    max_joint_step: float | None = 0.5,
    refine: int = 4,
    max_iter: int | None = None,
    scene: Scene | None = None,
    self_collision: bool = False,
    margin: float = 0.0,
) -> Trajectory:
    """Track the straight Cartesian line from FK(q0) to the target with warm-started IK.

    Args:
        robot: the robot.
        target: the line's end: a position (3-vector, m) or a pose (SE3 / 4x4).
        q0: the start configuration (waypoint 0).
        steps: the number of segments: steps + 1 waypoints, the start included.
        constraints: equality constraints every waypoint must obey (`kinik.Plane`, ...). The line
            ends at the target's projection onto them: the orthogonal one when they are all Planes
            on `frame`, else the constrained IK solution from q0 (`kinik.solve`). A start that
            violates them is first moved onto them (its projection).
        method, residual, tol, max_iter: passed to `kinik.solve` at each waypoint (residual default:
            "position" for a position target, "pose" for a pose).
        frame: the frame that follows the line (default the end effector).
        max_joint_step: the largest joint move (rad or m) allowed between two waypoints; a larger one
            is a jump (another IK branch) and counts as a failure. None: no limit.
        refine: how many times a failed or jumping waypoint is retried with halved sub-steps.
        scene, self_collision, margin: as for `kinik.solve`: every waypoint must be clear of collisions
            (coal). The line stops at the first waypoint that cannot be: the trajectory ends there, that
            waypoint failed, its message naming the pair in collision and where on the line it is. (A
            waypoint the solve steered clear, moving the joints more than max_joint_step, is a jump.)

    Returns a `Trajectory`; it never raises for an unreachable waypoint (see `failed`).

    The order before kinik 0.2, ``line(robot, q0, target)``, still works for one release with a
    DeprecationWarning: it is recognised when the second argument is a q (size nq) and the third a pose or
    a 3-vector (a robot with nq = 3 given two 3-vectors is read in the new order).
    """
    if _old_order(robot, target, q0):
        warn_deprecated("trajectory.line(robot, q0, target): the order is line(robot, target, q0) now, as in "
                        "kinik.solve; write line(robot, target, q0=q0)", stacklevel=4)
        target, q0 = q0, target
    steps = _check_steps(steps)
    q0 = robot.check_q(q0, "q0")
    refuse_task_target(target, "trajectory.line")
    target = as_target(target)
    fid = robot.frame_id(frame)
    fname = robot.frame_name(fid)
    if max_joint_step is not None:
        refuse_bool(max_joint_step, "max_joint_step", "a positive number (rad) or None")
    if max_joint_step is not None and not (isinstance(max_joint_step, (int, float)) and max_joint_step > 0):
        raise InvalidInputError(f"max_joint_step must be a positive number (rad) or None, got {max_joint_step!r}")
    refuse_bool(refine, "refine", "a non-negative integer")
    if not isinstance(refine, (int, np.integer)) or refine < 0:
        raise InvalidInputError(f"refine must be a non-negative integer, got {refine!r}")
    cons_raw = [] if constraints is None else ([constraints] if hasattr(constraints, "evaluate") else list(constraints))
    cons = bind_constraints(cons_raw, robot, q0)  # checked once, shapes included
    pose = isinstance(target, pin.SE3)
    if residual is None:
        residual = "pose" if pose else "position"
    opts = dict(method=method, residual=residual, tol=tol, frame=fid, constraints=cons or None, max_iter=max_iter,
                restarts=0)  # warm starts only: a random restart would make the joint path jump
    clear = collisions_asked(scene, self_collision, margin)
    if clear:
        model = robot._collision_model(scene, self_collision)
        opts.update(scene=scene, self_collision=self_collision, margin=check_margin(margin))
        if model.in_collision(q0, opts["margin"]):
            d = model.distance(q0)
            message = f"in collision at the start: {d.pair[0]} - {d.pair[1]} ({d.distance * 1e3:.3g} mm)"
            return _trajectory(robot, q0[None], np.array([robot.fk(q0, fid).translation]), np.array([False]), cons,
                               [message], [None], fid, "line")

    T0 = robot.fk(q0, fid)
    p_goal = target.translation if pose else target
    messages, results = ["start"], [None]
    q_start = q0
    if cons:
        violation0 = float(np.abs(np.concatenate([c.evaluate(q0, jacobian=False)[0] for c in cons])).max())
        if violation0 >= min(tol, 1e-10):  # the start is off the constraints: its projection first
            res0 = solve(robot, _pose_or_point(T0, T0.translation, pose), q0=q0, **opts)
            results[0], messages[0] = res0, "start projected: " + res0.message
            q_start = res0.q
        p_end = _project(cons_raw, p_goal, fname, robot)
        if p_end is None:  # general constraints: the constrained IK answer gives the line's end
            res_end = solve(robot, target, q0=q_start, **opts)
            p_end = robot.fk(res_end.q, fid).translation if res_end.success else p_goal
    else:
        p_end = np.array(p_goal, dtype=float)
    p_start = robot.fk(q_start, fid).translation
    R0 = robot.fk(q_start, fid).rotation
    w = pin.log3(R0.T @ target.rotation) if pose else None

    def waypoint(s: float):
        p = p_start + s * (p_end - p_start)
        return pin.SE3(R0 @ pin.exp3(s * w), p) if pose else p

    s_grid = np.linspace(0.0, 1.0, steps + 1)
    qs = [q_start]
    targets = [p_start]
    ok = [results[0] is None or results[0].success]
    for k in range(1, steps + 1):
        q_prev = qs[-1]
        res = _solve_segment(robot, waypoint, s_grid[k - 1], s_grid[k], q_prev, opts, max_joint_step, refine)
        qs.append(res.q)
        targets.append(waypoint(s_grid[k]).translation if pose else waypoint(s_grid[k]))
        good = _segment_ok(robot, res, q_prev, max_joint_step)
        ok.append(good)
        if res.success and not good:
            messages.append(f"jump: joints moved {_joint_step(robot, q_prev, res.q):.3g} > max_joint_step {max_joint_step}")
        else:
            messages.append(res.message)
        results.append(res)
        if clear and res.collision is not None:  # (the line cannot be followed clear of collisions: it stops)
            messages[-1] += f"; the line stops here (waypoint {k} of {steps}, s = {s_grid[k]:.3g})"
            break
    return _trajectory(robot, np.array(qs), np.array(targets), np.array(ok), cons, messages, results, fid, "line")


def _old_order(robot: Robot, target, q0) -> bool:
    """line(robot, q0, target), the order before kinik 0.2: a q where the target goes, a target where q0 goes."""
    if not isinstance(robot, Robot):
        return False
    a, b = _shape(target), _shape(q0)
    if a != (robot.nq,) or b is None:
        return False
    return b == (4, 4) or (b == (3,) and robot.nq != 3)


def _shape(x) -> tuple | None:
    if isinstance(x, pin.SE3):
        return (4, 4)
    try:
        return np.shape(x)
    except (TypeError, ValueError):  # (ragged nested sequences)
        return None


def _pose_or_point(T: pin.SE3, p: np.ndarray, pose: bool):
    return pin.SE3(T) if pose else np.array(p, dtype=float)


def _joint_step(robot: Robot, qa: np.ndarray, qb: np.ndarray) -> float:
    return float(np.abs(pin.difference(robot.model, qa, qb)).max())


def _solve_segment(robot, waypoint, s_a, s_b, q_prev, opts, max_joint_step, refine) -> IKResult:
    """IK at waypoint(s_b) from q_prev; on failure or a jump, through 2, 4, ... sub-steps."""
    res = solve(robot, waypoint(s_b), q0=q_prev, **opts)
    if _segment_ok(robot, res, q_prev, max_joint_step):
        return res
    best = res
    for level in range(1, refine + 1):
        n = 2**level
        q, sub = q_prev, None
        for s in np.linspace(s_a, s_b, n + 1)[1:]:
            sub = solve(robot, waypoint(s), q0=q, **opts)
            if not _segment_ok(robot, sub, q, max_joint_step):
                break
            q = sub.q
        else:
            if _segment_ok(robot, sub, q_prev, max_joint_step):
                sub.message += f" (through {n} sub-steps)"
                return sub
    return best


def _segment_ok(robot, res: IKResult, q_prev, max_joint_step) -> bool:
    return res.success and (max_joint_step is None or _joint_step(robot, q_prev, res.q) <= max_joint_step)


def _trajectory(robot, qs, targets, ok, cons, messages, results, fid, kind) -> Trajectory:
    positions = np.array([robot.fk(q, fid).translation for q in qs])
    if cons:
        viol = np.array([float(np.abs(np.concatenate([c.evaluate(q, jacobian=False)[0] for c in cons])).max())
                         for q in qs])
    else:
        viol = np.zeros(len(qs))
    steps = np.array([_joint_step(robot, a, b) for a, b in zip(qs[:-1], qs[1:])])
    return Trajectory(q=qs, positions=positions, targets=targets, success=bool(ok.all()),
                      failed=np.flatnonzero(~ok), errors=np.linalg.norm(positions - targets, axis=1),
                      constraint_violation=viol, joint_steps=steps, messages=messages, results=results,
                      frame=robot.frame_name(fid), kind=kind)


@known_options("kinik.trajectory.joint option")
@keyword_only("steps", "constraints", "frame")
def joint(
    robot: Robot,
    q_start: Sequence[float] | np.ndarray,
    q_end: Sequence[float] | np.ndarray,
    *,
    steps: int = 50,
    constraints: Sequence | None = None,
    frame: str | int | None = None,
) -> Trajectory:
    """The straight line in joint space, q_k = interpolate(q_start, q_end, k / steps) (Pinocchio's,
    so continuous joints turn the short way), for comparison with `line`.

    `targets` are the points of the straight Cartesian segment between the two end positions, so
    `errors` shows how far the end effector strays from it; with constraints, `constraint_violation`
    shows how far the joint-space path leaves them. Nothing is solved: success is always True.
    """
    steps = _check_steps(steps)
    qa, qb = robot.check_q(q_start, "q_start"), robot.check_q(q_end, "q_end")
    fid = robot.frame_id(frame)
    cons = bind_constraints(constraints, robot, qa)
    qs = np.array([pin.interpolate(robot.model, qa, qb, s) for s in np.linspace(0.0, 1.0, steps + 1)])
    pa, pb = robot.fk(qa, fid).translation, robot.fk(qb, fid).translation
    targets = pa + np.linspace(0.0, 1.0, steps + 1)[:, None] * (pb - pa)
    return _trajectory(robot, qs, targets, np.ones(steps + 1, dtype=bool), cons, ["interpolated"] * (steps + 1),
                       [None] * (steps + 1), fid, "joint")
