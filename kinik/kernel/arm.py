"""The Python side of the kernel: one robot's chain to one frame, ready for compiled solves.

`kernel_arm(robot, frame_id)` builds it once per robot and frame (under the robot's cache lock)
and checks it against Pinocchio (`chain.build_chain`); a model the kernel cannot take gives the
reason instead, and a warning says so once: such a robot solves on the Pinocchio path.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from numba import config as numba_config, typeof

from ..errors import InvalidInputError, KernelError
from ..residuals import transform_error
from .chain import build_chain
from .handoff import BATON, SPIN, solve_handing_off
from .rules import BAD_Q0, LM, NOT_PLAIN_LM, POSE
from .solve import N_INFO, RESULT, out_size, pack_arm

__all__ = ["KernelArm", "direct_call", "kernel_arm", "kernel_arm_for"]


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
        self._plain = (*pack_arm(*self._arrays), _NO_ROWS)  # (model_i, model_f, rows) without a seed table
        self._seeded = None  # ... and with it (packed on first use: see packed)
        self._no_q0 = np.zeros(self.nq)  # the q0 of a seeded solve (the kernel reads q0 only when not seeded, and never writes it)
        self._out_size = out_size(self.nq, 0, 1)  # (the out array's length without constraints or a recorded path)
        self._no_path = np.zeros((0, self.nq))
        self._no_path.flags.writeable = False
        # the compiled solves, called without numba's type dispatch (found on first use: see _find_call): [every
        # method, plain LM alone] (the default solve: less than half the compiled code to load)
        self._calls = [None, None]

    def packed(self, seeded: bool):
        """(model_i, model_f, table rows) for the kernel: with the seed table's arrays when seeded (the table
        is built on first use: about 0.5 s)."""
        if not seeded:
            return self._plain
        if self._seeded is None:  # (built once under the robot's lock; keeping it here saves the lookup)
            self._seeded = self.robot.cached(("packed seed table", self.frame_id), self._pack_table)
        return self._seeded

    def _find_call(self, lm_only):
        """direct_call of solve_handing_off for the argument types `solve` passes, lm_only None (every method)
        or True (plain LM alone); found on first use, under the robot's lock."""
        example = (BATON, SPIN, *self._plain, np.eye(4), np.zeros((0, 4)), self._no_q0, np.empty(self._out_size),
                   POSE, LM, True, True, 1e-6, 1, 0, 0, False, 0, 1, lm_only)  # (a seeded solve of one iteration)
        return direct_call(solve_handing_off, example)

    def _pack_table(self):
        q, order, X, centres, bounds = self.robot.seed_table(self.frame_id).arrays()
        model_i, model_f = pack_arm(*self._arrays, table_q=q, order=order, bounds=bounds)
        # the rows as columns, block by block (kernel.solve.block): the centres' (16 x clusters), then each
        # cluster's (16 x its rows), each block's rows one after the other: a query scores many samples an
        # instruction (kernel.solve.column_scores) and reads each block as one stretch of memory
        blocks = [centres] + [X[a:b] for a, b in bounds.tolist()]
        return model_i, model_f, np.concatenate([b.T.ravel() for b in blocks]).astype(np.float32)

    def solve(self, target: np.ndarray, pose_target: bool, residual: int, method: int, planes: np.ndarray,
              q0: np.ndarray | None, tol: float, max_iter: int, restarts: int, seed: int, record: bool,
              timeout: float | None) -> tuple:
        """Starts until one converges, restarts are spent or the timeout (s, checked between starts) passes.
        target: 4x4 float64, checked by the kernel (a position target: identity rotation, pose_target False;
        one the kernel refuses raises InvalidInputError); q0: None (seeded) or float64 of size nq, checked
        (finite, unit (cos, sin) pairs: else InvalidInputError) and projected into the limits by the kernel,
        never written; planes: (m, 4) float64; residual, method: kernel codes. Every array must be a
        writable C-contiguous float64 numpy array (kinik.solvers.solve makes them so): the kernel is called
        without numba's type checks (see direct_call).
        Returns (q, result, multipliers, path, errors, timed_out): result the tuple solve_packed returns (see
        kinik.kernel.rules.RESULT: the status, then converged, iterations, ...); q and the multipliers new
        arrays, the path and errors empty read-only arrays unless record."""
        seeded = q0 is None
        model_i, model_f, tab = self._seeded if seeded and self._seeded is not None else self.packed(seeded)
        if seeded:
            q0 = self._no_q0
        nq, m = self.nq, planes.shape[0]
        out = np.empty(self._out_size if m == 0 and not record else out_size(nq, m, max_iter + 1 if record else 1))
        timed_out = False
        # (the GIL released while it runs, and taken back without a sleep where another solving thread hands it
        # over: see kinik.kernel.handoff)
        plain_lm = method == LM and m == 0  # the default solve: its own smaller kernel
        lm_only = True if plain_lm else None
        call = self._calls[plain_lm]
        if call is None:  # (kept here once found, like the seed table: saves the lookup)
            call = self._calls[plain_lm] = self.robot.cached(("direct kernel call", self.frame_id, plain_lm),
                                                             self._find_call, lm_only)
        if timeout is None:
            result = call(BATON, SPIN, model_i, model_f, tab, target, planes, q0, out, residual, method, seeded,
                          pose_target, tol, max_iter, restarts, seed, record, 0, restarts + 1, lm_only)
        else:  # the kernel has no clock: one start a call, the deadline between
            deadline = time.perf_counter() + timeout
            s = 0
            while True:
                result = call(BATON, SPIN, model_i, model_f, tab, target, planes, q0, out, residual, method, seeded,
                              pose_target, tol, max_iter, restarts, seed, record, s, s + 1, lm_only)
                if result[0] != 0:
                    break
                s += 1
                if time.perf_counter() > deadline:
                    timed_out = True
                    break
        if result[0] < 0:
            if result[0] == -NOT_PLAIN_LM:  # (cannot happen: plain LM alone goes to that kernel)
                raise KernelError("the plain-LM kernel was called for another solve; please report this")
            if result[0] == -BAD_Q0:
                self.robot.check_q(q0, "q0")  # (raises, saying what is wrong)
                raise InvalidInputError(f"q0 = {q0.tolist()} has a NaN or inf entry, or a continuous joint's "
                                        "(cos, sin) pair off the unit circle; give finite numbers, and build q0 "
                                        "with robot.q_from_angles(angles) where the robot has continuous joints")
            raise transform_error(-result[0], target, "target")
        # out = [q | multipliers | info | best path | its errors | current path | its errors] (see solve_packed)
        if not record:
            return out[:nq], result, (out[nq:nq + m] if m else _NO_MULTIPLIERS), self._no_path, _NO_ERRORS, timed_out
        rows = (len(out) - nq - m - N_INFO) // (2 * (nq + 1))
        n, k = result[RESULT.index("path_length")], nq + m + N_INFO
        path = out[k:k + n * nq].reshape(n, nq).copy()
        errors = out[k + rows * nq:k + rows * nq + n].copy()
        return out[:nq], result, out[nq:nq + m], path, errors, timed_out


