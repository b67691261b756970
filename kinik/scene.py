"""Obstacles around a robot: `kinik.Scene` of boxes, spheres, capsules, cylinders, half-spaces and meshes.

    table = kinik.HalfSpace(normal=(0, 0, 1), offset=0.0)          # the solid z <= 0
    shelf = kinik.Box((0.4, 0.8, 0.02), pose=T_shelf, name="shelf")  # full side lengths (m), as URDF's <box size>
    scene = kinik.Scene([table, shelf, kinik.Sphere(0.05, center=(0.5, 0.0, 0.3))])
    robot.in_collision(q, scene)                                   # exact, by coal

Every pose is in the robot's base (world) frame: a `pinocchio.SE3` or a 4x4 array, default the identity.
A shape's local frame is coal's: a box, sphere, capsule or cylinder is centred on its origin, and a capsule
or cylinder lies along its local z axis (`length` excludes a capsule's end caps).

Shapes and scenes are values: immutable, comparable, picklable. The coal objects are built from them on
first use, once per process (`Scene.geometry_objects`), and not pickled.
"""

from __future__ import annotations

import math
import os
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import coal
import numpy as np
import pinocchio as pin

from .checks import checked_transform, holds_bool
from .errors import InvalidInputError, SceneError
from .packages import default_package_dirs
from .urdfdom import with_urdfdom_messages

__all__ = ["Shape", "Box", "Sphere", "Capsule", "Cylinder", "HalfSpace", "Mesh", "Scene"]


def _pose(pose, what: str) -> tuple:
    """A rigid transform (SE3 or 4x4 array; None: the identity) as a tuple of its 16 entries, row by row."""
    if pose is None:
        return tuple(np.eye(4).ravel())
    if isinstance(pose, pin.SE3):
        pose = pose.homogeneous
    try:
        arr = np.array(pose, dtype=float) if not holds_bool(pose) else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (4, 4):
        raise SceneError(f"{what}: pose must be a pinocchio.SE3 or a 4x4 array (robot base frame, m), got {pose!r}")
    try:
        T = checked_transform(arr, f"{what}'s pose")
    except InvalidInputError as err:
        raise SceneError(f"{what}: pose is not a rigid transform: {err}") from None
    return tuple(float(x) for x in T.ravel())


def _positive(x, what: str) -> float:
    if holds_bool(x) or not isinstance(x, (int, float, np.integer, np.floating)) or not (0 < float(x) < math.inf):
        raise SceneError(f"{what} must be a positive finite number (m), got {x!r}")
    return float(x)


def _vector3(v, what: str, example: str) -> tuple:
    try:
        arr = np.asarray(v, dtype=float) if not holds_bool(v) else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise SceneError(f"{what} must be 3 finite numbers, e.g. {example}; got {v!r}")
    return tuple(float(x) for x in arr)


def _name(name, kind: str):
    if name is not None and not (isinstance(name, str) and name):
        raise SceneError(f"{kind} name must be a non-empty str or None, got {name!r}")
    return name


@dataclass(frozen=True)
class Shape:
    """Base of the obstacle shapes: `name` (None: the scene names it after its kind and position),
    `pose` (16 numbers, the 4x4 transform row by row, robot base frame); `placement` and `matrix` read it."""

    kind = "shape"

    @property
    def matrix(self) -> np.ndarray:
        """The shape's pose as a 4x4 array (m)."""
        return np.array(self.pose, dtype=float).reshape(4, 4)

    @property
    def placement(self) -> pin.SE3:
        """The shape's pose as a `pinocchio.SE3`."""
        return pin.SE3(self.matrix)

    def geometry(self) -> coal.CollisionGeometry:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class Box(Shape):
    """A box of full side lengths `size` = (x, y, z) (m), centred on its pose's origin."""

    size: tuple
    pose: tuple = field(default=None, repr=False)
    name: str | None = None
    kind = "box"

    def __init__(self, size: Sequence[float], pose=None, name: str | None = None):
        size = _vector3(size, "Box size", "(0.4, 0.8, 0.02) (full side lengths, m)")
        if min(size) <= 0:
            raise SceneError(f"Box size must be 3 positive side lengths (m), got {size}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pose", _pose(pose, "Box"))
        object.__setattr__(self, "name", _name(name, "Box"))

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Box(*self.size)  # (coal's Box takes full side lengths too)


