"""Denavit-Hartenberg tables: a TOML format, plain-numpy forward kinematics, a URDF generator.

Units: lengths in metres (m), angles in radians (rad). A revolute joint's q is in
rad, a prismatic joint's q in m.

The two conventions (row i of a table describes joint i, i = 1..n):

* classic (also "standard", "distal"; Denavit-Hartenberg 1955, Spong)::

      A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)

  Joint i turns about (or slides along) z_{i-1}; frame i sits at the distal end
  of link i.

* modified (also "craig", "proximal"; Craig 1986)::

      A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)

  Row i holds alpha_{i-1}, a_{i-1}, d_i, theta_i (fields ``alpha``, ``a``, ``d``,
  ``theta`` of joint i). Joint i turns about (or slides along) z_i.

The joint variable q_i enters one entry of the row:

* revolute:  theta_i = q_i + offset_i, d_i = the row's ``d`` (``theta`` must be 0);
* prismatic: d_i = q_i + offset_i, theta_i = the row's ``theta`` (``d`` must be 0).

Frames: DH frame 0 is placed at ``base`` (identity by default), frame i at
``base A_1 ... A_i``, and the end effector at ``frame n @ tool``.

A table file (TOML)::

    name = "demo_arm"
    convention = "classic"            # or modified; aliases as above
    description = "optional text"

    [parameters]                      # optional named constants, in order;
    L1 = 0.3                          # each may use the ones above it
    L2 = "L1 / 2"

    [tool]                            # optional fixed transform after frame n, as in URDF:
    xyz = [0, 0, "L2"]                # T = Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll), m
    rpy = [0, "pi/2", 0]              # rad; or `matrix = [[4 numbers], x4]`; [base] likewise

    [[joint]]
    name = "joint_1"                  # optional, default joint_i for the i-th [[joint]]
    type = "revolute"                 # default revolute; or prismatic
    alpha = "pi/2"
    a = 0
    d = "L1"
    offset = 0                        # optional, default 0 (also theta, effort, velocity)
    lower = "-pi"                     # joint limits in q units (rad or m); see below
    upper = "pi"

Every number may be an expression string over the parameters, ``pi``, ``+ - * / **``,
parentheses and ``sin cos tan sqrt radians degrees``; a small ``ast`` walker
evaluates it (never ``eval``).

Limits: a prismatic joint needs ``lower`` and ``upper`` (m). A revolute joint may omit
both (not one): it then turns freely, with limits [-2 pi, 2 pi] (FREE_LIMITS): two full
turns either side of zero, so a solver never meets a limit at +-pi, and q stays one
angle per joint (a URDF "continuous" joint would take two entries of q in Pinocchio,
its cos and sin). This is what a table without limits (the Robotics Toolbox's
``qlim=None``) means.

Rotations given as a ``matrix`` must be rotations to 1e-9 (ROTATION_TOL, on
max |R^T R - I|): write exact entries as expressions (``"sqrt(2)/2"``, not 0.7071),
or give ``xyz``/``rpy`` instead.

This module does not import Pinocchio: ``dh_to_urdf`` writes a URDF that
Pinocchio (or yourdfpy, or ROS) loads.
"""

from __future__ import annotations

import ast
import math
import numbers
import operator
import os
import re
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from kinik.errors import DHError, InvalidInputError, RobotFileNotFoundError

__all__ = [
    "CONVENTIONS",
    "JOINT_TYPES",
    "FREE_LIMITS",
    "ROTATION_TOL",
    "DHJoint",
    "DHTable",
    "dh_classic",
    "dh_modified",
    "evaluate_expression",
    "parse_dh",
    "load_dh",
    "dump_dh",
    "save_dh",
    "dh_to_urdf",
    "write_urdf",
    "xyz_rpy_to_matrix",
    "matrix_to_xyz_rpy",
]

#: Accepted convention names -> the stored (normalised) name.
CONVENTIONS: dict[str, str] = {
    "classic": "classic",
    "standard": "classic",
    "distal": "classic",
    "modified": "modified",
    "craig": "modified",
    "proximal": "modified",
}

JOINT_TYPES: tuple[str, ...] = ("revolute", "prismatic")

#: Limits (rad) of a revolute joint whose table row gives neither 'lower' nor 'upper'.
FREE_LIMITS: tuple[float, float] = (-2 * math.pi, 2 * math.pi)

#: Largest max |R^T R - I| accepted for the rotation part of a base or tool matrix.
ROTATION_TOL = 1e-9

_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*\Z")


# --------------------------------------------------------------------------- maths


