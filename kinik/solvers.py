"""Inverse kinematics: the Newton family, on the compiled kernel or on Pinocchio.

    res = kinik.solve(robot, T)                             # Levenberg-Marquardt on the pose (T: 4x4 or SE3)
    res = kinik.solve(robot, (-0.2, 0.6, 0.4), q0=q0, method="newton")

With F(q) the residual (see `kinik.residuals`), J = dF/dq, f = 1/2 |F|^2 and
g = J^T F, each method is a step rule:

| method                | step dq                                      | globalisation        |
|-----------------------|----------------------------------------------|----------------------|
| "newton-raphson"      | dq = -J^+ F          (the first paper)       | none: full step      |
| "gauss-newton"        | dq = -J^+ F (least squares, minimum norm)    | Armijo backtracking  |
| "newton"              | dq = -(J^T J + S)^-1 g, S = sum F_i d2F_i    | Armijo backtracking  |
|                       | (not positive definite: eigenvalues -> max(|l_i|, 1e-8 max(1, max|l|))) | |
| "levenberg-marquardt" | dq = -(J^T J + lambda I)^-1 g, lambda = 0.01 |F|^2 + 1e-9 | full step   |

Unconstrained Levenberg-Marquardt on the pose steps with the frame Jacobian J_local (exact
up to Jlog6 = I + O(|F|), as in RTB, TRAC-IK and pink); every other case, a weighted error's too
(`weights`, `tolerance`: its free components stay large), uses the exact Jacobian.

Every iterate respects the joint limits: q <- clip(integrate(q, alpha dq), lower, upper)
(continuous joints stay on their circle: `pinocchio.integrate`); a joint on a limit that the
step would push further out is frozen and the step solved again (a small active set).
Restarts follow until success, the restart count or the time budget: from the seed table's
next candidates (without q0), then random configurations within the limits.

Two implementations of this one algorithm: the compiled kernel (`kinik.kernel`, numba; the
default wherever it applies: revolute, prismatic and continuous joints, the three residuals,
`Plane`/`Coordinate` constraints, locked joints by reduction) and the Pinocchio path below
(readable and general: any joint Pinocchio models, any constraint object, the paper's
"overwrite" and "zero-column" treatments of locked joints). Tests check that both take the same
iterates. `IKResult.backend` says which one ran.

With constraints c(q) = 0 (`kinik.constraints`), min f s.t. c = 0 with the
Lagrangian L = f + lambda^T c (a KKT point: g + A^T lambda = 0, c = 0). Each step
solves the KKT system  [[M, A^T], [A, 0]] [dq; lambda~] = [-g; -c]  (the second
paper's eq. 16, whose right-hand side -grad L(x_k, lambda_k) makes the unknown the
increment lambda~ - lambda_k: the same system), A = dc/dq, by the null-space method
(one SVD of A; see `_kkt_step`), with M = J^T J (Gauss-Newton, Newton-Raphson),
J^T J + lambda I (Levenberg-Marquardt, lambda from the KKT error), or the Hessian of
the Lagrangian J^T J + S + sum lambda_i d2c_i/dq2 (Newton: kinematic Hessians, made
positive definite on the null space of A only). Every method then backtracks on the
l1 merit phi = f + mu |c|_1 (mu > max |lambda_i|) with a second-order correction;
lambda_{k+1} = lambda_k + alpha (lambda~ - lambda_k) (the paper's step 2.4). Success
is a KKT point: max |c_i| < min(tol, 1e-10), |g + A^T lambda|_inf < tol over the
joints not held by a limit, and the paper's step 2.3, |g.dq| + sum |lambda_i c_i|
< 1e-4 tol. Contradictory or unreachable constraints end the run with success
False and a message that says so ("infeasible: ...").
"""

from __future__ import annotations

import functools
import inspect
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
import pinocchio as pin

from ._compat import keyword_only
from .checks import DEFAULT_MAX_ITER, MAX_COUNT, check_margin, collisions_asked, solve_options
from .constraints import Plane, bind_constraints, rebind_constraints
from .errors import InvalidInputError, KernelError, UnknownNameError, UnknownOptionError
from .compiled import DEFAULT_KERNEL_KEY, KernelArm, kernel_arm_for
from .kernel.handoff import BATON  # (the usual call hands the kernel the process's baton, as KernelArm does)
from .kernel import records, rules  # the kernel's records; the numbers both implementations follow (damping, ...)
from .kernel.rules import (ARMIJO_C, CTOL, FLAT_G2, GN_RCOND, KKT_CAP, KKT_INCONSISTENT_REL, KKT_RANK_REL, KKT_REG,
                           KKT_STATIONARY_REL, LM_MIN, LM_W, MAX_HALVINGS, MAX_STEP, MU_MARGIN, MU_MIN, MULTIPLIER_RCOND,
                           PAPER_EPS, PD_FLOOR, PSD_DROP, RHO_DOWN, RHO_MAX, RHO_MIN, RHO_UP, STALL, VIOL_PROGRESS)
from .residuals import RESIDUALS, Residual, Target, make_residual, target_matrix
from .robot import Robot, as_rng
from .scene import Scene
from . import branches
from .branches import compiled_search, kernel_single_start, nearest_copy, search, turned_joints
from .tasks import (Orientation, Pointing, Posture, Preferring, TaskSpec, WeightedResidual, check_shaping, objective_of,
                    objective_value, refine, refuse_task_target, task_spec)

__all__ = ["solve", "IKResult", "METHODS", "LOCKING", "BACKENDS", "locked_arm", "stream_seed"]

#: method names accepted by `solve`
METHODS = rules.METHODS
#: treatments of locked (broken) joints
LOCKING = ("reduced", "overwrite", "zero-column")
#: implementations: "auto" (the compiled kernel where it applies, else Pinocchio), or one of the two
BACKENDS = ("auto", "compiled", "pinocchio")

#: with q0=None, restarts begin at the seed table's next SEED_RESTARTS candidates (abandoned early when
#: slow), then its next PATIENT_SEEDS (never abandoned early: hard targets, near a limit or a singularity,
#: need patience), then random draws (patient too)
SEED_RESTARTS, PATIENT_SEEDS = rules.SEED_RESTARTS, rules.PATIENT_SEEDS
#: with an objective (posture=, objective=) and q0=None, the refined answers compared (the lowest objective wins)
OBJECTIVE_ANSWERS = rules.OBJECTIVE_ANSWERS