@dataclass(frozen=True)
class Sphere(Shape):
    """A sphere of `radius` (m) centred on `center` (m)."""

    radius: float
    center: tuple
    name: str | None = None
    kind = "sphere"

    def __init__(self, radius: float, center: Sequence[float] = (0.0, 0.0, 0.0), name: str | None = None):
        object.__setattr__(self, "radius", _positive(radius, "Sphere radius"))
        object.__setattr__(self, "center", _vector3(center, "Sphere center", "(0.5, 0.0, 0.3) (m)"))
        object.__setattr__(self, "name", _name(name, "Sphere"))

    @property
    def pose(self) -> tuple:
        T = np.eye(4)
        T[:3, 3] = self.center
        return tuple(T.ravel())

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Sphere(self.radius)


@dataclass(frozen=True)
class _Axial(Shape):
    """A shape of a `radius` and a `length` (m) along its local z axis, centred on its pose's origin."""

    radius: float
    length: float
    pose: tuple = field(default=None, repr=False)
    name: str | None = None

    def __init__(self, radius: float, length: float, pose=None, name: str | None = None):
        what = type(self).__name__
        object.__setattr__(self, "radius", _positive(radius, f"{what} radius"))
        object.__setattr__(self, "length", _positive(length, f"{what} length"))
        object.__setattr__(self, "pose", _pose(pose, what))
        object.__setattr__(self, "name", _name(name, what))


@dataclass(frozen=True, init=False)
class Capsule(_Axial):
    """A capsule: the points within `radius` (m) of a segment of `length` (m) along the local z axis."""

    kind = "capsule"

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Capsule(self.radius, self.length)


@dataclass(frozen=True, init=False)
class Cylinder(_Axial):
    """A solid cylinder of `radius` and `length` (m) along the local z axis."""

    kind = "cylinder"

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Cylinder(self.radius, self.length)


@dataclass(frozen=True)
class HalfSpace(Shape):
    """The solid n . x <= offset (n: `normal`, made unit; x and offset in m): a table top, a wall, a floor."""

    normal: tuple
    offset: float = 0.0
    name: str | None = None
    kind = "halfspace"

    def __init__(self, normal: Sequence[float] = (0.0, 0.0, 1.0), offset: float = 0.0, name: str | None = None):
        n = np.array(_vector3(normal, "HalfSpace normal", "(0, 0, 1) (the table's upward normal)"))
        if np.linalg.norm(n) < 1e-9:
            raise SceneError(f"HalfSpace normal must not be zero, got {tuple(n)}")
        if holds_bool(offset) or not isinstance(offset, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(offset)):
            raise SceneError(f"HalfSpace offset must be a finite number (m), got {offset!r}")
        object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        object.__setattr__(self, "offset", float(offset) / float(np.linalg.norm(n)))  # (n . x <= d, scaled with n)
        object.__setattr__(self, "name", _name(name, "HalfSpace"))

    @property
    def pose(self) -> tuple:
        return tuple(np.eye(4).ravel())

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Halfspace(np.array(self.normal), self.offset)


