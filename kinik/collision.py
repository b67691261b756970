"""Collision checks of a robot against itself and a `kinik.Scene`, exact by coal.

    robot.in_collision(q, scene)          # bool: any pair closer than margin (m)
    robot.collisions(q, scene)            # [(link, link or obstacle), ...]
    robot.distance(q, scene)              # Distance: the smallest signed distance (m), its pair, witness points
    robot.collision_pairs()               # which self-collision pairs are checked, which dropped and why

The geometry is the URDF's `<collision>` elements (Pinocchio's GeometryModel, meshes as coal BVH models,
checked as they are: no inflation). The pairs checked:

- self-collision: every two collision objects on different links, less the pairs of *adjacent* links (a
  joint between them), less the SRDF's `disable_collisions` where the robot has an SRDF (`kinik.load`
  ships example-robot-data's for the Panda, the Kinova, UR5, xArm7 and Z1); without one, the pairs found in
  collision at every one of `ALWAYS_SAMPLES` random configurations (always touching, as MoveIt's setup
  assistant drops them). Pairs never seen touching are kept: sampling cannot prove they never touch.
- obstacles: every collision object that moves (not fixed to the base) against every obstacle.

`in_collision` first bounds every pair's distance from below in the compiled kernel (`kinik.spheres`:
each object inside a few spheres; obstacles exact primitives) and runs coal only on the pairs whose bound
is under the margin, stopping at the first in collision: first on the meshes' convex hulls (a hull holds
its mesh, so a pair whose hulls are clear by the margin is clear; coal's GJK on a hull costs less than its
test of the mesh's triangles), then, for a pair whose hulls are not clear, on the meshes themselves, which
decide. `collisions` and `distance` run coal on every pair, on the meshes. A margin counts a pair closer
than it (m) as colliding (coal's security margin).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

import coal
import numpy as np
import pinocchio as pin

from .clearance import Clearance
from .errors import CollisionError, InvalidInputError, KernelError
from .kernel.chain import build_chain
from .kernel.cover import bounds
from .kernel import records
from .kernel.jit import call_or_recompile, direct_call
from .scene import Scene
from .spheres import robot_cover, scene_obstacles

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["CollisionPairs", "Distance", "CollisionModel", "collision_model", "self_collision_pairs",
           "ALWAYS_SAMPLES", "MAX_MODELS"]

#: random configurations over which a pair must collide at every one to be dropped as always touching
ALWAYS_SAMPLES = 2000

#: collision models (robot x scene) kept per robot, the first built dropped first
MAX_MODELS = 16


@dataclass(frozen=True)
class CollisionPairs:
    """The self-collision pairs of a robot, by link name.

    Attributes:
        checked: the pairs checked, each (link, link).
        dropped: {(link, link): why} for the pairs left out: "adjacent" (a joint between the links),
            "srdf" (the SRDF's disable_collisions), "always touching" (in collision at every sampled
            configuration) or "same link" (two collision elements of one link).
    """

    checked: tuple
    dropped: Mapping


@dataclass(frozen=True)
class Distance:
    """The closest pair at a configuration.

    Attributes:
        distance: the smallest signed distance (m) over the pairs checked; negative: the pair
            penetrates (by about that depth); inf when there is no pair to check.
        pair: (link, link or obstacle) of that pair; None when there is no pair.
        points: the witness points on each (world frame, m), a (2, 3) array, |points[1] - points[0]| = |distance|:
            the nearest points when clear, each body's point deepest inside the other when they penetrate;
            NaN when there is no pair.
    """

    distance: float
    pair: tuple | None
    points: np.ndarray


def _links(model: pin.Model, geometry: pin.GeometryModel) -> list[str]:
    """The link name (its frame's) of each collision object."""
    return [model.frames[g.parentFrame].name for g in geometry.geometryObjects]


def self_collision_pairs(robot: "Robot") -> CollisionPairs:
    """Which pairs of the robot's collision objects are checked for self-collision (built once per robot)."""
    return _pairs(robot)[0]


def _pairs(robot: "Robot") -> tuple[CollisionPairs, list[tuple[int, int]]]:
    """(the report, the pairs checked as indices of collision objects), built once per robot."""
    return robot.cached(("collision", "self pairs"), _self_pairs, robot)


def _geometry(robot: "Robot") -> pin.GeometryModel:
    geometry = robot.collision_model
    if geometry is None or geometry.ngeoms == 0:
        raise CollisionError(f"robot {robot.name!r} has no collision geometry (no <collision> element in its URDF); "
                             "add <collision> elements to the links, or check against a scene without "
                             "self_collision")
    return geometry


def _self_pairs(robot: "Robot") -> tuple[CollisionPairs, list[tuple[int, int]]]:
    model, geometry = robot.model, _geometry(robot)
    links = _links(model, geometry)
    objects = geometry.geometryObjects
    dropped: dict = {}
    candidates = []
    # (adjacency is read in the robot before any lock: a locked joint makes its two bodies one, and must not
    # make that body's neighbours adjacent, e.g. the Panda's link5 and fingers with joint 7 locked)
    root = robot
    while root.parent is not None:
        root = root.parent
    home = {g.name: g.parentJoint for g in _geometry(root).geometryObjects}
    for a in range(geometry.ngeoms):
        for b in range(a + 1, geometry.ngeoms):
            ja, jb = objects[a].parentJoint, objects[b].parentJoint
            ra, rb = home[objects[a].name], home[objects[b].name]
            key = (links[a], links[b])
            if links[a] == links[b]:
                dropped[key] = "same link"
            elif ja == jb or ra == rb or root.model.parents[ra] == rb or root.model.parents[rb] == ra:
                dropped[key] = "adjacent"  # (one body, or a joint between them: they touch at the joint)
            else:
                candidates.append((a, b))
    if robot.srdf:
        probe = geometry.copy()
        probe.removeAllCollisionPairs()
        for a, b in candidates:
            probe.addCollisionPair(pin.CollisionPair(a, b))
        try:
            pin.removeCollisionPairsFromXML(model, probe, robot.srdf, False)
        except (RuntimeError, ValueError) as err:
            raise CollisionError(f"robot {robot.name!r}: its SRDF could not be read: {err}") from None
        kept = {(p.first, p.second) for p in probe.collisionPairs}
        for a, b in candidates:
            if (a, b) not in kept:
                dropped[(links[a], links[b])] = "srdf"
        candidates = [p for p in candidates if p in kept]
    elif candidates:
        candidates = _drop_always_touching(robot, geometry, candidates, links, dropped)
    checked = tuple(dict.fromkeys((links[a], links[b]) for a, b in candidates))
    return CollisionPairs(checked, dict(dropped)), candidates


def _drop_always_touching(robot, geometry, candidates, links, dropped):
    """The candidates less those of the link pairs in collision at every sampled configuration (a link pair
    touches when any pair of their collision objects does)."""
    probe = geometry.copy()
    probe.removeAllCollisionPairs()
    for a, b in candidates:
        probe.addCollisionPair(pin.CollisionPair(a, b))
    link_pairs = list(dict.fromkeys((links[a], links[b]) for a, b in candidates))
    which = np.array([link_pairs.index((links[a], links[b])) for a, b in candidates])
    data, gdata = robot.model.createData(), probe.createData()
    always = np.ones(len(link_pairs), dtype=bool)
    for q in robot.random_configurations(ALWAYS_SAMPLES, rng=0):
        pin.computeCollisions(robot.model, data, probe, gdata, q, False)
        touching = np.zeros(len(link_pairs), dtype=bool)
        touching[which[[r.isCollision() for r in gdata.collisionResults]]] = True
        always &= touching
        if not always.any():
            break
    for pair in np.array(link_pairs, dtype=object)[always]:
        dropped[tuple(pair)] = "always touching"
    return [p for p, w in zip(candidates, which) if not always[w]]


def _hulls(geometry: pin.GeometryModel) -> pin.GeometryModel | None:
    """A copy of `geometry` with each mesh (a coal BVH model) replaced by its convex hull, every other
    object as it is; None without a mesh. A mesh qhull cannot take (flat, too few points) stays a mesh."""
    hulls, changed = geometry.copy(), False
    for obj in hulls.geometryObjects:
        mesh = obj.geometry
        if isinstance(mesh, coal.BVHModelBase) and mesh.num_vertices >= 4:
            copy = mesh.clone()
            try:
                copy.buildConvexHull(False, "Qt")
            except Exception:  # (qhull's refusal of a degenerate mesh: the mesh is its own bound)
                continue
            obj.geometry, changed = copy.convex, True
    return hulls if changed else None


class _ThreadState(threading.local):
    """Each thread's Pinocchio and coal data (coal's results are written by every query), per margin
    (a geometry data's requests hold the margin)."""

    def __init__(self):
        self.by_margin: OrderedDict = OrderedDict()
        self.scratch = None  # the cover's arrays (poses, centres, bounds)


_MARGINS_KEPT = 8  # data a thread keeps: the meshes' and the hulls' for a margin (a program uses one or two)

#: how much farther than the margin a pair's hulls must be for the first stage to call the pair clear (m):
#: coal's GJK leaves a distance within its tolerance, so a hull's may exceed its mesh's by about that much
HULL_SLACK = 1e-5


class CollisionModel:
    """A robot's collision objects and a scene's obstacles, with the pairs to check.

    Immutable once built (what changes per query lives in each thread's data); built once per
    (robot, scene, self_collision) by `collision_model`.
    """

    def __init__(self, robot: "Robot", scene: Scene | None, self_collision: bool):
        start = time.perf_counter()
        if scene is None and not self_collision:
            raise InvalidInputError("a collision check needs a scene or self_collision=True")
        self.robot = robot
        self.scene = scene
        self.self_collision = self_collision
        # (a scene alone needs no geometry of the robot's: a robot without any is then clear of everything)
        base = _geometry(robot) if self_collision else (robot.collision_model or pin.GeometryModel())
        geometry = base.copy()
        geometry.removeAllCollisionPairs()
        names = _links(robot.model, geometry) if geometry.ngeoms else []
        n_robot = geometry.ngeoms
        pairs = list(_pairs(robot)[1]) if self_collision else []
        if scene is not None:
            for obj in scene.geometry_objects():
                geometry.addGeometryObject(obj.copy())
            names += list(scene.names)
            moving = [a for a in range(n_robot) if geometry.geometryObjects[a].parentJoint != 0]
            pairs += [(a, n_robot + k) for a in moving for k in range(len(scene))]
        for a, b in pairs:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.geometry = geometry
        self.names = names  # of each collision object: its link, or the obstacle's name
        self.pairs = [(names[a], names[b]) for a, b in pairs]
        self._state = _ThreadState()
        self._n_robot, self._pair_array = n_robot, np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self._clears: dict = {}  # path -> the kernel's Clear for a chain (kernel_clear)
        self._clear_lock = threading.Lock()
        self._cover = _cover(robot, geometry, n_robot, scene, pairs)  # None: coal on every pair
        self._hulls = _hulls(geometry)  # the objects with each mesh's convex hull (None: no mesh)
        #: how long building this took (s), the robot's geometry and pairs included when this built them: a
        #: solve that took as long to find it built it (its setup_time, not its time)
        self.build_time = time.perf_counter() - start

    def _data(self, margin: float, contacts: bool = False, hulls: bool = False):
        """(Pinocchio data, geometry data) of this thread for this margin; with contacts, a geometry data
        whose requests compute contacts (penetration depths; slower); with hulls, the hulls' geometry data."""
        kept = self._state.by_margin
        key = (margin, contacts, hulls)
        found = kept.get(key)
        if found is None:
            gdata = (self._hulls if hulls else self.geometry).createData()
            for request in gdata.collisionRequests:
                request.security_margin = margin + HULL_SLACK if hulls else margin
                request.enable_contact = contacts
            found = kept[key] = (self.robot.model.createData(), gdata)
            while len(kept) > _MARGINS_KEPT:
                kept.popitem(last=False)
        return found

    def in_collision(self, q: np.ndarray, margin: float = 0.0) -> bool:
        """True if any pair is closer than margin (m) at q (q checked by the caller)."""
        if not self.pairs:
            return False
        data, gdata = self._data(margin)
        if self._cover is None:  # (Pinocchio's broad phase is no substitute: it missed pairs within the margin)
            return bool(pin.computeCollisions(self.robot.model, data, self.geometry, gdata, q, True))
        arm, clear, call = self._cover
        state = self._state
        if state.scratch is None:
            state.scratch = (np.empty((max(len(arm.path), 1), 3, 4)), np.empty((clear.radius.shape[0], 3)),
                             np.empty(len(self.pairs)))
        poses, centres, bound = state.scratch
        if type(q) is not np.ndarray or q.dtype != np.float64 or not q.flags.c_contiguous:
            q = np.ascontiguousarray(q, dtype=np.float64)  # (the types the direct call was made for)
        if call(arm, q, clear, margin, poses, centres, bound) == 0:
            return False  # (every bound at or over the margin: every pair is clear)
        return self._coal_on(q, bound, margin, data, gdata)

    def collides(self, q: np.ndarray, bound: np.ndarray, margin: float) -> bool:
        """Coal's verdict at q on the pairs whose cover bound (`bound`, as the kernel left it) is under the
        margin (m): whether one of them is closer than it."""
        data, gdata = self._data(margin)
        return self._coal_on(q, bound, margin, data, gdata)

    def _coal_on(self, q, bound, margin, data, gdata) -> bool:
        """Whether a pair whose bound is under the margin is closer than it at q: the hulls first, the meshes
        where the hulls are not clear (data, gdata: this thread's for the meshes)."""
        flagged = np.flatnonzero(bound < margin).tolist()
        if not flagged:
            return False
        model = self.robot.model
        if self._hulls is None:
            pin.updateGeometryPlacements(model, data, self.geometry, gdata, q)
            return any(pin.computeCollision(self.geometry, gdata, k) for k in flagged)
        hdata = self._data(margin, hulls=True)[1]
        pin.updateGeometryPlacements(model, data, self._hulls, hdata, q)
        placed = False
        for k in flagged:
            if not pin.computeCollision(self._hulls, hdata, k):
                continue  # (the hulls hold the meshes: clear by the margin)
            if not placed:  # (the meshes placed by the joints' placements just computed)
                pin.updateGeometryPlacements(model, data, self.geometry, gdata)
                placed = True
            if pin.computeCollision(self.geometry, gdata, k):
                return True
        return False

    def kernel_clear(self, path: np.ndarray) -> tuple:
        """(the kernel's Clear (records.Clear) of this model for a chain whose joints are `path` (a solve's
        frame's): the robot's cover on that chain, objects off it always checked by coal; the seconds this
        call spent building it, 0.0 once built)."""
        found = self._clears.get(id(path))  # (a solve's chain keeps its path array: found by identity)
        if found is not None and found[0] is path:
            return found[1], 0.0
        start = time.perf_counter()
        key = tuple(np.asarray(path).tolist())
        with self._clear_lock:
            found = self._clears.get(key)
            if found is None:
                cover = _robot_cover(self.robot, self.geometry, np.asarray(path, dtype=np.int64), self._n_robot)
                found = self._clears[key] = records.clear(cover, scene_obstacles(self.scene), self._pair_array)
            self._clears[id(path)] = (path, found)  # (it holds the array: its id is not reused meanwhile)
        return found, time.perf_counter() - start

    def clearance(self, frame_id: int, margin: float):
        """The clearance goal (kinik.clearance.Clearance) of the covers on the chain of frame `frame_id`, for
        the Pinocchio path's steering out of collision; None where the kernel's chain cannot take the robot
        (no covers: coal alone checks it, nothing steers)."""
        try:
            chain = self.robot.cached(("collision", "chain", frame_id), build_chain, self.robot.model, frame_id, False)
        except KernelError:
            return None
        cover = _robot_cover(self.robot, self.geometry, chain.path, self._n_robot)
        return Clearance(self.robot, chain.path, cover, scene_obstacles(self.scene), self._pair_array, margin)

    def bounds(self, q: np.ndarray) -> np.ndarray | None:
        """The cover's lower bound on each pair's distance at q (m), in the order of `pairs`; None without a
        cover (a robot the kernel cannot take)."""
        if self._cover is None:
            return None
        arm, clear, _ = self._cover
        out = np.empty(len(self.pairs))
        call_or_recompile(bounds, arm, np.ascontiguousarray(q, dtype=float), clear, 0.0,
                          np.empty((max(len(arm.path), 1), 3, 4)), np.empty((clear.radius.shape[0], 3)), out)
        return out

    def collisions(self, q: np.ndarray, margin: float = 0.0) -> list[tuple[str, str]]:
        """The pairs closer than margin (m) at q, each (link, link or obstacle) once, in the order checked."""
        if not self.pairs:
            return []
        data, gdata = self._data(margin)
        pin.computeCollisions(self.robot.model, data, self.geometry, gdata, q, False)
        # (each pair of names once: a link may have several collision objects)
        return list(dict.fromkeys(pair for pair, result in zip(self.pairs, gdata.collisionResults)
                                  if result.isCollision()))

    def distance(self, q: np.ndarray) -> Distance:
        """The smallest signed distance over the pairs at q (m), its pair and witness points."""
        if not self.pairs:
            return Distance(np.inf, None, np.full((2, 3), np.nan))
        data, gdata = self._data(0.0, contacts=True)
        model = self.robot.model
        # in collision, the deepest contact (meshes report a distance of 0 then, whatever the depth)
        pin.computeCollisions(model, data, self.geometry, gdata, q, False)
        depths = [result.getContact(0).penetration_depth if result.isCollision() and result.numContacts() else 0.0
                  for result in gdata.collisionResults]
        k = int(np.argmax(np.abs(depths)))
        if depths[k] != 0.0:  # (the witness points: each body's point deepest inside the other)
            contact = gdata.collisionResults[k].getContact(0)
            points = np.array([contact.getNearestPoint1(), contact.getNearestPoint2()])
            return Distance(-abs(float(depths[k])), self.pairs[k], points)
        k = pin.computeDistances(model, data, self.geometry, gdata, q)
        best = gdata.distanceResults[k]
        depth, points = best.min_distance, np.array([best.getNearestPoint1(), best.getNearestPoint2()])
        return Distance(float(depth), self.pairs[k], points)


def _cover(robot: "Robot", geometry: pin.GeometryModel, n_robot: int, scene: Scene | None, pairs: list):
    """(kernel arm, its Clear, the compiled bounds as a direct call) of the robot's end-effector chain; None
    where there is no pair, or the kernel cannot take the robot's chain."""
    if not pairs:
        return None
    try:
        chain = robot.cached(("collision", "chain"), build_chain, robot.model, robot.frame_id(), False)
    except KernelError:
        return None
    cover = _robot_cover(robot, geometry, chain.path, n_robot)
    arm = chain.arm()
    clear = records.clear(cover, scene_obstacles(scene), np.array(pairs, dtype=np.int64).reshape(-1, 2))
    example = (arm, robot.neutral(), clear, 0.0, np.empty((max(len(arm.path), 1), 3, 4)),
               np.empty((clear.radius.shape[0], 3)), np.empty(len(pairs)))
    return arm, clear, direct_call(bounds, example)  # (no type dispatch at each call)


def _robot_cover(robot: "Robot", geometry: pin.GeometryModel, path: np.ndarray, n_robot: int):
    """The robot's sphere cover on the chain `path`, fitted once per robot and chain: the robot's objects
    (the first n_robot of `geometry`) are the same in every scene."""
    return robot.cached(("collision", "cover", tuple(np.asarray(path).tolist())), robot_cover, robot.model,
                        geometry, np.asarray(path, dtype=np.int64), n_robot)


def collision_model(robot: "Robot", scene: Scene | None, self_collision: bool) -> CollisionModel:
    """The `CollisionModel` of robot x scene, built once (per robot, the MAX_MODELS last built kept)."""
    if scene is not None and type(scene) is not Scene and not isinstance(scene, Scene):
        raise InvalidInputError(f"scene must be a kinik.Scene (kinik.Scene([kinik.Box(...), ...])), got "
                                f"{type(scene).__name__}")
    try:
        models = robot._cache[_MODELS]  # (the usual case: built)
    except KeyError:
        models = robot.cached(_MODELS, _Models)
    return models.get(robot, scene, self_collision is True or bool(self_collision))


_MODELS = ("collision", "models")


class _Models:
    """A robot's collision models by (scene, self_collision): bounded, built under a lock."""

    def __init__(self):
        self._lock = threading.Lock()
        self._models: OrderedDict = OrderedDict()
        self._seen: dict = {}  # (id(scene), self_collision) -> (scene, model): the same scene object again

    def get(self, robot: "Robot", scene: Scene | None, self_collision: bool) -> CollisionModel:
        seen = self._seen.get((id(scene), self_collision))  # (a hit needs no lock: a dict read is atomic)
        if seen is not None and seen[0] is scene:  # (it holds the scene: its id is not reused meanwhile)
            return seen[1]
        key = (scene, self_collision)
        model = self._models.get(key)  # (an equal scene)
        if model is None:
            model = self._build(robot, key)
        if len(self._seen) >= MAX_MODELS:
            self._seen.clear()
        self._seen[(id(scene), self_collision)] = (scene, model)
        return model

    def _build(self, robot: "Robot", key: tuple) -> CollisionModel:
        scene, self_collision = key
        with self._lock:
            model = self._models.get(key)
            if model is None:
                model = CollisionModel(robot, scene, self_collision)
                self._models[key] = model
                while len(self._models) > MAX_MODELS:
                    self._models.popitem(last=False)
            return model
