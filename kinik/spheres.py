"""Sphere covers of a robot's collision objects, and a scene's obstacles as the kernel's primitives.

A cover is conservative: every point of the object lies inside one of its spheres. A sphere, box,
cylinder or capsule is cut along its longest axis into pieces, each inside the sphere around it; a mesh
has its triangles grouped into slabs across its principal axis, each slab's sphere holding every vertex of
its triangles (so the triangles: a sphere is convex); any other shape gets the sphere around its
bounding box. The covers feed `kinik.kernel.cover.bounds`: lower bounds on each pair's distance, so that
coal's exact check runs only on the pairs that may be closer than the margin.
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin

from .kernel import cover as kc
from .scene import Box, Capsule, Cylinder, HalfSpace, Mesh, Scene, Sphere

__all__ = ["object_spheres", "robot_cover", "scene_obstacles", "MAX_PIECES", "PIECES_PER_WIDTH", "MESH_SPHERES",
           "SPHERE_SPAN"]

#: the most spheres per collision object cut along an axis (a box, a cylinder, a capsule), and how many
#: pieces per width it is cut into (a piece half as long as wide: a cylinder's sphere reaches about 12 % of
#: its radius past its side, where a piece as long as wide reaches 41 %)
MAX_PIECES = 12
PIECES_PER_WIDTH = 2

#: the most spheres per mesh (its triangles in as many slabs), and the thickness of a slab (m)
MESH_SPHERES = 16
SPHERE_SPAN = 0.04


def _pieces(length: float, width: float) -> int:
    """How many pieces a shape `length` long and `width` wide is cut into: about PIECES_PER_WIDTH per width."""
    return int(min(MAX_PIECES, max(1, math.ceil(PIECES_PER_WIDTH * length / max(width, 1e-9)))))


def _along_z(half_length: float, n: int) -> np.ndarray:
    """The centres (n, 3) of n equal pieces of the segment z in [-l, l]."""
    return np.array([[0.0, 0.0, -half_length + (2 * i + 1) * half_length / n] for i in range(n)])


def object_spheres(geometry: coal.CollisionGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(centres (k, 3), radii (k,)) covering `geometry`, in its own frame (m)."""
    if isinstance(geometry, coal.Sphere):
        return np.zeros((1, 3)), np.array([geometry.radius])
    if isinstance(geometry, coal.Box):
        h = np.array(geometry.halfSide, dtype=float)
        axis = int(np.argmax(h))
        n = _pieces(2 * h[axis], 2 * np.sort(h)[1])
        piece = h.copy()
        piece[axis] = h[axis] / n
        centres = np.zeros((n, 3))
        centres[:, axis] = [-h[axis] + (2 * i + 1) * piece[axis] for i in range(n)]
        return centres, np.full(n, float(np.linalg.norm(piece)))  # (the half-diagonal of a piece)
    if isinstance(geometry, coal.Cylinder):
        r, half = geometry.radius, geometry.halfLength
        n = _pieces(2 * half, 2 * r)
        return _along_z(half, n), np.full(n, math.hypot(r, half / n))
    if isinstance(geometry, coal.Capsule):
        r, half = geometry.radius, geometry.halfLength
        n = _pieces(2 * half + 2 * r, 2 * r)
        return _along_z(half, n), np.full(n, r + half / n)  # (a piece of the segment is within half/n of its middle)
    if isinstance(geometry, coal.BVHModelBase) and geometry.num_tris > 0:
        return _mesh_spheres(np.asarray(geometry.vertices(), dtype=float),
                             np.array([[t[0], t[1], t[2]] for t in
                                       (geometry.tri_indices(i) for i in range(geometry.num_tris))], dtype=np.int64))
    geometry.computeLocalAABB()
    box = geometry.aabb_local
    lo, hi = np.asarray(box.min_, dtype=float), np.asarray(box.max_, dtype=float)
    return ((lo + hi) / 2)[None], np.array([np.linalg.norm(hi - lo) / 2])


def _split(tris: np.ndarray, longest: float) -> np.ndarray:
    """The triangles (m, 3, 3) cut at the middle of their longest edge until no edge is longer than `longest`
    (m): the same surface, in pieces small enough for spheres to hug it."""
    while True:
        edges = np.linalg.norm(tris - np.roll(tris, -1, axis=1), axis=2)  # edge i: vertex i to vertex i + 1
        long = edges.max(axis=1) > longest
        if not long.any():
            return tris
        t, e = tris[long], edges[long].argmax(axis=1)
        rows = np.arange(len(t))
        a, b, c = t[rows, e], t[rows, (e + 1) % 3], t[rows, (e + 2) % 3]
        m = (a + b) / 2
        tris = np.concatenate([tris[~long], np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])


