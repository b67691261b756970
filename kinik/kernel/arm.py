"""The Python side of the kernel: one robot's chain to one frame, ready for compiled solves.

`kernel_arm(robot, frame_id)` builds it once per robot and frame (under the robot's cache lock)
and checks it against Pinocchio (`chain.build_chain`); a model the kernel cannot take gives the
reason instead, and a warning says so once: such a robot solves on the Pinocchio path.
"""

from __future__ import annotations

import time
import warnings
import numpy as np

from ..errors import KernelError
from ..residuals import transform_error
from .chain import build_chain
from .solve import INFO, N_INFO, out_size, pack_arm, solve_packed

__all__ = ["KernelArm", "kernel_arm"]


class KernelArm:
    """A robot's chain to one frame, packed for the kernel (see kinik.kernel.solve.pack_arm); the seed
    table's arrays are packed in on first use."""

    def __init__(self, robot, frame_id: int):
        self.robot = robot
        self.frame_id = frame_id
        self.chain = c = build_chain(robot.model, frame_id)  # raises KernelError (unsupported, or a failed check)
        self.nq, self.nv = robot.nq, robot.nv
        vq, vv = robot.vector_indices
        # random draws: per joint, uniform on [lower, upper] of its q entry (unbounded: [-pi, pi])
        lo, hi = robot.lower[c.iq], robot.upper[c.iq]
        sample_lower = np.where(np.isfinite(lo), lo, -np.pi)
        sample_span = np.where(np.isfinite(hi), hi, np.pi) - sample_lower
        self._arrays = (c.kind, c.axis, c.placement, c.iq, c.iv, c.path, c.tool, robot.lower, robot.upper, vq, vv,
                        self.nv, sample_lower, sample_span)
        self._plain = pack_arm(*self._arrays)  # (model_i, model_f) without a seed table
        self._no_path = np.zeros((0, self.nq))
        self._no_path.flags.writeable = False

    def packed(self, seeded: bool):
        """(model_i, model_f, table rows) for the kernel: with the seed table's arrays when seeded (the table
        is built on first use: about 0.5 s)."""
        if not seeded:
            return (*self._plain, _NO_ROWS)
        return self.robot.cached(("packed seed table", self.frame_id), self._pack_table)

    def _pack_table(self):
        q, order, X, centres, bounds = self.robot.seed_table(self.frame_id).arrays()
        model_i, model_f = pack_arm(*self._arrays, table_q=q, order=order, bounds=bounds)
        # the rows as columns (16 x (clusters + rows)): a query scores many samples an instruction (kernel.solve._column_scores)
        return model_i, model_f, np.ascontiguousarray(np.concatenate([centres, X]).T, dtype=np.float32)

    def solve(self, target: np.ndarray, pose_target: bool, residual: int, method: int, planes: np.ndarray,
              q0: np.ndarray | None, tol: float, max_iter: int, restarts: int, seed: int, record: bool,
              timeout: float | None) -> tuple:
        """Starts until one converges, restarts are spent or the timeout (s, checked between starts) passes.
        target: 4x4 float64, checked by the kernel (a position target: identity rotation, pose_target False;
        one the kernel refuses raises InvalidInputError); residual, method: kernel codes.
        Returns (out, timed_out), out as solve_packed fills it (read it with unpack_out)."""
        seeded = q0 is None
        model_i, model_f, tab = self.packed(seeded)
        if seeded:
            q0 = np.zeros(self.nq)
        out = np.empty(out_size(self.nq, planes.shape[0], max_iter + 1 if record else 1))
        if timeout is None:
            code = solve_packed(model_i, model_f, tab, target, planes, q0, out, residual, method, seeded, pose_target,
                                tol, max_iter, restarts, seed, record, 0, restarts + 1)
            if code < 0:
                raise transform_error(-code, target, "target")
            return out, False
        deadline = time.perf_counter() + timeout  # the kernel has no clock: one start a call, the deadline between
        s = 0
        while True:
            code = solve_packed(model_i, model_f, tab, target, planes, q0, out, residual, method, seeded, pose_target,
                                tol, max_iter, restarts, seed, record, s, s + 1)
            if code < 0:
                raise transform_error(-code, target, "target")
            if code > 0:
                return out, False
            s += 1
            if time.perf_counter() > deadline:
                return out, True

    def unpack_out(self, out: np.ndarray, m: int, record: bool) -> tuple:
        """(q, info as a list (see INFO), multipliers, path, errors) from solve's out; q and multipliers are
        views of out (a new array each call), the path and errors empty read-only arrays unless record."""
        nq = self.nq
        info = out[nq + m:nq + m + N_INFO].tolist()  # (Python floats: cheaper to read than numpy scalars)
        if not record:
            return out[:nq], info, out[nq:nq + m], self._no_path, _NO_ERRORS
        rows = (len(out) - nq - m - N_INFO) // (2 * (nq + 1))
        n, k = int(info[INFO["path_length"]]), nq + m + N_INFO
        path = out[k:k + n * nq].reshape(n, nq).copy()
        errors = out[k + rows * nq:k + rows * nq + n].copy()
        return out[:nq], info, out[nq:nq + m], path, errors


# (writable like the real table's: numba compiles one version per writability)
_NO_ROWS = np.zeros((16, 0), dtype=np.float32)  # no seed table
_NO_ERRORS = np.zeros(0)  # (record_path=False: shared, read-only)
_NO_ERRORS.flags.writeable = False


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
