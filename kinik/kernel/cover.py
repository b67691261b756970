"""Lower bounds on the distances of collision pairs, from sphere covers of the links, compiled.

Each collision object of the arm is covered by a few spheres fixed to its joint (every point of the
object inside one of them: `kinik.spheres` fits them); obstacles are exact primitives. The distance of a
sphere (centre c, radius rho) to a primitive is exact, so the least of them over an object's spheres is a
lower bound on the object's distance to the primitive, and the least over two objects' sphere pairs on
their distance: a pair whose bound is at least the margin is clear, with no exact check. Most pairs are far
apart: a sphere around each object is tested first, against the other's (a ball around an obstacle, then
the primitive), and the object's own spheres only where that test is not clear by the margin; distances
are compared squared, and a root taken only for a sphere pair under the margin.

    Cover(center (s, 3) in the joint's frame, radius (s,), link (s,): the joint's position on the path, or
          -1 fixed to the world, start (n + 1,): object a's spheres are start[a]:start[a + 1], or none;
          around (n,): the index of a sphere holding all of object a's, first in each pair's test)
    Obstacles(kind (b,) one of SPHERE BOX HALFSPACE CAPSULE CYLINDER, inverse (b, 3, 4): the world in the
              obstacle's frame, size (b, 4): radius | half sides | normal and offset | radius, half length,
              ball (b, 4): a sphere around the obstacle, its centre (world) and radius (inf for a half-space))
    place(arm, q, clear, poses, centers)    centers[s] = sphere s's centre in the world at q
    bounds(arm, q, clear, margin, poses, centers, out) -> how many bounds are under margin (clear: a
        records.Clear, the cover, the obstacles and the pairs)
        out[p] = the bound on pair p = (a, b) (m): b < n an object of the arm, else obstacle b - n: the
        least distance of its sphere pairs where one is under the margin, else a bound at least the margin
        (the margin itself, or the primitive's distance to the sphere around a); -inf where an object has
        no spheres (its pairs are always checked exactly). margin >= 0.

Units: m.
"""

from __future__ import annotations

import math
from collections import namedtuple

from .jit import kernel_jit
from .kinematics import joint_poses

__all__ = ["Cover", "Obstacles", "SPHERE", "BOX", "HALFSPACE", "CAPSULE", "CYLINDER", "place", "bounds",
           "sphere_distance"]

Cover = namedtuple("Cover", "center radius link start around")
Obstacles = namedtuple("Obstacles", "kind inverse size ball")

#: values of ``Obstacles.kind``
SPHERE, BOX, HALFSPACE, CAPSULE, CYLINDER = 0, 1, 2, 3, 4


# (inlined into bounds' two loops: a call per pair cost more than the distance itself)
@kernel_jit(nogil=True, error_model="numpy", inline="always")
def sphere_distance(obstacles, b, x, y, z, rho):
    """The signed distance (m) of the sphere (centre (x, y, z), radius rho) to obstacle b of `obstacles` (an
    Obstacles or a records.Clear: its kind, inverse and size): its distance from the centre, less rho."""
    kind, M, size = obstacles.kind[b], obstacles.inverse[b], obstacles.size[b]
    if kind == HALFSPACE:  # the solid n . x <= offset: n . c - offset
        return size[0] * x + size[1] * y + size[2] * z - size[3] - rho
    # the centre in the obstacle's frame: p = M [c; 1]
    px = M[0, 0] * x + M[0, 1] * y + M[0, 2] * z + M[0, 3]
    py = M[1, 0] * x + M[1, 1] * y + M[1, 2] * z + M[1, 3]
    pz = M[2, 0] * x + M[2, 1] * y + M[2, 2] * z + M[2, 3]
    if kind == SPHERE:
        return math.sqrt(px * px + py * py + pz * pz) - size[0] - rho
    if kind == BOX:  # |max(|p| - h, 0)| + min(max_i(|p_i| - h_i), 0)
        dx, dy, dz = abs(px) - size[0], abs(py) - size[1], abs(pz) - size[2]
        ox, oy, oz = max(dx, 0.0), max(dy, 0.0), max(dz, 0.0)
        return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(dx, max(dy, dz)), 0.0) - rho
    if kind == CAPSULE:  # the distance to the segment z in [-l, l], less the radius
        zc = min(max(pz, -size[1]), size[1])
        return math.sqrt(px * px + py * py + (pz - zc) * (pz - zc)) - size[0] - rho
    # CYLINDER: radial and axial excesses dr = sqrt(px^2 + py^2) - r, dz = |pz| - l
    dr, dz = math.sqrt(px * px + py * py) - size[0], abs(pz) - size[1]
    orr, oz = max(dr, 0.0), max(dz, 0.0)
    return math.sqrt(orr * orr + oz * oz) + min(max(dr, dz), 0.0) - rho