def _mesh_spheres(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangles cut small (`_split`), grouped into slabs across the mesh's principal axis (the first
    right singular vector of its centred vertices), as many as SPHERE_SPAN-thick slabs span it (at most
    MESH_SPHERES), each triangle by its centroid; a sphere around each slab's vertices: centre the middle
    of their bounding box, radius the farthest of them (so it holds the slab's triangles: a sphere is
    convex). Slabs rather than clusters of triangles: the sphere of a slab t thick of a tube of radius r is
    centred on the tube's axis and reaches sqrt(r^2 + t^2 / 4) - r past its surface, where the sphere of a
    patch of the surface is centred on it and reaches past it by its own radius."""
    middle = vertices.mean(axis=0)
    axis = np.linalg.svd(vertices - middle, full_matrices=False)[2][0]
    along = (vertices - middle) @ axis
    length = float(np.ptp(along))
    n = int(min(MESH_SPHERES, max(1, math.ceil(length / SPHERE_SPAN))))
    tris = _split(vertices[triangles], max(float(np.ptp(vertices, axis=0).max()) / (4 * n), 1e-4))
    where = (tris.mean(axis=1) - middle) @ axis  # (each piece's centroid along the axis)
    slab = np.clip(((where - along.min()) / max(length, 1e-12) * n).astype(np.int64), 0, n - 1)
    out_c, out_r = [], []
    for j in range(n):
        v = tris[slab == j].reshape(-1, 3)
        if len(v) == 0:
            continue
        c = (v.min(axis=0) + v.max(axis=0)) / 2
        out_c.append(c)
        out_r.append(float(np.linalg.norm(v - c, axis=1).max()) * (1 + 1e-12) + 1e-12)
    return np.array(out_c), np.array(out_r)


def robot_cover(model: pin.Model, geometry: pin.GeometryModel, path: np.ndarray, count: int) -> kc.Cover:
    """The kernel's Cover of the first `count` objects of `geometry` (the robot's), each in its joint's frame;
    `path`: the kernel chain's joints (joint id - 1) that the spheres' joints are found on. An object on
    a joint off the path gets no spheres (its pairs are checked exactly). The spheres around each object
    come after all the covers' (`Cover.around`)."""
    position = {int(k) + 1: i for i, k in enumerate(path)}
    centres, radii, links, start, outer = [], [], [], [0], []
    for g in list(geometry.geometryObjects)[:count]:
        joint = g.parentJoint
        if joint != 0 and joint not in position:
            start.append(start[-1])
            outer.append((np.zeros(3), 0.0, -1))
            continue
        c, r = object_spheres(g.geometry)
        M = g.placement  # the object in its joint's frame
        c = c @ M.rotation.T + M.translation
        link = -1 if joint == 0 else position[joint]
        centres.append(c)
        radii.append(r)
        links.append(np.full(len(r), link, dtype=np.int64))
        start.append(start[-1] + len(r))
        mid = (np.min(c - r[:, None], axis=0) + np.max(c + r[:, None], axis=0)) / 2  # (of the spheres' box)
        outer.append((mid, float(np.max(np.linalg.norm(c - mid, axis=1) + r)) * (1 + 1e-12), link))
    around = np.arange(start[-1], start[-1] + len(outer), dtype=np.int64)
    centres.append(np.array([o[0] for o in outer]).reshape(-1, 3))
    radii.append(np.array([o[1] for o in outer]))
    links.append(np.array([o[2] for o in outer], dtype=np.int64))
    return kc.Cover(np.ascontiguousarray(np.concatenate(centres), dtype=np.float64),
                    np.ascontiguousarray(np.concatenate(radii), dtype=np.float64),
                    np.ascontiguousarray(np.concatenate(links), dtype=np.int64), np.array(start, dtype=np.int64),
                    around)


def scene_obstacles(scene: Scene | None) -> kc.Obstacles:
    """The scene's obstacles as the kernel's exact primitives; a mesh as the box around it (a lower bound
    on the distance to the mesh)."""
    shapes = list(scene) if scene is not None else []
    kind = np.zeros(len(shapes), dtype=np.int64)
    inverse = np.zeros((len(shapes), 3, 4))
    size = np.zeros((len(shapes), 4))
    ball = np.zeros((len(shapes), 4))  # (a sphere around each: the kernel's first, cheaper test)
    for b, shape in enumerate(shapes):
        T = shape.matrix
        if isinstance(shape, HalfSpace):
            kind[b], size[b] = kc.HALFSPACE, (*shape.normal, shape.offset)
        elif isinstance(shape, Sphere):
            kind[b], size[b, 0] = kc.SPHERE, shape.radius
        elif isinstance(shape, Box):
            kind[b], size[b, :3] = kc.BOX, np.array(shape.size) / 2
        elif isinstance(shape, Capsule):
            kind[b], size[b, :2] = kc.CAPSULE, (shape.radius, shape.length / 2)
        elif isinstance(shape, Cylinder):
            kind[b], size[b, :2] = kc.CYLINDER, (shape.radius, shape.length / 2)
        elif isinstance(shape, Mesh):
            mesh = scene.geometry_objects()[b].geometry
            mesh.computeLocalAABB()
            lo, hi = np.asarray(mesh.aabb_local.min_), np.asarray(mesh.aabb_local.max_)
            shift = np.eye(4)
            shift[:3, 3] = (lo + hi) / 2
            T = T @ shift
            kind[b], size[b, :3] = kc.BOX, (hi - lo) / 2
        R, p = T[:3, :3], T[:3, 3]
        inverse[b, :, :3], inverse[b, :, 3] = R.T, -R.T @ p
        # about the shape's centre: radius r | half diagonal |h| | r + l | sqrt(r^2 + l^2); none for a half-space
        reach = {kc.HALFSPACE: np.inf, kc.SPHERE: size[b, 0], kc.BOX: np.linalg.norm(size[b, :3]),
                 kc.CAPSULE: size[b, 0] + size[b, 1], kc.CYLINDER: np.hypot(size[b, 0], size[b, 1])}[kind[b]]
        ball[b] = (*p, reach)
    return kc.Obstacles(kind, inverse, size, ball)
