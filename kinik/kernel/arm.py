"""The Python side of the kernel: one robot's chain to one frame, ready for compiled solves.

`kernel_arm(robot, frame_id)` builds it once per robot and frame (under the robot's cache lock)
and checks it against Pinocchio (`chain.build_chain`); a model the kernel cannot take gives the
reason instead, and a warning says so once: such a robot solves on the Pinocchio path.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import KernelError
from .chain import build_chain
from .solve import INFO, final_errors, solve_one

__all__ = ["KernelArm", "KernelRun", "kernel_arm"]


@dataclass
class KernelRun:
    """What one compiled solve gives back (the caller words it as an IKResult)."""

    q: np.ndarray
    info: np.ndarray  # see kinik.kernel.solve.INFO
    multipliers: np.ndarray
    path: np.ndarray
    errors: np.ndarray
    timed_out: bool


class KernelArm:
    """A robot's chain to one frame, as the kernel's arrays, and the seed table's arrays (on first use)."""

    def __init__(self, robot, frame_id: int):
        self.robot = robot
        self.frame_id = frame_id
        self.chain = c = build_chain(robot.model, frame_id)  # raises KernelError (unsupported, or a failed check)
        self.nq, self.nv = robot.nq, robot.nv
        vq, vv = robot.vector_indices
        self.vq, self.vv = np.ascontiguousarray(vq, dtype=np.int64), np.ascontiguousarray(vv, dtype=np.int64)
        # random draws: per joint, uniform on [lower, upper] of its q entry (unbounded: [-pi, pi])
        lo, hi = robot.lower[c.iq], robot.upper[c.iq]
        self.sample_lower = np.where(np.isfinite(lo), lo, -np.pi)
        self.sample_span = np.where(np.isfinite(hi), hi, np.pi) - self.sample_lower
        self.lower = np.ascontiguousarray(robot.lower, dtype=float)
        self.upper = np.ascontiguousarray(robot.upper, dtype=float)
        self._chain_args = (c.kind, c.axis, c.placement, c.iq, c.iv, c.path, c.tool)

    def seed_arrays(self):
        """The seed table's arrays (the table is built on first use: about 0.5 s)."""
        return self.robot.cached(("seed arrays", self.frame_id), lambda: self.robot.seed_table(self.frame_id).arrays())

    def solve(self, target: np.ndarray, pose_target: bool, residual: int, method: int, planes: np.ndarray,
              q0: np.ndarray | None, tol: float, max_iter: int, restarts: int, seed: int, record: bool,
              timeout: float | None) -> KernelRun:
        """Starts until one converges, restarts are spent or the timeout (s, checked between starts) passes.
        target: 4x4 (a position target: identity rotation, pose_target False); residual, method: kernel codes."""
        seeded = q0 is None
        table = self.seed_arrays() if seeded else _NO_TABLE
        q_start = np.zeros(self.nq) if seeded else q0
        m = planes.shape[0]
        q_best, lam_best, info = np.empty(self.nq), np.zeros(m), np.zeros(len(INFO))
        rows = max_iter + 1 if record else 1
        path_best, err_best = np.empty((rows, self.nq)), np.empty(rows)
        path_cur, err_cur = np.empty((rows, self.nq)), np.empty(rows)
        args = (*self._chain_args, self.lower, self.upper, self.vq, self.vv, self.nv, self.sample_lower,
                self.sample_span, *table, residual, method, target, planes, q_start, seeded, tol, max_iter, restarts,
                seed, record)
        outs = (q_best, lam_best, info, path_best, err_best, path_cur, err_cur)
        timed_out = False
        if timeout is None:
            solve_one(*args, 0, restarts + 1, *outs)
        else:  # the kernel has no clock: one start a call, the deadline checked between calls
            deadline = time.perf_counter() + timeout
            s = 0
            while not solve_one(*args, s, s + 1, *outs):
                s += 1
                if time.perf_counter() > deadline:
                    timed_out = True
                    break
        errors = np.zeros(3)
        final_errors(*self._chain_args, self.nv, residual, target, pose_target, q_best, errors)
        info[INFO["error"]], info[INFO["position_error"]], info[INFO["orientation_error"]] = errors[:3]
        n = int(info[INFO["path_length"]]) if record else 0
        return KernelRun(q_best, info, lam_best, path_best[:n].copy() if record else path_best[:0],
                         err_best[:n].copy() if record else err_best[:0], timed_out)


def _read_only(*arrays):
    for a in arrays:
        a.flags.writeable = False
    return arrays


# (read-only like the real table's arrays: numba compiles one version per writability)
_NO_TABLE = _read_only(np.zeros((1, 1)), np.zeros(1, dtype=np.int64), np.zeros((1, 16), dtype=np.float32),
                       np.zeros((1, 16), dtype=np.float32), np.zeros((1, 2), dtype=np.int64))


def kernel_arm(robot, frame_id: int) -> "KernelArm | str":
    """The robot's KernelArm for this frame, built once; or, where the kernel cannot take the model or
    its check against Pinocchio fails, the reason (a warning says it once: solves run on Pinocchio)."""

    def build():
        try:
            return KernelArm(robot, frame_id)
        except KernelError as err:
            warnings.warn(f"kinik: robot {robot.name!r} solves on the Pinocchio path: {err}", RuntimeWarning, stacklevel=4)
            return str(err)

    return robot.cached(("kernel", frame_id), build)
