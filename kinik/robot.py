"""`Robot`: a thin layer over a Pinocchio model, its data and its end-effector frame.

Robot is the one place that turns a configuration q into poses, Jacobians and
kinematic Hessians; everything is Pinocchio's analytic algorithms.

How q is laid out: q is Pinocchio's configuration vector (size `nq`); its
tangent (velocities, steps dq) has size `nv`. A revolute or prismatic joint
with limits takes one entry of each, its angle (rad) or offset (m). A
*continuous* joint (URDF type "continuous", no limits) takes two entries of q,
(cos theta, sin theta), and one of v. So example-robot-data's kinova has
nq = 9 and nv = 6. Convert with `q_from_angles` / `angles_from_q`, and move q
with `pinocchio.integrate(model, q, dq)`, never `q + dq`.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Hashable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from .checks import check_margin, holds_bool, refuse_bool
from .collision import CollisionPairs, Distance, collision_model, self_collision_pairs
from .errors import InvalidInputError, LockError, UnknownNameError
from .kernel.chain import sample_range
from .kernel.rules import LIMIT_SLACK, UNIT_TOL

if TYPE_CHECKING:  # (seeds and scene import this module)
    from .scene import Scene
    from .seeds import SeedTable

__all__ = ["Robot", "REFERENCE_FRAMES", "as_rng"]

#: names accepted by ``reference=`` and the Pinocchio frames they stand for
REFERENCE_FRAMES = {
    "local_world_aligned": pin.LOCAL_WORLD_ALIGNED,  # origin at the frame, axes of the world
    "local": pin.LOCAL,  # origin and axes of the frame
    "world": pin.WORLD,  # origin and axes of the world
}


def as_rng(rng: int | np.random.Generator | None) -> np.random.Generator:
    """A numpy Generator from a seed, a Generator, or None (seed 0: repeatable by default)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return np.random.default_rng(0)
    refuse_bool(rng, "rng", "an int seed or a numpy.random.Generator")
    if isinstance(rng, (int, np.integer)):
        return np.random.default_rng(int(rng))
    raise InvalidInputError(f"rng must be an int seed or a numpy.random.Generator, got {type(rng).__name__}")


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


