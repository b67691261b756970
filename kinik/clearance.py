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
from .kernel.rules import CLEAR_EXTRA, CLEAR_FD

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

    def _sphere_pairs(self, centres: np.ndarray):
        """(s, t or None, obstacle or None, d) of each sphere pair under reach, in the kernel's order."""
        start, radius = self.cover.start, self.cover.radius
        for a, b in self.pairs:
            if start[a] == start[a + 1] or (b < self.n and start[b] == start[b + 1]):
                continue  # (an object without spheres: the exact check alone decides)
            for s in range(start[a], start[a + 1]):
                if b < self.n:
                    for t in range(start[b], start[b + 1]):
                        d = np.linalg.norm(centres[s] - centres[t]) - radius[s] - radius[t]
                        if d < self.reach:
                            yield s, t, None, d
                else:
                    d = sphere_distance(self.obstacles, b - self.n, *centres[s], radius[s])
                    if d < self.reach:
                        yield s, None, b - self.n, d

    def value(self, q: np.ndarray) -> float:
        """phi at q (m^2)."""
        return 0.5 * sum((self.reach - d) ** 2 for *_, d in self._sphere_pairs(self._centres(q)))

    def clear_of_margin(self, q: np.ndarray) -> bool:
        """Whether no sphere pair is under the margin at q (the covers then show every pair clear by it)."""
        return all(d >= self.margin for *_, d in self._sphere_pairs(self._centres(q)))

    def rows(self, q: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(G, G2 = dG/dq) at q, a row per sphere pair under reach; the held joints' columns zero."""
        model, data = self.robot.model, self.data
        centres = self._centres(q)
        pin.computeJointJacobians(model, data, q)
        G, G2 = [], []
        for s, t, b, d in self._sphere_pairs(centres):
            G.append(self.reach - d)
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

    def _point_jacobian(self, s: int, c: np.ndarray) -> np.ndarray:
        """d c / dq (3 x nv) of sphere s's centre c: J_v - [c - o]x J_w of its joint (LOCAL_WORLD_ALIGNED)."""
        j = self.cover.link[s]
        if j < 0:
            return np.zeros((3, self.robot.model.nv))
        jid = int(self.joint[j])
        J = pin.getJointJacobian(self.robot.model, self.data, jid, pin.LOCAL_WORLD_ALIGNED)
        return J[:3] - pin.skew(c - self.data.oMi[jid].translation) @ J[3:]
