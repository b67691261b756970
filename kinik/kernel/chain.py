"""`Chain`: a Pinocchio model's kinematic chain as the plain arrays the compiled kernel reads.

    chain = build_chain(robot.model, robot.frame_id())   # checked against Pinocchio at 20 q
    T = chain.fk(q)                                      # 4x4, m
    J = chain.jacobian(q)                                # 6 x nv, LOCAL_WORLD_ALIGNED

The kernel takes revolute, prismatic and continuous joints about any fixed axis
(Pinocchio's RX/RY/RZ/RevoluteUnaligned, PX/PY/PZ/PrismaticUnaligned,
RUBX/RUBY/RUBZ/RevoluteUnboundedUnaligned); `unsupported_reason` says why a model
is not of that kind. Array conventions: `kinik.kernel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidInputError, KernelError
from . import kinematics as kin
from . import records

__all__ = ["Chain", "build_chain", "unsupported_reason", "sample_range", "random_q", "JOINT_KINDS"]

#: Pinocchio joint shortname -> (kernel kind, axis in the joint frame; None: read from the joint)
JOINT_KINDS: dict[str, tuple[int, tuple[float, float, float] | None]] = {
    "JointModelRX": (kin.REVOLUTE, (1.0, 0.0, 0.0)),
    "JointModelRY": (kin.REVOLUTE, (0.0, 1.0, 0.0)),
    "JointModelRZ": (kin.REVOLUTE, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": (kin.REVOLUTE, None),
    "JointModelPX": (kin.PRISMATIC, (1.0, 0.0, 0.0)),
    "JointModelPY": (kin.PRISMATIC, (0.0, 1.0, 0.0)),
    "JointModelPZ": (kin.PRISMATIC, (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": (kin.PRISMATIC, None),
    "JointModelRUBX": (kin.CONTINUOUS, (1.0, 0.0, 0.0)),
    "JointModelRUBY": (kin.CONTINUOUS, (0.0, 1.0, 0.0)),
    "JointModelRUBZ": (kin.CONTINUOUS, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnboundedUnaligned": (kin.CONTINUOUS, None),
}

_CHECK_SAMPLES = 20  # random configurations of the build check
_CHECK_TOL = 1e-12  # relative to the size of Pinocchio's numbers (1 + max |entry|)
_UNBOUNDED = 1e10  # a limit beyond this (m or rad) is no limit for sampling


@dataclass(frozen=True, eq=False)
class Chain:
    """The arrays of one frame's chain (read-only; conventions in `kinik.kernel`).

    kind (n,) 0 revolute / 1 prismatic / 2 continuous; axis (n, 3) unit axis in the joint
    frame; placement (n, 4, 4) joint k's placement in its parent; iq, iv (n,) first q / v
    index; path (m,) joints moving the frame, root first; tool (4, 4) the frame in the
    last joint of the path (in the world if the path is empty); nq, nv sizes of q and v;
    lower, upper (nq,) Pinocchio's position limits. n = model.njoints - 1.
    """

    kind: np.ndarray
    axis: np.ndarray
    placement: np.ndarray
    iq: np.ndarray
    iv: np.ndarray
    path: np.ndarray
    tool: np.ndarray
    nq: int
    nv: int
    lower: np.ndarray
    upper: np.ndarray

    # --- the kernel's record, and conveniences (new arrays at each call: for tests and checks, not loops)
    def arm(self) -> records.Arm:
        """The kernel's Arm of this chain: its arrays, the plain-coordinate joints' q and v indices (vq, vv:
        every joint but the continuous ones) and the sampling ranges of random starts (`sample_range`)."""
        plain = self.kind != kin.CONTINUOUS
        lo, span = sample_range(self.lower[self.iq], self.upper[self.iq])
        return records.arm(self, lo, span, self.iq[plain], self.iv[plain])

    def _poses(self, q) -> tuple[records.Arm, np.ndarray, np.ndarray]:
        arr = np.ascontiguousarray(q, dtype=np.float64)
        if arr.shape != (self.nq,):
            raise InvalidInputError(f"q must have nq = {self.nq} entries, got shape {arr.shape}")
        arm, n = self.arm(), max(len(self.path), 1)
        zo, T = np.empty((n, 6)), np.empty((4, 4))
        kin.forward(arm, arr, np.empty((n, 2)), zo, T)
        return arm, zo, T

    def fk(self, q) -> np.ndarray:
        """The frame's pose T(q) in the world (4x4, m)."""
        return self._poses(q)[2]

    def jacobian(self, q, local: bool = False) -> np.ndarray:
        """The frame Jacobian (6 x nv, rows [v; w]): LOCAL_WORLD_ALIGNED, or LOCAL if local."""
        arm, zo, T = self._poses(q)
        J = np.empty((6, self.nv))
        kin.jacobian(arm, T, zo, bool(local), J)
        return J

    def hessian(self, q, local: bool = False) -> np.ndarray:
        """The kinematic Hessian (6 x nv x nv), H[:, :, k] = dJ/dq_k, of J in LOCAL_WORLD_ALIGNED or LOCAL."""
        arm, zo, T = self._poses(q)
        J = np.empty((6, self.nv))
        kin.jacobian(arm, T, zo, False, J)
        H = np.empty((6, self.nv, self.nv))
        kin.hessian(arm, T, J, bool(local), H)
        return H