@dataclass(frozen=True)
class Mesh(Shape):
    """A triangle mesh from a file (STL, OBJ, DAE: what coal's loader reads), its vertices scaled by `scale`
    (one number or three), placed at `pose`."""

    path: str
    pose: tuple = None
    scale: tuple = (1.0, 1.0, 1.0)
    name: str | None = None
    kind = "mesh"

    def __init__(self, path: str | os.PathLike, pose=None, scale: float | Sequence[float] = 1.0, name: str | None = None):
        if not isinstance(path, (str, os.PathLike)):
            raise SceneError(f"Mesh path must be a file path, got {path!r}")
        p = Path(path)
        if not p.is_file():
            raise SceneError(f"Mesh file {str(p)!r} does not exist")
        if isinstance(scale, (int, float, np.integer, np.floating)) and not holds_bool(scale):
            scale = (scale, scale, scale)
        scale = _vector3(scale, "Mesh scale", "1.0 or (1, 1, 1)")
        if min(scale) <= 0:
            raise SceneError(f"Mesh scale must be positive, got {scale}")
        object.__setattr__(self, "path", str(p.resolve()))
        object.__setattr__(self, "pose", _pose(pose, "Mesh"))
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "name", _name(name, "Mesh"))

    def geometry(self) -> coal.CollisionGeometry:
        try:
            return coal.MeshLoader().load(self.path, np.array(self.scale))
        except Exception as err:  # (coal's loader raises a bare RuntimeError or ValueError)
            raise SceneError(f"Mesh {self.path!r} could not be read by coal: {err}") from None


_SHAPES = (Box, Sphere, Capsule, Cylinder, HalfSpace, Mesh)


class Scene:
    """Obstacles, in the robot's base frame: an immutable, picklable sequence of shapes.

    scene.shapes: the shapes, in order; scene.names: each obstacle's name (a shape's own, else its kind
    and position, e.g. "box_2"). Scenes compare equal when their shapes and names are equal (so the
    collision model a solve builds once per robot and scene is found again for an equal scene).
    """

    __slots__ = ("shapes", "names", "_built", "_lock", "_hash")

    def __init__(self, shapes: Iterable[Shape] = ()):
        if isinstance(shapes, Shape):
            shapes = [shapes]
        try:
            shapes = tuple(shapes)
        except TypeError:
            raise SceneError(f"Scene takes a list of shapes (kinik.Box, Sphere, ...), got {shapes!r}") from None
        names = []
        for i, s in enumerate(shapes):
            if not isinstance(s, _SHAPES):
                raise SceneError(f"Scene: obstacle {i} is a {type(s).__name__}; obstacles are "
                                 f"{', '.join('kinik.' + c.__name__ for c in _SHAPES)}")
            names.append(s.name or f"{s.kind}_{i}")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SceneError(f"Scene: obstacle names must differ; repeated: {', '.join(dup)}")
        object.__setattr__(self, "shapes", shapes)
        object.__setattr__(self, "names", tuple(names))
        object.__setattr__(self, "_built", {})
        object.__setattr__(self, "_lock", threading.Lock())
        object.__setattr__(self, "_hash", hash((shapes, tuple(names))))  # (a solve looks its scene up by it)

    def __setattr__(self, key, value):
        raise AttributeError(f"a Scene is immutable: cannot set {key!r}; make a new one (kinik.Scene([...]))")

    @classmethod
    def from_urdf(cls, path: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] | None = None) -> "Scene":
        """Every `<collision>` element of a URDF as an obstacle, placed where it is with the URDF's joints at
        their neutral values (a work cell described for ROS). Names: the collision elements' (Pinocchio's)."""
        p = Path(path)
        if not p.is_file():
            raise SceneError(f"Scene.from_urdf: URDF file {str(p)!r} does not exist")
        _check_collision_elements(p)
        dirs = [str(d) for d in (package_dirs or [])] + default_package_dirs(p)
        where = f"Scene.from_urdf: {p}"
        model = with_urdfdom_messages(lambda: pin.buildModelFromUrdf(str(p)), where, SceneError)
        try:
            geometry = pin.buildGeomFromUrdf(model, str(p), pin.COLLISION, package_dirs=dirs)
        except (ValueError, RuntimeError) as err:
            raise SceneError(f"{where}: {err}; pass package_dirs=[the folder that holds the package]") from None
        data, gdata = model.createData(), geometry.createData()
        pin.updateGeometryPlacements(model, data, geometry, gdata, pin.neutral(model))
        shapes = []
        for g, M in zip(geometry.geometryObjects, gdata.oMg):
            shapes.append(_shape_of(g, M, p))
        return cls(shapes)

    def __len__(self) -> int:
        return len(self.shapes)

    def __iter__(self) -> Iterator[Shape]:
        return iter(self.shapes)

    def __getitem__(self, key: int | str) -> Shape:
        if isinstance(key, str):
            if key not in self.names:
                from .errors import UnknownNameError

                raise UnknownNameError("obstacle", key, self.names)
            return self.shapes[self.names.index(key)]
        return self.shapes[key]

    def __eq__(self, other) -> bool:
        return self is other or (isinstance(other, Scene) and self._hash == other._hash
                                 and (self.shapes, self.names) == (other.shapes, other.names))

    def __hash__(self) -> int:
        return self._hash

    def __reduce__(self):
        return Scene, (self.shapes,)  # (the coal objects are built again where it is unpickled)

    def __repr__(self) -> str:
        return f"Scene({', '.join(f'{n} ({s.kind})' for n, s in zip(self.names, self.shapes)) or 'empty'})"

    def geometry_objects(self) -> list[pin.GeometryObject]:
        """Each obstacle as a `pinocchio.GeometryObject` fixed to the world (joint 0), built once per process."""
        if "objects" not in self._built:
            with self._lock:
                if "objects" not in self._built:
                    self._built["objects"] = [
                        pin.GeometryObject(name, 0, 0, s.placement, s.geometry())
                        for name, s in zip(self.names, self.shapes)]
        return self._built["objects"]