class Robot:
    """A kinematic model with an end-effector frame; immutable once built, safe to share between threads.

    Attributes:
        model: the `pinocchio.Model` (public; read it, never change it: `with_limits` makes new limits).
        data: a `pinocchio.Data` for `model`, one per thread (this object's methods use the caller's).
        visual_model, collision_model: `pinocchio.GeometryModel`s, or None.
        name: a short name (the robot's, or the file's).
        srdf: the SRDF text (MoveIt's format) whose `disable_collisions` prune the self-collision pairs, or None.
        ee: name of the end-effector frame used when ``frame=None``.
        lower, upper: configuration limits (size nq; rad or m per joint), read-only arrays.

    Nothing about a solve is stored here: a solve's state lives in a workspace no other call touches (the
    kernel's is the calling thread's, reused from call to call: kinik.compiled.KernelArm.workspace). What is
    built lazily (seed tables, compiled kernels, locked arms) is built once, under a lock.
    """

    def __init__(
        self,
        model: pin.Model,
        ee: str | None = None,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        name: str | None = None,
        source: str | None = None,
        urdf: str | None = None,
        geometry_loader: Callable[[], tuple[pin.GeometryModel, pin.GeometryModel]] | None = None,
        srdf: str | None = None,
        package_dirs: Sequence[str] | None = None,
    ):
        if not isinstance(model, pin.Model):
            raise InvalidInputError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        if model.nv == 0:
            raise InvalidInputError(f"robot {name or model.name!r} has no movable joint (nv = 0)")
        if (model.lowerPositionLimit > model.upperPositionLimit).any():
            bad = [model.names[j] for j in range(1, model.njoints)
                   if (model.lowerPositionLimit[model.joints[j].idx_q:model.joints[j].idx_q + model.joints[j].nq]
                       > model.upperPositionLimit[model.joints[j].idx_q:model.joints[j].idx_q + model.joints[j].nq]).any()]
            raise InvalidInputError(f"robot {name or model.name!r}: joint(s) {', '.join(bad)} have a lower limit above the "
                                    "upper one; fix the limits in the robot description")
        self.model = model
        self._local = threading.local()  # each thread's pinocchio.Data (see `data`)
        # geometry is loaded on first use (reading meshes takes time; kinematics need none of it)
        self._geometry = (visual_model, collision_model) if visual_model or collision_model else None
        self._geometry_loader = geometry_loader
        self.name = name or model.name
        self.source = source
        self.urdf = urdf  # the URDF text the model was built from (what a pickled Robot carries), if known
        self.srdf = srdf  # the SRDF text whose disable_collisions prune the self-collision pairs, if any
        # where the URDF's meshes are found (a pickled Robot rebuilds its geometry from these), if known
        self.package_dirs = tuple(package_dirs) if package_dirs is not None else None
        # frame name -> index; where a joint and a link share a name, the link (BODY frame) wins
        self._frame_ids: dict[str, int] = {}
        for i, f in enumerate(model.frames):
            if f.name not in self._frame_ids or f.type == pin.FrameType.BODY:
                self._frame_ids[f.name] = i
        self.ee = self.frame_name(default_ee_frame(model) if ee is None else ee)
        self.lower = _read_only(model.lowerPositionLimit)
        self.upper = _read_only(model.upperPositionLimit)
        # Pinocchio's neutral, where it lies within the limits; elsewhere the middle of the limits
        neutral = pin.neutral(model)
        outside = (neutral < self.lower) | (neutral > self.upper)
        neutral[outside] = 0.5 * (self.lower[outside] + self.upper[outside])
        self._neutral = neutral
        # information about the joint kinds, used to check and convert q
        self._continuous = [
            j for j in range(1, model.njoints) if model.joints[j].nq == 2 and model.joints[j].nv == 1
        ]
        # (q index, v index) of every coordinate of the vector-space joints (revolute, prismatic)
        self._vector_q_to_v = np.array(
            [(j.idx_q + k, j.idx_v + k) for j in model.joints[1:] if j.nq == j.nv for k in range(j.nq)], dtype=int
        ).reshape(-1, 2)
        self._vq, self._vv = self._vector_q_to_v[:, 0].copy(), self._vector_q_to_v[:, 1].copy()
        self._vq.flags.writeable = self._vv.flags.writeable = False
        self._plain = model.nq == model.nv  # q and v indices coincide
        self._sample_lower, self._sample_span = sample_range(self.lower[self._vq], self.upper[self._vq])
        self._cache: dict = {}  # lazily built, never changed: seed tables, kernels, locked arms (see `cached`)
        self._cache_lock = threading.RLock()
        self._parent: tuple | None = None  # set by lock(): (parent Robot, q index map, parent q, locked values)
        self._frozen = True  # from here on, attributes cannot be set (see __setattr__)

    def __setattr__(self, key, value):
        if getattr(self, "_frozen", False):
            raise AttributeError(f"a Robot is immutable: cannot set {key!r}; make a new one (e.g. robot.with_limits(...), "
                                 "robot.lock(...), kinik.load(..., ee=...))")
        object.__setattr__(self, key, value)

    @property
    def data(self) -> pin.Data:
        """A `pinocchio.Data` for `model`, the calling thread's own (made on first use in each thread)."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.model.createData()
        return data

    def cached(self, key: Hashable, build: Callable[..., object], *args):
        """The value stored under `key`, built by `build(*args)` the first time, once, under a lock
        (seed tables, compiled kernels, locked arms: derived from this immutable robot, so never stale)."""
        try:
            return self._cache[key]
        except KeyError:
            pass
        with self._cache_lock:
            if key not in self._cache:
                self._cache[key] = build(*args)
            return self._cache[key]

    @property
    def vector_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(q indices, v indices) of every coordinate of the revolute and prismatic joints (read-only);
        continuous joints (two entries of q, one of v) are left out."""
        return self._vq, self._vv

    def with_limits(self, lower: Sequence[float] | np.ndarray | None = None,
                    upper: Sequence[float] | np.ndarray | None = None) -> "Robot":
        """A new Robot with other joint limits (size nq each; None keeps the current ones). rad or m."""
        new_lower = self.lower if lower is None else self._check_limit(lower, "lower")
        new_upper = self.upper if upper is None else self._check_limit(upper, "upper")
        bad = [self.model.names[j] for j in range(1, self.model.njoints)
               if (new_lower[self.model.joints[j].idx_q:self.model.joints[j].idx_q + self.model.joints[j].nq]
                   > new_upper[self.model.joints[j].idx_q:self.model.joints[j].idx_q + self.model.joints[j].nq]).any()]
        if bad:
            raise InvalidInputError(f"with_limits: lower > upper for joint(s) {', '.join(bad)}")
        for j in self._continuous:
            i = self.model.joints[j].idx_q
            if np.isfinite(new_lower[i:i + 2]).any() or np.isfinite(new_upper[i:i + 2]).any():
                raise InvalidInputError(f"with_limits: joint {self.model.names[j]!r} is continuous (q holds cos, sin): "
                                        "its limits must stay infinite")
        model = pin.Model(self.model)
        model.lowerPositionLimit = np.array(new_lower)
        model.upperPositionLimit = np.array(new_upper)
        new = Robot(model, ee=self.ee, name=self.name, source=self.source, urdf=self.urdf,
                    geometry_loader=self._geometry_source(), srdf=self.srdf, package_dirs=self.package_dirs)
        if self._parent:
            object.__setattr__(new, "_parent", self._parent)
        return new

    def _check_limit(self, value, what: str) -> np.ndarray:
        refuse_bool(value, f"with_limits: {what}", f"{self.nq} numbers (rad or m)")
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"with_limits: {what} must be {self.nq} numbers (rad or m), got {value!r}") from None
        if arr.shape != (self.nq,) or np.isnan(arr).any():
            raise InvalidInputError(f"with_limits: {what} must be {self.nq} numbers (size nq, no NaN), got shape {arr.shape}")
        return arr

    def _geometry_source(self):
        if self._geometry is not None:
            geometry = self._geometry
            return lambda: geometry
        return self._geometry_loader

    # --------------------------------------------------------------- geometry
    @property
    def visual_model(self) -> pin.GeometryModel | None:
        """Visual geometry (meshes, primitives), loaded on first access; None if the robot has none."""
        return self._load_geometry()[0]

    @property
    def collision_model(self) -> pin.GeometryModel | None:
        """Collision geometry, loaded on first access; None if the robot has none."""
        return self._load_geometry()[1]

    def _load_geometry(self) -> tuple:
        if self._geometry is None:
            with self._cache_lock:
                if self._geometry is None:
                    object.__setattr__(self, "_geometry",
                                       self._geometry_loader() if self._geometry_loader else (None, None))
        return self._geometry

    # ------------------------------------------------------------------ names
    @property
    def nq(self) -> int:
        """Size of q."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Size of the tangent space (dq, velocities, Jacobian columns)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Names of the movable joints, in q order (the 'universe' joint excluded)."""
        return list(self.model.names)[1:]

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model (links, joints, fixed frames)."""
        return [f.name for f in self.model.frames]

    def frame_id(self, frame: str | int | None = None) -> int:
        """Index of a frame given by name or index; None means the end effector."""
        if frame is None:
            frame = self.ee
        if type(frame) is str:  # the usual case first (solve calls this at each target)
            fid = self._frame_ids.get(frame)
            if fid is not None:
                return fid
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
            if 0 <= frame < self.model.nframes:
                return int(frame)
            raise UnknownNameError("frame", frame, self.frame_names, f"indices go from 0 to {self.model.nframes - 1}")
        if isinstance(frame, str) and frame in self._frame_ids:
            return self._frame_ids[frame]
        raise UnknownNameError("frame", frame, self.frame_names)

    def frame_name(self, frame: str | int | None = None) -> str:
        """The name of a frame given by name or index."""
        return self.model.frames[self.frame_id(frame)].name

    def joint_id(self, joint: str | int) -> int:
        """Pinocchio's index (1 ... njoints-1) of a joint given by name or by its position in `joint_names`."""
        names = self.joint_names
        if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
            if 0 <= joint < len(names):
                return int(joint) + 1
            raise UnknownNameError("joint", joint, names, f"indices go from 0 to {len(names) - 1}")
        if isinstance(joint, str) and joint in names:
            return self.model.getJointId(joint)
        raise UnknownNameError("joint", joint, names)

    # ------------------------------------------------------------ configurations
    def check_q(self, q: Sequence[float] | np.ndarray, name: str = "q") -> np.ndarray:
        """q as a float array of size nq; raises InvalidInputError if it has the wrong size or is not finite."""
        if type(q) is np.ndarray and q.dtype is _FLOAT64:
            arr = q  # (the usual case: what asarray would return, without its checks' cost)
        else:
            refuse_bool(q, name, f"a vector of {self.nq} numbers (rad or m)")
            try:
                if np.iscomplexobj(q):  # asarray(dtype=float) would silently drop the imaginary part
                    raise TypeError
                arr = np.asarray(q, dtype=float)
            except (TypeError, ValueError):
                raise InvalidInputError(f"{name} must be a vector of {self.nq} numbers, got {q!r}") from None
        if arr.shape != (self.nq,):
            raise InvalidInputError(
                f"{name} must have nq = {self.nq} entries for robot {self.name!r} (joints: "
                f"{', '.join(self.joint_names)}), got shape {arr.shape}"
                + (". Continuous joints take two entries (cos, sin): use robot.q_from_angles(angles)" if self._continuous else "")
            )
        if not all(map(math.isfinite, arr.tolist())):  # (for a few numbers, quicker than np.isfinite's array)
            raise InvalidInputError(f"{name} has NaN or inf entries: {arr}")
        for j in self._continuous:
            i = self.model.joints[j].idx_q
            if abs(arr[i] ** 2 + arr[i + 1] ** 2 - 1.0) > UNIT_TOL:
                raise InvalidInputError(
                    f"{name}[{i}:{i + 2}] = ({arr[i]}, {arr[i + 1]}) is not a unit (cos, sin) pair for continuous joint "
                    f"{self.model.names[j]!r}; build q with robot.q_from_angles(angles)"
                )
        return arr

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration; a joint whose neutral lies outside its limits is at their middle."""
        return self._neutral.copy()

    def random_configuration(self, rng: int | np.random.Generator | None = None) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits (continuous joints: angle in [-pi, pi)).

        rng: a seed or a `numpy.random.Generator`; the default (None) is seed 0, so calls repeat.
        """
        rng = as_rng(rng)
        # revolute, prismatic: lower + (upper - lower) u, u uniform in [0, 1) (what rng.uniform computes, without
        # its argument handling)
        values = self._sample_lower + self._sample_span * rng.random(self._sample_span.size)
        if self._plain:  # (q and v indices coincide: values is q)
            return values
        q = pin.neutral(self.model)
        q[self._vq] = values
        dq = np.zeros(self.nv)
        other = np.setdiff1d(np.arange(self.nv), self._vv)
        dq[other] = rng.uniform(-np.pi, np.pi, other.size)  # continuous joints: a uniform angle on the circle
        return pin.integrate(self.model, q, dq)

    def random_configurations(self, n: int, rng: int | np.random.Generator | None = None) -> np.ndarray:
        """n configurations (n x nq) drawn like `random_configuration`'s, in one go for revolute,
        prismatic and continuous joints (not the stream of n calls of `random_configuration`)."""
        rng = as_rng(rng)
        vq = self._vq
        if len(vq) + 2 * len(self._continuous) != self.nq:  # other joint kinds: one at a time
            return np.array([self.random_configuration(rng) for _ in range(n)])
        q = np.empty((n, self.nq))
        q[:, vq] = self._sample_lower + self._sample_span * rng.random((n, len(vq)))
        for j in self._continuous:  # (cos t, sin t), t uniform in [-pi, pi)
            t = rng.uniform(-np.pi, np.pi, n)
            i = self.model.joints[j].idx_q
            q[:, i], q[:, i + 1] = np.cos(t), np.sin(t)
        return q

    def q_from_angles(self, angles: Sequence[float] | np.ndarray) -> np.ndarray:
        """q from one plain value per degree of freedom (rad or m): q = integrate(q_zero, angles).

        For revolute/prismatic joints the value is copied; a continuous joint's
        angle theta becomes (cos theta, sin theta).
        """
        refuse_bool(angles, "angles", f"{self.nv} numbers (one per joint, rad or m)")
        arr = np.asarray(angles, dtype=float)
        if arr.shape != (self.nv,) or not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"angles must be {self.nv} finite numbers (one per joint), got {arr!r}")
        return pin.integrate(self.model, pin.neutral(self.model), arr)

    def angles_from_q(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """One plain value per degree of freedom: difference(q_zero, q); continuous joints give atan2(sin, cos)."""
        q = self.check_q(q)
        return pin.difference(self.model, pin.neutral(self.model), q)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True if q lies within the joint limits (up to tol)."""
        refuse_bool(q, "q", f"a vector of {self.nq} numbers (rad or m)")
        refuse_bool(tol, "tol", "a number (rad or m)")
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ------------------------------------------------------------- kinematics
    def fk(self, q: Sequence[float] | np.ndarray, frame: str | int | None = None) -> pin.SE3:
        """Pose of a frame in the world (a copy): T = oMf(q). Translation in m."""
        q = self.check_q(q)
        fid = self.frame_id(frame)
        data = self.data  # (this thread's)
        pin.forwardKinematics(self.model, data, q)
        return pin.SE3(pin.updateFramePlacement(self.model, data, fid))

    def fk_all(self, q: Sequence[float] | np.ndarray) -> dict[str, pin.SE3]:
        """Poses of every frame, by name."""
        q = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return {f.name: pin.SE3(self.data.oMf[i]) for i, f in enumerate(self.model.frames)}

    def position(self, q: Sequence[float] | np.ndarray, frame: str | int | None = None) -> np.ndarray:
        """Position of a frame's origin in the world (m), a 3-vector."""
        return self.fk(q, frame).translation.copy()

    def jacobian(
        self,
        q: Sequence[float] | np.ndarray,
        frame: str | int | None = None,
        reference: str = "local_world_aligned",
    ) -> np.ndarray:
        """Frame Jacobian J (6 x nv): the frame's spatial velocity [v; w] = J dq.

        reference: "local_world_aligned" (v of the frame origin, in world axes),
        "local" (in the frame's own axes) or "world" (v of the point at the world origin).
        """
        q = self.check_q(q)
        fid, rf = self.frame_id(frame), self._reference(reference)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, rf).reshape(6, self.nv).copy()  # (6,) when nv = 1

    def hessian(
        self,
        q: Sequence[float] | np.ndarray,
        frame: str | int | None = None,
        reference: str = "local_world_aligned",
    ) -> np.ndarray:
        """Kinematic Hessian H (6 x nv x nv) of a frame, H[:, :, k] = dJ/dq_k.

        Pinocchio's `computeJointKinematicHessians` + `getFrameKinematicHessian`;
        the derivative is along pinocchio.integrate(q, eps e_k).
        """
        q = self.check_q(q)
        fid, rf = self.frame_id(frame), self._reference(reference)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.computeJointKinematicHessians(self.model, self.data)
        return frame_hessian(self.model, self.data, fid, rf)

    # ------------------------------------------------------------- IK support
    def seed_table(self, frame: str | int | None = None) -> SeedTable:
        """The `kinik.seeds.SeedTable` of this robot and frame: FK samples for IK starts
        (100,000 samples, 14 MB, kept on this object; built on first use, under a second, and kept on disk
        for the next process: see `kinik.seeds.default_table`)."""
        from .seeds import default_table  # seeds imports this module

        fid = self.frame_id(frame)
        return self.cached(("seed table", fid), default_table, self, fid)

    # ------------------------------------------------------------- collisions
    def in_collision(self, q: Sequence[float] | np.ndarray, scene: Scene | None = None, *, self_collision: bool = True,
                     margin: float = 0.0) -> bool:
        """True if a pair of links (`collision_pairs`), or a link and an obstacle of `scene` (a `kinik.Scene`),
        is closer than `margin` (m) at q; exact by coal (see `kinik.collision`)."""
        q = self.check_q(q)
        return self._collision_model(scene, self_collision).in_collision(q, check_margin(margin))

    def collisions(self, q: Sequence[float] | np.ndarray, scene: Scene | None = None, *, self_collision: bool = True,
                   margin: float = 0.0) -> list[tuple[str, str]]:
        """The pairs closer than `margin` (m) at q, each (link, link or obstacle name)."""
        q = self.check_q(q)
        return self._collision_model(scene, self_collision).collisions(q, check_margin(margin))

    def distance(self, q: Sequence[float] | np.ndarray, scene: Scene | None = None, *,
                 self_collision: bool = True) -> Distance:
        """The smallest signed distance (m; negative: penetration) over the pairs at q, with its pair and
        witness points: a `kinik.collision.Distance`."""
        q = self.check_q(q)
        return self._collision_model(scene, self_collision).distance(q)

    def collision_pairs(self) -> CollisionPairs:
        """The self-collision pairs checked, and those dropped with the reason (`kinik.collision.CollisionPairs`)."""
        return self_collision_pairs(self)

    def _collision_model(self, scene, self_collision):
        if self_collision is not True and self_collision is not False and not isinstance(self_collision, np.bool_):
            raise InvalidInputError(f"self_collision must be True or False, got {self_collision!r}")
        if scene is None and not self_collision:
            raise InvalidInputError("nothing to check: give a scene (kinik.Scene([...])) or self_collision=True")
        return collision_model(self, scene, bool(self_collision))

    # ---------------------------------------------------------------- locking
    def lock(self, joints: Mapping[str | int, float], name: str | None = None) -> "Robot":
        """A Robot over the reduced model where the given joints are fixed ("broken").

        joints: {joint name or index in `joint_names`: value}, the value being the
        joint's angle (rad; for a continuous joint too, not its cos/sin pair) or
        offset (m). Uses `pinocchio.buildReducedModel`; frames keep their names and
        the geometry is reduced with the model. The returned robot takes and returns
        its own (reduced) q; `expand` / `reduce` map to and from this robot's q.
        name: the new robot's name (default: this one's, with " (locked)").
        """
        arm_name = name  # (the loop below names joints)
        if not isinstance(joints, Mapping) or not joints:
            raise LockError("lock() takes a non-empty mapping {joint name: value}, e.g. {'joint_3': 0.4}")
        q_ref = self.neutral()
        ids: dict[int, str] = {}
        for key, value in joints.items():
            try:
                jid = self.joint_id(key)
            except UnknownNameError as err:
                raise LockError(f"cannot lock: {err}") from None
            name = self.model.names[jid]
            if jid in ids:
                raise LockError(f"joint {name!r} is locked twice (as {ids[jid]!r} and {key!r}); give each joint once")
            ids[jid] = key
            joint = self.model.joints[jid]
            if joint.nv != 1:
                raise LockError(f"joint {name!r} has {joint.nv} degrees of freedom; only 1-dof joints can be locked")
            if holds_bool(value):
                raise LockError(f"locked value for joint {name!r} must be a number (rad or m); got a bool ({value!r})")
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise LockError(f"locked value for joint {name!r} must be a number, got {value!r}") from None
            if not np.isfinite(value):
                raise LockError(f"locked value for joint {name!r} must be finite, got {value}")
            iq = joint.idx_q
            if joint.nq == 1:
                lo, hi = self.lower[iq], self.upper[iq]
                if not lo - LIMIT_SLACK <= value <= hi + LIMIT_SLACK:
                    raise LockError(f"locked value {value} of joint {name!r} is outside its limits [{lo}, {hi}]")
                q_ref[iq] = value
            else:  # continuous: the angle becomes (cos, sin)
                q_ref[iq : iq + 2] = np.cos(value), np.sin(value)
        if len(ids) == self.model.njoints - 1:
            raise LockError(f"cannot lock every joint of {self.name!r}: at least one must stay free")
        locked_ids = sorted(ids)
        reduced = pin.buildReducedModel(self.model, locked_ids, q_ref)

        def geometry():
            both = (self.visual_model, self.collision_model)
            present = [g for g in both if g is not None]  # reduce each one there is (never hand one back unreduced)
            if not present:
                return None, None
            reduced_geoms = iter(pin.buildReducedModel(self.model, present, locked_ids, q_ref)[1])
            return tuple(next(reduced_geoms) if g is not None else None for g in both)

        arm = Robot(reduced, ee=self.ee, name=arm_name or f"{self.name} (locked)", source=self.source, urdf=self.urdf,
                    geometry_loader=geometry, srdf=self.srdf, package_dirs=self.package_dirs)
        # which entries of this robot's q each entry of the reduced q is
        q_map = []
        for j in range(1, reduced.njoints):
            full = self.model.joints[self.model.getJointId(reduced.names[j])]
            q_map.extend(range(full.idx_q, full.idx_q + full.nq))
        object.__setattr__(arm, "_parent", (self, np.array(q_map, dtype=int), q_ref,
                                            {self.model.names[j]: float(joints[k]) for j, k in ids.items()}))
        return arm

    @property
    def parent(self) -> "Robot | None":
        """The robot this one was locked from (None for a robot that was not made by `lock`)."""
        return self._parent[0] if self._parent else None

    @property
    def locked(self) -> dict[str, float]:
        """{joint name: value} of the joints locked by `lock` (empty for an unlocked robot)."""
        return dict(self._parent[3]) if self._parent else {}

    def expand(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """The parent robot's q from this (locked) robot's q: free joints copied, locked joints at their values."""
        parent, q_map, q_ref, _ = self._require_parent("expand")
        q_full = q_ref.copy()
        q_full[q_map] = self.check_q(q)
        return q_full

    def reduce(self, q_full: Sequence[float] | np.ndarray) -> np.ndarray:
        """This (locked) robot's q from the parent robot's q: the locked joints' entries are dropped."""
        parent, q_map, _, _ = self._require_parent("reduce")
        return parent.check_q(q_full, name="q_full")[q_map].copy()

    def _require_parent(self, what: str) -> tuple:
        if not self._parent:
            raise LockError(f"{what}() needs a robot made by robot.lock(...); {self.name!r} has no locked joints")
        return self._parent

    @staticmethod
    def _reference(reference: str) -> pin.ReferenceFrame:
        try:
            return REFERENCE_FRAMES[reference]
        except (KeyError, TypeError):
            raise UnknownNameError("reference", reference, REFERENCE_FRAMES) from None

    # --------------------------------------------------------------- pickling
    def __reduce__(self):
        """A Robot travels by value (to worker processes): its URDF text, end effector, locks and limits;
        the receiving process rebuilds it once and keeps it (see `_rebuild`)."""
        if self.urdf is None:
            raise InvalidInputError(f"robot {self.name!r} cannot be pickled: it was built from a pinocchio.Model "
                                    "without its URDF text; build it with kinik.load / load_urdf / load_urdf_string, "
                                    "or pass urdf= to Robot(...)")
        chain = []  # (locks, lower, upper) from the first robot down to this one
        robot = self
        while robot is not None:
            chain.append((robot.locked_values() if robot._parent else None, robot.lower.tolist(), robot.upper.tolist(),
                          robot.name, robot.ee))
            robot = robot.parent
        return _rebuild, (self.urdf, tuple(reversed(chain)), self.source, self.srdf, self.package_dirs)

    def locked_values(self) -> dict[str, float]:
        """{joint name: value} this robot was locked with by `lock` (empty if none), as `lock` takes them."""
        return dict(self._parent[3]) if self._parent else {}

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, ee={self.ee!r})"