def sample_range(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(low, span) of the uniform draws of random configurations, per coordinate: [lower, upper], or
    [-pi, pi] where a limit is infinite or beyond 1e10 (unbounded: Pinocchio's defaults)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    lo = np.where(np.isfinite(lower) & (lower > -_UNBOUNDED), lower, -np.pi)
    hi = np.where(np.isfinite(upper) & (upper < _UNBOUNDED), upper, np.pi)
    return lo, hi - lo


def _joint_axis(joint, shortname: str, fixed: tuple | None, q: np.ndarray) -> np.ndarray:
    """The joint's unit axis in its own frame: fixed for X/Y/Z joints, else the motion subspace
    S = [v; w] of the joint (revolute: w = axis; prismatic: v = axis)."""
    if fixed is not None:
        return np.array(fixed)
    # (RevoluteUnboundedUnaligned has no `axis` attribute in the Python bindings: read S for all three)
    data = joint.createData()
    joint.calc(data, q)
    S = np.asarray(data.S, dtype=float).reshape(6)
    a = S[:3] if JOINT_KINDS[shortname][0] == kin.PRISMATIC else S[3:]
    return a / np.linalg.norm(a)


def unsupported_reason(model: pin.Model) -> str | None:
    """Why the kernel cannot take this model (the first joint of another kind, by name and type), or None."""
    for j in range(1, model.njoints):
        shortname = model.joints[j].shortname()
        if shortname not in JOINT_KINDS:
            return (
                f"joint {model.names[j]!r} (id {j}) is a {shortname}; the kernel takes only revolute, "
                "prismatic and continuous joints about one axis (RX/RY/RZ/RevoluteUnaligned, PX/PY/PZ/"
                "PrismaticUnaligned, RUBX/RUBY/RUBZ/RevoluteUnboundedUnaligned)"
            )
    return None


def _readonly(a) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def build_chain(model: pin.Model, frame_id: int, check: bool = True) -> Chain:
    """The `Chain` of frame `frame_id` of `model`.

    Raises KernelError if the model has a joint the kernel lacks (`unsupported_reason`), or,
    with check=True, if the kernel's FK or LOCAL_WORLD_ALIGNED / LOCAL Jacobians differ from
    Pinocchio's by more than 1e-12 (relative) at 20 random q within the limits.
    """
    if not isinstance(model, pin.Model):
        raise InvalidInputError(f"model must be a pinocchio.Model, got {type(model).__name__}")
    if isinstance(frame_id, bool) or not isinstance(frame_id, (int, np.integer)) or not 0 <= frame_id < model.nframes:
        raise InvalidInputError(f"frame_id must be a frame index from 0 to {model.nframes - 1}, got {frame_id!r}")
    frame_id = int(frame_id)
    reason = unsupported_reason(model)
    if reason is not None:
        raise KernelError(f"model {model.name!r}: {reason}")
    n = model.njoints - 1
    q0 = pin.neutral(model)
    kind = np.empty(n, dtype=np.int64)
    axis = np.empty((n, 3))
    placement = np.empty((n, 4, 4))
    iq = np.empty(n, dtype=np.int64)
    iv = np.empty(n, dtype=np.int64)
    for k in range(n):
        joint = model.joints[k + 1]
        shortname = joint.shortname()
        kind[k], fixed = JOINT_KINDS[shortname]
        axis[k] = _joint_axis(joint, shortname, fixed, q0)
        placement[k] = model.jointPlacements[k + 1].homogeneous
        iq[k], iv[k] = joint.idx_q, joint.idx_v
    frame = model.frames[frame_id]
    # supports[j]: the joints from the universe (0) down to j; kernel index = joint id - 1
    path = np.array([s - 1 for s in model.supports[frame.parentJoint] if s != 0], dtype=np.int64)
    chain = Chain(
        kind=_readonly(kind),
        axis=_readonly(axis),
        placement=_readonly(placement),
        iq=_readonly(iq),
        iv=_readonly(iv),
        path=_readonly(path),
        tool=_readonly(frame.placement.homogeneous),
        nq=int(model.nq),
        nv=int(model.nv),
        lower=_readonly(model.lowerPositionLimit.copy()),
        upper=_readonly(model.upperPositionLimit.copy()),
    )
    if check:
        _check_against_pinocchio(chain, model, frame_id)
    return chain


def random_q(chain: Chain, rng: np.random.Generator) -> np.ndarray:
    """A q within the limits, drawn from numpy's `rng` by the rule of `sample_range`; continuous joints
    (cos t, sin t), t uniform in [-pi, pi)."""
    q = np.empty(chain.nq)
    lo, span = sample_range(chain.lower[chain.iq], chain.upper[chain.iq])
    for k in range(chain.kind.shape[0]):
        i = chain.iq[k]
        if chain.kind[k] == kin.CONTINUOUS:
            t = rng.uniform(-np.pi, np.pi)
            q[i], q[i + 1] = np.cos(t), np.sin(t)
        else:
            q[i] = lo[k] + span[k] * rng.random()
    return q


def _check_against_pinocchio(chain: Chain, model: pin.Model, frame_id: int) -> None:
    """Raise KernelError unless T, J_lwa and J_local match Pinocchio's at _CHECK_SAMPLES random q."""
    data = model.createData()
    rng = np.random.default_rng(0)
    name = model.frames[frame_id].name
    for _ in range(_CHECK_SAMPLES):
        q = random_q(chain, rng)
        pin.forwardKinematics(model, data, q)
        T_pin = pin.updateFramePlacement(model, data, frame_id).homogeneous
        pairs = [("pose", chain.fk(q), T_pin)]
        for label, rf, local in (("LOCAL_WORLD_ALIGNED Jacobian", pin.LOCAL_WORLD_ALIGNED, False),
                                 ("LOCAL Jacobian", pin.LOCAL, True)):
            pairs.append((label, chain.jacobian(q, local), pin.computeFrameJacobian(model, data, q, frame_id, rf).reshape(6, model.nv)))
        for label, mine, ref in pairs:
            err = float(np.max(np.abs(mine - ref), initial=0.0))
            scale = 1.0 + float(np.max(np.abs(ref), initial=0.0))
            if not err <= _CHECK_TOL * scale:  # (also catches NaN)
                raise KernelError(
                    f"model {model.name!r}, frame {name!r}: the kernel's {label} is off Pinocchio's by {err:.3g} "
                    f"(tolerance {_CHECK_TOL * scale:.3g}) at q = {q.tolist()}"
                )