def direct_call(dispatcher, example: tuple):
    """The numba function `dispatcher` compiled for the types of the `example` arguments, as a callable that
    skips numba's type dispatch (which types every argument at every call: 4-9 % of a default kinik.solve,
    measured). The example gives every argument, defaulted ones included. It converts scalars as the
    dispatcher does (int, float, bool), but arrays must have exactly the example's dtype, dimensions and
    layout: it does not check them. Where numba's JIT is disabled
    (NUMBA_DISABLE_JIT), the function itself, uncalled."""
    if numba_config.DISABLE_JIT or not hasattr(dispatcher, "overloads"):
        return dispatcher
    dispatcher(*example)  # (compiled, or loaded from numba's cache, once)
    return dispatcher.overloads[tuple(typeof(a) for a in example)].entry_point


# (writable like the real table's: numba compiles one version per writability)
_NO_ROWS = np.zeros(0, dtype=np.float32)  # no seed table
_NO_ERRORS = np.zeros(0)  # (record_path=False: shared, read-only)
_NO_ERRORS.flags.writeable = False
_NO_MULTIPLIERS = _NO_ERRORS  # (no constraints)


def kernel_arm(robot, frame_id: int) -> "KernelArm | str":
    """The robot's KernelArm for this frame, built once; or, where the kernel cannot take the model or
    its check against Pinocchio fails, the reason (a warning says it once: solves run on Pinocchio)."""

    return robot.cached(("kernel", frame_id), _build_kernel_arm, robot, frame_id)


def kernel_arm_for(robot, frame) -> "KernelArm | str":
    """kernel_arm(robot, robot.frame_id(frame)) for `frame` as a caller gives it (a name, an index, or None:
    the end effector); a name or None is found by one lookup once it has been met (an unknown name raises,
    and is not kept)."""
    if frame is None or type(frame) is str:  # (names only: True == 1 as a key, but True is not a frame)
        return robot.cached(("kernel for", frame), _kernel_arm_for, robot, frame)
    return _kernel_arm_for(robot, frame)


def _kernel_arm_for(robot, frame) -> "KernelArm | str":
    return kernel_arm(robot, robot.frame_id(frame))


def _build_kernel_arm(robot, frame_id: int) -> "KernelArm | str":
    try:
        return KernelArm(robot, frame_id)
    except KernelError as err:
        warnings.warn(f"kinik: robot {robot.name!r} solves on the Pinocchio path: {err}", RuntimeWarning, stacklevel=4)
        return str(err)
