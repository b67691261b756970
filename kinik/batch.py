"""IK for many targets at once: `solve_many`, on every core, or on a process pool or a Dask cluster.

    res = kinik.solve_many(robot, targets)                # (N, 4, 4) poses, N pinocchio.SE3, or (N, 3) positions
    res.q, res.success, res.error                         # (N, nq), (N,), (N,) arrays
    res[17]                                               # row 17 as a kinik.IKResult
    res.save("ik.npz"); kinik.BatchResult.load("ik.npz")

Each target is solved as `kinik.solve` solves it on the compiled kernel (same methods, residuals, limits,
seed-table starts and restarts), in a compiled loop over the targets (`kinik.kernel.batch`) that runs
on `workers` threads at once (it releases the GIL), with no Python per target. Row i's random restarts
draw from a stream seeded by a splitmix64 mix of (seed, i), so the answers are bit-identical for any
`workers`, `chunk_size` or executor: row i equals `kinik.solve(robot, targets[i], q0[i], ...,
rng=kinik.kernel.starts.row_seed(seed, i))`.

`executor=` spreads the chunks over a `concurrent.futures.Executor` (a `ProcessPoolExecutor`, ...) or
a `dask.distributed.Client` (more than one machine: ``pip install "kinik[dask]"``). The robot travels
by value (its URDF text, frame, locks and limits); each worker process rebuilds it once, then its seed
table and kernel, and keeps them. Results come back in order; Dask re-runs the chunks of a lost worker.
A chunk whose worker died (a ProcessPoolExecutor's BrokenProcessPool, Dask's KilledWorker) is run once
more: on the same executor if it still takes work, else on a fresh ProcessPoolExecutor made like the
broken one. Chunks lost again raise `kinik.BatchError`, which carries the finished rows (`err.partial`).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import tempfile
import threading
import time
from concurrent.futures import BrokenExecutor, Executor, ProcessPoolExecutor, ThreadPoolExecutor, as_completed, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from .errors import BatchError, InvalidInputError, KernelError, UnknownNameError, known_options
from .kernel import rules
from .compiled import SLICE_ITERATIONS, kernel_arm
from .kernel import records
from .kernel.batch import Rows, Solved, check_poses
from .kernel.entries import solve_rows
from .kernel.jit import call_or_recompile
from .checks import transform_error
from .robot import Robot
from .checks import check_margin, collisions_asked, count, is_int, read_npz, refuse_bool, solve_options
from .scene import Scene
from .solvers import METHODS, SHAPED_NOTE, IKResult, collision_message, locked_arm, solve, stream_seed, worded
from .residuals import Target
from .tasks import Pointing, check_shaping, pointing_rows, task_spec

__all__ = ["solve_many", "BatchResult", "LOST"]

_RESIDUALS = tuple(rules.RESIDUAL_CODES)
_INT = np.int32
#: the status of a row not solved because its chunk was lost (BatchError.partial)
LOST = -1
_LOST_MESSAGE = "not solved: its chunk was lost (the worker running it died)"


# ----------------------------------------------------------------------------- the result
@dataclass(repr=False, eq=False)
class BatchResult:
    """What `solve_many` returns: one row per target, in the targets' order.

    Attributes:
        q: (N, nq) the best configuration found for each target (within the limits).
        success: (N,) bool, |F(q)| < tol.
        iterations: (N,) iterations of the winning start; iterations_total: over every start.
        error: (N,) |F(q)| (m for "position"; mixed m/rad otherwise).
        position_error: (N,) |p(q) - p*| (m). orientation_error: (N,) angle of R(q)^T R* (rad; 0 for positions).
        starts: (N,) starts tried (1 + restarts used). status: (N,) int8 message code (kinik.kernel.rules.MESSAGES;
            LOST, -1: a row of a chunk lost with its worker, in a BatchError's partial result).
        patience: (N,) the iterations without progress after which the winning start stopped (its message says
            so where it stalled).
        time: the call's own wall time (s): not the one-off setup (setup_time). method, residual: the names
            used. robot: the robot's name.
        tol: the tolerance. seed: the random streams' seed (row i draws from row_seed(seed, i)).
        setup_time: the part of the call spent building what later calls reuse (s): compiling or loading the
            batch kernel, building the seed table; 0.0 once they exist.
        shaped: whether the error was weighted (weights=, tolerance=): success was judged on the weighted error.
        collisions: {row: (its closest pair, a `kinik.collision.Distance`; the margin, m)} of the rows that
            failed in collision or nearer than the margin (with a scene or self_collision); `save` does not keep it.
    """

    q: np.ndarray
    success: np.ndarray
    iterations: np.ndarray
    iterations_total: np.ndarray
    error: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    starts: np.ndarray
    status: np.ndarray
    patience: np.ndarray
    time: float
    method: str
    residual: str
    robot: str
    tol: float
    seed: int
    setup_time: float = 0.0
    shaped: bool = False
    collisions: dict = field(default_factory=dict)

    _ARRAYS = ("q", "success", "iterations", "iterations_total", "error", "position_error", "orientation_error",
               "starts", "status", "patience")
    _SCALARS = ("time", "method", "residual", "robot", "tol", "seed", "setup_time", "shaped")

    def __len__(self) -> int:
        return len(self.success)

    def __getitem__(self, i: int) -> IKResult:
        """Row i as an `IKResult` (its `time` is the batch's mean time per target)."""
        if not is_int(i):
            raise InvalidInputError(f"a BatchResult is indexed by an int row, got {type(i).__name__}")
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"row {i} out of range for a batch of {n}")
        i = int(i) % n
        ok, starts = bool(self.success[i]), int(self.starts[i])
        code = int(self.status[i])
        message = _LOST_MESSAGE if code == LOST else worded(rules.MESSAGES[code], int(self.patience[i]), 0.0, False,
                                                            starts, ok)  # (as solve words it)
        if ok and self.shaped:
            message += SHAPED_NOTE
        collision = None
        if i in self.collisions:  # (as solve says it: the closest pair, how deep or near)
            collision, margin = self.collisions[i]
            message = collision_message(collision, margin, starts)
        nq = self.q.shape[1]
        return IKResult(q=self.q[i].copy(), success=ok, iterations=int(self.iterations[i]),
                        iterations_total=int(self.iterations_total[i]), error=float(self.error[i]),
                        position_error=float(self.position_error[i]),
                        orientation_error=float(self.orientation_error[i]), path=np.zeros((0, nq)),
                        errors=np.zeros(0), time=self.time / max(n, 1), method=self.method, residual=self.residual,
                        message=message, starts=starts, backend="compiled", collision=collision)

    @property
    def success_rate(self) -> float:
        """The fraction of targets solved (0 to 1; NaN for an empty batch)."""
        return float(self.success.mean()) if len(self) else math.nan

    def save(self, path: str | os.PathLike) -> Path:
        """Write the arrays and the settings to a .npz file (numpy; no pickle); returns its path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")  # (np.savez would add it anyway)
        np.savez(path, **{k: getattr(self, k) for k in self._ARRAYS},
                 **{k: np.array(getattr(self, k)) for k in self._SCALARS})
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "BatchResult":
        """A BatchResult read back from `save`'s .npz file."""
        arrays = tuple(k for k in cls._ARRAYS if k != "patience")
        scalars = tuple(k for k in cls._SCALARS if k not in ("setup_time", "shaped"))
        f = read_npz(path, "BatchResult", (*arrays, *scalars), optional=("patience", "setup_time", "shaped"))  # (older)
        patience = f.pop("patience", np.zeros(len(f["success"]), np.int64))
        return cls(**{k: f[k] for k in arrays}, patience=patience, **{k: f[k].item() for k in f if k not in arrays})

    def __repr__(self) -> str:
        n = len(self)
        rate = f"{100 * self.success_rate:.1f} %" if n else "-"
        speed = f", {n / self.time:.0f} targets/s" if self.time > 0 and n else ""
        return (f"BatchResult(N={n}, success={rate}, time={self.time:.3g} s{speed}, robot={self.robot!r}, "
                f"method={self.method!r}, residual={self.residual!r})")


# ----------------------------------------------------------------------------- the call
@dataclass(frozen=True)
class _Spec:
    """A batch's options, as the kernel takes them (small and picklable: it goes to remote workers)."""

    frame: str
    residual: int
    method: int
    seeded: bool
    pose_target: bool
    tol: float
    max_iter: int
    restarts: int
    seed: int
    timeout: float | None
    weights: tuple = (1.0,) * 6  # (kinik.tasks: the error's weights, tolerance and axes code)
    tolerance: tuple = (0.0,) * 6
    axes: int = rules.UNSHAPED


@known_options("kinik.solve_many option")
def solve_many(
    robot: Robot,
    targets: np.ndarray | Sequence[Target | Pointing],
    q0: Sequence[float] | np.ndarray | None = None,
    *,
    method: str = "levenberg-marquardt",
    residual: str | None = None,
    tol: float = 1e-6,
    max_iter: int | None = None,
    restarts: int = 20,
    timeout: float | None = None,
    locked: Mapping[str | int, float] | None = None,
    frame: str | int | None = None,
    workers: int | None = None,
    executor: Executor | Any | None = None,  # (or a dask.distributed.Client)
    chunk_size: int | None = None,
    progress: bool | None = None,
    rng: int | np.random.Generator | None = None,
    scene: Scene | None = None,
    self_collision: bool = False,
    margin: float = 0.0,
    weights: Sequence[float] | None = None,
    tolerance: Sequence[float] | None = None,
    axes: str = "target",
) -> BatchResult:
    """Solve F(q_i) = 0 for every target i (as `kinik.solve` does, on the compiled kernel).

    Args:
        robot: the robot.
        targets: (N, 4, 4) poses, a sequence of N `pinocchio.SE3`, or (N, 3) positions (m; the position
            residual then). Checked before any work: a row with NaN/inf, a 4x4 that is not a rigid transform
            (rotation within 1e-6 of orthonormal; it is then made exact), or a wrong shape raises
            InvalidInputError naming the first bad row.
        q0: None (each target starts from the seed table's nearest sample), one start (nq,) for all, or one
            per target (N, nq) (a warm start along a path); projected into the limits.
        method, residual, tol, max_iter, restarts, locked, frame: as for `kinik.solve` (residual: a name).
        timeout: seconds per target (None: no bound; the answers are then independent of timing). The kernel
            has no clock: with a timeout each chunk runs one start at a time over its unconverged rows, and
            stops giving starts when the time spent per pending row (sum over the passes of the pass's wall
            time / its rows) exceeds `timeout`. A row may overrun by one start (<= max_iter iterations).
            Rows cut short are success=False, status "timeout". Answers then depend on the machine's speed.
        workers: threads in this process (default: every core, os.cpu_count()); not with `executor`.
        executor: a `concurrent.futures.Executor` or a `dask.distributed.Client` to run the chunks on.
        chunk_size: targets per chunk (default: about 8 chunks per thread, 64 to 4096; with an executor
            about 64 chunks, 256 to 100,000). It changes no answer.
        progress: a tqdm bar on stderr: True, False, or None (on when stderr is a terminal, shown after 1 s).
        rng: int seed or numpy Generator (one draw from it) for the random restarts; default seed 0.
        scene, self_collision, margin: as for `kinik.solve`: a row's success is also clear of collisions
            (coal's check on each converged row, in this process; a row in collision is solved again by
            `kinik.solve` with the scene and the row's q0, on `workers` threads, its start from q0 steered
            out of collision where it can be; one still in collision has status IN_COLLISION, "in
            collision").
        weights, tolerance, axes: as for `kinik.solve`, the same for every row (success on the weighted,
            tolerated error).

    Returns a `BatchResult`. A target that fails is success=False with its best q: no target makes the
    batch raise. Raises KernelError where the compiled kernel cannot take the robot; with an executor,
    BatchError when chunks are lost with their workers even after one retry (err.partial: every row, the
    lost ones success=False, q NaN, status LOST).
    """
    start_time = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InvalidInputError(f"robot must be a kinik.Robot (kinik.load(...)), got {type(robot).__name__}")
    tol, max_iter, restarts, timeout = solve_options(method, METHODS, tol, max_iter, restarts, timeout, rng)
    clear = None  # with a scene or self_collision: (the collision model, the margin)
    if collisions_asked(scene, self_collision, margin):
        clear = robot._collision_model(scene, self_collision), check_margin(margin)
    if executor is not None and workers is not None:
        raise InvalidInputError("workers= sets the threads of this process; with executor= the executor's workers "
                                "run the chunks: give one of the two")
    workers = (os.cpu_count() or 1) if workers is None else count(workers, "workers", 1)
    if chunk_size is not None:
        chunk_size = count(chunk_size, "chunk_size", 1)
    if progress is not None and not isinstance(progress, (bool, np.bool_)):
        raise InvalidInputError(f"progress must be True, False or None, got {progress!r}")
    executor = _as_executor(executor)

    targets, weights = pointing_rows(targets, weights, axes)
    pose_target, poses, points = batch_targets(targets)
    n = len(poses) if pose_target else len(points)
    res_name = _residual_name(residual, pose_target)
    frame_name = robot.frame_name(frame)
    q0s = starts = batch_q0(robot, q0, n)  # (starts: the full robot's, for the rows solved again with a scene)
    solved = robot
    if locked:  # broken joints: solve on the reduced robot (built once, kept on `robot`), answer in full q
        solved = locked_arm(robot, locked)
        if q0s is not None:
            q0s = np.ascontiguousarray(q0s[:, _q_map(solved)])
    shaping = check_shaping(res_name, weights, tolerance, axes)
    spec = _Spec(frame=frame_name, residual=rules.RESIDUAL_CODES[res_name], method=METHODS.index(method),
                 seeded=q0s is None, pose_target=pose_target, tol=tol, max_iter=max_iter, restarts=restarts,
                 seed=stream_seed(rng), timeout=timeout,
                 **({} if shaping is None else dict(weights=tuple(shaping[0]), tolerance=tuple(shaping[1]),
                                                   axes=shaping[2])))
    arm, setup = _kernel(solved, spec)  # (here too with an executor: a robot the kernel refuses fails now, not remotely)
    if q0s is None:
        q0s = np.zeros((0, solved.nq))
    out = _allocate(n, solved.nq)

    bar = _progress_bar(progress, n)
    lost: list[tuple[int, int]] = []
    try:
        if executor is None:
            _solve_here(arm, spec, poses, points, q0s, out, workers, chunk_size, bar)
        else:
            lost, why = _solve_remote(executor, solved, spec, poses, points, q0s, out, chunk_size, bar)
    finally:
        if bar is not None:
            bar.close()
    q = out.pop("q")
    if solved is not robot:
        q = _expand(solved, q)
    collisions = {}
    if clear is not None:
        collisions = _clear_rows(robot, poses if pose_target else points, starts, q, out, clear, workers, locked=locked or None,
                    method=method, residual=res_name, tol=tol, max_iter=max_iter, restarts=restarts, timeout=timeout,
                    frame=frame_name, weights=weights, tolerance=tolerance, axes=axes)
    result = BatchResult(q=q, **out, time=time.perf_counter() - start_time - setup, method=method, residual=res_name,
                         robot=robot.name, tol=tol, seed=spec.seed, setup_time=setup, shaped=shaping is not None,
                         collisions=collisions)
    if lost:
        raise _lost_error(result, lost, why)
    return result


def _clear_rows(robot: Robot, targets, starts, q, out, clear, workers: int, **options) -> dict:
    """The converged rows coal finds in collision, solved again by `kinik.solve` with the scene (on `workers`
    threads) from the row's q0 (starts: None, or (1 or N, nq); a start from q0 is steered out of collision
    where it can: the answer stays near it), written back into q and out; a row still in collision gets
    status IN_COLLISION. Returns {row: (closest pair, margin)} of the rows still in collision (BatchResult.collisions)."""
    model, margin = clear
    rows = [i for i in np.flatnonzero(out["success"]) if model.in_collision(q[i], margin)]
    collisions = {}
    if not rows:
        return collisions

    def again(i):
        q0 = None if starts is None else starts[i if len(starts) > 1 else 0]
        return i, solve(robot, targets[i], q0, scene=model.scene, self_collision=model.self_collision, margin=margin,
                        rng=i, **options)

    with ThreadPoolExecutor(max_workers=max(1, min(workers, len(rows))), thread_name_prefix="kinik-clear") as pool:
        for i, res in pool.map(again, rows):
            q[i] = res.q
            out["success"][i] = res.success
            out["iterations"][i] = res.iterations
            out["iterations_total"][i] += res.iterations_total
            out["starts"][i] += res.starts
            out["error"][i], out["position_error"][i] = res.error, res.position_error
            out["orientation_error"][i] = res.orientation_error
            # (the row's first start converges again, in collision: a failure is the collision's)
            out["status"][i] = rules.CONVERGED if res.success else rules.IN_COLLISION
            if not res.success and res.collision is not None:
                collisions[int(i)] = (res.collision, margin)
    return collisions


# ----------------------------------------------------------------------------- checks
def batch_targets(targets) -> tuple[bool, np.ndarray, np.ndarray]:
    """(pose_target, poses (N, 4, 4), points (N, 3)), one of the two empty; every row checked (vectorised:
    a compiled pass over the poses, numpy over the points), rotations made exactly orthonormal."""
    if isinstance(targets, pin.SE3):
        raise InvalidInputError("targets is one pinocchio.SE3: solve_many takes many (a list of SE3, or an (N, 4, 4) "
                                "array); use kinik.solve for one target")
    if not isinstance(targets, np.ndarray):
        try:
            seq = list(targets)
        except TypeError:
            raise InvalidInputError(f"targets must be an (N, 4, 4) or (N, 3) array or a sequence of pinocchio.SE3, got "
                                    f"{type(targets).__name__}") from None
        if any(isinstance(t, pin.SE3) for t in seq[:1]) or any(isinstance(t, pin.SE3) for t in seq):
            for i, t in enumerate(seq):
                if not isinstance(t, pin.SE3):
                    raise InvalidInputError(f"targets[{i}] is a {type(t).__name__} among pinocchio.SE3 targets; "
                                            "give every row as an SE3, or an (N, 4, 4) array")
            targets = np.array([t.homogeneous for t in seq]).reshape(-1, 4, 4)
        else:
            refuse_bool(seq, "targets", "(N, 4, 4) poses or (N, 3) positions (m), numbers")  # (before numpy makes them 0, 1)
            targets = _stack_rows(seq)
    if np.iscomplexobj(targets) or targets.dtype == object:
        raise InvalidInputError(f"targets must be real numbers, got dtype {targets.dtype}")
    refuse_bool(targets, "targets", "(N, 4, 4) poses or (N, 3) positions (m), numbers")
    try:
        arr = np.asarray(targets, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"targets must be numbers: {err}") from None
    if arr.ndim == 3 and arr.shape[1:] == (4, 4):
        A = np.ascontiguousarray(arr)
        poses = np.empty_like(A)
        i, code = call_or_recompile(check_poses, A, poses)  # compiled: every row, rotations made orthonormal
        if code:
            raise transform_error(code, A[i], f"targets[{i}]")
        return True, poses, np.zeros((0, 3))
    if arr.ndim == 2 and arr.shape[1] == 3:
        finite = np.isfinite(arr).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            raise InvalidInputError(f"targets[{i}] has NaN or inf entries: {arr[i].tolist()}")
        return False, np.zeros((0, 4, 4)), np.require(arr, np.float64, ["C", "W"])
    if arr.shape == (4, 4) or arr.shape == (3,):
        raise InvalidInputError(f"targets has shape {arr.shape}: one target; solve_many takes N of them, shape (N, 4, 4) "
                                "or (N, 3) (e.g. targets[None]); kinik.solve takes one")
    if arr.ndim == 1 and arr.size == 0:
        return False, np.zeros((0, 4, 4)), np.zeros((0, 3))
    raise InvalidInputError(f"targets must be (N, 4, 4) poses, (N, 3) positions (m) or a sequence of pinocchio.SE3; "
                            f"got shape {arr.shape}")


def _stack_rows(seq: list) -> np.ndarray:
    """A list of rows as one array; rows of different shapes: the first one that differs is named."""
    try:
        return np.asarray(seq, dtype=np.float64)
    except (TypeError, ValueError):
        pass
    shapes = [np.shape(t) if not isinstance(t, (str, bytes)) else None for t in seq]
    want = shapes[0] if shapes and shapes[0] in ((4, 4), (3,)) else None
    for i, s in enumerate(shapes):
        if s != want or s is None:
            try:
                np.asarray(seq[i], dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidInputError(f"targets[{i}] is not numbers: {seq[i]!r}") from None
            raise InvalidInputError(f"targets[{i}] has shape {s}; every row must be a 4x4 pose or a 3-vector "
                                    f"position{f' like targets[0], {want}' if want else ''}")
    raise InvalidInputError("targets must be numbers")


def _residual_name(residual, pose_target: bool) -> str:
    if residual is None:
        return "pose" if pose_target else "position"
    if not isinstance(residual, str) or residual not in _RESIDUALS:
        raise UnknownNameError("residual", residual, _RESIDUALS, hint="solve_many takes a residual's name")
    if residual != "position" and not pose_target:
        raise InvalidInputError(f"the {residual!r} residual needs pose targets ((N, 4, 4) or SE3), got (N, 3) positions;"
                                " use residual='position'")
    return residual


def batch_q0(robot: Robot, q0, n: int) -> np.ndarray | None:
    """None, or (1, nq) / (n, nq) starts within the limits (each row checked as robot.check_q does)."""
    if q0 is None:
        return None
    refuse_bool(q0, "q0", f"one start (nq = {robot.nq} numbers) or one per target (N, nq)")
    try:
        if np.iscomplexobj(q0):
            raise TypeError
        arr = np.asarray(q0, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f"q0 must be one start (nq = {robot.nq}) or one per target (N, nq), got "
                                f"{type(q0).__name__}") from None
    if arr.shape == (robot.nq,):
        return np.clip(robot.check_q(arr, "q0"), robot.lower, robot.upper)[None, :]
    if arr.shape != (n, robot.nq):
        raise InvalidInputError(f"q0 must have shape ({robot.nq},) (one start for all) or ({n}, {robot.nq}) (one per "
                                f"target), got {arr.shape}")
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise InvalidInputError(f"q0[{i}] has NaN or inf entries: {arr[i].tolist()}")
    if robot.nq != robot.nv:  # continuous joints: unit (cos, sin) pairs, row by row (only robots that have them)
        for i in range(n):
            robot.check_q(arr[i], f"q0[{i}]")
    return np.clip(arr, robot.lower, robot.upper)  # (a new array: the caller's is not changed)


def _as_executor(executor) -> Executor | None:
    """A concurrent.futures Executor; a dask.distributed.Client gives its own (pure=False: every call runs)."""
    if executor is None or isinstance(executor, Executor):
        return executor
    if type(executor).__module__.startswith("distributed") and hasattr(executor, "get_executor"):
        return executor.get_executor(pure=False)
    raise InvalidInputError(f"executor must be a concurrent.futures.Executor or a dask.distributed.Client, got "
                            f"{type(executor).__name__}")


def _progress_bar(progress, n: int):
    """A tqdm bar on stderr, or None. None: on when stderr is a terminal, shown once the batch takes 1 s."""
    if progress is False or (progress is None and not _isatty(sys.stderr)) or n == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        if progress:
            raise ImportError("progress=True needs tqdm: pip install tqdm (or pip install 'kinik[batch]')") from None
        return None
    return tqdm(total=n, unit="targets", file=sys.stderr, delay=0.0 if progress else 1.0, desc="kinik.solve_many",
                dynamic_ncols=True)


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


# ----------------------------------------------------------------------------- the work
def _kernel(robot: Robot, spec: _Spec) -> tuple:
    """(arm, table) records of the robot's kernel for this batch (built once per robot and process), and the
    seconds this call spent building them or compiling (or loading) the batch entry: 0.0 once they exist."""
    start = time.perf_counter()
    fid = robot.frame_id(spec.frame)
    built = ("kernel", fid) not in robot._cache  # (kernel_arm's key: the arm still to build)
    arm = kernel_arm(robot, fid)
    if isinstance(arm, str):
        raise KernelError(f"solve_many runs on the compiled kernel, which cannot take robot {robot.name!r}: {arm}; "
                          "loop over kinik.solve(..., backend='pinocchio') instead")
    built |= spec.seeded and arm._table is None  # (the seed table still to build)
    table = arm.table() if spec.seeded else arm._no_table
    built |= _ready(arm, table, spec)
    return (arm.arm, table), (time.perf_counter() - start if built else 0.0)


_prepared: set = set()  # (whether this process has compiled or loaded the batch entry, seeded or not)
_prepared_lock = threading.Lock()


def _ready(arm, table, spec: _Spec) -> bool:
    """Compile (or load) the batch entry for these records once, on no rows: a corrupt cache entry
    is then discarded and compiled again (kernel.jit.call_or_recompile) before any chunk runs. Returns
    whether this call did."""
    key = spec.seeded
    if key in _prepared:
        return False
    with _prepared_lock:
        if key in _prepared:
            return False
        nq = arm.nq
        rows = Rows(np.zeros((0, 4, 4)), np.zeros((0, 3)), np.zeros((0, nq)), np.zeros(0, np.int64), 0,
                    np.zeros(0, np.bool_), records.no_task())
        opts = records.options(spec.residual, spec.method, spec.seeded, spec.pose_target, spec.tol, 1, 0, 0, False)
        call_or_recompile(solve_rows, arm.arm, table, rows, opts, Solved(np.zeros((0, nq)), np.zeros((0, rules.N_INFO))))
        _prepared.add(key)
    return True


def _allocate(n: int, nq: int) -> dict:
    """The result arrays (about 90 bytes a target for nq = 6), filled by the kernel."""
    return {"q": np.zeros((n, nq)), "success": np.zeros(n, bool), "iterations": np.zeros(n, _INT),
            "iterations_total": np.zeros(n, _INT), "error": np.zeros(n), "position_error": np.zeros(n),
            "orientation_error": np.zeros(n), "starts": np.zeros(n, _INT), "status": np.zeros(n, np.int8),
            "patience": np.zeros(n, _INT)}


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    return [(lo, min(lo + size, n)) for lo in range(0, n, size)]


def _q0_rows(q0s: np.ndarray, lo: int, hi: int) -> np.ndarray:
    return q0s[lo:hi] if q0s.shape[0] > 1 else q0s  # one per target, or (0 or 1, nq) for all


def _solve_chunk(kernel, spec: _Spec, poses, points, q0s, first_index: int, out: Mapping,
                 stop: "threading.Event | _StopFlag | None" = None) -> None:
    """Solve one chunk's rows into `out` (arrays of the chunk's length): its rows in slices of bounded work
    (compiled.SLICE_ITERATIONS), between which Python sees Ctrl-C and `stop` (set: return now); with a
    timeout, one start at a time over the rows still unconverged (see solve_many's `timeout`)."""
    arm, table = kernel
    n = len(out["success"])
    rows = np.arange(n, dtype=np.int64)
    solved = Solved(out["q"], np.zeros((n, rules.N_INFO)))  # (q written in place: out's rows of the chunk)
    batch = Rows(poses, points, q0s, rows, first_index, np.zeros(n, dtype=np.bool_),
                 records.no_task() if spec.axes == rules.UNSHAPED else
                 task_spec(np.array(spec.weights), np.array(spec.tolerance), spec.axes, None).record)

    def starts(first, last, rows):
        opts = records.options(spec.residual, spec.method, spec.seeded, spec.pose_target, spec.tol, spec.max_iter,
                               spec.restarts, spec.seed, False, first, last)
        per_call = max(1, SLICE_ITERATIONS // ((last - first) * spec.max_iter))
        for a in range(0, rows.size, per_call):
            if stop is not None and stop.is_set():
                raise _Stopped
            solve_rows(arm, table, batch._replace(rows=rows[a:a + per_call]), opts, solved)

    if spec.timeout is None:
        starts(0, spec.restarts + 1, rows)
    else:
        spent, s = 0.0, 0  # the time spent per pending row so far; the start number
        while rows.size:
            t = time.perf_counter()
            starts(s, s + 1, rows)
            spent += (time.perf_counter() - t) / rows.size
            rows = rows[~batch.done[rows]]
            s += 1
            if rows.size and spent > spec.timeout:
                break
    _unpack(solved.info, out)
    if spec.timeout is not None and rows.size:
        out["status"][rows[~out["success"][rows]]] = rules.TIMEOUT


class _Stopped(Exception):
    """A chunk stopped because the call was interrupted (raised in its worker thread, never seen outside)."""


def _unpack(info: np.ndarray, out: Mapping) -> None:
    """The result arrays from the kernel's info rows (kernel.rules.INFO)."""
    i = rules.INFO
    out["success"][:] = info[:, i["converged"]] > 0.5
    out["iterations"][:] = info[:, i["iterations"]]
    out["iterations_total"][:] = info[:, i["total"]]
    out["starts"][:] = info[:, i["starts"]]
    out["status"][:] = info[:, i["message"]]
    out["patience"][:] = info[:, i["patience"]]
    out["error"][:] = info[:, i["error"]]
    out["position_error"][:] = info[:, i["position_error"]]
    out["orientation_error"][:] = info[:, i["orientation_error"]]


def _solve_here(kernel, spec, poses, points, q0s, out, workers: int, chunk_size, bar) -> None:
    """The chunks on `workers` threads of this process, written straight into `out`'s slices."""
    n = len(out["success"])
    size = chunk_size or max(64, min(4096, math.ceil(n / (8 * workers))))
    chunks = _chunks(n, size)

    stop = threading.Event()  # set when the caller is interrupted: the other chunks stop within a slice

    def run(lo, hi):
        _solve_chunk(kernel, spec, poses[lo:hi], points[lo:hi], _q0_rows(q0s, lo, hi), lo,
                     {k: v[lo:hi] for k, v in out.items()}, stop)
        return hi - lo

    if workers == 1 or len(chunks) <= 1:
        for lo, hi in chunks:
            done = run(lo, hi)
            if bar is not None:
                bar.update(done)
        return
    with ThreadPoolExecutor(max_workers=min(workers, len(chunks)), thread_name_prefix="kinik-batch") as pool:
        futures = [pool.submit(run, lo, hi) for lo, hi in chunks]
        try:
            for f in as_completed(futures):
                done = f.result()
                if bar is not None:
                    bar.update(done)
        except BaseException:
            stop.set()
            for f in futures:
                f.cancel()
            raise


def solve_chunk_remote(robot: Robot, spec: _Spec, poses, points, q0s, first_index: int,
                       stop: "_StopFlag | None" = None) -> dict:
    """A chunk solved in a worker process (what an executor runs; module level, so importable there):
    the robot arrives by value and is rebuilt once per process (kinik.robot._rebuild), with its kernel.
    `stop` set (the caller was interrupted): the chunk ends within a slice, raising _Stopped."""
    out = _allocate(len(poses) if spec.pose_target else len(points), robot.nq)
    _solve_chunk(_kernel(robot, spec)[0], spec, poses, points, q0s, first_index, out, stop)
    return out


class _StopFlag:
    """Tells the chunks running on an executor's workers to stop, when solve_many is interrupted: a file in a
    temporary folder of this machine for a concurrent.futures executor (its workers are processes or
    threads here), a `distributed.Event` for Dask (workers anywhere). Pickled with each chunk; its
    worker asks `is_set()` between slices. `close()` removes the folder."""

    def __init__(self, executor: Executor):
        self.folder, self.event_name, self._event = None, None, None
        client = getattr(executor, "_client", None) if type(executor).__module__.startswith("distributed") else None
        if client is not None:
            from distributed import Event
            self.event_name = f"kinik-stop-{os.getpid()}-{id(self)}-{time.time_ns()}"
            self._event = Event(self.event_name, client=client)
        else:
            self.folder = tempfile.mkdtemp(prefix="kinik-stop-")

    def __getstate__(self):
        return {"folder": self.folder, "event_name": self.event_name, "_event": None}

    def is_set(self) -> bool:
        if self.folder is not None:
            return os.path.exists(os.path.join(self.folder, "stop"))
        if self._event is None:  # (in a Dask worker: the event by its name, through the worker's client)
            from distributed import Event
            self._event = Event(self.event_name)
        return self._event.is_set()

    def set(self) -> None:
        if self.folder is not None:
            with contextlib.suppress(OSError):
                open(os.path.join(self.folder, "stop"), "x").close()
        else:
            self._event.set()

    def close(self) -> None:
        # (a Dask event stays as it is: a cancelled task counts as done while its worker still runs it,
        # and the worker must still see the event set; its name is this call's alone)
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)


def _solve_remote(executor: Executor, robot, spec, poses, points, q0s, out, chunk_size, bar
                  ) -> tuple[list[tuple[int, int]], str]:
    """The chunks on an executor, each result copied into its rows of `out` as it arrives. A chunk whose
    worker died is run once more: on `executor` if it still takes work (another worker), else on a fresh
    executor made like it (`_fresh_like`). Returns the chunks lost even so, and why the first was lost."""
    n = len(out["success"])
    size = chunk_size or max(256, min(100_000, math.ceil(n / 64)))
    stop = _StopFlag(executor)
    job = (robot, spec, poses, points, q0s, out, bar, stop)
    try:
        lost, broken, why = _run_chunks(executor, _chunks(n, size), *job)
        if not lost:
            return [], ""
        retry = _fresh_like(executor) if broken else executor
        if retry is None:
            return lost, why + "; no executor to retry on (a broken one takes no work, and kinik can remake only a " \
                               "ProcessPoolExecutor)"
        try:
            lost, _, why_again = _run_chunks(retry, lost, *job)
        finally:
            if retry is not executor:
                retry.shutdown(wait=True, cancel_futures=True)
    finally:
        stop.close()
    where = "a fresh ProcessPoolExecutor" if retry is not executor else "the executor"
    return lost, f"{why_again or why}, and again when retried once on {where}"


def _run_chunks(executor: Executor, chunks, robot, spec, poses, points, q0s, out, bar, stop: _StopFlag
                ) -> tuple[list[tuple[int, int]], bool, str]:
    """Submit the chunks and collect them: (the chunks whose worker died, whether the executor is broken,
    the first such error's text). Any other error of a chunk, or an interrupt, is raised, the chunks not
    started cancelled and the running ones told to stop (they end within a slice: waited for, briefly)."""
    futures = {}
    lost, broken, why = [], False, ""
    for lo, hi in chunks:
        try:
            f = executor.submit(solve_chunk_remote, robot, spec, poses[lo:hi], points[lo:hi], _q0_rows(q0s, lo, hi),
                                lo, stop)
        except BrokenExecutor as err:  # (broken before this chunk went in: it never ran)
            lost.append((lo, hi))
            broken, why = True, why or _why(err)
            continue
        futures[f] = (lo, hi)
    try:
        for f in as_completed(futures):
            lo, hi = futures[f]
            try:
                part = f.result()
            except Exception as err:
                if not _worker_died(err):
                    raise
                lost.append((lo, hi))
                broken, why = broken or isinstance(err, BrokenExecutor), why or _why(err)
                continue
            for k, v in out.items():
                v[lo:hi] = part[k]
            if bar is not None:
                bar.update(hi - lo)
    except BaseException:
        stop.set()
        for f in futures:
            f.cancel()
        wait(futures, timeout=_STOP_WAIT)  # (so that no worker still solves when the caller goes on)
        raise
    return sorted(lost), broken, why


#: how long an interrupted solve_many waits for the chunks running on an executor to see the stop (s)
_STOP_WAIT = 5.0


def _worker_died(err: BaseException) -> bool:
    """The chunk's worker process died (the chunk itself raised nothing): concurrent.futures' BrokenExecutor
    (BrokenProcessPool, and loky's TerminatedWorkerError under it), or Dask's KilledWorker (a task whose
    workers died `allowed-failures` times; matched by name: distributed is optional)."""
    return isinstance(err, BrokenExecutor) or type(err).__name__ == "KilledWorker"


def _why(err: BaseException) -> str:
    text = " ".join(str(err).split())  # (one line: the CLI prints errors as one)
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _fresh_like(executor: Executor) -> Executor | None:
    """A new ProcessPoolExecutor with the broken one's settings (workers, start method, initializer), or None
    for any other executor (kinik cannot know how to remake it). A ProcessPoolExecutor whose worker died
    refuses all work from then on; its settings are read from its (private, CPython 3.10+) attributes."""
    if type(executor) is not ProcessPoolExecutor:
        return None
    try:
        options = dict(max_workers=executor._max_workers, mp_context=executor._mp_context,
                       initializer=executor._initializer, initargs=executor._initargs)
    except AttributeError:
        return None
    if getattr(executor, "_max_tasks_per_child", None) is not None:  # (Python 3.11+)
        options["max_tasks_per_child"] = executor._max_tasks_per_child
    return ProcessPoolExecutor(**options)


def _lost_error(result: BatchResult, lost: list[tuple[int, int]], why: str) -> BatchError:
    """BatchError for the lost chunks, carrying `result` with their rows marked not solved (q and errors NaN)."""
    done = np.ones(len(result), bool)
    for lo, hi in lost:
        done[lo:hi] = False
    for k in ("q", "error", "position_error", "orientation_error"):
        getattr(result, k)[~done] = np.nan
    for k in ("success", "iterations", "iterations_total", "starts"):
        getattr(result, k)[~done] = 0
    result.status[~done] = LOST
    shown = ", ".join(f"{lo}-{hi - 1}" for lo, hi in lost[:10]) + (f", ... ({len(lost)} chunks)" if len(lost) > 10 else "")
    return BatchError(f"solve_many lost {int((~done).sum())} of {len(result)} rows (rows {shown}): their worker died "
                      f"({why}); err.partial holds the {int(done.sum())} finished rows", partial=result, lost=lost,
                      done=done)


# ----------------------------------------------------------------------------- locked joints
def _q_map(arm: Robot) -> np.ndarray:
    """The parent robot's q index of each entry of the locked arm's q."""
    return arm._parent[1]


def _expand(arm: Robot, q: np.ndarray) -> np.ndarray:
    """(N, nq_full) from the locked arm's (N, nq): free joints copied, locked joints at their values
    (arm.expand, row-wise)."""
    _, q_map, q_ref, _ = arm._parent
    full = np.empty((len(q), len(q_ref)))
    full[:] = q_ref
    full[:, q_map] = q
    return full