@dataclass(slots=True)
class IKResult:
    """What `solve` returns; a failed solve returns its best iterate, it does not raise.

    The fields, in four groups (their order in the constructor is another, kept for compatibility):

    The answer:
        q: the best configuration found (the robot's q, size nq; a new array, within the limits).
        success: the residual norm reached `tol` (with constraints: a KKT point, see `solve`).
        message: why it stopped: "converged", "max_iter", "stalled: ...", "line search failed", "timeout",
            "infeasible: ..." (constraints); a failure over several starts ends "(the best of N starts)".

    The errors at q:
        error: the residual norm |F(q)| (m for "position"; mixed m and rad otherwise).
        position_error: |p(q) - p_target| (m), from the final FK.
        orientation_error: the angle of R(q)^T R_target (rad); 0.0 for a position target.
        constraint_violation: max |c_i(q)| (0.0 without constraints).
        multipliers: the Lagrange multipliers at q (constraints only; else empty).

    The effort:
        iterations: iterations of the winning (returned) run.
        iterations_total: iterations over every start.
        starts: how many starts were tried (1 + the restarts used).
        time: the solve's own wall time (s): not the one-off setup of a robot's first solves (setup_time).
        setup_time: the part of the call spent building what later solves reuse (s): compiling a kernel,
            or reading or building the seed table; 0.0 once they exist.

    The details:
        path: every iterate's q of the winning run, the start included ((k + 1) x nq); empty (0 x nq)
            unless ``record_path=True``.
        errors: the residual norm of each iterate in `path`.
        method: the method's name (one of `METHODS`).
        residual: the residual's name ("position", "pose" or "matrix").
        backend: "compiled" (the numba kernel) or "pinocchio": the implementation that ran.
        collision: with a scene or self_collision, when q is in collision or closer than the margin (so
            success is False): the closest pair, a `kinik.collision.Distance`; else None.
        objective: with posture= or objective=, (its value where the task was solved, its value at q):
            phi = 1/2 sum_k (w_k (q_k - q_ref,k))^2 (rad^2); else None.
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
    backend: str = "pinocchio"
    setup_time: float = 0.0
    collision: object = None
    objective: tuple[float, float] | None = None

    def __repr__(self) -> str:  # the four groups, one line each
        q = np.array2string(np.asarray(self.q), separator=", ", threshold=12, max_line_width=10**6,
                            formatter={"float_kind": lambda x: f"{x:.4g}"})
        errors = (f"error={self.error:.3g}, position_error={self.position_error:.3g} m, "
                  f"orientation_error={self.orientation_error:.3g} rad")
        if self.constraint_violation or len(self.multipliers):
            errors += f", constraint_violation={self.constraint_violation:.3g}, multipliers={len(self.multipliers)}"
        if self.collision is not None:
            errors += f", collision={self.collision.pair[0]} - {self.collision.pair[1]} ({self.collision.distance:.3g} m)"
        return (f"IKResult(success={self.success}, message={self.message!r},\n"
                f"         q={q},\n"
                f"         {errors},\n"
                f"         iterations={self.iterations} ({self.iterations_total} over {self.starts} start"
                f"{'s' if self.starts != 1 else ''}), time={self.time * 1e3:.3g} ms,\n"
                f"         method={self.method!r}, residual={self.residual!r}, backend={self.backend!r}, "
                f"path={len(self.path)} iterates)")


@dataclass(slots=True)
class _Run:
    q: np.ndarray
    f: float
    iterations: int
    message: str
    converged: bool
    path: list
    errors: list
    multipliers: np.ndarray | None = None  # (constraints only)
    violation: float = 0.0
    objective: list | None = None  # (an objective only: its value at the start of the null-space phase, at the end)


@keyword_only("method", "residual", "tol", "max_iter", "restarts", "timeout", "rng", "frame", "constraints", "locked",
              "locking", "record_path", "backend",  # (positional until 0.1: deprecated; later options never were)
              stacklevel=4)  # (the warning points at the user's line, above the public `solve` below)
def solve(
    robot: Robot,
    target: Target | Pointing | Preferring,
    q0: Sequence[float] | np.ndarray | None = None,
    *,
    method: str = "levenberg-marquardt",
    residual: str | Residual | None = None,
    tol: float = 1e-6,
    max_iter: int | None = None,
    restarts: int = 20,
    timeout: float | None = None,
    rng: int | np.random.Generator | None = None,
    frame: str | int | None = None,
    constraints: Sequence | None = None,
    locked: Mapping[str | int, float] | None = None,
    locking: str = "reduced",
    record_path: bool = False,
    backend: str = "auto",
    scene: Scene | None = None,
    self_collision: bool = False,
    margin: float = 0.0,
    weights: Sequence[float] | None = None,
    tolerance: Sequence[float] | None = None,
    axes: str = "target",
    posture: Sequence[float] | np.ndarray | None = None,
    objective: "str | Posture | None" = None,
    prefer: str | None = None,
) -> IKResult:
    """Solve F(q) = 0 (or min 1/2 |F(q)|^2) for q, within the joint limits (and clear of collisions).

    Args:
        robot: the robot (a locked robot works like any other).
        target: `pinocchio.SE3` or 4x4 array (a pose), a 3-vector (a position, m), or a target with free
            axes (`kinik.pointing`).
        q0: initial guess (size nq; what TRAC-IK calls the seed), projected into the limits; default:
            the best sample of `robot.seed_table()` (with `locked`, of the reduced robot's).
        method: one of METHODS.
        residual: "position", "pose" (default for a pose), "matrix", or a Residual object aimed at
            `target` (one aimed elsewhere, or made for another robot, is refused).
        tol: convergence when |F(q)| < tol (m for positions). With constraints: max |c_i| <
            min(tol, 1e-10) and either |F| < tol or a KKT point (see the module's docstring):
            the distance to the target is then reported (`position_error`), it need not be 0.
        max_iter: iterations per start (default 100; 500 for newton-raphson).
        restarts: extra starts, tried while unsuccessful (default 20; 0 for a single run from q0):
            with q0=None the seed table's next SEED_RESTARTS candidates (abandoned early when slow),
            its next PATIENT_SEEDS, then random configurations within the limits (those two never
            abandoned early).
        timeout: a bound (s) on the time from the first start on, checked between starts (a robot's
            first solve without q0 builds its seed table before the clock starts: `IKResult.setup_time`).
        rng: seed or `numpy.random.Generator` for the restarts' random draws (default seed 0: repeatable).
        frame: the frame to place (default the robot's end effector).
        constraints: equality constraints c(q) = 0 (`kinik.Plane`, ...), solved by KKT steps.
        locked: {joint: value} held fixed ("broken" joints); q0 and the result stay full-size.
        locking: how locked joints are treated: "reduced" (a reduced model, the default),
            "overwrite" (reset after each iteration) or "zero-column" (their J columns zeroed).
        record_path: keep every iterate in `IKResult.path` (off by default: it costs time).
        backend: "auto" (the compiled kernel where it applies, else Pinocchio; while the kernel compiles
            for the first time on this machine, in the background, Pinocchio), "compiled" (waits for the
            kernel; raises KernelError where it does not apply, saying why) or "pinocchio".
        scene: obstacles (a `kinik.Scene`, robot base frame) the answer must be clear of.
        self_collision: the answer must be clear of self-collision too (`robot.collision_pairs()`).
        margin: with a scene or self_collision, every pair checked must be at least this far apart (m).
            Success then also means coal finds no pair closer than `margin` at q; each start's answer in
            collision counts as a failed start, and the next start is tried (`IKResult.collision` says
            which pair was closest when every start failed so). The start from q0 and a last start are
            first steered out of collision in the task's null space (docs/collisions.md).
        weights: 6 weights >= 0 on the pose error (vx, vy, vz, wx, wy, wz; 3 for a position), in `axes`; a 0
            frees that axis (`kinik.tasks`). Success is then judged on the weighted error (`error`).
        tolerance: 6 half-widths (m, rad; 3 for a position): an error component within its half-width
            counts as zero.
        axes: "target" (the target's axes, default) or "world": the axes of weights and tolerance.
        posture: a configuration (nq) to stay near: with the task solved, 1/2 |q - posture|^2 is decreased
            in the task's null space (`IKResult.objective` reports it); the task's tol still holds. With
            q0=None the first start is the posture (never abandoned early; then random restarts), and the
            first OBJECTIVE_ANSWERS starts that converge are refined and compared: the answer is the one
            nearest the posture (with a q0, the first start that converges: near q0).
        objective: "limits" (stay near the middle of the joint limits), "manipulability" (raise
            sqrt(det(J J^T)): the objective is 1/2 (1 / m)^2), a `kinik.Posture(q, weights)` or a
            `kinik.Orientation(R, weight)` (a position target's rotation near R); not with `posture`. With
            q0=None, as for posture: the lowest objective of OBJECTIVE_ANSWERS refined answers.
        prefer: "nearest": of every branch that reaches the pose (the search of `kinik.solve_all`, bounded
            by `timeout`, default NEAREST_TIMEOUT), the one nearest q0 (the current configuration, needed):
            what a controller following a path wants. `IKResult.starts` counts the search's single starts.
    """
    start_time = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InvalidInputError(f"robot must be a kinik.Robot (kinik.load(...)), got {type(robot).__name__}")
    try:  # the usual call, every option at its default (`==` on tuples tests identity first): one kernel call
        plain = (method, residual, tol, max_iter, restarts, timeout, rng, frame, constraints, locked, locking,
                 record_path, backend, scene, self_collision, margin, weights, tolerance, axes, posture, objective,
                 prefer) == _DEFAULTS and type(tol) is float and type(restarts) is int
        # (the usual bounded or collision-free call: the same, with restarts, a timeout, a scene or
        # self_collision and a margin, each of the type solve_options and check_margin take without a call)
        quick = not plain and (method, residual, tol, max_iter, rng, frame, constraints, locked, locking, record_path,
                               backend, weights, tolerance, axes, posture, objective, prefer) == _DEFAULTS_QUICK \
            and type(tol) is float and _quick_types(restarts, timeout, scene, self_collision, margin)
    except (TypeError, ValueError):  # (an option that cannot be compared so, e.g. an array: checked below)
        plain = quick = False
    if plain:
        res = _solve_plain(robot, target, q0, start_time)
        if res is not None:
            return res
    elif quick:
        res = _solve_plain(robot, target, q0, start_time, scene, self_collision, margin, restarts, timeout)
        if res is not None:
            return res
    if prefer is not None:
        return _solve_nearest(robot, target, q0, start_time, prefer=prefer, method=method, residual=residual, tol=tol,
                              timeout=timeout, rng=rng, frame=frame, scene=scene, self_collision=self_collision,
                              margin=margin, others=dict(max_iter=max_iter, constraints=constraints, locked=locked,
                                                         record_path=record_path, weights=weights,
                                                         tolerance=tolerance, posture=posture, objective=objective),
                              backend=backend, restarts=restarts)
    clear, built = None, 0.0  # with a scene or self_collision: (the collision model, the margin)
    if collisions_asked(scene, self_collision, margin) and not (locked and locking == "reduced"):
        # (with joints locked by reduction, the reduced robot's model: the solve below on it builds that)
        clear, built = _clear_of(robot, scene, self_collision, margin, start_time)
    if locking not in LOCKING:
        raise UnknownNameError("locking mode", locking, LOCKING)
    if backend not in BACKENDS:
        raise UnknownNameError("backend", backend, BACKENDS)
    if (max_iter is None and timeout is None and rng is None and type(tol) is float and 0.0 < tol < math.inf
            and type(restarts) is int and 0 <= restarts <= MAX_COUNT and method in METHODS):
        max_iter = DEFAULT_MAX_ITER[method]  # (the usual options, as solve_options takes them, without the call)
    else:
        tol, max_iter, restarts, timeout = solve_options(method, METHODS, tol, max_iter, restarts, timeout, rng)
    if not isinstance(record_path, (bool, np.bool_)):
        raise InvalidInputError(f"record_path must be True or False, got {record_path!r}")
    if constraints is not None:
        constraints = _as_list(constraints)  # (once: a generator is read once)
    if type(target) is Pointing:
        if weights is not None or axes != "target":
            raise InvalidInputError("a kinik.pointing target carries its own weights (in the target's axes): "
                                    "give no weights= or axes= with it")
        target, weights = target.pose, target.weights
    elif type(target) is Preferring:
        if posture is not None or objective is not None:
            raise InvalidInputError("a kinik.preferring target carries its own objective (the orientation): give "
                                    "no posture= or objective= with it")
        target, objective = target.position, target.objective
    # ("pose", 4x4) or ("position", 3-vector); a pose is checked here, or by the kernel where it may run (below)
    checked = backend == "pinocchio" or bool(locked) or isinstance(residual, Residual)
    if (not checked and type(target) is np.ndarray and target.dtype is _FLOAT64 and target.shape == (4, 4)
            and target.flags.carray):
        kind, T = "pose", target  # (the usual case, as target_matrix(target, check=False) takes it, without the call)
    else:
        kind, T = target_matrix(target, check=checked)
    if residual is None:  # (the usual case, as _residual_name takes it, without the call)
        res_name = "pose" if kind == "pose" else "position"
    else:
        res_name, frame = _residual_name(robot, kind, T, residual, frame)
    task = None  # (weights, tolerance, axes code, posture reference, preference): kernel.records.Problem's
    if weights is not None or tolerance is not None or axes != "target" or posture is not None or objective is not None:
        task = _task(robot, res_name, weights, tolerance, axes, posture, objective, constraints)
        if q0 is None and task is not None and task.has_objective:  # (no q0: the best of a few answers)
            task = task._replace(answers=OBJECTIVE_ANSWERS)
            if task.reference.size:
                q0 = task.reference.copy()  # (a posture: the first start is the posture, the answer near it)
    if q0 is not None and not (type(q0) is np.ndarray and q0.dtype is _FLOAT64 and q0.shape == (robot.nq,)
                               and q0.flags.carray):
        # a list, another dtype or size: made an array, or refused, here; a read-only or strided array: copied
        # (the kernel is compiled for writable C-contiguous arrays: another layout would compile another one)
        q0 = np.array(robot.check_q(q0, "q0"))
    record_path = bool(record_path)

    waited = 0.0
    if not locked and backend != "pinocchio":
        plain = residual is None and constraints is None  # (the usual case: nothing the kernel could refuse)
        why = (None if plain and not record_path
               else _kernel_refusal(robot, robot.frame_id(frame), constraints, residual, record_path, max_iter))
        if why is None:
            found = time.perf_counter()
            compiled = kernel_arm_for(robot, frame)
            if type(compiled) is not KernelArm:
                why = compiled  # the model cannot be compiled: the reason
            elif backend == "compiled" or compiled.ready():  # (else it compiles: Pinocchio meanwhile)
                found = time.perf_counter() - found  # (this call built the arm if it took as long: setup)
                found = found if found >= compiled.build_time else 0.0
                planes = _NO_PLANES if plain else _planes(robot, constraints, frame)
                return _solve_compiled(compiled, kind, T, q0, planes, start_time, method, res_name, tol, max_iter,
                                       restarts, timeout, rng, record_path, built + found, clear, task)
            else:  # (this call built the arm, and began the kernel's compile, if it took as long: setup)
                waited = time.perf_counter() - found
                waited = waited if waited >= compiled.build_time else 0.0
        if backend == "compiled":
            if q0 is not None:
                robot.check_q(q0, "q0")  # (a bad q0 is refused as such first, as on every other path)
            raise KernelError(f"the compiled kernel cannot run this solve: {why}; use backend='auto' or 'pinocchio'")
    waited += built
    if not checked and kind == "pose":  # (the kernel did not take this solve: check the pose here)
        T = target_matrix(T)[1]
    if q0 is not None:  # (the kernel checks q0 itself: here, for the other paths)
        q0 = np.clip(robot.check_q(q0, "q0"), robot.lower, robot.upper)  # a start outside the limits: projected
    opts = dict(method=method, residual=res_name, tol=tol, max_iter=max_iter, restarts=restarts, timeout=timeout,
                rng=rng, record_path=record_path)
    if locked:  # broken joints: the reduced robot, built once and kept on `robot`
        arm = locked_arm(robot, locked)
        frame_name = robot.frame_name(frame)
        if locking == "reduced":  # solve over the reduced robot, answer in full q
            given = q0 is not None and (task is None or task.answers == 1)  # (not the posture put in for none)
            q0_arm = arm.reduce(_with_locked(robot, q0, arm.locked)) if given else None
            shaped = {} if task is None else _reduced_task(robot, arm, task, weights, tolerance, axes)
            res = solve(arm, T, q0=q0_arm, frame=frame_name, constraints=rebind_constraints(constraints, arm),
                        backend=backend, scene=scene, self_collision=self_collision, margin=margin, **shaped, **opts)
            res.q = arm.expand(res.q)
            res.path = np.array([arm.expand(q) for q in res.path]) if len(res.path) else np.zeros((0, robot.nq))
            res.time = time.perf_counter() - start_time - res.setup_time
            return res
        if backend == "compiled":
            raise KernelError(f"locking={locking!r} runs on the Pinocchio path only (the kernel locks joints by "
                              "reduction: locking='reduced')")
        return _solve_pinocchio(robot, kind, T, q0, frame, constraints, start_time, arm=arm, locking=locking,
                                setup=built, clear=clear, task=task, **opts)
    return _solve_pinocchio(robot, kind, T, q0, frame, constraints, start_time, setup=waited, clear=clear, task=task,
                            **opts)


#: solve's options at their defaults, in its signature's order: the usual call (see `_solve_plain`)
_DEFAULTS = tuple(p.default for p in inspect.signature(solve).parameters.values() if p.kind is p.KEYWORD_ONLY)
#: the defaults of every option but restarts, timeout, scene, self_collision and margin (see `_solve_plain`)
_DEFAULTS_QUICK = tuple(p.default for p in inspect.signature(solve).parameters.values() if p.kind is p.KEYWORD_ONLY
                        and p.name not in ("restarts", "timeout", "scene", "self_collision", "margin"))
_DEFAULT_METHOD, _DEFAULT_TOL, _DEFAULT_RESTARTS = (inspect.signature(solve).parameters[name].default
                                                    for name in ("method", "tol", "restarts"))
#: the kernel's Options of the usual call, without q0 (seeded) and with one: every start in one call
_PLAIN_OPTIONS = {seeded: records.options(rules.RESIDUAL_CODES["pose"], METHODS.index(_DEFAULT_METHOD), seeded, True,
                                          _DEFAULT_TOL, DEFAULT_MAX_ITER[_DEFAULT_METHOD], _DEFAULT_RESTARTS, 0, False)
                  for seeded in (True, False)}


@functools.lru_cache(maxsize=16)
def _first_start_options(restarts: int) -> dict:
    """The usual call's options (`_PLAIN_OPTIONS`) for its first start alone, with these restarts (the start
    rules read them): a bounded or collision-free call runs that start in one kernel call (KernelArm.first_start),
    and goes on through KernelArm.solve only where it does not end the solve (`_solve_plain`)."""
    return {seeded: options._replace(restarts=restarts, first_start=0, last_start=1)
            for seeded, options in _PLAIN_OPTIONS.items()}


_solve = solve  # the general path: every option, checked (`solve` below answers the usual call first)
_general = _solve.__wrapped__  # (the same without keyword_only's frame: for a call with no option by position)


@functools.wraps(_solve)  # (its signature, its docstring)
def solve(*args, _fallback: bool = True, **options):
    """The usual call, `solve(robot, target)` or `solve(robot, target, q0)` (q0 by position or keyword) with
    every option at its default, in one kernel call and no other kinik function, where the target is a float64
    4x4 array or an SE3, q0 None or a float64 array of size nq, and the kernel (and without q0 the seed table)
    is ready in this process. The kernel reads the arrays as they are, and refuses one that is not C-contiguous
    (rules.LAYOUT). Any other call runs the general path (`_solve`), which checks the arguments (saying what
    is wrong, or copying what is laid out otherwise), builds what is missing and counts that as setup; it
    hands a call whose options are all at their defaults back here, with _fallback=False (None, not the
    general path, where this cannot answer it).

    Flat on purpose, and the function users call itself (no wrapper's frame): between a program's calls its
    caches go cold, and each function, record and lookup on the way costs cache misses (`python -m bench call
    --sweep 32`)."""
    start_time = time.perf_counter()
    if len(args) == 2 and "q0" in options:
        args = (*args, options.pop("q0"))  # (q0 by keyword: as by position)
    if options or not 2 <= len(args) <= 3:  # (options by position, deprecated: keyword_only's wrapper takes them)
        if len(args) <= 3 and options.keys() <= _QUICK_OPTIONS:  # (the bounded or collision-free call)
            res = _solve_quick(args, options, start_time)
            if res is not None:
                return res
        elif not options.keys() <= _OPTION_NAMES:
            name = min(options.keys() - _OPTION_NAMES)
            raise UnknownOptionError("kinik.solve option", name, sorted(_OPTION_NAMES))
        return (_general if len(args) <= 3 else _solve)(*args, **options)
    robot, target, q0 = args if len(args) == 3 else (*args, None)
    if type(target) is pin.SE3:
        target = target.homogeneous  # (a new C-contiguous float64 array, checked by the kernel)
    elif not (type(target) is np.ndarray and target.dtype is _FLOAT64 and target.shape == (4, 4)):
        return _general(robot, target, q0) if _fallback else None  # (the shape for numba's unboxing too)
    # (the lookup kernel_arm_for makes through robot.cached, without its two calls)
    compiled = robot._cache.get(DEFAULT_KERNEL_KEY) if isinstance(robot, Robot) else None
    if type(compiled) is not KernelArm:
        return _general(robot, target, q0) if _fallback else None
    if q0 is None:
        direct = compiled.direct_seeded
        if direct is None:
            return _general(robot, target, q0) if _fallback else None
        call, plan, no_q0, extra = direct
        q = np.empty(compiled.nq)
        result = call(BATON, plan, target, no_q0, _PLAIN_OPTIONS[True], q, extra,
                      compiled.workspaces.seeded or compiled.workspace(True))
    else:
        direct = compiled.direct_q0
        if direct is None or not (type(q0) is np.ndarray and q0.dtype is _FLOAT64 and q0.shape == (compiled.nq,)):
            return _general(robot, target, q0) if _fallback else None
        call, plan, extra = direct
        q = np.empty(compiled.nq)
        result = call(BATON, plan, target, q0, _PLAIN_OPTIONS[False], q, extra,
                      compiled.workspaces.q0 or compiled.workspace(False))
    status, converged, iterations, total, code, starts, violation, position_error, orientation_error, error, _, \
        patience = result
    if status != 1:  # (a target or q0 the kernel refused: the general path says what is wrong, or copies it)
        return _general(robot, target, q0) if _fallback else None
    message = rules.MESSAGES[code]  # (kernel_result's lines, inline: a call less on the usual call's way)
    if not (converged and starts == 1):
        message = worded(message, patience, violation, False, starts, converged)
    none = compiled._no_lam
    return IKResult(q, converged, iterations, total, error, position_error, orientation_error, compiled._no_path, none,
                    time.perf_counter() - start_time, _DEFAULT_METHOD, "pose", message, starts, none, violation,
                    "compiled", 0.0)


#: the keyword arguments solve takes
_OPTION_NAMES = frozenset(name for name in inspect.signature(_general).parameters if name not in ("robot", "target"))
#: the options `_solve_quick` takes (the others at their defaults)
_QUICK_OPTIONS = frozenset(("restarts", "timeout", "scene", "self_collision", "margin"))


def _quick_types(restarts, timeout, scene, self_collision, margin) -> bool:
    """Whether `_solve_plain` takes these options as they are: restarts an int in range, timeout None or a float
    > 0 (s), and a margin other than 0.0 only with a scene or self_collision (a margin alone, or one of another
    type, is refused or converted by the general path's checks)."""
    return (type(restarts) is int and 0 <= restarts <= MAX_COUNT
            and (timeout is None or (type(timeout) is float and 0.0 < timeout < math.inf))
            and (scene is not None or self_collision is not False or (type(margin) is float and margin == 0.0)))


def _solve_quick(args: tuple, options: dict, start_time: float) -> IKResult | None:
    """solve(robot, target[, q0], restarts=, timeout=, scene=, self_collision=, margin=), the other options at
    their defaults, where each given is of a type `_solve_plain` takes (`_quick_types`): straight to it, as the
    general path hands such a call there after comparing its options. None where the general path must run
    (it checks, refuses or converts what is given otherwise)."""
    restarts, timeout = options.get("restarts", _DEFAULT_RESTARTS), options.get("timeout")
    scene, self_collision, margin = options.get("scene"), options.get("self_collision", False), options.get("margin", 0.0)
    if not _quick_types(restarts, timeout, scene, self_collision, margin):
        return None
    robot, target, q0 = args if len(args) == 3 else (*args, None)
    if not isinstance(robot, Robot):
        return None
    return _solve_plain(robot, target, q0, start_time, scene, self_collision, margin, restarts, timeout)


if TYPE_CHECKING:
    solve = _solve  # noqa: F811 (type checkers see the general path's signature, which `solve` has)


def _task(robot: Robot, residual: str, weights, tolerance, axes, posture, objective, constraints) -> TaskSpec | None:
    """The TaskSpec (kinik.tasks) of a solve's task options, checked; None for the plain task. Weights
    without an objective come from a small cache: a program passes the same ones call after call."""
    if posture is None and objective is None:
        try:
            return _shaped_task(residual, _numbers(weights), _numbers(tolerance), axes)
        except (TypeError, ValueError):  # (not numbers, or not hashable: checked, and refused, below)
            pass
    shaping = check_shaping(residual, weights, tolerance, axes)
    goal = objective_of(robot, posture, objective)
    if goal is not None and constraints:
        raise InvalidInputError("posture= and objective= are decreased in the task's null space, which constraints "
                                "would change: give constraints or an objective, not both")
    if shaping is None and goal is None:
        return None
    w, t, code = shaping if shaping is not None else (np.ones(6), np.zeros(6), rules.UNSHAPED)
    return task_spec(w, t, code, goal)


def _numbers(values) -> tuple | None:
    """values as a tuple of floats (a cache key), None as None; TypeError or ValueError for anything else."""
    if values is None:
        return None
    if type(values) in (tuple, list):
        return tuple(map(float, values))
    if type(values) is np.ndarray:
        return tuple(values.astype(float).ravel().tolist())
    raise TypeError(values)  # (anything else: checked, and made an array or refused, by check_shaping)


@functools.lru_cache(maxsize=64)
def _shaped_task(residual: str, weights: tuple | None, tolerance: tuple | None, axes: str) -> TaskSpec | None:
    """_task's answer for weights and tolerance alone (no objective): made once per distinct options."""
    shaping = check_shaping(residual, weights, tolerance, axes)
    if shaping is None:
        return None
    spec = task_spec(*shaping, None)
    for a in (spec.weights, spec.tolerance, spec.seed_mask):
        a.flags.writeable = False  # (shared by every solve with these options)
    return spec


def _reduced_task(robot: Robot, arm: Robot, task: TaskSpec, weights, tolerance, axes) -> dict:
    """The task options of `solve` on the reduced robot of locked joints (the posture without them)."""
    options = dict(weights=weights, tolerance=tolerance, axes=axes)
    if task.reference.size:
        free = np.setdiff1d(np.arange(robot.nv), _fixed_v(robot, arm.locked))
        options["objective"] = Posture(arm.reduce(_with_locked(robot, task.reference, arm.locked)),
                                       task.preference[free])
    elif task.orientation.shape[0]:
        options["objective"] = Orientation(task.orientation, task.orientation_weight)
    return options


# ----------------------------------------------------------------------------- the branch nearest q0
#: solve(..., prefer="nearest")'s bound on its branch search without a timeout (s)
NEAREST_TIMEOUT = 0.02
#: what prefer= takes
PREFER = ("nearest",)


def _solve_nearest(robot: Robot, target, q0, start_time: float, *, prefer, method, residual, tol, timeout, rng,
                   frame, scene, self_collision, margin, others: dict, backend, restarts) -> IKResult:
    """solve(..., prefer="nearest"): the branch search (kinik.branches.search, in the kernel where it runs) from
    the seed table and q0's own run, every branch as its copy nearest q0, the nearest one clear of collisions returned as a solve from it;
    none found: the plain solve from q0."""
    if prefer not in PREFER:
        raise UnknownNameError("prefer value", prefer, PREFER)
    if q0 is None:
        raise InvalidInputError("prefer='nearest' picks the branch nearest q0, the current configuration: give q0")
    given = [k for k, v in others.items() if v is not None and v is not False]
    if given or (residual not in (None, "pose")) or method != "levenberg-marquardt":
        what = ", ".join(given + ([f"residual={residual!r}"] if residual not in (None, "pose") else [])
                         + ([f"method={method!r}"] if method != "levenberg-marquardt" else []))
        raise InvalidInputError(f"prefer='nearest' searches the branches of a full pose with the default method; "
                                f"it does not take {what}")
    refuse_task_target(target, "prefer='nearest'")
    kind, T = target_matrix(target)
    if kind != "pose":
        raise InvalidInputError("prefer='nearest' needs a pose (a 4x4 array or a pinocchio.SE3): a position alone "
                                "leaves a continuum of configurations, not branches")
    q0 = np.array(robot.check_q(q0, "q0"), dtype=float)
    tol = solve_options("levenberg-marquardt", METHODS, tol, None, restarts, timeout, rng)[0]
    setup = time.perf_counter()
    robot.seed_table(frame)
    setup = time.perf_counter() - setup
    single = kernel_single_start(robot, T, tol, frame) or single_by_solve(robot, T, tol, frame)
    search_time = NEAREST_TIMEOUT if timeout is None else timeout
    own = single(np.clip(q0, robot.lower, robot.upper))  # (q0's own run first: its branch, if it converges)
    options = dict(timeout=search_time, separation=1e-3, patience=branches.PATIENCE, frame=frame, rng=rng)
    found, starts = (compiled_search(robot, T, tol, q0, **options) or search(robot, T, single, q0, **options))[:2]
    if own is not None:
        found.append(nearest_copy(robot, own, q0, turned_joints(robot)))
    if scene is not None or self_collision:
        found = [q for q in found if not robot.in_collision(q, scene, self_collision=self_collision, margin=margin)]
    clear = dict(scene=scene, self_collision=self_collision, margin=margin, frame=frame, tol=tol, backend=backend)
    if not found:  # (none found, or none clear: the plain solve from q0 says why)
        res = solve(robot, T, q0, restarts=restarts, timeout=timeout, rng=rng, **clear)
    else:
        nearest = min(found, key=lambda q: float(np.abs(pin.difference(robot.model, q0, q)).max()))
        res = solve(robot, T, nearest, restarts=0, **clear)
        res.starts += starts + 1
    res.setup_time += setup
    res.time = time.perf_counter() - start_time - res.setup_time
    return res


def single_by_solve(robot: Robot, T: np.ndarray, tol: float, frame):
    """start -> the converged q of one `solve` run from it (None if it fails): where the kernel does not run."""
    def by_solve(start):
        res = solve(robot, T, start, restarts=0, tol=tol, frame=frame, max_iter=branches.MAX_ITER)
        return res.q if res.success else None
    return by_solve


# ----------------------------------------------------------------------------- clear of collisions
def _collision_result(res: IKResult, model, margin: float, starts: int) -> IKResult:
    """The result of a solve whose best answer converged in collision: a failure naming the closest pair."""
    res.success = False
    d = res.collision = model.distance(res.q)
    res.message = collision_message(d, margin, starts)
    return res


def collision_message(d, margin: float, starts: int) -> str:
    """How a failure in collision is worded: the closest pair (a kinik.collision.Distance) and how deep or near."""
    where = (f"in collision: {d.pair[0]} - {d.pair[1]}, {-d.distance * 1e3:.3g} mm deep" if d.distance < 0 else
             f"closer than the margin: {d.pair[0]} - {d.pair[1]}, {d.distance * 1e3:.3g} mm apart (margin "
             f"{margin * 1e3:.3g} mm)")
    return f"{where} (the best of {starts} start{'s' if starts != 1 else ''})"


# ----------------------------------------------------------------------------- argument checks
def _residual_name(robot: Robot, kind: str, T, residual, frame):
    """(residual name, frame) for this solve; a Residual object must be this robot's and aimed at T."""
    if residual is None:  # (the usual case first)
        return ("pose" if kind == "pose" else "position"), frame
    if isinstance(residual, Residual):
        if residual.robot is not robot and not (robot.parent is not None and residual.robot is robot.parent):
            raise InvalidInputError(f"residual {residual.name!r} was made for robot {residual.robot.name!r}, not "
                                    f"{robot.name!r}; make it with kinik.make_residual(robot, target, ...) or pass "
                                    f"residual={residual.name!r}")
        aim = residual.target
        aim_m = aim.homogeneous if isinstance(aim, pin.SE3) else np.asarray(aim)
        mine = T if (kind == "pose") == isinstance(aim, pin.SE3) else None
        if residual.name == "position":  # a position residual reads the translation alone
            aim_m = aim_m[:3, 3] if aim_m.shape == (4, 4) else aim_m
            mine = T[:3, 3] if kind == "pose" else T
        if mine is None or not np.allclose(mine, aim_m, rtol=0, atol=1e-12):
            raise InvalidInputError(f"the residual object is aimed at another target than `target`; pass "
                                    f"residual={residual.name!r} (kinik aims it at target), or make the residual "
                                    "with this target")
        if frame is not None and robot.frame_id(frame) != residual.frame_id:
            raise InvalidInputError(f"frame={frame!r} disagrees with the residual's frame "
                                    f"{residual.robot.frame_name(residual.frame_id)!r}")
        return residual.name, residual.robot.frame_name(residual.frame_id)
    if not isinstance(residual, str) or residual not in RESIDUALS:
        raise UnknownNameError("residual", residual, RESIDUALS)
    if residual != "position" and kind != "pose":
        raise InvalidInputError(f"the {residual!r} residual needs a pose target (SE3 or 4x4), got a 3-vector "
                                "position; use residual='position'")
    return residual, frame


#: the longest path the kernel records (record_path=True): it holds (max_iter + 1) x nq floats from the start,
#: where the Pinocchio path grows its list as it goes
MAX_RECORDED = 1_000_000


def _kernel_refusal(robot, fid: int, constraints, residual, record_path: bool = False,
                    max_iter: int = 0) -> str | None:
    """Why the kernel cannot take this solve of frame `fid` (None: it can)."""
    if record_path and max_iter >= MAX_RECORDED:
        return (f"record_path=True with max_iter={max_iter}: the kernel would hold the path in (max_iter + 1) x nq "
                f"floats from the start; give max_iter < {MAX_RECORDED:,} (the Pinocchio path records as it goes)")
    if isinstance(residual, Residual) and type(residual) not in RESIDUALS.values():
        return f"the residual is a {type(residual).__name__}, not one of kinik's {', '.join(RESIDUALS)}"
    if constraints is None:
        return None
    for c in _as_list(constraints):
        if not isinstance(c, Plane):
            return (f"constraint {c!r} is not a kinik.Plane or kinik.Coordinate (Python constraints run on the "
                    "Pinocchio path)")
        if c.bind(robot).frame_id != fid:
            return f"{c!r} constrains another frame than the solved one (the kernel constrains the solved frame)"
    return None


def _as_list(constraints) -> list:
    if constraints is None:
        return []
    if hasattr(constraints, "evaluate"):
        return [constraints]
    try:
        return list(constraints)
    except TypeError:
        raise InvalidInputError(f"constraints must be a constraint (kinik.Plane(...), ...) or a list of them, got "
                                f"{type(constraints).__name__}") from None


def _planes(robot: Robot, constraints, frame) -> np.ndarray:
    """(m, 4) rows n_x n_y n_z offset of the planes (each on the solved frame)."""
    if constraints is None:
        return _NO_PLANES
    rows = []
    for c in _as_list(constraints):
        bound = c.bind(robot)  # (on the solved frame: see _kernel_refusal)
        row = [*np.ravel(bound.normal), bound.offset]
        if len(row) != 4:
            raise InvalidInputError(f"{c!r}: its normal must be 3 numbers, got {np.ravel(bound.normal).tolist()} "
                                    "(make a new kinik.Plane rather than changing `normal`)")
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, 4)


_NO_PLANES = np.zeros((0, 4))  # (never written)
_FLOAT64 = np.dtype(np.float64)  # (a singleton: `dtype is _FLOAT64` is the cheap test)


def locked_arm(robot: Robot, locked: Mapping) -> Robot:
    """robot.lock(locked) for solve(..., locked=locked): built once per set of locked values and kept on the robot (a reduced model
    and its seed table and kernel are reused by every solve with the same broken joints)."""
    if not isinstance(locked, Mapping):
        raise InvalidInputError(f"locked must be a mapping {{joint name: value}}, got {type(locked).__name__}")
    try:
        key = ("locked", tuple(sorted((str(k), float(v)) for k, v in locked.items())))
    except (TypeError, ValueError):
        return robot.lock(locked)  # lock() says what is wrong
    return robot.cached(key, lambda: robot.lock(locked))


# ----------------------------------------------------------------------------- the compiled path
def _solve_compiled(compiled: KernelArm, kind, T, q0, planes, start_time, method, residual, tol, max_iter, restarts,
                    timeout, rng, record_path, built: float = 0.0, clear=None, task=None, checked=None,
                    resume=None) -> IKResult:
    pose = kind == "pose"
    if checked is None and clear is not None:  # (checked: KernelArm.solve's clear, made here unless given)
        checked, covered = _kernel_check(compiled, clear)
        built += covered
    q, result, multipliers, path, errors, timed_out, kernel_setup, in_collision = compiled.solve(
        T if pose else _point(T), pose, rules.RESIDUAL_CODES[residual], METHODS.index(method), planes, q0, tol,
        max_iter, restarts, 0 if rng is None else stream_seed(rng), record_path, timeout, checked, task, resume)
    setup = built + kernel_setup  # (building the arm, compiling, the seed table: not the solve's own time)
    res = kernel_result(q, result, multipliers, path, errors, timed_out, start_time, setup, method, residual)
    if task is not None:
        _task_result(res, task, *result[12:])
    if in_collision:
        _collision_result(res, *clear, res.starts)
        res.time = time.perf_counter() - start_time - setup
    return res


def kernel_result(q, result: tuple, multipliers, path, errors, timed_out: bool, start_time: float, setup: float,
                   method: str, residual: str) -> IKResult:
    """The IKResult of a kernel solve: result is rules.RESULT's tuple; its time ends now, less the setup (s)."""
    _, converged, iterations, total, code, starts, violation, position_error, orientation_error, error, _, patience = \
        result[:12]
    message = rules.MESSAGES[code]
    if not (converged and starts == 1):  # (the usual case needs no rewording)
        message = worded(message, patience, violation, timed_out, starts, converged)
    return IKResult(  # (positional: cheaper than keywords)
        q, converged, iterations, total, error, position_error, orientation_error, path, errors,
        time.perf_counter() - start_time - setup, method, residual, message, starts, multipliers, violation, "compiled",
        setup)


def _clear_of(robot: Robot, scene, self_collision, margin, start_time: float) -> tuple:
    """((the collision model, the margin), setup): what a solve must be clear of, its options checked; setup
    the seconds since start_time if this call built the model (counted apart from the solve's time)."""
    clear = (robot._collision_model(scene, self_collision), check_margin(margin))
    found = time.perf_counter() - start_time
    return clear, (found if found >= clear[0].build_time else 0.0)


def _kernel_check(compiled: KernelArm, clear: tuple) -> tuple:
    """(KernelArm.solve's clear for clear = (the collision model, the margin): the kernel's Clear of the
    compiled chain, the margin, the exact checks, the number of pairs; None without pairs), the seconds
    spent fitting the covers (0.0 once fitted)."""
    model, margin = clear
    if not model.pairs:
        return None, 0.0
    record, covered = model.kernel_clear(compiled.chain.path)
    return (record, margin, lambda q, bound: model.collides(q, bound, margin),
            lambda q: model.in_collision(q, margin), len(model.pairs)), covered


def _clear_checked(compiled: KernelArm, robot: Robot, scene, self_collision, margin, start_time: float) -> tuple:
    """(clear, checked, setup): _clear_of's and _kernel_check's, found with no lookup where the last
    collision-free solve on `compiled` had the same scene object, self_collision and float margin
    (KernelArm.last_clear: the lookups touch enough code and data to cost a cold call microseconds)."""
    last = compiled.last_clear
    if (last is not None and last[0] is scene and last[1] is self_collision and type(margin) is float
            and margin == last[2]):
        return last[3], last[4], 0.0
    clear, built = _clear_of(robot, scene, self_collision, margin, start_time)
    checked, covered = _kernel_check(compiled, clear)
    compiled.last_clear = (scene, self_collision, margin, clear, checked)
    return clear, checked, built + covered


def _solve_plain(robot: Robot, target, q0, start_time: float, scene=None, self_collision=False, margin=0.0,
                 restarts: int = _DEFAULT_RESTARTS, timeout: float | None = None) -> IKResult | None:
    """`solve(robot, target, q0)` with every option at its default (given by keyword), in the public `solve`'s
    one kernel call; with other restarts (an int in range), a timeout (a float > 0, s), a scene or
    self_collision (and a margin): the first start in one kernel call too (KernelArm.first_start), and where it
    does not end the solve, the rest through KernelArm.solve (the clock between starts; the exact check of the
    converged starts the covers cannot clear), where the kernel is ready and the target (and q0) are
    writable C-contiguous float64 arrays. None where the rest of the general path must run (anything else, a
    first solve, a refused input)."""
    collision_free = scene is not None or self_collision is not False
    if not (collision_free or timeout is not None or restarts != _DEFAULT_RESTARTS):
        return solve(robot, target, q0, _fallback=False)  # (the usual call's kernel call, timed from there)
    if type(target) is pin.SE3:
        target = target.homogeneous  # (a new C-contiguous float64 array, checked by the kernel)
    elif not (type(target) is np.ndarray and target.dtype is _FLOAT64 and target.shape == (4, 4)
              and target.flags.carray):
        return None
    if q0 is not None and not (type(q0) is np.ndarray and q0.dtype is _FLOAT64 and q0.shape == (robot.nq,)
                               and q0.flags.carray):
        return None
    compiled = kernel_arm_for(robot, None)
    if type(compiled) is not KernelArm or compiled.needs_setup(q0 is None):  # (a first solve: the general path
        return None                                                           # counts its setup)
    clear, checked, built = (_clear_checked(compiled, robot, scene, self_collision, margin, start_time)
                             if collision_free else (None, None, 0.0))
    # the first start in one kernel call (KernelArm.first_start); where it does not end the solve, the next ones
    q, result, resume = compiled.first_start(target, q0, _first_start_options(restarts)[q0 is None], checked)
    if result is not None:
        left = None if timeout is None else timeout - (time.perf_counter() - start_time - built)
        if result[0] == 1 or (left is not None and left <= 0):  # (over, or its time spent: KernelArm.solve stops so)
            return kernel_result(q, result, compiled._no_lam, compiled._no_path, compiled._no_lam, result[0] != 1,
                                 start_time, built, _DEFAULT_METHOD, "pose")
        timeout = left
    return _solve_compiled(compiled, "pose", target, q0, _NO_PLANES, start_time, _DEFAULT_METHOD, "pose",
                           _DEFAULT_TOL, DEFAULT_MAX_ITER[_DEFAULT_METHOD], restarts, timeout, None, False,
                           built, clear, None, checked, resume)


#: what a weighted solve's message adds where it succeeded: success was judged on the weighted error
SHAPED_NOTE = " (the weighted, tolerated error)"


def _task_result(res: IKResult, task: TaskSpec, objective_start: float, objective_end: float) -> None:
    """A weighted or objective solve's result: its objective values, and a message that says what success means."""
    if task.has_objective:
        res.objective = (float(objective_start), float(objective_end))
    if task.shaped and res.success:
        res.message += SHAPED_NOTE


def _point(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def stream_seed(rng) -> int:
    """The kernel's random stream seed from `rng`: the int given (None: 0), or one drawn from a Generator
    (which advances it)."""
    if rng is None:
        return 0
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(0, 2**63 - 1))
    return int(rng) % 2**63  # (the kernel takes an int64)


def _said(code: int, patience: int = 0, violation: float = 0.0) -> str:
    """How one start's end is worded: rules.MESSAGES[code] as `worded` says it (the Pinocchio path's stops)."""
    return worded(rules.MESSAGES[code], patience, violation, False, 1, False)


_CONVERGED_TEXT = rules.MESSAGES[rules.CONVERGED]


def worded(text: str, patience: int, violation: float, timed_out: bool, starts: int, converged: bool) -> str:
    """How a solve's end is said: a message of rules.MESSAGES (text) with what it stands for (the stall window, the
    violation, m), "timeout" where the clock ended a failed solve, and the starts tried where several failed."""
    if text == rules.MESSAGES[rules.NO_PROGRESS]:
        text = f"stalled: no progress in {patience} iterations"
    elif text == rules.MESSAGES[rules.CONTRADICTORY]:
        text = ("infeasible: the constraints are contradictory (dependent constraints with different values); "
                f"max |c| = {violation:.3g}")
    elif text == rules.MESSAGES[rules.OUT_OF_REACH]:
        text = f"infeasible: the constraints are out of reach (the violation is at a local minimum); max |c| = {violation:.3g}"
    elif text == rules.MESSAGES[rules.STALLED_C]:
        text = (f"infeasible: the constraints look out of reach (max |c| stalled at {violation:.3g} for {rules.STALL} "
                f"iterations, and meeting them would take steps over {MAX_STEP} rad)")
    elif text == rules.MESSAGES[rules.LS_FAILED] and violation >= CTOL:
        text += f" (max |c| = {violation:.3g}: out of reach or contradictory?)"
    if not converged and timed_out:
        text = "timeout"
    if not converged and starts > 1:
        text = f"{text.split(';')[0]} (the best of {starts} starts)"
    return text


# ----------------------------------------------------------------------------- the Pinocchio path
def _solve_pinocchio(robot: Robot, kind, T, q0, frame, constraints, start_time, arm: Robot | None = None,
                     locking: str | None = None, *, method, residual, tol, max_iter, restarts, timeout, rng,
                     record_path, setup: float = 0.0, clear=None, task=None) -> IKResult:
    """The readable implementation: Pinocchio's algorithms, one start at a time (`_run`). setup: seconds
    this call spent before, on what later solves reuse (counted in setup_time, not in time). clear: None,
    or (a collision model, margin): a start that converges in collision (coal) is a failed start."""
    target = pin.SE3(T) if kind == "pose" else T
    seeded = q0 is None  # no guess: start from the seed table's best sample
    seeds, fixed = None, None
    mask = task.seed_mask if task is not None and task.shaped else None  # (free axes: the query's mask)
    setup_start = time.perf_counter()  # (a first seeded solve reads or builds the seed table: setup_time)
    if arm is not None:  # "overwrite" or "zero-column": the full model, the locked entries held
        if seeded:
            seeds = arm.seed_table(robot.frame_name(frame))
            q0 = arm.expand(seeds.nearest(target, mask))
        else:
            q0 = _with_locked(robot, q0, arm.locked)
        fixed = (_fixed_v(robot, arm.locked), q0.copy(), _fixed_q(robot, arm.locked), locking)
    elif seeded:
        seeds = robot.seed_table(frame)
        q0 = seeds.nearest(target, mask)
    if seeded:
        found = time.perf_counter() - setup_start
        setup += found if found >= seeds.made_in else 0.0  # (this call made the table if it took as long)
    res = make_residual(robot, target, residual, frame)  # this call's own workspace
    if task is not None and task.shaped:
        res = WeightedResidual(res, task.weights, task.tolerance, task.axes)
    if method == "newton" and type(res).second_order is Residual.second_order:
        raise InvalidInputError(f"method 'newton' needs exact second derivatives, which the {res.name!r} "
                                "residual does not provide; use method='gauss-newton' or 'levenberg-marquardt'")
    cons = bind_constraints(constraints, robot, q0)
    deadline = None if timeout is None else time.perf_counter() + timeout  # (after a first call's table build)

    best: _Run | None = None
    total, starts, rejected = 0, 0, []
    answers = task.answers if task is not None and task.has_objective else 1
    exact = exact_jacobian(method, cons, res)
    refined = 0  # with answers > 1: the converged starts refined so far (best: the lowest objective of them)
    q_start, patient = q0, answers > 1 and not seeded  # patient: never abandoned early (the posture's start)
    candidates = None  # with seeds: an iterator over the table's next candidates
    while True:
        starts += 1
        seen = [q_start, np.inf]  # the run's best iterate, returned when it fails (unconstrained)
        run = _run(robot, res, cons, method, q_start, tol, max_iter, deadline, fixed, record_path,
                   can_abandon=starts <= restarts and not patient, seen=seen)
        if not run.converged and not cons and seen[1] < run.f:
            run.q, run.f = seen[0], seen[1]
        steer = fixed is None and ((not seeded and starts == 1) or starts > restarts)  # (q0's start, the last)
        if run.converged and clear is not None and clear[0].in_collision(run.q, clear[1]) \
                and not (steer and _steered(robot, res, run, tol, exact, clear, cons)):
            run.converged = False  # (a start that ends in collision: failed; the next starts compete with its f)
            rejected.append(run)
        total += run.iterations
        if answers > 1 and run.converged:  # an answer to refine and compare with the others
            _refine_best(robot, res, run, tol, exact, task, clear, True, rules.NULL_REL_COMPARE)
            refined += 1
            if best is None or not best.converged or run.objective[1] < best.objective[1]:
                best = run
        elif best is None or (run.converged, -run.violation, -run.f) > (best.converged, -best.violation, -best.f):
            best = run
        done = refined == answers if answers > 1 else best.converged
        timed_out = deadline is not None and time.perf_counter() > deadline
        if done or starts > restarts or timed_out:
            break
        if seeds is not None and candidates is None:  # the first restart: the table's next candidates
            candidates = seeds.candidates(target, 1 + SEED_RESTARTS + PATIENT_SEEDS, mask)
            next(candidates)  # the nearest: start 1
        q_start = next(candidates, None) if candidates is not None else None
        if q_start is not None:
            q_start = q_start if fixed is None else arm.expand(q_start)
            patient = starts > SEED_RESTARTS  # (starts: the ones done, this candidate's excluded)
            continue
        patient = True  # random starts: hard targets (near a limit or a singularity) need patience
        if not isinstance(rng, np.random.Generator):
            rng = as_rng(rng)
        if fixed is None:
            q_start = robot.random_configuration(rng)
        else:  # the reduced robot's draw: every treatment restarts from the same configurations
            q_start = arm.expand(arm.random_configuration(rng))

    if task is not None and task.has_objective and refined == 0:
        _refine_best(robot, res, best, tol, exact, task,
                     clear if best.converged and not any(best is r for r in rejected) else None,
                     best.converged and not any(best is r for r in rejected))
    elif refined:  # the answer kept, refined on (to NULL_REL); its objective's value where the task was solved
        start = best.objective[0]
        _refine_best(robot, res, best, tol, exact, task, clear, True)
        best.objective[0] = start
    if not best.converged and timed_out:  # (the clock ended the solve, as the kernel's message says)
        best.message = _said(rules.TIMEOUT)
    if not best.converged and starts > 1:
        best.message = f"{best.message.split(';')[0]} (the best of {starts} starts)"
    result = _result(robot, res, target, best, total, starts, method, time.perf_counter() - start_time - setup)
    result.setup_time = setup
    if task is not None:
        _task_result(result, task, *(best.objective or (0.0, 0.0)))
    if any(best is r for r in rejected):  # (the best start converged in collision: none was clear)
        _collision_result(result, *clear, starts)
    return result


def _steered(robot: Robot, res: Residual, run: _Run, tol: float, exact: bool, clear, constraints) -> bool:
    """Whether the converged run, found in collision, was steered out of it within the task (the null-space
    phase on the clearance: kinik.clearance, as the kernel's KernelArm._steered): run.q then holds the q
    coal finds clear. Not with constraints (their steps are not the task's), nor without covers (nor, by the
    caller, with locked joints held by overwriting or zeroed columns: the phase would move them)."""
    model, margin = clear
    goal = None if constraints else model.clearance(res.frame_id, margin)
    if goal is None:
        return False
    q = refine(robot, res, run.q, tol, exact, goal, rules.CLEAR_REL)[0]
    if model.in_collision(q, margin):
        return False
    r = res.evaluate(q, jacobian=False)[0]
    run.q, run.f = q, 0.5 * float(r @ r)
    return True


def _refine_best(robot: Robot, res: Residual, best: _Run, tol: float, exact: bool, task: TaskSpec, clear,
                 converged: bool, rel: float = rules.NULL_REL) -> None:
    """The null-space phase of the best start (kinik.tasks.refine, to a gain of rel) where it converged
    clear, else its objective's value alone; a refined q `clear` finds in collision goes back to the q it
    began at."""
    if not converged:
        res.evaluate(best.q, jacobian=False)  # (its FK)
        best.objective = [objective_value(robot, best.q, task, res.data.oMf[res.frame_id], res.frame_id)] * 2
        return
    q, start, end = refine(robot, res, best.q, tol, exact, task, rel)
    if clear is not None and clear[0].in_collision(q, clear[1]):
        best.objective = [start, start]
        return
    best.q, best.objective = q, [start, end]
    r = res.evaluate(q, jacobian=False)[0]
    best.f = 0.5 * float(r @ r)


def _result(robot, res: Residual, target, run: _Run, total, starts, method, elapsed) -> IKResult:
    r = res.evaluate(run.q, jacobian=False)[0]
    oMf = res.data.oMf[res.frame_id]
    if isinstance(target, pin.SE3):
        position_error = float(np.linalg.norm(oMf.translation - target.translation))
        orientation_error = float(np.linalg.norm(pin.log3(oMf.rotation.T @ target.rotation)))
    else:
        position_error, orientation_error = float(np.linalg.norm(oMf.translation - target)), 0.0
    return IKResult(
        q=run.q.copy(), success=bool(run.converged), iterations=run.iterations, iterations_total=total,
        error=float(np.linalg.norm(r)), position_error=position_error, orientation_error=orientation_error,
        path=np.array(run.path) if run.path else np.zeros((0, robot.nq)),
        errors=np.array(run.errors, dtype=float) if run.path else np.zeros(0),
        time=elapsed, method=method, residual=res.name, message=run.message, starts=starts,
        multipliers=np.zeros(0) if run.multipliers is None else np.asarray(run.multipliers, dtype=float).copy(),
        constraint_violation=float(run.violation), backend="pinocchio")


def _run(robot: Robot, res: Residual, cons: list, method: str, q: np.ndarray, tol: float, max_iter: int,
         deadline: float | None, fixed, record_path: bool, can_abandon: bool, seen: list) -> _Run:
    """One start: iterate the method's step from q until converged, stalled, max_iter or the deadline.
    `seen` is kept at [best q, its f] over the iterates."""
    model, lower, upper, nv = robot.model, robot.lower, robot.upper, robot.nv
    q = q.copy()
    tol2 = tol * tol
    exact = exact_jacobian(method, cons, res)

    def evaluate(q):
        return res.evaluate(q, jacobian=True, exact=exact)

    r, J = evaluate(q)
    f = 0.5 * float(r @ r)
    seen[0], seen[1] = q, f
    at_bound = _at_bound(q, lower, upper)  # look for active limits only where some joint sits on one
    path, errors = ([q.copy()], [np.sqrt(2 * f)]) if record_path else ([], [])
    increases, lam, mu = 0, np.zeros(0), 1.0
    best_f, best_it = f, 0  # progress watch: a start that stops improving is abandoned
    # (the same rule as the kernel's: LM gives up sooner while restarts remain, constraints never do)
    patience, rel, abandon = rules.start_rules(rules.METHOD_CODES[method], bool(cons), bool(can_abandon))
    fixed_v = fixed[0] if fixed is not None else None
    for it in range(1, max_iter + 1):
        if fixed is not None and fixed[3] == "zero-column":
            J[:, fixed_v] = 0.0  # the first paper's second treatment
        JtJ = J.T @ J
        g = J.T @ r  # gradient of f = 1/2 |F|^2
        if cons:
            c, A = _stack(cons, q)
            if fixed is not None and fixed[3] == "zero-column":
                A[:, fixed_v] = 0.0
            if lam.size == 0:  # lambda_0 (the paper's step 1): the least-squares multipliers
                lam = _multiplier_estimate(A, g)
                rho, viol_best, viol_it = 0.0, np.inf, 0  # adaptive regularisation; infeasibility watch
            if 2 * f < tol2 and np.abs(c).max() < _ctol(tol):
                return _Run(q, f, it - 1, _CONVERGED_TEXT, True, path, errors, lam, float(np.abs(c).max()))
        elif 2 * f < tol2:
            return _Run(q, f, it - 1, _CONVERGED_TEXT, True, path, errors)

        # --- the step: dq from the method's model of f
        if method == "newton-raphson":
            M = None
        elif method == "levenberg-marquardt":
            M = JtJ + (LM_W * (2 * f) + LM_MIN) * np.eye(nv)  # J^T J + lambda I, lambda = 0.01 |F|^2 + 1e-9
        elif method == "gauss-newton":
            M = JtJ
        else:  # newton: J^T J + S, S = sum F_i d2F_i
            M = JtJ + res.second_order(q)
            if cons:
                M += sum(ci.second_order(q, li) for ci, li in zip(cons, _split(cons, lam)) if hasattr(ci, "second_order"))
        if fixed is not None and fixed[3] == "zero-column" and M is not None:
            M[fixed_v, :] = 0.0  # J's columns are zero: so are S's rows and columns (no curvature along
            M[:, fixed_v] = 0.0  # a broken joint); 1 on the diagonal keeps M definite, the step there 0
            M[fixed_v, fixed_v] = 1.0
        if cons:
            kkt = _kkt_step(JtJ if method in ("newton-raphson", "levenberg-marquardt") else M, g, c, A, q,
                            robot, method, fixed_v, rho)
            dq, lam_new = kkt.dq, kkt.lam
            stop = _kkt_stop(kkt, tol)  # the paper's step 2.3, and more (see _kkt_stop)
            # infeasibility watch: the violation stalls while the linearisation asks for long steps
            if kkt.violation < viol_best * (1 - VIOL_PROGRESS) or not kkt.far:
                viol_best, viol_it = min(viol_best, kkt.violation), it
            elif stop is None and it - viol_it >= STALL:
                stop = (_said(rules.STALLED_C, violation=kkt.violation), False)
            if stop is not None:
                return _Run(q, f, it - 1, stop[0], stop[1], path, errors, lam_new, kkt.violation)
            mu = max(mu, MU_MARGIN * float(np.abs(lam_new).max(initial=0.0)) + MU_MIN)
        else:
            dq = _unconstrained_step(method, M, J, r, g, None)
            active = _pushed_out(q, dq, lower, upper, robot) if at_bound else None
            if active is not None:  # the step pushes joints on a limit outward: freeze them, solve again
                dq = _unconstrained_step(method, M, J, r, g, active)
        if fixed is not None:  # broken joints take no step. "zero-column": it is 0 already (up to rounding);
            dq[fixed_v] = 0.0  # "overwrite": the full J's step, its locked entries dropped (= reset after it),
            #                    so that the line search's slope g.dq is that of the step actually taken
        if float(g @ g) < FLAT_G2 and not cons:  # (with constraints: _kkt_stop tells)
            return _Run(q, f, it - 1, _said(rules.LOCAL_MIN), False, path, errors)

        # --- globalisation: full step, or backtracking on f (l1 merit with constraints)
        if cons:  # every method: backtracking on the l1 merit, with a second-order correction
            ls = _merit_line_search(model, res, cons, q, dq, f, c, A, g, mu, kkt, lower, upper, fixed)
            if ls is None:
                r, J = evaluate(q)
                return _Run(q, f, it - 1, _said(rules.LS_FAILED, violation=kkt.violation), False, path, errors, lam,
                            kkt.violation)
            q_new, at_bound, r, J, f_new, alpha, full = ls
        elif method in ("gauss-newton", "newton"):  # Armijo backtracking on f
            slope = float(g @ dq)
            alpha = min(1.0, MAX_STEP / max(np.abs(dq).max(), 1e-300))  # start no longer than 1 rad
            for _ in range(MAX_HALVINGS):
                q_new, at_bound = _step(model, q, alpha * dq, lower, upper, fixed)
                r, J = evaluate(q_new)
                f_new = 0.5 * float(r @ r)
                if f_new <= f + ARMIJO_C * alpha * min(slope, 0.0):
                    break
                alpha *= 0.5
            else:
                r, J = evaluate(q)
                return _Run(q, f, it - 1, _said(rules.LS_FAILED), False, path, errors)
        else:
            q_new, at_bound = _step(model, q, dq, lower, upper, fixed)
            r, J = evaluate(q_new)
            f_new = 0.5 * float(r @ r)
            if not f_new < np.inf:  # NaN or inf: a singular step
                r, J = evaluate(q)
                return _Run(q, f, it - 1, _said(rules.NOT_FINITE), False, path, errors)
            if f_new > f:
                increases += 1
                if abandon > 0 and increases >= abandon:
                    q, f = q_new, f_new
                    _record(path, errors, q, f, record_path)
                    return _Run(q, f, it, _said(rules.ROSE), False, path, errors)
        if cons:  # the paper's step 2.4: lambda_{k+1} = lambda_k + alpha (lambda~ - lambda_k)
            lam = lam + alpha * (lam_new - lam)
            rho = rho * RHO_DOWN if full else min(max(RHO_UP * rho, RHO_MIN), RHO_MAX)  # a refused full step: regularise more
        q, f = q_new, f_new
        _record(path, errors, q, f, record_path)
        if f < seen[1]:
            seen[0], seen[1] = q, f
        if f < best_f * (1 - rel):
            best_f, best_it = f, it
        elif it - best_it >= patience and not cons:
            return _Run(q, f, it, _said(rules.NO_PROGRESS, patience), False, path, errors)
        if deadline is not None and time.perf_counter() > deadline:
            c_v = float(np.abs(_stack(cons, q, jacobian=False)).max()) if cons else 0.0
            ok = np.sqrt(2 * f) < tol and c_v < _ctol(tol) if cons else np.sqrt(2 * f) < tol
            return _Run(q, f, it, _CONVERGED_TEXT if ok else _said(rules.TIMEOUT), ok, path, errors, lam, c_v)
    c_v = float(np.abs(_stack(cons, q, jacobian=False)).max()) if cons else 0.0
    ok = np.sqrt(2 * f) < tol and c_v < (_ctol(tol) if cons else tol)
    return _Run(q, f, max_iter, _CONVERGED_TEXT if ok else _said(rules.MAX_ITER), ok, path, errors, lam, c_v)


def exact_jacobian(method: str, cons: list, res: Residual) -> bool:
    """Whether the steps use the exact Jacobian: not plain LM, whose pose steps use J_local (PoseResidual), unless
    the error is weighted (its free components stay large at the answer, where J_local is no approximation)."""
    return not (method == "levenberg-marquardt" and not cons and not isinstance(res, WeightedResidual))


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
    if fixed is not None:  # locked entries exactly at their values: "overwrite" (the first paper's first
        q_new[fixed[2]] = fixed[1][fixed[2]]  # treatment); for "zero-column" this only removes rounding
    return q_new, at_bound


def _at_bound(q, lower, upper) -> bool:
    """True if some entry of q is on or beyond a limit."""
    return bool(((q <= lower) | (q >= upper)).any())


def _pushed_out(q, dq, lower, upper, robot) -> np.ndarray | None:
    """Tangent indices of joints at a limit that the step dq would push outward."""
    qi, vi = robot.vector_indices
    hit = vi[((q[qi] <= lower[qi]) & (dq[vi] < 0)) | ((q[qi] >= upper[qi]) & (dq[vi] > 0))]
    return hit if hit.size else None


def _unconstrained_step(method, M, J, r, g, active):
    if active is not None:  # freeze joints pushed against their limits
        dq = _unconstrained_step(method, _freeze(M, active), _freeze_columns(J, active), r, None, None)
        dq[active] = 0.0  # exactly (not a rounding off it): a frozen joint stays on its limit
        return dq
    if g is None:
        g = J.T @ r
    if method == "newton-raphson":
        return -np.linalg.lstsq(J, r, rcond=None)[0]  # dq = -J^+ F
    if method == "gauss-newton":  # min |F + J dq|: the minimum-norm solution where J loses rank
        return -np.linalg.lstsq(J, r, rcond=GN_RCOND)[0]
    if method == "newton":
        M = _make_positive_definite(M)
    return -np.linalg.solve(M, g)  # (M positive definite: LM's damping, or made so for Newton)


def _freeze(M, active):
    """M with the rows and columns of frozen joints zeroed and 1 on their diagonal (None stays None)."""
    if M is None:
        return None
    M = M.copy()
    M[active, :] = 0.0
    M[:, active] = 0.0
    M[active, active] = 1.0
    return M


def _freeze_columns(J, active):
    J = J.copy()
    J[:, active] = 0.0  # no motion of a frozen joint
    return J


def _make_positive_definite(M: np.ndarray) -> np.ndarray:
    """M itself when Cholesky succeeds; otherwise V diag(max(|l_i|, delta)) V^T: the eigenvalues'
    absolute values, floored at delta = 1e-8 max(1, max |l_i|) (a modified Newton)."""
    try:
        np.linalg.cholesky(M)
        return M
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(M)
    delta = PD_FLOOR * max(1.0, np.abs(w).max())
    return (V * np.maximum(np.abs(w), delta)) @ V.T




def _ctol(tol: float) -> float:
    return min(tol, CTOL)


@dataclass
class _KKT:
    """One KKT step at q and what the termination tests need."""

    dq: np.ndarray  # the step (nv; zero on frozen joints)
    lam: np.ndarray  # the new multipliers lambda~_{k+1} (L = f + lambda^T c)
    grad_l: float  # |g + A^T lambda|_inf over the joints free to move: KKT stationarity
    decrease: float  # the paper's step 2.3: |g.dq| + sum |lambda_i c_i|
    violation: float  # max |c_i|
    gradient_c: float  # |A^T c| over the free joints: 0 where the violation cannot be reduced
    inconsistent: bool  # A dq = -c has no solution: A loses rank and c is not in its range
    far: bool  # A dq = -c asks for more than MAX_STEP: the normal step was shortened
    rank: int  # rank of A over the free joints
    correction: object  # c_new -> -A^+ c_new (nv): the second-order correction

    def __post_init__(self):
        self.m = self.lam.size


def _multiplier_estimate(A: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The least-squares multipliers argmin |g + A^T lambda| (lambda_0 of the paper's step 1)."""
    return -np.linalg.lstsq(A.T, g, rcond=MULTIPLIER_RCOND)[0]


def _kkt_step(M, g, c, A, q, robot, method, frozen=None, rho: float = 0.0) -> _KKT:
    """Solve the KKT system [[M, A^T], [A, 0]] [dq; lambda] = [-g; -c] (the paper's eq. 16, see below).

    By the null-space method, over the joints free to move (locked joints and joints that the
    step would push through a limit are frozen, the latter found by re-solving):
    one SVD A = U S V^T gives rank r, Y = V[:, :r] and the null space Z = V[:, r:];
    the normal step dn = -Y S^-1 U^T c meets the linearised constraints A dq = -c (least
    squares when they are inconsistent: contradictory constraints); the tangential step
    Z y minimises the model on A dq = -c, (Z^T M Z) y = -Z^T (g + M dn), solved by
    eigenvalues: for "newton" their absolute values (M made positive definite on the null
    space of A only, where the paper's step 2.1 asks for it), and the minimum-norm solution
    where Z^T M Z is singular (a redundant arm). Then A^T lambda = -(g + M dq) in least squares.
    No matrix_rank, no lstsq of the (nv+m) KKT matrix: the SVD of the m x nv matrix A.
    Z^T M Z gets + (delta + rho max eig) I: delta = min(KKT error, 1e-2) keeps near-singular
    directions (the arm's self-motion, singular poses) from long steps and vanishes at the solution
    (quadratic rate kept); rho grows tenfold after each refused full step and shrinks after an
    accepted one (a Levenberg-Marquardt-like safeguard). Far from the constraint set (a normal step
    over 1 rad) the normal and tangential steps are shortened to 1 rad each.

    The paper writes -grad_x L(x_k, lambda_k) = -(g + A^T lambda_k) on the right of eq. 16; with
    that right-hand side the unknown is the increment lambda~ - lambda_k. The two forms are one
    system; this one has -g on the right and the new multiplier lambda~ as unknown, which is what
    the paper's step 2.4 interpolates: lambda_{k+1} = lambda_k + alpha (lambda~ - lambda_k).
    """
    nv = g.size
    lower, upper = robot.lower, robot.upper
    qi, vi = robot.vector_indices
    at_low, at_high = q[qi] <= lower[qi], q[qi] >= upper[qi]
    frozen_mask = np.zeros(nv, dtype=bool)
    if frozen is not None:
        frozen_mask[frozen] = True
    # the KKT error at q, with the least-squares multipliers: it sizes the regularisation
    err = float(np.linalg.norm(g + A.T @ _multiplier_estimate(A, g)) + np.linalg.norm(c))
    if method == "levenberg-marquardt":  # M = J^T J + lambda I, lambda from the KKT error, not from
        M = M.copy()                       # |F|^2, which need not vanish on the constraint set
        M.flat[:: nv + 1] += LM_W * err + LM_MIN
    # + delta I on Z^T M Z, delta = min(KKT_REG err, KKT_CAP): near-singular directions (the arm's self-motion,
    # singular poses) take no long steps; the rate stays quadratic, as delta ~ the error
    delta = min(KKT_REG * err, KKT_CAP) if method != "levenberg-marquardt" else 0.0
    while True:
        free = ~frozen_mask
        if not free.any():  # every joint locked or pushed against a limit: no step
            return _KKT(dq=np.zeros(nv), lam=np.zeros(c.size), grad_l=0.0, decrease=0.0,
                        violation=float(np.abs(c).max()), gradient_c=0.0, inconsistent=False, far=False, rank=0,
                        correction=lambda c_new: np.zeros(nv))
        Af, Mf, gf = A[:, free], M[np.ix_(free, free)], g[free]
        U, s, Vt = np.linalg.svd(Af)
        rank = int((s > KKT_RANK_REL * max(1.0, s[0] if s.size else 0.0)).sum())
        Ur, sr, Y, Z = U[:, :rank], s[:rank], Vt[:rank].T, Vt[rank:].T
        dn = -Y @ ((Ur.T @ c) / sr)
        dn_norm = float(np.abs(dn).max(initial=0.0))
        if dn_norm > MAX_STEP:  # far from the constraint set (out of reach?): move toward it by at most
            dn *= MAX_STEP / dn_norm  # 1 rad, and let the tangential step optimise from there
        Mz = Z.T @ Mf @ Z
        y = _psd_solve(Mz, -(Z.T @ (gf + Mf @ dn)), modify=method == "newton", delta=delta, rho=rho)
        dt = Z @ y
        dt_norm = float(np.abs(dt).max(initial=0.0))
        if dt_norm > MAX_STEP and dn_norm > MAX_STEP:  # the model is poor this far off: keep its direction
            dt *= MAX_STEP / dt_norm                          # but not a step longer than the normal one
        dqf = dn + dt
        dq = np.zeros(nv)
        dq[free] = dqf
        pushed = vi[(at_low & (dq[vi] < 0)) | (at_high & (dq[vi] > 0))]
        if pushed.size == 0 or frozen_mask[pushed].all():
            break
        frozen_mask[pushed] = True  # a joint on its limit that the step pushes outward: frozen, solve again
    lam = -Ur @ ((Y.T @ (gf + Mf @ dqf)) / sr)
    grad_l = gf + Af.T @ lam

    def correction(c_new, free=free, Ur=Ur, sr=sr, Y=Y):
        d = np.zeros(nv)
        d[free] = -Y @ ((Ur.T @ c_new) / sr)
        return d

    c_norm = float(np.linalg.norm(c))
    # dependent rows of A whose values disagree (y = 0 and y = 0.1): no step can meet them
    inconsistent = (rank < c.size and float(np.linalg.norm(c - Ur @ (Ur.T @ c)))
                    > max(_ctol(1.0), KKT_INCONSISTENT_REL * c_norm))
    return _KKT(dq=dq, lam=lam, grad_l=float(np.abs(grad_l).max()) if grad_l.size else 0.0,
                decrease=abs(float(g @ dq)) + float(np.abs(lam * c).sum()), violation=float(np.abs(c).max()),
                gradient_c=float(np.linalg.norm(Af.T @ c)), inconsistent=inconsistent, far=dn_norm > MAX_STEP,
                rank=rank, correction=correction)


def _psd_solve(Mz: np.ndarray, b: np.ndarray, modify: bool, delta: float = 0.0, rho: float = 0.0) -> np.ndarray:
    """(Mz + (delta + rho max eig) I)^+ b by eigenvalues (Mz symmetric); modify: |eigenvalues| (a modified Newton).
    Eigenvalues below PSD_DROP max(1, max) are dropped: the minimum-norm solution where Mz is singular."""
    if Mz.size == 0:
        return np.zeros(0)
    w, V = np.linalg.eigh(0.5 * (Mz + Mz.T))
    if modify:
        w = np.abs(w)
    w = w + (delta + rho * max(float(w.max()), PSD_DROP))
    keep = w > PSD_DROP * max(1.0, float(w.max()))
    Vk = V[:, keep]
    return Vk @ ((Vk.T @ b) / w[keep])


def _kkt_stop(step: _KKT, tol: float):
    """(message, success) when the run is over at this iterate, else None.

    Success (a KKT point): max |c_i| < min(tol, 1e-10), the Lagrangian's gradient over the free
    joints |g + A^T lambda|_inf < tol, and the paper's step 2.3, |g.dq| + sum |lambda_i c_i| < PAPER_EPS tol
    (with the gradient test: stricter than the paper's test alone, which a tiny step with a large M would pass).
    Failure: the violation is stationary (|A^T c| ~ 0 with c != 0): the constraints cannot be met
    from here (contradictory, or out of reach).
    """
    ctol = _ctol(tol)
    if step.violation < ctol:
        if step.grad_l < tol and step.decrease < PAPER_EPS * tol:
            return _said(rules.KKT_POINT), True
        return None
    if step.gradient_c <= KKT_STATIONARY_REL * step.violation or step.inconsistent:
        code = rules.CONTRADICTORY if step.inconsistent and step.rank > 0 else rules.OUT_OF_REACH
        return _said(code, violation=step.violation), False
    return None


def _merit_line_search(model, res, cons, q, dq, f, c, A, g, mu, step: _KKT, lower, upper, fixed):
    """Backtracking on the l1 merit phi = f + mu |c|_1 (mu > max |lambda_i|: an exact penalty),
    Armijo on the linearised decrease g.dq + mu (|c + A dq|_1 - |c|_1); when the full step is
    refused, a second-order correction -A^+ c(q + dq) is tried before halving (it keeps the full
    steps, hence Newton's quadratic rate, where the constraint's curvature would refuse them).

    Returns (q_new, at_bound, r, J, f_new, alpha, full) with r, J evaluated at q_new (full: the first
    trial was taken), or None."""
    c1 = float(np.abs(c).sum())
    phi0 = f + mu * c1
    slope = min(float(g @ dq) + mu * (float(np.abs(c + A @ dq).sum()) - c1), 0.0)
    slack = 1e-14 * max(1.0, phi0)  # rounding of phi
    alpha = min(1.0, MAX_STEP / max(np.abs(dq).max(), 1e-300))  # start no longer than 1 rad
    first = True
    for _ in range(MAX_HALVINGS):
        q_new, at_bound = _step(model, q, alpha * dq, lower, upper, fixed)
        c_new = _stack(cons, q_new, jacobian=False)
        r = res.evaluate(q_new, jacobian=False)[0]
        f_new = 0.5 * float(r @ r)
        if f_new + mu * np.abs(c_new).sum() <= phi0 + ARMIJO_C * alpha * slope + slack:
            break
        if first and alpha == 1.0:  # second-order correction of the full step
            q_soc, at_soc = _step(model, q_new, step.correction(c_new), lower, upper, fixed)
            r = res.evaluate(q_soc, jacobian=False)[0]
            f_soc = 0.5 * float(r @ r)
            if f_soc + mu * np.abs(_stack(cons, q_soc, jacobian=False)).sum() <= phi0 + ARMIJO_C * slope + slack:
                q_new, at_bound, f_new = q_soc, at_soc, f_soc
                break
        first = False
        alpha *= 0.5
    else:
        return None
    r, J = res.evaluate(q_new)
    return q_new, at_bound, r, J, f_new, alpha, first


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