@kernel_jit(nogil=True, error_model="numpy")
def place(arm, q, clear, poses, centers):
    """centers[s] = sphere s's centre in the world at q, c_world = R c + o of its joint's pose (poses: the
    joints' poses at q, kernel.kinematics.joint_poses)."""
    joint_poses(arm, q, poses)
    center, link = clear.center, clear.link
    for s in range(link.shape[0]):
        j = link[s]
        cx, cy, cz = center[s, 0], center[s, 1], center[s, 2]
        if j < 0:
            centers[s, 0], centers[s, 1], centers[s, 2] = cx, cy, cz
        else:
            for r in range(3):
                centers[s, r] = poses[j, r, 0] * cx + poses[j, r, 1] * cy + poses[j, r, 2] * cz + poses[j, r, 3]


@kernel_jit(nogil=True, error_model="numpy")
def bounds(arm, q, clear, margin, poses, centers, out):
    """out[p] = a lower bound on the signed distance of pair p at q (m), see the module's docstring; returns
    how many are under `margin` (m): the pairs that may be in collision. poses (n_path, 3, 4), centers
    (s, 3): scratch."""
    place(arm, q, clear, poses, centers)
    radius, start, around, pairs, ball = clear.radius, clear.start, clear.around, clear.pairs, clear.ball
    n = start.shape[0] - 1
    under = 0
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        if start[a] == start[a + 1] or (b < n and start[b] == start[b + 1]):
            out[p] = -math.inf  # (an object without a cover: checked exactly)
            under += 1
            continue
        # first the spheres around each object: a pair clear by as much as the margin needs no more
        o = around[a]
        if b < n:
            t = around[b]
            dx, dy, dz = centers[o, 0] - centers[t, 0], centers[o, 1] - centers[t, 1], centers[o, 2] - centers[t, 2]
            reach = margin + radius[o] + radius[t]
            if dx * dx + dy * dy + dz * dz >= reach * reach:  # (squared: no root where the pair is clear)
                out[p] = margin
                continue
        else:  # the ball around the obstacle first (a half-space's is infinite), then the primitive itself
            dx, dy, dz = centers[o, 0] - ball[b - n, 0], centers[o, 1] - ball[b - n, 1], centers[o, 2] - ball[b - n, 2]
            reach = margin + radius[o] + ball[b - n, 3]
            if dx * dx + dy * dy + dz * dz >= reach * reach:
                out[p] = margin
                continue
            best = sphere_distance(clear, b - n, centers[o, 0], centers[o, 1], centers[o, 2], radius[o])
            if best >= margin:
                out[p] = best
                continue
        best = margin  # (the least of the sphere pairs' distances under the margin; the margin if none is)
        for s in range(start[a], start[a + 1]):
            x, y, z = centers[s, 0], centers[s, 1], centers[s, 2]
            if b < n:  # two spheres: |c_s - c_t| - rho_s - rho_t; first the one around b's
                t = around[b]
                dx, dy, dz = x - centers[t, 0], y - centers[t, 1], z - centers[t, 2]
                reach = margin + radius[s] + radius[t]
                if dx * dx + dy * dy + dz * dz >= reach * reach:  # (s is clear of every sphere of b)
                    continue
                for t in range(start[b], start[b + 1]):
                    dx, dy, dz = x - centers[t, 0], y - centers[t, 1], z - centers[t, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    reach = margin + radius[s] + radius[t]
                    if d2 < reach * reach:
                        best = min(best, math.sqrt(d2) - radius[s] - radius[t])
            else:
                best = min(best, sphere_distance(clear, b - n, x, y, z, radius[s]))
        out[p] = best
        under += best < margin
    return under
