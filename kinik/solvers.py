"""Inverse kinematics: the Newton family over one iteration loop.

    res = kinik.solve(robot, target)                       # Levenberg-Marquardt on the pose
    res = kinik.solve(robot, (-0.2, 0.6, 0.4), q0=q0, method="newton")

With F(q) the residual (see `kinik.residuals`), J = dF/dq, f = 1/2 |F|^2 and
g = J^T F, each method is a step rule:

| method                | step dq                                      | globalisation        |
|-----------------------|----------------------------------------------|----------------------|
| "newton-raphson"      | dq = -J^+ F          (the first paper)       | none: full step      |
| "gauss-newton"        | dq = -(J^T J)^-1 g   (least squares)         | Armijo backtracking  |
| "newton"              | dq = -(J^T J + S)^-1 g, S = sum F_i d2F_i    | Armijo backtracking  |
| "levenberg-marquardt" | dq = -(J^T J + lambda I)^-1 g, lambda = 0.01 f*2 + 1e-9 | adaptive damping |

The loop is written once: q <- clip(integrate(q, alpha dq), lower, upper) —
joint limits hold in every iterate by projection (continuous joints stay on
their circle: `pinocchio.integrate`); a joint held at a limit by the gradient
is frozen for that step (a small active set). Random restarts within the
limits follow until success, the restart count or the time budget.

With constraints c(q) = 0 (`kinik.constraints`), each step solves the KKT
system  [[M, A^T], [A, 0]] [dq; lambda] = [-g; -c]  (the second paper's eq. 16),
A = dc/dq, M = J^T J (Gauss-Newton, Levenberg-Marquardt: + lambda I) or the
Hessian of the Lagrangian J^T J + S + sum lambda_i d2c_i (Newton), with an
l1-merit line search phi = f + mu |c|_1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import eigenpy
import numpy as np
import pinocchio as pin

from .errors import InvalidInputError, UnknownNameError
from .residuals import Residual, as_target, make_residual
from .robot import Robot, _as_rng

__all__ = ["solve", "IKResult", "METHODS", "LOCKING"]

#: method names accepted by `solve`
METHODS = ("levenberg-marquardt", "gauss-newton", "newton", "newton-raphson")
#: treatments of locked (broken) joints
LOCKING = ("reduced", "overwrite", "zero-column")

_ARMIJO_C = 1e-4  # sufficient decrease: f(q + a dq) <= f + c a g.dq
_MAX_HALVINGS = 30
_MAX_STEP = 1.0  # rad (or m): the line search's first trial step is at most this long


@dataclass
class IKResult:
    """What `solve` returns; a failed solve returns its best iterate, it does not raise.

    Attributes:
        q: the best configuration found (the robot's q, size nq).
        success: the residual norm reached `tol` (with constraints: a KKT point, see `solve`).
        iterations: iterations of the winning (returned) run.
        iterations_total: iterations over every start.
        error: residual norm |F(q)| at q (m for "position"; mixed m/rad otherwise).
        position_error: |p(q) - p_target| (m), from the final FK.
        orientation_error: angle of R(q)^T R_target (rad); 0.0 for a position target.
        path: every iterate's q of the winning run, start included (k+1 x nq).
        errors: residual norm of each iterate in `path`.
        time: wall time of the whole solve (s).
        method, residual: the names used.
        message: why it stopped: "converged", "max_iter", "stalled: ...", "line search failed", "timeout".
        starts: how many starts were tried (1 + restarts used).
        multipliers: Lagrange multipliers at q (constraints only; else empty).
        constraint_violation: max |c_i(q)| (0.0 without constraints).
    """

    q: np.ndarray
    success: bool
    iterations: int
    iterations_total: int
    error: float
    position_error: float
    orientation_error: float
    path: np.ndarray
    errors: np.ndarray
    time: float
    method: str
    residual: str
    message: str
    starts: int = 1
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    constraint_violation: float = 0.0

    def __repr__(self) -> str:
        return (f"IKResult(success={self.success}, error={self.error:.3g}, iterations={self.iterations}, "
                f"starts={self.starts}, time={self.time * 1e3:.3g} ms, method={self.method!r}, message={self.message!r})")


@dataclass
class _Run:
    q: np.ndarray
    f: float
    iterations: int
    message: str
    converged: bool
    path: list
    errors: list
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    violation: float = 0.0


def solve(
    robot: Robot,
    target,
    q0: Sequence[float] | np.ndarray | None = None,
    method: str = "levenberg-marquardt",
    residual: str | Residual | None = None,
    tol: float = 1e-6,
    max_iter: int | None = None,
    restarts: int = 0,
    timeout: float | None = None,
    rng: int | np.random.Generator | None = None,
    frame: str | int | None = None,
    constraints: Sequence | None = None,
    locked: Mapping[str | int, float] | None = None,
    locking: str = "reduced",
    record_path: bool = True,
) -> IKResult:
    """Solve F(q) = 0 (or min 1/2 |F(q)|^2) for q, within the joint limits.

    Args:
        robot: the robot (a locked robot works like any other).
        target: `pinocchio.SE3` or 4x4 array (a pose), or a 3-vector (a position, m).
        q0: initial guess (size nq; what TRAC-IK calls the seed); default `robot.neutral()`.
        method: one of METHODS.
        residual: "position", "pose" (default for a pose), "matrix", or a Residual object.
        tol: convergence when |F(q)| < tol (m for positions); with constraints, also |c| < tol
            and the step's predicted decrease |g.dq| + sum |lambda_i c_i| < tol^2.
        max_iter: iterations per start (default 100; 500 for newton-raphson).
        restarts: extra starts from random configurations within the limits, tried while
            unsuccessful; `timeout` (s) bounds the whole solve's time.
        rng: seed or `numpy.random.Generator` for the restarts (default seed 0: repeatable).
        frame: the frame to place (default the robot's end effector).
        constraints: equality constraints c(q) = 0 (`kinik.Plane`, ...), solved by KKT steps.
        locked: {joint: value} held fixed ("broken" joints); q0 and the result stay full-size.
        locking: how locked joints are treated: "reduced" (a reduced model, the default),
            "overwrite" (reset after each iteration) or "zero-column" (their J columns zeroed).
        record_path: keep every iterate in `IKResult.path` (turn off for speed).
    """
    start_time = time.perf_counter()
    if method not in METHODS:
        raise UnknownNameError("method", method, METHODS)
    if locking not in LOCKING:
        raise UnknownNameError("locking mode", locking, LOCKING)
    if not (isinstance(tol, (int, float)) and tol > 0):
        raise InvalidInputError(f"tol must be a positive number, got {tol!r}")
    if max_iter is None:
        max_iter = 500 if method == "newton-raphson" else 100
    if not isinstance(restarts, (int, np.integer)) or restarts < 0:
        raise InvalidInputError(f"restarts must be a non-negative integer, got {restarts!r}")
    target = as_target(target)
    q0 = robot.neutral() if q0 is None else robot.check_q(q0, "q0")

    if locked and locking == "reduced":  # solve over the reduced robot, answer in full q
        arm = robot.lock(locked)
        res = solve(arm, target, q0=arm.reduce(_with_locked(robot, q0, arm.locked)), method=method,
                    residual=residual, tol=tol, max_iter=max_iter, restarts=restarts, timeout=timeout,
                    rng=rng, frame=robot.frame_name(frame), constraints=_rebind(constraints, arm),
                    record_path=record_path)
        res.q = arm.expand(res.q)
        res.path = np.array([arm.expand(q) for q in res.path]) if len(res.path) else res.path
        res.time = time.perf_counter() - start_time
        return res

    fixed = None
    if locked:  # "overwrite" or "zero-column": hold these entries of q and v
        arm_values = robot.lock(locked).locked  # validates names, values, limits
        q0 = _with_locked(robot, q0, arm_values)
        fixed = (_fixed_v(robot, arm_values), q0.copy(), _fixed_q(robot, arm_values), locking)

    res_obj = make_residual(robot, target, residual, frame)
    if method == "newton" and type(res_obj).second_order is Residual.second_order:
        raise InvalidInputError(
            f"method 'newton' needs exact second derivatives, which the {res_obj.name!r} residual lacks "
            "(Pinocchio has no second derivative of log6); use residual='matrix' (the papers' 12 entries) "
            "or 'position', or method='gauss-newton'")
    cons = list(constraints or [])
    for c in cons:
        if not hasattr(c, "evaluate"):
            raise InvalidInputError(f"constraint {c!r} is not a kinik constraint (it needs evaluate(q) -> (c, A))")

    rng = _as_rng(rng)
    deadline = None if timeout is None else start_time + timeout
    best: _Run | None = None
    total, starts = 0, 0
    q_start = q0
    while True:
        starts += 1
        run = _run(robot, res_obj, cons, method, q_start, tol, max_iter, deadline, fixed, record_path,
                   can_abandon=starts <= restarts)
        total += run.iterations
        if best is None or (run.converged, -run.violation, -run.f) > (best.converged, -best.violation, -best.f):
            best = run
        if best.converged or starts > restarts or (deadline is not None and time.perf_counter() > deadline):
            break
        q_start = robot.random_configuration(rng)
        if fixed is not None:
            q_start = _with_locked(robot, q_start, robot.lock(locked).locked)

    return _result(robot, res_obj, target, best, total, starts, method, time.perf_counter() - start_time)


def _run(robot: Robot, res: Residual, cons: list, method: str, q: np.ndarray, tol: float, max_iter: int,
         deadline: float | None, fixed, record_path: bool, can_abandon: bool) -> _Run:
    """One start: iterate the method's step from q until converged, stalled, max_iter or the deadline."""
    model, lower, upper, nv = robot.model, robot.lower, robot.upper, robot.nv
    q = q.copy()
    tol2 = tol * tol
    r, J = res.evaluate(q)
    f = 0.5 * float(r @ r)
    at_bound = _at_bound(q, lower, upper)  # look for active limits only where some joint sits on one
    path, errors = ([q.copy()], [np.sqrt(2 * f)]) if record_path else ([], [])
    increases, lam, mu = 0, np.zeros(0), 1.0
    best_f, best_it = f, 0  # progress watch: a start that stops improving is abandoned
    patience = 30 if method == "newton-raphson" else 15
    fixed_v = fixed[0] if fixed is not None else None
    for it in range(1, max_iter + 1):
        if fixed is not None and fixed[3] == "zero-column":
            J[:, fixed_v] = 0.0  # the first paper's second treatment
        g = J.T @ r  # gradient of f = 1/2 |F|^2
        if cons:
            c, A = _stack(cons, q)
            if fixed is not None and fixed[3] == "zero-column":
                A[:, fixed_v] = 0.0
            if 2 * f < tol2 and np.abs(c).max() < tol:
                return _Run(q, f, it - 1, "converged", True, path, errors, lam, float(np.abs(c).max()))
        elif 2 * f < tol2:
            return _Run(q, f, it - 1, "converged", True, path, errors)

        # --- the step: dq from the method's model of f
        active = _active_set(q, g, lower, upper, robot) if at_bound else None
        if method == "newton-raphson":
            M = None
        elif method == "levenberg-marquardt":
            M = J.T @ J
            M.flat[:: nv + 1] += 0.01 * (2 * f) + 1e-9  # J^T J + lambda I, lambda = 0.01 |F|^2 + 1e-9
        elif method == "gauss-newton":
            M = J.T @ J
        else:  # newton: J^T J + S, S = sum F_i d2F_i
            M = J.T @ J + res.second_order(q)
            if cons:
                M += sum(ci.second_order(q, li) for ci, li in zip(cons, _split(cons, lam)) if hasattr(ci, "second_order"))
        if cons:
            dq, lam_new = _kkt_step(M if M is not None else J.T @ J, g, c, A, active, method)
            if dq is None:
                return _Run(q, f, it - 1, "stalled: constraints are contradictory or out of reach (singular KKT system)",
                            False, path, errors, lam, float(np.abs(c).max()))
            # termination of the paper's step 2.3: predicted decrease and complementarity are small
            if abs(g @ dq) + np.abs(lam_new * c).sum() < tol**2 and np.abs(c).max() < tol:
                return _Run(q, f, it - 1, "converged (KKT point)", True, path, errors, lam_new, float(np.abs(c).max()))
            mu = max(mu, 1.1 * np.abs(lam_new).max() + 1e-3)
        else:
            dq = _unconstrained_step(method, M, J, r, g, active)
            pushed = _pushed_out(q, dq, lower, upper, robot, active) if at_bound else None
            if pushed is not None:  # the step pushes a joint at a limit outward: freeze it too
                active = pushed if active is None else np.union1d(active, pushed)
                dq = _unconstrained_step(method, M, J, r, g, active)
        dq2 = float(dq @ dq)
        if not np.isfinite(dq2):
            return _Run(q, f, it - 1, "stalled: the step is not finite", False, path, errors)
        if dq2 < 1e-28 and float(g @ g) < 1e-28:
            return _Run(q, f, it - 1, "stalled: the residual cannot be reduced further (local minimum)",
                        False, path, errors, *((lam, float(np.abs(c).max())) if cons else ()))

        # --- globalisation: full step, or backtracking on f (l1 merit with constraints)
        if method in ("gauss-newton", "newton"):
            phi0 = f + mu * np.abs(c).sum() if cons else f
            slope = g @ dq - (mu * np.abs(c).sum() if cons else 0.0)
            alpha = min(1.0, _MAX_STEP / max(np.abs(dq).max(), 1e-300))  # start no longer than 1 rad
            for _ in range(_MAX_HALVINGS):
                q_new, at_bound = _step(model, q, alpha * dq, lower, upper, fixed)
                r, J = res.evaluate(q_new)
                f_new = 0.5 * float(r @ r)
                phi = f_new + mu * np.abs(_stack(cons, q_new, jacobian=False)).sum() if cons else f_new
                if phi <= phi0 + _ARMIJO_C * alpha * min(slope, 0.0):
                    break
                alpha *= 0.5
            else:
                r, J = res.evaluate(q)
                return _Run(q, f, it - 1, "line search failed", False, path, errors,
                            *((lam, float(np.abs(c).max())) if cons else ()))
        else:
            q_new, at_bound = _step(model, q, dq, lower, upper, fixed)
            r, J = res.evaluate(q_new)
            f_new = 0.5 * float(r @ r)
            if f_new > f and not cons:
                increases += 1
                if method == "levenberg-marquardt" and increases >= 2 and can_abandon:
                    q, f = q_new, f_new
                    _record(path, errors, q, f, record_path)
                    return _Run(q, f, it, "stalled: error rose twice; restarting", False, path, errors)
        if cons:
            lam = lam_new
        q, f = q_new, f_new
        _record(path, errors, q, f, record_path)
        if f < best_f * (1 - 1e-3):
            best_f, best_it = f, it
        elif it - best_it >= patience and not cons:
            return _Run(q, f, it, f"stalled: no progress in {patience} iterations", False, path, errors)
        if deadline is not None and time.perf_counter() > deadline:
            c_v = float(np.abs(_stack(cons, q, jacobian=False)).max()) if cons else 0.0
            ok = np.sqrt(2 * f) < tol and c_v < tol if cons else np.sqrt(2 * f) < tol
            return _Run(q, f, it, "converged" if ok else "timeout", ok, path, errors, lam, c_v)
    c_v = float(np.abs(_stack(cons, q, jacobian=False)).max()) if cons else 0.0
    ok = np.sqrt(2 * f) < tol and c_v < tol
    return _Run(q, f, max_iter, "converged" if ok else "max_iter", ok, path, errors, lam, c_v)


def _record(path, errors, q, f, record_path):
    if record_path:
        path.append(q.copy())
        errors.append(np.sqrt(2 * f))


def _step(model, q, dq, lower, upper, fixed):
    """(q_new, at_bound): q_new = clip(integrate(q, dq), lower, upper), locked entries reset
    ("overwrite"); at_bound tells whether some joint ended on a limit."""
    q_new = pin.integrate(model, q, dq)
    at_bound = _at_bound(q_new, lower, upper)
    if at_bound:
        np.maximum(q_new, lower, out=q_new)
        np.minimum(q_new, upper, out=q_new)
    if fixed is not None and fixed[3] == "overwrite":
        q_new[fixed[2]] = fixed[1][fixed[2]]  # the first paper's first treatment
    return q_new, at_bound


def _at_bound(q, lower, upper) -> bool:
    """True if some entry of q is on or beyond a limit."""
    return not ((lower < q).all() and (q < upper).all())


def _active_set(q, g, lower, upper, robot) -> np.ndarray | None:
    """Tangent indices of joints at a limit that the descent direction -g pushes outward (frozen this step)."""
    if robot.nq != robot.nv:  # map through the 1-dof vector joints only
        idx = robot._vector_q_to_v
        at_low = (q[idx[:, 0]] <= lower[idx[:, 0]]) & (g[idx[:, 1]] > 0)
        at_high = (q[idx[:, 0]] >= upper[idx[:, 0]]) & (g[idx[:, 1]] < 0)
        hit = idx[at_low | at_high, 1]
    else:
        hit = np.flatnonzero(((q <= lower) & (g > 0)) | ((q >= upper) & (g < 0)))
    return hit if hit.size else None


def _pushed_out(q, dq, lower, upper, robot, active) -> np.ndarray | None:
    """Tangent indices of joints at a limit that the step dq would push outward."""
    idx = robot._vector_q_to_v
    qi, vi = idx[:, 0], idx[:, 1]
    hit = vi[((q[qi] <= lower[qi]) & (dq[vi] < 0)) | ((q[qi] >= upper[qi]) & (dq[vi] > 0))]
    if active is not None:
        hit = np.setdiff1d(hit, active)
    return hit if hit.size else None


def _unconstrained_step(method, M, J, r, g, active):
    if active is not None:  # freeze joints pushed against their limits
        J = J.copy()
        J[:, active] = 0.0
        g = J.T @ r
        if M is not None:
            M = M.copy()
            M[active, :] = 0.0
            M[:, active] = 0.0
            M[active, active] = 1.0
    if method == "newton-raphson":
        return -np.linalg.lstsq(J, r, rcond=None)[0]  # dq = -J^+ F
    if method == "gauss-newton":  # min |F + J dq|: the minimum-norm solution where J loses rank
        return -np.linalg.lstsq(J, r, rcond=1e-10)[0]
    if method == "newton":
        M = _make_positive_definite(M)
    llt = eigenpy.LLT(M)
    return -llt.solve(g)


def _make_positive_definite(M: np.ndarray) -> np.ndarray:
    """M itself when Cholesky succeeds; otherwise V diag(max(|l_i|, delta)) V^T: the eigenvalues'
    absolute values, floored at delta = 1e-8 max(1, max |l_i|) (a modified Newton)."""
    if eigenpy.LLT(M).info() == eigenpy.ComputationInfo.Success:
        return M
    w, V = np.linalg.eigh(M)
    delta = 1e-8 * max(1.0, np.abs(w).max())
    return (V * np.maximum(np.abs(w), delta)) @ V.T


def _kkt_step(M, g, c, A, active, method):
    """Solve [[M, A^T], [A, 0]] [dq; lambda] = [-g; -c]; None if singular."""
    nv, m = M.shape[0], c.size
    if method == "newton":
        M = _make_positive_definite(M)
    M = M + 1e-10 * np.eye(nv)
    if active is not None:
        M = M.copy()
        A = A.copy()
        g = g.copy()
        M[active, :] = 0.0
        M[:, active] = 0.0
        M[active, active] = 1.0
        A[:, active] = 0.0
        g[active] = 0.0
    K = np.zeros((nv + m, nv + m))
    K[:nv, :nv] = M
    K[:nv, nv:] = A.T
    K[nv:, :nv] = A
    rhs = np.concatenate([-g, -c])
    sol, *_ = np.linalg.lstsq(K, rhs, rcond=None)
    if np.linalg.matrix_rank(A, tol=1e-10) < m:
        return None, None
    return sol[:nv], sol[nv:]


def _stack(cons, q, jacobian=True):
    if jacobian:
        parts = [c.evaluate(q) for c in cons]
        return np.concatenate([p[0] for p in parts]), np.vstack([p[1] for p in parts])
    return np.concatenate([c.evaluate(q, jacobian=False)[0] for c in cons])


def _split(cons, lam):
    out, k = [], 0
    for c in cons:
        n = c.size
        out.append(lam[k : k + n] if lam.size else np.zeros(n))
        k += n
    return out


def _with_locked(robot: Robot, q: np.ndarray, values: Mapping[str, float]) -> np.ndarray:
    """q with the locked joints set to their values (angles -> cos/sin for continuous joints)."""
    q = q.copy()
    for name, value in values.items():
        joint = robot.model.joints[robot.model.getJointId(name)]
        if joint.nq == 1:
            q[joint.idx_q] = value
        else:
            q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
    return q


def _fixed_v(robot: Robot, values: Mapping[str, float]) -> np.ndarray:
    return np.array([robot.model.joints[robot.model.getJointId(n)].idx_v for n in values], dtype=int)


def _fixed_q(robot: Robot, values: Mapping[str, float]) -> np.ndarray:
    idx = []
    for n in values:
        joint = robot.model.joints[robot.model.getJointId(n)]
        idx.extend(range(joint.idx_q, joint.idx_q + joint.nq))
    return np.array(idx, dtype=int)


def _rebind(constraints, arm: Robot):
    """Constraints built on the full robot, rebuilt on the locked one (by frame name)."""
    if not constraints:
        return constraints
    return [c.rebind(arm) if hasattr(c, "rebind") else c for c in constraints]


def _result(robot, res, target, run: _Run, total, starts, method, elapsed) -> IKResult:
    T = robot.fk(run.q, res.frame_id)
    if isinstance(target, pin.SE3):
        pos_err = float(np.linalg.norm(T.translation - target.translation))
        rot_err = float(np.linalg.norm(pin.log3(T.rotation.T @ target.rotation)))
    else:
        pos_err, rot_err = float(np.linalg.norm(T.translation - target)), 0.0
    r = res.evaluate(run.q, jacobian=False)[0]
    return IKResult(
        q=run.q, success=bool(run.converged), iterations=run.iterations, iterations_total=total,
        error=float(np.linalg.norm(r)), position_error=pos_err, orientation_error=rot_err,
        path=np.array(run.path) if run.path else np.zeros((0, robot.nq)), errors=np.array(run.errors),
        time=elapsed, method=method, residual=res.name, message=run.message, starts=starts,
        multipliers=np.asarray(run.multipliers), constraint_violation=float(run.violation),
    )
