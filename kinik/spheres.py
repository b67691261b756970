"""Sphere covers of a robot's collision objects, and a scene's obstacles as the kernel's primitives.

A cover is conservative: every point of the object lies inside one of its spheres. A sphere, box,
cylinder or capsule is cut along its longest axis into pieces, each inside the sphere around it; a mesh
is cut along its principal axis into slices of triangles, each slice's sphere holding every vertex of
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

__all__ = ["object_spheres", "robot_cover", "scene_obstacles", "MAX_PIECES"]

#: the most spheres per collision object
MAX_PIECES = 6


def _pieces(length: float, width: float) -> int:
    """How many pieces a shape `length` long and `width` wide is cut into: about one per width."""
    return int(min(MAX_PIECES, max(1, math.ceil(length / max(width, 1e-9)))))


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
        r, l = geometry.radius, geometry.halfLength
        n = _pieces(2 * l, 2 * r)
        return _along_z(l, n), np.full(n, math.hypot(r, l / n))
    if isinstance(geometry, coal.Capsule):
        r, l = geometry.radius, geometry.halfLength
        n = _pieces(2 * l + 2 * r, 2 * r)
        return _along_z(l, n), np.full(n, r + l / n)  # (a piece of the segment is within l/n of its middle)
    if isinstance(geometry, coal.BVHModelBase) and geometry.num_tris > 0:
        return _mesh_spheres(np.asarray(geometry.vertices(), dtype=float),
                             np.array([[t[0], t[1], t[2]] for t in
                                       (geometry.tri_indices(i) for i in range(geometry.num_tris))], dtype=np.int64))
    geometry.computeLocalAABB()
    box = geometry.aabb_local
    lo, hi = np.asarray(box.min_, dtype=float), np.asarray(box.max_, dtype=float)
    return ((lo + hi) / 2)[None], np.array([np.linalg.norm(hi - lo) / 2])


def _mesh_spheres(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slices of the triangles along the vertices' principal axis (by each triangle's centroid), a sphere
    around each slice's vertices: centre the middle of their bounding box, radius the farthest of them."""
    mean = vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(vertices - mean, full_matrices=False)
    s = (vertices - mean) @ vt[0]
    widths = np.ptp((vertices - mean) @ vt[1:].T, axis=0)
    n = _pieces(float(np.ptp(s)), float(widths.max()))
    t = s[triangles].mean(axis=1)  # each triangle's centroid along the axis
    edges = np.linspace(s.min(), s.max(), n + 1)
    slot = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n - 1)
    centres, radii = [], []
    for k in range(n):
        used = np.unique(triangles[slot == k])
        if len(used) == 0:
            continue
        v = vertices[used]
        c = (v.min(axis=0) + v.max(axis=0)) / 2
        centres.append(c)
        radii.append(float(np.linalg.norm(v - c, axis=1).max()) * (1 + 1e-12) + 1e-12)
    return np.array(centres), np.array(radii)


def robot_cover(model: pin.Model, geometry: pin.GeometryModel, path: np.ndarray, count: int) -> kc.Cover:
    """The kernel's Cover of the first `count` objects of `geometry` (the robot's), each in its joint's frame;
    `path`: the kernel chain's joints (joint id - 1) that the spheres' joints are found on. An object on
    a joint off the path gets no spheres (its pairs are checked exactly)."""
    position = {int(k) + 1: i for i, k in enumerate(path)}
    centres, radii, links, start = [], [], [], [0]
    for g in list(geometry.geometryObjects)[:count]:
        joint = g.parentJoint
        if joint == 0 or joint in position:
            c, r = object_spheres(g.geometry)
            M = g.placement  # the object in its joint's frame
            centres.append(c @ M.rotation.T + M.translation)
            radii.append(r)
            links.append(np.full(len(r), -1 if joint == 0 else position[joint], dtype=np.int64))
        start.append(start[-1] + (len(radii[-1]) if joint == 0 or joint in position else 0))
    cat = (lambda parts, shape, dtype: np.ascontiguousarray(np.concatenate(parts), dtype=dtype) if parts
           else np.zeros(shape, dtype=dtype))
    return kc.Cover(cat(centres, (0, 3), np.float64), cat(radii, (0,), np.float64), cat(links, (0,), np.int64),
                    np.array(start, dtype=np.int64))


def scene_obstacles(scene: Scene | None) -> kc.Obstacles:
    """The scene's obstacles as the kernel's exact primitives; a mesh as the box around it (a lower bound
    on the distance to the mesh)."""
    shapes = list(scene) if scene is not None else []
    kind = np.zeros(len(shapes), dtype=np.int64)
    inverse = np.zeros((len(shapes), 3, 4))
    size = np.zeros((len(shapes), 4))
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
    return kc.Obstacles(kind, inverse, size)