_SIZES = {"box": (("size", 3),), "sphere": (("radius", 1),), "cylinder": (("radius", 1), ("length", 1)),
          "capsule": (("radius", 1), ("length", 1))}


def _check_collision_elements(path: Path) -> None:
    """SceneError unless the URDF is XML whose every <collision> holds one shape of positive sizes (urdfdom
    would drop a malformed one without a word), and there is at least one."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise SceneError(f"Scene.from_urdf: {path} is not XML: {err}") from None
    found = 0
    for link in root.iter("link"):
        for k, element in enumerate(link.findall("collision")):
            where = f"Scene.from_urdf: {path}: link {link.get('name')!r}, collision element {k}"
            shapes = list(element.find("geometry") if element.find("geometry") is not None else [])
            if len(shapes) != 1:
                raise SceneError(f"{where} must hold one <geometry> with one shape, e.g. <box size=\"1 1 0.1\"/>")
            shape = shapes[0]
            for attribute, count in _SIZES.get(shape.tag, ()):
                text = shape.get(attribute, "")
                try:
                    values = [float(x) for x in text.split()]
                except ValueError:
                    values = []
                if len(values) != count or not all(0 < v < math.inf for v in values):
                    raise SceneError(f"{where}: <{shape.tag} {attribute}=\"{text}\"> must be {count} positive "
                                     f"number{'s' if count > 1 else ''} (m)")
            if shape.tag == "mesh" and not shape.get("filename"):
                raise SceneError(f"{where}: <mesh> needs a filename")
            found += 1
    if not found:
        raise SceneError(f"Scene.from_urdf: {path} has no <collision> element: no obstacle to take")


def _shape_of(g: pin.GeometryObject, M: pin.SE3, where: Path) -> Shape:
    """A kinik shape for one of Pinocchio's collision objects, at world placement M."""
    geom, T = g.geometry, M.homogeneous
    if isinstance(geom, coal.Box):
        return Box(tuple(2 * geom.halfSide), T, name=g.name)
    if isinstance(geom, coal.Sphere):
        return Sphere(geom.radius, tuple(M.translation), name=g.name)
    if isinstance(geom, coal.Capsule):
        return Capsule(geom.radius, 2 * geom.halfLength, T, name=g.name)
    if isinstance(geom, coal.Cylinder):
        return Cylinder(geom.radius, 2 * geom.halfLength, T, name=g.name)
    if g.meshPath and Path(g.meshPath).is_file():
        return Mesh(g.meshPath, T, tuple(g.meshScale), name=g.name)
    raise SceneError(f"Scene.from_urdf: {where}: collision element {g.name!r} is a {type(geom).__name__}, "
                     "which kinik's obstacles cannot describe (boxes, spheres, capsules, cylinders, meshes)")