def frame_hessian(model: pin.Model, data: pin.Data, frame_id: int, rf: pin.ReferenceFrame) -> np.ndarray:
    """`getFrameKinematicHessian` reordered so that H[:, :, k] = dJ/dq_k.

    Pinocchio returns a (6, nv, nv) array over a buffer in Eigen's column-major
    order; read in numpy's C order it is wrong (by about 1), reordered so it agrees
    with finite differences of the frame Jacobian (to about 5e-8). Assumes
    `computeJointKinematicHessians` has been run on `data`.
    """
    raw = pin.getFrameKinematicHessian(model, data, frame_id, rf)
    return np.ascontiguousarray(raw.ravel("C").reshape((6, model.nv, model.nv), order="F"))


def default_ee_frame(model: pin.Model) -> str:
    """The last body of the longest kinematic chain: the BODY frame with the most
    movable joints above it, ties broken by the most fixed frames above it.
    Never a frame fixed to the root."""
    best, best_key = None, None
    for i, f in enumerate(model.frames):
        if f.type != pin.FrameType.BODY or f.parentJoint == 0:
            continue
        depth, k = 0, i
        while k != 0 and model.frames[k].parentFrame != k:  # walk up through fixed frames
            k = model.frames[k].parentFrame
            depth += 1
        key = (len(model.supports[f.parentJoint]), depth)
        if best_key is None or key > best_key:
            best, best_key = f.name, key
    if best is None:  # no body frame: the last joint's frame
        return model.frames[model.getFrameId(model.names[model.njoints - 1])].name
    return best