def dh_classic(alpha: float, a: float, d: float, theta: float) -> np.ndarray:
    """Classic DH matrix A = Rz(theta) Tz(d) Tx(a) Rx(alpha) (4x4; m, rad).

    ::

        [[ct, -st*ca,  st*sa, a*ct],
         [st,  ct*ca, -ct*sa, a*st],
         [ 0,     sa,     ca,    d],
         [ 0,      0,      0,    1]]
    """
    alpha, a, d, theta = _reals("dh_classic", alpha=alpha, a=a, d=d, theta=theta)
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_modified(alpha: float, a: float, d: float, theta: float) -> np.ndarray:
    """Modified (Craig) DH matrix A = Rx(alpha) Tx(a) Rz(theta) Tz(d) (4x4; m, rad).

    Here alpha and a are alpha_{i-1}, a_{i-1} of row i. ::

        [[   ct,    -st,   0,     a],
         [st*ca,  ct*ca, -sa, -sa*d],
         [st*sa,  ct*sa,  ca,  ca*d],
         [    0,      0,   0,     1]]
    """
    alpha, a, d, theta = _reals("dh_modified", alpha=alpha, a=a, d=d, theta=theta)
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def xyz_rpy_to_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """URDF origin -> 4x4: T = Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll), rpy = (roll, pitch, yaw)."""
    (x, y, z), (r, p, w) = _vector3("xyz_rpy_to_matrix", "xyz", xyz), _vector3("xyz_rpy_to_matrix", "rpy", rpy)
    cr, sr, cp, sp, cw, sw = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(w), math.sin(w)
    return np.array(
        [
            [cw * cp, cw * sp * sr - sw * cr, cw * sp * cr + sw * sr, x],
            [sw * cp, sw * sp * sr + cw * cr, sw * sp * cr - cw * sr, y],
            [-sp, cp * sr, cp * cr, z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def matrix_to_xyz_rpy(T: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """4x4 -> URDF (xyz, rpy) with R = Rz(yaw) Ry(pitch) Rx(roll); accurate at gimbal lock too.

    yaw = atan2(R10, R00) first; then M = Rz(-yaw) R = Ry(pitch) Rx(roll) exactly, so
    pitch = atan2(-M20, M00) and roll = atan2(-M12, M11) come from entries of size ~1.
    When cos(pitch) ~ 0 the yaw is arbitrary (R00, R10 ~ 0) but roll and pitch absorb
    it, so the matrix is reproduced to rounding error at every pitch.
    """
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"matrix_to_xyz_rpy: T must be a 4x4 numeric matrix, got {T!r}") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f"matrix_to_xyz_rpy: T must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    yaw = math.atan2(R[1, 0], R[0, 0])  # yaw = atan2(R10, R00)
    cw, sw = math.cos(yaw), math.sin(yaw)
    m00 = cw * R[0, 0] + sw * R[1, 0]  # M = Rz(-yaw) R: M00 = cos(pitch)
    m11 = -sw * R[0, 1] + cw * R[1, 1]  # M11 = cos(roll)
    m12 = -sw * R[0, 2] + cw * R[1, 2]  # M12 = -sin(roll)
    pitch = math.atan2(-R[2, 0], m00)  # M20 = R20 = -sin(pitch)
    roll = math.atan2(-m12, m11)
    xyz = (float(T[0][3]), float(T[1][3]), float(T[2][3]))
    return xyz, (roll, pitch, yaw)


def _reals(function: str, **values: Any) -> list[float]:
    """The values as floats, or InvalidInputError naming the function and the argument."""
    out = []
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise InvalidInputError(f"{function}: {key} must be a real number, got {value!r}")
        if not math.isfinite(value):
            raise InvalidInputError(f"{function}: {key} must be finite, got {value!r}")
        out.append(float(value))
    return out


def _vector3(function: str, name: str, value: Any) -> list[float]:
    """Three finite floats, or InvalidInputError naming the argument."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{function}: {name} must be 3 numbers, got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InvalidInputError(f"{function}: {name} must be 3 finite numbers, got {value!r}")
    return v.tolist()


def _check_transform(value: Any, what: str) -> np.ndarray:
    """A read-only float 4x4 rigid transform, or DHError naming `what`."""
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise DHError(f"{what}: not a 4x4 numeric matrix ({err})") from None
    if T.shape != (4, 4):
        raise DHError(f"{what}: expected a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise DHError(f"{what}: contains a non-finite number")
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise DHError(f"{what}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    off = float(np.abs(R.T @ R - np.eye(3)).max())  # 0 for a rotation
    det = float(np.linalg.det(R))  # +1 for a rotation, -1 for a reflection
    if off > ROTATION_TOL or det < 0:
        why = f"det R = {det:.6g} < 0 (a reflection)" if det < 0 else (
            f"max |R^T R - I| = {off:.2g}, over the tolerance {ROTATION_TOL:g}")
        raise DHError(
            f"{what}: the 3x3 block is not a rotation (R^T R = I, det R = +1): {why}. Rounded entries "
            "such as 0.7071 are too coarse: write them exactly (the expression \"sqrt(2)/2\" in a table "
            "file, math.sqrt(2)/2 in Python), or give xyz and rpy instead of a matrix"
        )
    T.setflags(write=False)
    return T


# ------------------------------------------------------------------------- classes


@dataclass(frozen=True)
class DHJoint:
    """One DH row (units m, rad; q, lower, upper in rad for revolute, m for prismatic).

    revolute:  theta_i = q + offset, d_i = d       (field theta must be 0)
    prismatic: d_i = q + offset,     theta_i = theta (field d must be 0)

    In a modified table, ``alpha`` and ``a`` are alpha_{i-1}, a_{i-1}.
    ``effort`` (N m or N) and ``velocity`` (rad/s or m/s) go to the URDF <limit>.
    """

    name: str
    type: str
    alpha: float
    a: float
    d: float
    theta: float
    offset: float
    lower: float
    upper: float
    effort: float = 100.0
    velocity: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise DHError(
                f"DH joint {self.name!r}: field 'name' must be a non-empty name of letters, "
                "digits, '_', '-', '.' (not starting with a digit)"
            )
        if self.type not in JOINT_TYPES:
            raise DHError(
                f"DH joint {self.name!r}: field 'type': unknown joint type {self.type!r}; "
                f"valid types: {', '.join(JOINT_TYPES)}"
            )
        for key in ("alpha", "a", "d", "theta", "offset", "lower", "upper", "effort", "velocity"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise DHError(f"DH joint {self.name!r}: field {key!r} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise DHError(f"DH joint {self.name!r}: field {key!r} must be finite, got {value!r}")
            object.__setattr__(self, key, float(value))
        if not self.lower < self.upper:
            raise DHError(
                f"DH joint {self.name!r}: field 'lower' ({self.lower!r}) must be < 'upper' ({self.upper!r})"
            )
        for key in ("effort", "velocity"):
            if getattr(self, key) <= 0:
                raise DHError(f"DH joint {self.name!r}: field {key!r} must be > 0")
        fixed = "theta" if self.type == "revolute" else "d"
        if getattr(self, fixed) != 0.0:
            raise DHError(
                f"DH joint {self.name!r}: field {fixed!r} must be 0 for a {self.type} joint "
                f"(its {fixed} is q + offset; put a constant part in 'offset')"
            )

    def values(self, q: float) -> tuple[float, float, float, float]:
        """(alpha, a, d, theta) of this row at joint value q (rad or m)."""
        (q,) = _reals(f"DHJoint {self.name!r}.values", q=q)
        if self.type == "revolute":
            return self.alpha, self.a, self.d, q + self.offset  # theta = q + offset
        return self.alpha, self.a, q + self.offset, self.theta  # d = q + offset


def _identity() -> np.ndarray:
    return np.eye(4)


@dataclass(frozen=True)
class DHTable:
    """A DH chain: ``joints`` (DH rows 1..n), ``convention``, fixed ``base`` and ``tool``.

    ``convention`` is stored normalised ("classic" or "modified"; see CONVENTIONS).
    ``base`` (4x4, default identity) places DH frame 0 in the world; ``tool``
    (4x4, default identity) is the fixed transform from DH frame n to the end effector:

        frame_0 = base,  frame_i = frame_{i-1} A_i(q_i),  end_effector = frame_n tool.
    """

    name: str
    convention: str
    joints: tuple[DHJoint, ...]
    tool: np.ndarray = field(default_factory=_identity)
    base: np.ndarray = field(default_factory=_identity)
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise DHError(f"DH table: field 'name' must be a non-empty string, got {self.name!r}")
        where = f"DH table {self.name!r}"
        key = self.convention.lower() if isinstance(self.convention, str) else self.convention
        if key not in CONVENTIONS:
            raise DHError(
                f"{where}: field 'convention': unknown convention {self.convention!r}; "
                f"valid conventions: {', '.join(CONVENTIONS)}"
            )
        object.__setattr__(self, "convention", CONVENTIONS[key])
        if isinstance(self.joints, (str, bytes, Mapping)) or not isinstance(self.joints, Iterable):
            raise DHError(f"{where}: field 'joints' must be a sequence of DHJoint, got {type(self.joints).__name__}")
        joints = tuple(self.joints)
        if not joints:
            raise DHError(f"{where}: needs at least one joint")
        for joint in joints:
            if not isinstance(joint, DHJoint):
                raise DHError(f"{where}: joints must be DHJoint, got {type(joint).__name__}")
        object.__setattr__(self, "joints", joints)
        names = [j.name for j in joints]
        reserved = set(_generated_names(len(joints)))
        for i, name in enumerate(names, start=1):
            if names.index(name) != i - 1:
                raise DHError(f"{where}: joint {i}: duplicate joint name {name!r}")
            if name in reserved:
                raise DHError(f"{where}: joint {i}: name {name!r} is reserved for a generated URDF link or joint")
        object.__setattr__(self, "tool", _check_transform(self.tool, f"{where}: field 'tool'"))
        object.__setattr__(self, "base", _check_transform(self.base, f"{where}: field 'base'"))
        if not isinstance(self.description, str):
            raise DHError(f"{where}: field 'description' must be a string")

    # numpy arrays need an explicit equality; hash follows it
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DHTable):
            return NotImplemented
        return (
            (self.name, self.convention, self.joints, self.description)
            == (other.name, other.convention, other.joints, other.description)
            and np.array_equal(self.tool, other.tool)
            and np.array_equal(self.base, other.base)
        )

    def __hash__(self) -> int:
        return hash((self.name, self.convention, self.joints, self.tool.tobytes(), self.base.tobytes()))

    @property
    def n(self) -> int:
        """Number of joints (= DH rows = nq)."""
        return len(self.joints)

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def frame_names(self) -> tuple[str, ...]:
        """URDF link names of frames(q): base_link, link_1 .. link_n, end_effector."""
        return ("base_link", *(f"link_{i}" for i in range(1, self.n + 1)), "end_effector")

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits (rad or m), shape (n,)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits (rad or m), shape (n,)."""
        return np.array([j.upper for j in self.joints])

    def _q(self, q: Any) -> np.ndarray:
        try:
            q = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"q must be {self.n} numbers, got {q!r}") from None
        if q.shape != (self.n,):
            raise InvalidInputError(f"q must have shape ({self.n},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise InvalidInputError(f"q must be finite, got {q.tolist()}")
        return q

    def frames(self, q: Any) -> list[np.ndarray]:
        """World placements at q: [frame_0, frame_1, ..., frame_n, end_effector] (n + 2 4x4 arrays).

        frame_0 = base, frame_i = frame_{i-1} @ A_i(q_i), end_effector = frame_n @ tool;
        they are the URDF links named by ``frame_names``.
        """
        q = self._q(q)
        A = dh_classic if self.convention == "classic" else dh_modified
        out = [self.base.copy()]
        for joint, qi in zip(self.joints, q):
            out.append(out[-1] @ A(*joint.values(float(qi))))  # frame_i = frame_{i-1} A_i
        out.append(out[-1] @ self.tool)  # end effector = frame_n tool
        return out

    def transform(self, q: Any) -> np.ndarray:
        """End-effector pose at q: base @ A_1 ... A_n @ tool (4x4; m)."""
        return self.frames(q)[-1]


def _generated_names(n: int) -> list[str]:
    """Link and fixed-joint names dh_to_urdf makes for n joints (a table's joint may not use them)."""
    names = ["world", "base_link", "base_link_fixed", "end_effector", "end_effector_fixed"]
    for i in range(1, n + 1):
        names += [f"link_{i}", f"link_{i}_proximal", f"link_{i}_fixed"]
    return names


# --------------------------------------------------------------------- expressions

_FUNCTIONS: dict[str, Callable[[float], float]] = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "sqrt": math.sqrt,
    "radians": math.radians,
    "degrees": math.degrees,
}
_CONSTANTS: dict[str, float] = {"pi": math.pi}
_BINARY: dict[type, Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: math.pow,  # float power: no huge ints, no complex results
}
_UNARY: dict[type, Callable[[float], float]] = {ast.USub: operator.neg, ast.UAdd: operator.pos}


def evaluate_expression(text: str, names: Mapping[str, float] | None = None) -> float:
    """Value of an arithmetic expression such as ``"-(D3 + sin(pi/6)/sin(pi/3)*D4)"``.

    Allowed: numbers, ``pi``, the given ``names``, + - * / ** (binary), unary - +,
    parentheses, and calls of sin cos tan sqrt radians degrees. Anything else
    (attributes, other calls, subscripts, strings, ...) raises DHError; so does a
    result that is not a finite float.
    """
    if not isinstance(text, str):
        raise InvalidInputError(f"evaluate_expression: text must be a str, got {type(text).__name__}")
    if names is not None and not isinstance(names, Mapping):
        raise InvalidInputError(f"evaluate_expression: names must be a mapping {{name: number}}, got {names!r}")
    for key, value in (names or {}).items():
        if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise InvalidInputError(f"evaluate_expression: names[{key!r}] must be a number, got {value!r}")
    variables = {**_CONSTANTS, **(names or {})}
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise DHError(f"bad expression {text!r}: not a valid arithmetic expression") from None

    def walk(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise DHError(f"bad expression {text!r}: constant {node.value!r} is not a number")
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id not in variables:
                raise DHError(
                    f"bad expression {text!r}: unknown name {node.id!r}; "
                    f"known names: {', '.join(variables)}"
                )
            return variables[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _BINARY[type(node.op)](walk(node.left), walk(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](walk(node.operand))
        if isinstance(node, ast.Call):
            fname = node.func.id if isinstance(node.func, ast.Name) else None
            if fname not in _FUNCTIONS or node.keywords or len(node.args) != 1:
                shown = fname if fname else ast.unparse(node.func)
                raise DHError(
                    f"bad expression {text!r}: call of {shown!r} is not allowed; "
                    f"allowed functions (one argument): {', '.join(_FUNCTIONS)}"
                )
            return _FUNCTIONS[fname](walk(node.args[0]))
        raise DHError(f"bad expression {text!r}: {type(node).__name__} is not allowed")

    try:
        value = walk(tree)
    except (ArithmeticError, ValueError, RecursionError) as err:
        if isinstance(err, DHError):
            raise
        raise DHError(f"bad expression {text!r}: cannot be evaluated ({err})") from None
    if not math.isfinite(value):
        raise DHError(f"bad expression {text!r}: value {value!r} is not finite")
    return value


def _number(value: Any, names: Mapping[str, float], where: str) -> float:
    """A TOML value (number or expression string) as a finite float, or DHError at `where`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise DHError(f"{where}: expected a number or an expression string, got {value!r}")
    if isinstance(value, str):
        try:
            return evaluate_expression(value, names)
        except DHError as err:
            raise DHError(f"{where}: {err}") from None
    if not math.isfinite(value):
        raise DHError(f"{where}: value {value!r} is not finite")
    return float(value)


# ---------------------------------------------------------------------------- TOML

_TOP_KEYS = ("name", "convention", "description", "parameters", "tool", "base", "joint")
_JOINT_KEYS = ("name", "type", "alpha", "a", "d", "theta", "offset", "lower", "upper", "effort", "velocity")
_TRANSFORM_KEYS = ("xyz", "rpy", "matrix")


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise DHError(f"{where}: unknown field {key!r}; valid fields: {', '.join(allowed)}")


def _parse_transform(raw: Any, names: Mapping[str, float], where: str) -> np.ndarray:
    """[tool] / [base]: xyz and rpy (URDF: Trans(xyz) Rz(y) Ry(p) Rx(r)), or a 4x4 `matrix`."""
    if not isinstance(raw, dict):
        raise DHError(f"{where}: must be a table with xyz/rpy or matrix")
    _check_keys(raw, _TRANSFORM_KEYS, where)
    if "matrix" in raw:
        if "xyz" in raw or "rpy" in raw:
            raise DHError(f"{where}: give either 'matrix' or 'xyz'/'rpy', not both")
        rows = raw["matrix"]
        if not isinstance(rows, list) or len(rows) != 4 or any(not isinstance(r, list) or len(r) != 4 for r in rows):
            raise DHError(f"{where}: field 'matrix' must be 4 rows of 4 numbers")
        T = [
            [_number(v, names, f"{where}: field 'matrix'[{r}][{c}]") for c, v in enumerate(row)]
            for r, row in enumerate(rows)
        ]
        return _check_transform(T, where)
    vectors = []
    for key in ("xyz", "rpy"):
        vec = raw.get(key, [0.0, 0.0, 0.0])
        if not isinstance(vec, list) or len(vec) != 3:
            raise DHError(f"{where}: field {key!r} must be a list of 3 numbers, got {vec!r}")
        vectors.append([_number(v, names, f"{where}: field {key!r}[{k}]") for k, v in enumerate(vec)])
    return _check_transform(xyz_rpy_to_matrix(*vectors), where)


def _parse_joint(raw: Any, index: int, names: Mapping[str, float], source: str) -> DHJoint:
    where = f"{source}: joint {index}"
    if not isinstance(raw, dict):
        raise DHError(f"{where}: each [[joint]] must be a table")
    name = raw.get("name", f"joint_{index}")  # default name: joint_i
    if isinstance(name, str):
        where += f" ({name!r})"
    _check_keys(raw, _JOINT_KEYS, where)
    jtype = raw.get("type", "revolute")
    if jtype not in JOINT_TYPES:
        raise DHError(f"{where}: field 'type': unknown joint type {jtype!r}; valid types: {', '.join(JOINT_TYPES)}")
    if jtype == "revolute" and ("lower" in raw) != ("upper" in raw):
        given, missing = ("lower", "upper") if "lower" in raw else ("upper", "lower")
        raise DHError(
            f"{where}: field {given!r} without {missing!r}: give both, or neither "
            f"(a revolute joint without limits turns freely, in [-2 pi, 2 pi])"
        )
    required = ["alpha", "a"] + (["d"] if jtype == "revolute" else ["lower", "upper"])
    for key in required:
        if key not in raw:
            why = " (a prismatic joint needs limits, in m)" if key in ("lower", "upper") else ""
            raise DHError(f"{where}: missing field {key!r}{why} (required: {', '.join(required)})")
    if not isinstance(name, str):
        raise DHError(f"{where}: field 'name' must be a string, got {name!r}")
    defaults = {"d": 0.0, "theta": 0.0, "offset": 0.0, "effort": 100.0, "velocity": 1.0,
                "lower": FREE_LIMITS[0], "upper": FREE_LIMITS[1]}  # limits: revolute only (checked above)
    values = {
        key: _number(raw.get(key, defaults.get(key)), names, f"{where}: field {key!r}")
        for key in _JOINT_KEYS[2:]
    }
    try:
        return DHJoint(name=name, type=jtype, **values)
    except DHError as err:
        raise DHError(f"{where}: {err}") from None


def parse_dh(text: str, source: str = "<string>") -> DHTable:
    """A DHTable from TOML text (format in the module docstring); errors are DHError naming `source`."""
    if not isinstance(text, str):
        raise InvalidInputError(f"parse_dh: text must be a str (TOML text), got {type(text).__name__}")
    if not isinstance(source, str):
        raise InvalidInputError(f"parse_dh: source must be a str, got {type(source).__name__}")
    if text.lstrip("\ufeff \t\r\n").startswith("<"):
        raise DHError(f"{source}: this is XML (a URDF?), not a DH table in TOML: load a URDF with kinik.load or kinik.load_urdf")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise DHError(f"{source}: bad TOML syntax: {err}") from None
    _check_keys(data, _TOP_KEYS, source)
    for key in ("name", "convention", "joint"):
        if key not in data:
            raise DHError(f"{source}: missing field {key!r}")
    for key in ("name", "convention", "description"):
        if key in data and not isinstance(data[key], str):
            raise DHError(f"{source}: field {key!r} must be a string, got {data[key]!r}")
    convention = data["convention"].lower()
    if convention not in CONVENTIONS:
        raise DHError(
            f"{source}: field 'convention': unknown convention {data['convention']!r}; "
            f"valid conventions: {', '.join(CONVENTIONS)}"
        )

    names: dict[str, float] = {}
    raw_parameters = data.get("parameters", {})
    if not isinstance(raw_parameters, dict):
        raise DHError(f"{source}: [parameters] must be a table")
    for pname, raw in raw_parameters.items():
        where = f"{source}: parameter {pname!r}"
        if not pname.isidentifier() or pname in _CONSTANTS or pname in _FUNCTIONS:
            raise DHError(f"{where}: not a valid parameter name (an identifier other than pi or a function name)")
        names[pname] = _number(raw, names, where)  # may use the parameters above it

    joints_raw = data["joint"]
    if not isinstance(joints_raw, list) or not joints_raw:
        raise DHError(f"{source}: field 'joint' must be a non-empty array of tables ([[joint]])")
    joints = tuple(_parse_joint(raw, i, names, source) for i, raw in enumerate(joints_raw, start=1))

    extra = {}
    for key in ("tool", "base"):
        if key in data:
            extra[key] = _parse_transform(data[key], names, f"{source}: [{key}]")
    try:
        return DHTable(
            name=data["name"],
            convention=convention,
            joints=joints,
            description=data.get("description", ""),
            **extra,
        )
    except DHError as err:
        raise DHError(f"{source}: {err}") from None


def load_dh(path: str | Path) -> DHTable:
    """Read a DH table TOML file (UTF-8, as TOML requires); a missing file raises RobotFileNotFoundError."""
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidInputError(f"load_dh: path must be a str or os.PathLike, got {type(path).__name__}")
    path = Path(path)
    if not path.is_file():
        raise RobotFileNotFoundError(f"DH table file not found: {str(path)!r}" + (" (it is a folder)" if path.is_dir() else ""))
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DHError(f"{path}: cannot read it: {err.strerror or err}") from None
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark is tolerated
    except UnicodeDecodeError as err:
        raise DHError(
            f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}); a DH table is a TOML "
            "file, and TOML files are UTF-8: save it as UTF-8"
        ) from None
    return parse_dh(text, source=str(path))


def _check_table(function: str, table: Any) -> None:
    if not isinstance(table, DHTable):
        raise InvalidInputError(f"{function}: table must be a DHTable, got {type(table).__name__}")


def _check_path(function: str, path: Any) -> None:
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidInputError(f"{function}: path must be a str or os.PathLike, got {type(path).__name__}")


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _f(x: float) -> str:
    """repr of a float (round-trips exactly); -0.0 written as 0.0."""
    return repr(float(x) + 0.0)


def _dump_transform(key: str, T: np.ndarray) -> list[str]:
    """TOML lines of a [tool]/[base] table: xyz/rpy when they reproduce T exactly, else the matrix."""
    if np.array_equal(T, np.eye(4)):
        return []
    xyz, rpy = matrix_to_xyz_rpy(T)
    lines = ["", f"[{key}]"]
    if np.array_equal(xyz_rpy_to_matrix(xyz, rpy), T):
        lines.append(f"xyz = [{', '.join(map(_f, xyz))}]")
        lines.append(f"rpy = [{', '.join(map(_f, rpy))}]")
    else:
        rows = ", ".join("[" + ", ".join(map(_f, row)) + "]" for row in T)
        lines.append(f"matrix = [{rows}]")
    return lines


def dump_dh(table: DHTable) -> str:
    """TOML text of `table`; parse_dh reads it back to an equal table (floats via repr)."""
    _check_table("dump_dh", table)
    lines = [
        f"name = {_toml_string(table.name)}",
        f"convention = {_toml_string(table.convention)}",
    ]
    if table.description:
        lines.append(f"description = {_toml_string(table.description)}")
    lines += _dump_transform("base", table.base)
    lines += _dump_transform("tool", table.tool)
    for j in table.joints:
        lines += ["", "[[joint]]", f"name = {_toml_string(j.name)}", f"type = {_toml_string(j.type)}"]
        lines += [f"{key} = {_f(getattr(j, key))}" for key in _JOINT_KEYS[2:]]
    return "\n".join(lines) + "\n"


def save_dh(table: DHTable, path: str | Path) -> None:
    """Write dump_dh(table) to `path` (UTF-8, '\\n' line ends)."""
    _check_table("save_dh", table)
    _check_path("save_dh", path)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(dump_dh(table))


# ---------------------------------------------------------------------------- URDF

_MATERIALS = {  # name -> rgba
    "kinik_base": "0.25 0.25 0.28 1.0",
    "kinik_link": "0.55 0.62 0.75 1.0",
    "kinik_joint": "0.95 0.55 0.15 1.0",
    "kinik_tool": "0.2 0.75 0.3 1.0",
}
_MASS = 0.01  # kg, every link: Pinocchio and simulators want an inertia
_INERTIA = 1e-5  # kg m^2, ~ a 1 cm-radius solid sphere scaled up


def _origin(parent: ET.Element, xyz: Iterable[float], rpy: Iterable[float]) -> None:
    ET.SubElement(parent, "origin", xyz=" ".join(map(_f, xyz)), rpy=" ".join(map(_f, rpy)))


class _URDFWriter:
    """Builds the <robot> element link by link; sizes of the visual markers scale with the arm."""

    def __init__(self, table: DHTable) -> None:
        self.table = table
        self.robot = ET.Element("robot", name=table.name)
        reach = sum(abs(j.a) + abs(j.d) + abs(j.offset if j.type == "prismatic" else 0.0) for j in table.joints)
        reach += float(np.linalg.norm(table.tool[:3, 3]))
        self.radius = min(0.02, max(0.001, 0.03 * reach))  # m, cylinder radius of a link segment

    def material(self, name: str) -> None:
        mat = ET.SubElement(self.robot, "material", name=name)
        ET.SubElement(mat, "color", rgba=_MATERIALS[name])

    def link(self, name: str, inertial: bool = True) -> ET.Element:
        link = ET.SubElement(self.robot, "link", name=name)
        if inertial:
            el = ET.SubElement(link, "inertial")
            ET.SubElement(el, "mass", value=_f(_MASS))
            _origin(el, (0, 0, 0), (0, 0, 0))
            inertia = _f(_INERTIA)
            ET.SubElement(el, "inertia", ixx=inertia, ixy="0.0", ixz="0.0", iyy=inertia, iyz="0.0", izz=inertia)
        return link

    def shape(self, link: ET.Element, xyz, rpy, kind: str, material: str, collision: dict | None = None,
              **size: float) -> None:
        """The geometry as a <visual> (with `material`) and a <collision> of `link` (of other sizes if given)."""
        for tag, sizes in (("visual", size), ("collision", collision or size)):
            el = ET.SubElement(link, tag)
            _origin(el, xyz, rpy)
            ET.SubElement(ET.SubElement(el, "geometry"), kind, **{k: _f(v) for k, v in sizes.items()})
            if tag == "visual":
                ET.SubElement(el, "material", name=material)

    def sphere(self, link: ET.Element, radius: float, material: str) -> None:
        # (the joint marker is drawn larger than the links; as a collision body it is as thick as they are)
        self.shape(link, (0, 0, 0), (0, 0, 0), "sphere", material, collision={"radius": min(radius, self.radius)},
                   radius=radius)

    def pedestal(self, link: ET.Element) -> None:
        """A flat disc just below the link origin (the robot's base)."""
        self.shape(link, (0, 0, -0.5 * self.radius), (0, 0, 0), "cylinder", "kinik_base", radius=3 * self.radius,
                   length=self.radius)

    def segment(self, link: ET.Element, start: Sequence[float], end: Sequence[float]) -> None:
        """A cylinder from `start` to `end` (link coordinates, m); none if they coincide."""
        u = np.subtract(end, start, dtype=float)
        length = float(np.linalg.norm(u))
        if length < 1e-9:
            return
        # URDF cylinders lie along local z: Rz(yaw) Ry(pitch) e_z = u / |u|
        pitch = math.atan2(math.hypot(u[0], u[1]), u[2])  # pitch = angle between z and u
        yaw = math.atan2(u[1], u[0])  # yaw = azimuth of u
        self.shape(link, (np.add(start, end) / 2).tolist(), (0.0, pitch, yaw), "cylinder", "kinik_link",
                   radius=self.radius, length=length)

    def joint(self, name: str, jtype: str, parent: str, child: str, origin: Any) -> ET.Element:
        """A <joint>; `origin` is (xyz, rpy) or a 4x4 transform."""
        joint = ET.SubElement(self.robot, "joint", name=name, type=jtype)
        xyz, rpy = origin if isinstance(origin, tuple) else matrix_to_xyz_rpy(origin)
        _origin(joint, xyz, rpy)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        return joint

    def actuated(self, dh: DHJoint, parent: str, child: str, origin: Any) -> None:
        joint = self.joint(dh.name, dh.type, parent, child, origin)
        ET.SubElement(joint, "axis", xyz="0.0 0.0 1.0")
        limits = {key: _f(getattr(dh, key)) for key in ("lower", "upper", "effort", "velocity")}
        ET.SubElement(joint, "limit", **limits)


def dh_to_urdf(table: DHTable) -> str:
    """URDF text of `table`: link ``link_i`` is DH frame i exactly, for every q.

    Links: ``base_link`` (DH frame 0), ``link_1`` .. ``link_n`` (DH frames), and the fixed
    ``end_effector`` (frame n @ tool). A non-identity ``base`` adds a root link ``world``
    with fixed joint ``base_link_fixed``. Actuated joints carry the table's names, axis z,
    limits in q units; offsets are baked into the joint origins, so the URDF q is the
    table's q.

    classic: joint i turns about z_{i-1}, so it moves an intermediate link
    ``link_i_proximal`` (on the axis, at frame i-1's origin)::

        joint i origin Rz(theta_c), motion Rz(q) or Tz(q),
        fixed joint ``link_i_fixed``: link_i_proximal -> link_i, origin Tz(d_c) Tx(a) Rx(alpha),

    where revolute: theta_c = offset, d_c = d; prismatic: theta_c = theta, d_c = offset
    (Rz(q + offset) = Rz(offset) Rz(q); Tz commutes with Tz).
    modified: joint i turns about z_i: joint i goes straight from link_{i-1} to link_i with
    origin Rx(alpha) Tx(a) Rz(theta_c) Tz(d_c).

    Geometry, each shape both a visual and a collision element: a sphere at each actuated
    joint (as a collision element no thicker than the links), a cylinder along each non-zero
    offset (the DH a and d segments, and the tool). Every link but ``world`` has a small
    inertial. The output is deterministic (floats written with repr).
    """
    _check_table("dh_to_urdf", table)
    w = _URDFWriter(table)
    w.robot.append(ET.Comment(
        f" generated by kinik.dh.dh_to_urdf from the {table.convention} DH table {table.name!r}; do not edit "
    ))
    for name in _MATERIALS:
        w.material(name)
    if not np.array_equal(table.base, np.eye(4)):
        w.link("world", inertial=False)
        base_link = w.link("base_link")
        w.joint("base_link_fixed", "fixed", "world", "base_link", table.base)
    else:
        base_link = w.link("base_link")
    w.pedestal(base_link)

    parent, parent_el = "base_link", base_link
    for i, j in enumerate(table.joints, start=1):
        theta_c, d_c = (j.offset, j.d) if j.type == "revolute" else (j.theta, j.offset)
        link_i = f"link_{i}"
        if table.convention == "classic":
            proximal = w.link(f"{link_i}_proximal")
            w.sphere(proximal, 1.75 * w.radius, "kinik_joint")
            w.actuated(j, parent, f"{link_i}_proximal", ((0.0, 0.0, 0.0), (0.0, 0.0, theta_c)))  # Rz(theta_c)
            w.segment(proximal, (0, 0, 0), (0, 0, d_c))  # along z_{i-1}: the d segment
            w.segment(proximal, (0, 0, d_c), (j.a, 0, d_c))  # along x_i: the a segment
            child_el = w.link(link_i)
            fixed_part = ((j.a, 0.0, d_c), (j.alpha, 0.0, 0.0))  # Tz(d_c) Tx(a) Rx(alpha): xyz (a, 0, d_c), rpy (alpha, 0, 0)
            w.joint(f"{link_i}_fixed", "fixed", f"{link_i}_proximal", link_i, fixed_part)
        else:
            ca, sa = math.cos(j.alpha), math.sin(j.alpha)
            w.segment(parent_el, (0, 0, 0), (j.a, 0, 0))  # along x_{i-1}: the a segment
            w.segment(parent_el, (j.a, 0, 0), (j.a, -sa * d_c, ca * d_c))  # along z_i: the d segment
            child_el = w.link(link_i)
            w.sphere(child_el, 1.75 * w.radius, "kinik_joint")
            origin = dh_modified(j.alpha, j.a, d_c, theta_c)  # Rx(alpha) Tx(a) Rz(theta_c) Tz(d_c)
            w.actuated(j, parent, link_i, origin)
        parent, parent_el = link_i, child_el

    w.segment(parent_el, (0, 0, 0), table.tool[:3, 3])
    tool_el = w.link("end_effector")
    w.sphere(tool_el, w.radius, "kinik_tool")
    w.joint("end_effector_fixed", "fixed", parent, "end_effector", table.tool)

    ET.indent(w.robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(w.robot, encoding="unicode") + "\n"


def write_urdf(table: DHTable, path: str | Path) -> None:
    """Write dh_to_urdf(table) to `path` (UTF-8, '\\n' line ends)."""
    _check_table("write_urdf", table)
    _check_path("write_urdf", path)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(dh_to_urdf(table))
