"""The records of many targets in one compiled call (kernel.entries.solve_rows, kinik.solve_many's loop).

    Rows = (poses (N, 4, 4), points (N, 3), q0s, rows, first_index, done, task)
    Solved = (q (N, nq), info (N, rules.N_INFO)): each row's best answer so far

`entries.solve_rows` runs one target's whole solve for each row in `rows` of a chunk; it releases the
GIL, so kinik.batch calls it from several threads on different chunks at once. Targets: poses[r]
(4x4) or points[r] (3-vector, m; the target is then the identity rotation with that translation); every
row's error is weighed by the task's weights, tolerance and axes (a kernel.records.Task, without objective). q0s:
(0, nq) when seeded, (1, nq) one start for all, or one per row. done[r]: the row's solve is over.
"""

from __future__ import annotations

from collections import namedtuple


from .jit import kernel_jit
from .targets import rigid_transform

__all__ = ["Rows", "Solved", "check_poses"]

Rows = namedtuple("Rows", "poses points q0s rows first_index done task")
Solved = namedtuple("Solved", "q info")


@kernel_jit(nogil=True, error_model="numpy")
def check_poses(A, out):
    """out[i] = A[i] with its rotation made orthonormal, for each 4x4 row; returns (first bad row, its
    code) with the codes of targets.rigid_transform (1 NaN/inf, 2 last row, 3 not a rotation), or (-1, 0)."""
    for i in range(A.shape[0]):
        code = rigid_transform(A[i], out[i])
        if code != 0:
            return i, code
    return -1, 0