_REBUILT: dict = {}  # this process's robots rebuilt from pickles: each is built (and compiled) once
_REBUILT_LOCK = threading.Lock()
_FLOAT64 = np.dtype(np.float64)  # (a singleton: `dtype is _FLOAT64` is the cheap test)


def _geometry_from_text(model: pin.Model, urdf: str, source: str | None, package_dirs: tuple | None):
    """A loader of (visual, collision) geometry for a model built from URDF text."""
    dirs = list(package_dirs or ())
    if source:  # (relative mesh paths are relative to the file's folder)
        dirs.append(str(Path(source).resolve().parent))

    def geometry():
        return (pin.buildGeomFromUrdfString(model, urdf, pin.VISUAL, package_dirs=dirs),
                pin.buildGeomFromUrdfString(model, urdf, pin.COLLISION, package_dirs=dirs))

    return geometry


def _rebuild(urdf: str, chain: tuple, source: str | None, srdf: str | None = None,
             package_dirs: tuple | None = None) -> "Robot":
    """The Robot a pickle describes (see Robot.__reduce__), built once per process and then reused; its
    geometry, on first use, from the URDF text and the package folders (a file's relative mesh paths from
    its folder, where the file is still there)."""
    key = (urdf, repr(chain), srdf, package_dirs)
    with _REBUILT_LOCK:
        robot = _REBUILT.get(key)
        if robot is None:
            model = pin.buildModelFromXML(urdf)
            robot = None
            for locks, lower, upper, name, ee in chain:
                if robot is None:
                    robot = Robot(model, ee=ee, name=name, source=source, urdf=urdf, srdf=srdf,
                                  package_dirs=package_dirs, geometry_loader=_geometry_from_text(model, urdf, source,
                                                                                                 package_dirs))
                else:
                    robot = robot.lock(locks, name=name)
                if not (np.array_equal(robot.lower, lower) and np.array_equal(robot.upper, upper)):
                    robot = robot.with_limits(np.array(lower), np.array(upper))
            _REBUILT[key] = robot
        return robot
