"""The clearance goal on the Pinocchio path: kernel.clearance's, in numpy with Pinocchio's kinematics.

A converged start found in collision is steered out of it by the null-space phase (kinik.tasks.refine with
a `Clearance` as its goal): the task stays solved while

    phi(q) = 1/2 sum_i (reach - d_i)^2   over the sphere pairs i with d_i < reach,  reach = margin + CLEAR_EXTRA

decreases, d_i the distance (m) of two spheres of the links' covers, or of a sphere and an obstacle (the
kernel's exact primitives). The covers are the kernel's for the chain of the solved frame. Here each sphere
centre comes from Pinocchio's joint placements and its Jacobian from Pinocchio's joint Jacobian
(LOCAL_WORLD_ALIGNED: J_c = J_v - [c - o]x J_w); the kernel computes both from its own chain, and the
tests compare the two. Units: m.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .kernel.cover import sphere_distance
from .kernel.rules import CLEAR_EXTRA, CLEAR_FD, GUARD_DAMPING, GUARD_DEPENDENT, GUARD_GAIN, GUARD_SWAPS, GUARD_TOL, GUARD_WINDOW

__all__ = ["Clearance"]


class Clearance:
    """The clearance of `robot`'s sphere covers on a chain (path: its joints, Pinocchio's ids less one)
    against themselves and the obstacles (a kernel.cover.Cover, Obstacles and pairs, as
    CollisionModel.clearance makes them), for a margin (m)."""

    def __init__(self, robot, path: np.ndarray, cover, obstacles, pairs: np.ndarray, margin: float):
        self.robot, self.margin, self.reach = robot, margin, margin + CLEAR_EXTRA
        self.joint = np.asarray(path, dtype=np.int64) + 1  # (a sphere's path position -> Pinocchio's joint id)
        self.cover, self.obstacles, self.pairs = cover, obstacles, np.asarray(pairs, dtype=np.int64)
        self.n = len(cover.start) - 1
        self.data = robot.model.createData()

    def _centres(self, q: np.ndarray) -> np.ndarray:
        """Every sphere's centre in the world at q (the joints' placements computed in self.data)."""
        pin.forwardKinematics(self.robot.model, self.data, q)
        return np.array([c if j < 0 else self.data.oMi[int(self.joint[j])].act(c)
                         for c, j in zip(self.cover.center, self.cover.link)]).reshape(-1, 3)

    def _sphere_pairs(self, centres: np.ndarray, reach: float | None = None):
        """(s, t or None, obstacle or None, d) of each sphere pair under reach (m; None: self.reach), in the
        kernel's order."""
        reach = self.reach if reach is None else reach
        start, radius = self.cover.start, self.cover.radius
        for a, b in self.pairs:
            if start[a] == start[a + 1] or (b < self.n and start[b] == start[b + 1]):
                continue  # (an object without spheres: the exact check alone decides)
            for s in range(start[a], start[a + 1]):
                if b < self.n:
                    for t in range(start[b], start[b + 1]):
                        d = np.linalg.norm(centres[s] - centres[t]) - radius[s] - radius[t]
                        if d < reach:
                            yield s, t, None, d
                else:
                    d = sphere_distance(self.obstacles, b - self.n, *centres[s], radius[s])
                    if d < reach:
                        yield s, None, b - self.n, d

    def value(self, q: np.ndarray) -> float:
        """phi at q (m^2)."""
        return 0.5 * sum((self.reach - d) ** 2 for *_, d in self._sphere_pairs(self._centres(q)))

    def clear_of_margin(self, q: np.ndarray) -> bool:
        """Whether no sphere pair is under the margin at q (the covers then show every pair clear by it)."""
        return all(d >= self.margin for *_, d in self._sphere_pairs(self._centres(q)))

    def rows(self, q: np.ndarray, held: np.ndarray, reach: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(G, G2 = dG/dq) at q, a row G_i = reach - d_i per sphere pair under reach (m; None: self.reach);
        the held joints' columns zero."""
        model, data = self.robot.model, self.data
        reach = self.reach if reach is None else reach
        centres = self._centres(q)
        pin.computeJointJacobians(model, data, q)
        G, G2 = [], []
        for s, t, b, d in self._sphere_pairs(centres, reach):
            G.append(reach - d)
            if t is not None:  # grad d = u^T (J_s - J_t), u from c_t to c_s
                gap = centres[s] - centres[t]
                u = gap / np.linalg.norm(gap) if np.linalg.norm(gap) > 0 else np.zeros(3)
                grad = u @ (self._point_jacobian(s, centres[s]) - self._point_jacobian(t, centres[t]))
            else:  # grad d = n^T J_s, n = grad sd_b by central differences (as the kernel takes it)
                h, r = CLEAR_FD, self.cover.radius[s]
                n = np.array([sphere_distance(self.obstacles, b, *(centres[s] + h * e), r)
                              - sphere_distance(self.obstacles, b, *(centres[s] - h * e), r) for e in np.eye(3)]) / (2 * h)
                grad = n @ self._point_jacobian(s, centres[s])
            G2.append(np.where(held, 0.0, -grad))  # dG = -grad d
        nv = model.nv
        return np.array(G, dtype=float), np.array(G2, dtype=float).reshape(-1, nv)

    def keep_clear(self, q: np.ndarray, dq: np.ndarray, M: np.ndarray, held: np.ndarray) -> np.ndarray:
        """The LM step dq (M: its matrix J^T J + lambda I, held: the frozen joints) of a guarded start kept
        clear, as kernel.clearance.keep_clear keeps it: argmin 1/2 (x - dq)^T M (x - dq) subject to the
        linearised distance of every sphere pair within reach + GUARD_WINDOW being at least reach (a pair
        under reach: GUARD_GAIN of the way out), a_i x <= b_i (a_i = dG_i/dq, b_i = d_i - reach, or
        GUARD_GAIN (d_i - reach) under reach), by the same active set."""
        G, A = self.rows(q, held, self.reach + GUARD_WINDOW)
        if not G.size:
            return dq
        Mw = M.copy()  # (a frozen joint: its row and column those of I, as the step solved it)
        Mw[held, :] = 0.0
        Mw[:, held] = 0.0
        Mw[held, held] = 1.0
        Mw += GUARD_DAMPING * np.eye(len(dq))  # (M alone is nearly singular along J's null space)
        K = np.linalg.solve(Mw, A.T).T  # K_i = M^-1 a_i
        b = GUARD_WINDOW - G  # d_i - reach
        b = np.where(b >= 0.0, b, GUARD_GAIN * b)
        x, working = dq, []

        def multipliers(rows):  # mu of (A_W M^-1 A_W^T) mu = A_W dq - b_W; None: the last row depends on the others
            S = A[rows] @ K[rows].T
            try:
                L = np.linalg.cholesky(S)
            except np.linalg.LinAlgError:
                return None
            if rows and L[-1, -1] ** 2 < GUARD_DEPENDENT * S[-1, -1]:
                return None
            return np.linalg.solve(S, A[rows] @ dq - b[rows])

        for _ in range(GUARD_SWAPS):
            violation = A @ x - b
            violation[working] = -np.inf
            add = int(np.argmax(violation))
            if violation[add] <= GUARD_TOL or len(working) == min(len(G), len(dq)):
                break
            mu = multipliers(working + [add])
            if mu is None:  # (dependent on W's rows: left out, and the step kept as it was)
                break
            working.append(add)
            while working and mu.min() < 0.0:  # (rows with mu < 0 leave W, the most negative first)
                working.pop(int(np.argmin(mu)))
                mu = multipliers(working) if working else np.zeros(0)
                if mu is None:  # (a subset of independent rows found dependent, by rounding: no correction)
                    working = []
            x = dq - K[working].T @ mu if working else dq
        return x

    def _point_jacobian(self, s: int, c: np.ndarray) -> np.ndarray:
        """d c / dq (3 x nv) of sphere s's centre c: J_v - [c - o]x J_w of its joint (LOCAL_WORLD_ALIGNED)."""
        j = self.cover.link[s]
        if j < 0:
            return np.zeros((3, self.robot.model.nv))
        jid = int(self.joint[j])
        J = pin.getJointJacobian(self.robot.model, self.data, jid, pin.LOCAL_WORLD_ALIGNED)
        return J[:3] - pin.skew(c - self.data.oMi[jid].translation) @ J[3:]
