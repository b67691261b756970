"""Loading robots: kinik's own (robots/), example-robot-data's by name, any URDF file.

    robot = kinik.load("kinova_j2n6s300")        # the papers' arm, from its DH table
    robot = kinik.load("panda")                  # example-robot-data, meshes resolved
    robot = kinik.load_urdf("arm.urdf", ee="tool0", package_dirs=["..."])
"""

from __future__ import annotations

import math
import numbers
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import pinocchio as pin

from .errors import InvalidInputError, RobotFileNotFoundError, UnknownNameError, URDFError, known_options
from .packages import default_package_dirs as _default_package_dirs, erd_share_dir
from .urdfdom import with_urdfdom_messages as _with_urdfdom_messages
from .robot import Robot

if TYPE_CHECKING:
    from .dh import DHTable

__all__ = [
    "load",
    "load_urdf",
    "load_urdf_string",
    "available_robots",
    "robots_dir",
    "erd_share_dir",
    "MAX_DEPTH",
    "MAX_DOF",
]

#: Deepest kinematic chain accepted, in joints from the root link to the farthest leaf.
#: Pinocchio's URDF parser recurses once per link, so a chain deep enough overflows the stack
#: and crashes the process (bench/results/design_measurements.md: where); this leaves a margin
#: (threads with a smaller stack than the main thread's have less).
MAX_DEPTH = 1000

#: Most degrees of freedom accepted (nv: 1 per revolute, continuous or prismatic joint,
#: 3 per planar, 6 per floating). Pinocchio's Data grows as nv^3 (bench/results/design_measurements.md).
#: The largest example-robot-data robots have about 50.
MAX_DOF = 200


@dataclass(frozen=True)
class _ERDRobot:
    """An example-robot-data robot: its URDF under robots/, end effector, joints locked at load."""

    urdf: str
    ee: str
    lock: dict = field(default_factory=dict)  # e.g. the Panda's fingers: not part of the arm
    srdf: str | None = None  # the SRDF whose disable_collisions prune the self-collision pairs


#: example-robot-data arms known by name (the grippers' joints are locked open/closed)
ERD_ROBOTS = {
    "panda": _ERDRobot("panda_description/urdf/panda.urdf", "panda_hand_tcp",
                       {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}, srdf="panda_description/srdf/panda.srdf"),
    "kinova": _ERDRobot("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", srdf="kinova_description/srdf/kinova.srdf"),
    "ur3": _ERDRobot("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": _ERDRobot("ur_description/urdf/ur5_robot.urdf", "tool0", srdf="ur_description/srdf/ur5.srdf"),
    "ur10": _ERDRobot("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "xarm7": _ERDRobot("xarm_description/urdf/xarm7.urdf", "link_eef", srdf="xarm_description/srdf/xarm7.srdf"),
    "z1": _ERDRobot("z1_description/urdf/z1.urdf", "gripperStator", {"jointGripper": 0.0}, srdf="z1_description/srdf/z1.srdf"),
    "so101": _ERDRobot("so_arm_description/urdf/so101.urdf", "gripper_frame_link", {"gripper": 0.0}),
}

#: kinik's own robots (robots/NAME.urdf) and their end-effector frames
BUILTIN_EE = {"kinova_j2n6s300": "end_effector"}


def robots_dir() -> Path:
    """The folder of kinik's own robot descriptions (installed as kinik/robots, or robots/ in a checkout)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "robots", here.parent / "robots"):
        if candidate.is_dir():
            return candidate
    raise RobotFileNotFoundError(f"kinik's robots folder is missing (looked in {here / 'robots'}); reinstall kinik")


def available_robots() -> list[str]:
    """The names `load` knows: kinik's own robots, then example-robot-data's."""
    own = sorted(p.stem for p in robots_dir().glob("*.urdf"))
    return own + sorted(ERD_ROBOTS)


@known_options("kinik.load option")
def load(name: "str | os.PathLike | DHTable", ee: str | None = None, *, lock: Mapping[str, float] | None = None) -> Robot:
    """A robot by name (see `available_robots`), from a path to a URDF or DH TOML file, or from a `DHTable`.

    lock: {joint name: value (rad or m)} joints fixed at load, as for `load_urdf` (a named robot's own locks,
    such as the Panda's fingers, stay; a joint given here takes the value given).

    A path is read by its content, whatever its extension (``arm.URDF``, ``K.TOML``, ``arm``):
    text starting with ``<`` (after a byte-order mark and white space) is a URDF, anything
    else a DH table in TOML (format: `kinik.dh`). A DH robot's default end effector is the
    table's ``end_effector`` frame (the tool).
    """
    from .dh import DHTable

    _check_optional_str(ee, "ee")
    lock = _check_lock(lock)
    if isinstance(name, DHTable):
        return _load_dh_table(name, ee, f"DH table {name.name!r}", lock)
    if not isinstance(name, (str, os.PathLike)):
        raise UnknownNameError(
            "robot", name, available_robots(), "give a robot name, a path to a URDF or DH TOML file, or a DHTable"
        )
    path = Path(name)
    if path.is_file():  # a folder named like a robot is not a path
        return _load_dh_file(path, ee, lock) if _looks_like_toml(path) else load_urdf(path, ee=ee, lock=lock)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return _load_dh_file(path, ee, lock)  # says the file does not exist
    if suffix in (".urdf", ".xml"):
        return load_urdf(path, ee=ee, lock=lock)
    if not isinstance(name, str):
        raise UnknownNameError("robot", name, available_robots(), f"and there is no file {str(path)!r}")
    own = robots_dir() / f"{name}.urdf"
    if own.is_file():
        return load_urdf(own, ee=ee or BUILTIN_EE.get(name), name=name, lock=lock)
    if name in ERD_ROBOTS:
        spec = ERD_ROBOTS[name]
        share = erd_share_dir()
        robots = share / "example-robot-data" / "robots"
        return load_urdf(robots / spec.urdf, ee=ee or spec.ee, package_dirs=[share], name=name,
                         lock={**spec.lock, **lock}, srdf=robots / spec.srdf if spec.srdf else None)
    raise UnknownNameError("robot", name, available_robots(), "or give a path to a URDF or DH TOML file")


def _looks_like_toml(path: Path) -> bool:
    """True unless the file's first non-blank character (after a UTF-8 byte-order mark) is '<' (XML)."""
    with open(path, "rb") as fh:
        start = fh.read(4096)
    start = start.removeprefix(b"\xef\xbb\xbf").lstrip()
    if start.startswith(b"<"):
        return False
    if start.startswith((b"\xff\xfe", b"\xfe\xff")):  # UTF-16: XML may be written so, TOML may not
        return False
    return True


def _load_dh_file(path: Path, ee: str | None, lock: dict[str, float]) -> Robot:
    from .dh import load_dh  # dh is light, but only needed here

    return _load_dh_table(load_dh(path), ee, str(path), lock)


def _load_dh_table(table: "DHTable", ee: str | None, source: str, lock: dict[str, float]) -> Robot:
    from .dh import dh_to_urdf

    return load_urdf_string(dh_to_urdf(table), ee=ee or "end_effector", name=table.name, source=source, lock=lock)


@known_options("kinik.load_urdf option")
def load_urdf(
    path: str | os.PathLike,
    ee: str | None = None,
    package_dirs: Sequence[str | os.PathLike] | str | os.PathLike | None = None,
    name: str | None = None,
    lock: Mapping[str, float] | None = None,
    srdf: str | os.PathLike | None = None,
) -> Robot:
    """A Robot from a URDF file.

    ee: end-effector frame; default: the last link of the longest kinematic chain.
    package_dirs: folders (or one folder) that resolve `package://` mesh paths; the file's
    own folder, its parents and example-robot-data's share folder are always tried.
    lock: {joint name: value (rad or m)} joints fixed at load (`Robot.lock`); the one way
    to load a URDF with mimic joints: lock each follower and its leader, at values that
    satisfy follower = multiplier * leader + offset.
    srdf: an SRDF file (MoveIt's format) whose `disable_collisions` prune the self-collision pairs.
    Errors say which check failed: no such file, not UTF-8 (the byte offset), not XML, not a
    valid robot (with the reason Pinocchio's URDF parser gives), a kinematic cycle or a second
    parent (naming the joint), a joint missing from the model Pinocchio built, a chain deeper
    than MAX_DEPTH or with more than MAX_DOF degrees of freedom, a mimic joint, a zero axis,
    lower > upper. An <axis> without xyz is URDF's default, (1, 0, 0).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidInputError(f"load_urdf: path must be a str or os.PathLike, got {type(path).__name__}")
    _check_optional_str(ee, "ee")
    _check_optional_str(name, "name")
    lock = _check_lock(lock)
    if isinstance(package_dirs, (str, os.PathLike)):
        package_dirs = [package_dirs]
    if package_dirs is not None and (
        not isinstance(package_dirs, Sequence) or not all(isinstance(d, (str, os.PathLike)) for d in package_dirs)
    ):
        raise InvalidInputError(f"load_urdf: package_dirs must be a list of folder paths, got {package_dirs!r}")
    path = Path(path)
    if not path.is_file():
        raise RobotFileNotFoundError(f"URDF file {str(path)!r} does not exist" + (" (it is a folder)" if path.is_dir() else ""))
    srdf_text = None
    if srdf is not None:
        if not isinstance(srdf, (str, os.PathLike)) or not Path(srdf).is_file():
            raise RobotFileNotFoundError(f"load_urdf: SRDF file {srdf!r} does not exist")
        srdf_text = _decode(Path(srdf).read_bytes(), str(srdf))
    text = _decode(path.read_bytes(), str(path))
    text, joints = _check_urdf_xml(text, str(path), lock)
    # (the model from the text read and checked, not from the file again: the two cannot differ)
    model = _with_urdfdom_messages(lambda: pin.buildModelFromXML(text), str(path))
    _check_model(model, joints, str(path))
    dirs = [str(d) for d in (package_dirs or [])] + _default_package_dirs(path)

    def geometry():
        try:
            visual = pin.buildGeomFromUrdf(model, str(path), pin.VISUAL, package_dirs=dirs)
            collision = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION, package_dirs=dirs)
        except ValueError as err:
            raise URDFError(f"{path}: {err}; pass package_dirs=[the folder that holds the package] to load_urdf") from None
        return visual, collision

    robot = Robot(model, ee=ee, name=name or path.stem, source=str(path), urdf=text, geometry_loader=geometry,
                  srdf=srdf_text, package_dirs=dirs)
    return _locked(robot, lock)


@known_options("kinik.load_urdf_string option")
def load_urdf_string(
    text: str,
    ee: str | None = None,
    name: str | None = None,
    source: str | None = None,
    lock: Mapping[str, float] | None = None,
) -> Robot:
    """A Robot from URDF text (primitive geometry only; meshes need a file and `load_urdf`).

    ee, lock: as for `load_urdf`; name: the robot's name (default: the URDF's);
    source: what error messages and `Robot.source` call the text.
    """
    if not isinstance(text, str):
        raise InvalidInputError(f"load_urdf_string: text must be a str (URDF XML), got {type(text).__name__}")
    _check_optional_str(ee, "ee")
    _check_optional_str(name, "name")
    _check_optional_str(source, "source")
    lock = _check_lock(lock)
    where = source or "URDF text"
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as err:  # (a lone surrogate, e.g. from bytes decoded with errors="surrogateescape")
        raise URDFError(f"{where}: character {err.start} ({text[err.start]!r}) cannot be written as UTF-8, which "
                        "Pinocchio reads names in; decode the file as UTF-8") from None
    text, joints = _check_urdf_xml(text, where, lock)
    model = _with_urdfdom_messages(lambda: pin.buildModelFromXML(text), where)
    _check_model(model, joints, where)

    def geometry():
        return (pin.buildGeomFromUrdfString(model, text, pin.VISUAL),
                pin.buildGeomFromUrdfString(model, text, pin.COLLISION))

    robot = Robot(model, ee=ee, name=name or model.name, source=source, urdf=text, geometry_loader=geometry)
    return _locked(robot, lock)


def _decode(data: bytes, where: str) -> str:
    """A URDF file's bytes as text: UTF-8 (a byte-order mark dropped), else URDFError naming the byte offset."""
    bom = 3 if data.startswith(b"\xef\xbb\xbf") else 0
    try:
        return data[bom:].decode("utf-8")
    except UnicodeDecodeError as err:
        at = bom + err.start
        line = data.count(b"\n", 0, at) + 1
        hint = " (it looks like UTF-16)" if data.startswith((b"\xff\xfe", b"\xfe\xff")) else ""
        raise URDFError(f"{where} is not UTF-8 text{hint}: byte offset {at} (line {line}) holds "
                        f"{data[at:at + err.end - err.start]!r}, {err.reason}; save the file as UTF-8") from None


def _check_model(model: pin.Model, joints: list[str], where: str) -> None:
    """Every joint of the URDF is in the model Pinocchio built (urdfdom leaves out, silently, what the
    tree from the root link does not reach): a movable joint as a joint, a fixed one as a frame."""
    built = {f.name for f in model.frames if f.type in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)}
    missing = [j for j in joints if j not in built]
    if missing:
        raise URDFError(f"{where} is not a valid robot: joint(s) {', '.join(map(repr, missing))} are not in the model "
                        "Pinocchio built from it (not reached from the root link: a detached part or a kinematic "
                        "cycle)")


def _check_optional_str(value: object, what: str) -> None:
    if value is not None and not isinstance(value, str):
        raise InvalidInputError(f"{what} must be a str or None, got {type(value).__name__} {value!r}")


def _check_lock(lock: object) -> dict[str, float]:
    """lock as {joint name: float} (empty for None); InvalidInputError naming `lock` otherwise."""
    if lock is None:
        return {}
    if not isinstance(lock, Mapping) or not all(isinstance(k, str) for k in lock):
        raise InvalidInputError(f"lock must be a mapping {{joint name: value}}, e.g. {{'joint_3': 0.4}}, got {lock!r}")
    out = {}
    for key, value in lock.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise InvalidInputError(f"lock[{key!r}] must be a finite number (rad or m), got {value!r}")
        out[key] = float(value)
    return out


def _locked(robot: Robot, lock: dict[str, float]) -> Robot:
    if not lock:
        return robot
    return robot.lock(lock, name=robot.name)


_NV = {"revolute": 1, "continuous": 1, "prismatic": 1, "planar": 3, "floating": 6, "fixed": 0}  # dofs per URDF type


def _floats(text: str | None, default: list[float]) -> list[float] | None:
    """The numbers of an attribute such as xyz="0 0 1" (default if absent; None if malformed)."""
    if text is None:
        return default
    try:
        return [float(v) for v in text.split()]
    except ValueError:
        return None  # urdfdom reports malformed numbers, with their place


def _check_urdf_xml(text: str, source: str, lock: Mapping[str, float] | None = None) -> tuple[str, list[str]]:
    """Say precisely what is wrong before Pinocchio does, and refuse what it would take silently.

    Pinocchio alone says only 'not a valid URDF' for most faults; it accepts a zero axis (and
    makes an empty <axis/> one), lower > upper, mimic joints (as free joints) and kinematic cycles
    apart from the root's tree (leaving them out), and crashes on very deep chains.
    Returns (the text to hand Pinocchio: each empty <axis/> given URDF's default xyz="1 0 0", the
    names of the joints).
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise URDFError(f"{source} is not XML: {err}") from None
    bad = f"{source} is not a valid robot:"
    if root.tag != "robot":
        raise URDFError(f"{source} is XML but not a URDF: its root element is <{root.tag}>, not <robot>")
    links = [link.get("name") for link in root.findall("link")]
    if not links:
        raise URDFError(f"{bad} it has no <link>")
    seen = set()
    for k, link in enumerate(links, start=1):
        if not link:
            raise URDFError(f"{bad} <link> number {k} has no name")
        if link in seen:
            raise URDFError(f"{bad} link {link!r} is defined twice")
        seen.add(link)
    children: dict[str, str] = {}  # child link -> parent link
    child_of: dict[str, str] = {}  # child link -> its joint
    dofs = 0
    no_xyz = []  # movable joints whose <axis> has no xyz: URDF's default (1, 0, 0), which urdfdom makes (0, 0, 0)
    joints = root.findall("joint")
    mimics = []
    for k, joint in enumerate(joints, start=1):
        jname = joint.get("name")
        if not jname:
            raise URDFError(f"{bad} <joint> number {k} has no name")
        for tag in ("parent", "child"):
            elem = joint.find(tag)
            ref = elem.get("link") if elem is not None else None
            if ref is None:
                raise URDFError(f"{bad} joint {jname!r} has no <{tag} link=...>")
            if ref not in seen:
                raise URDFError(f"{bad} joint {jname!r} names {tag} link {ref!r}, which does not exist")
        child, parent = joint.find("child").get("link"), joint.find("parent").get("link")
        if child == parent:
            raise URDFError(f"{bad} joint {jname!r} has link {child!r} as both its parent and its child (a kinematic "
                            "cycle); URDF describes a tree")
        if child in children:
            raise URDFError(f"{bad} joint {jname!r} gives link {child!r} a second parent (it is already the child of "
                            f"joint {child_of[child]!r}): a kinematic cycle or a closed chain, which URDF cannot "
                            "describe; remove one of the two joints")
        children[child], child_of[child] = parent, jname
        jtype = joint.get("type")
        dofs += _NV.get(jtype, 0)  # an unknown type: urdfdom names it below
        if jtype in ("revolute", "continuous", "prismatic", "planar"):
            if joint.find("axis") is not None and joint.find("axis").get("xyz") is None:
                no_xyz.append(jname)
            axis = _floats(joint.find("axis").get("xyz") if joint.find("axis") is not None else None, [1.0, 0.0, 0.0])
            # urdfdom normalises a non-unit axis (so does yourdfpy); a zero one it keeps, and
            # FK then returns cos(q) I as a "rotation"
            if axis is not None and len(axis) == 3 and math.hypot(*axis) < 1e-9:
                raise URDFError(f"{bad} joint {jname!r} has axis xyz=\"{joint.find('axis').get('xyz')}\", "
                                "of zero length; a joint needs a direction, e.g. xyz=\"0 0 1\"")
        limit = joint.find("limit")
        if jtype in ("revolute", "prismatic") and limit is not None:
            lower = _floats(limit.get("lower"), [0.0])  # URDF: both default to 0
            upper = _floats(limit.get("upper"), [0.0])
            if lower and upper and len(lower) == len(upper) == 1 and lower[0] > upper[0]:
                raise URDFError(f"{bad} joint {jname!r} has lower limit {lower[0]!r} > upper limit {upper[0]!r}")
        mimic = joint.find("mimic")
        if mimic is not None:
            mimics.append((jname, mimic))
    _check_mimics(mimics, {j.get("name"): j for j in joints}, lock or {}, source)
    if dofs > MAX_DOF:
        raise URDFError(
            f"{source}: {dofs} degrees of freedom; kinik loads at most MAX_DOF = {MAX_DOF} "
            "(Pinocchio's Data grows as dof^3: 0.5 GB at 200, 1.7 GB at 300)"
        )
    cycle = _find_cycle(links, children)
    if cycle:
        closing = child_of[cycle[0]]
        ring = " -> ".join([*cycle, cycle[0]])
        raise URDFError(f"{bad} joint {closing!r} closes a kinematic cycle: its child link {cycle[0]!r} is an ancestor "
                        f"of its parent link {children[cycle[0]]!r} ({ring}, each link the parent of the next)"
                        + (", so the tree has no root link" if len(cycle) == len(links) else "")
                        + "; URDF describes a tree: remove or re-parent that joint")
    depth = _depth(links, children)
    if depth > MAX_DEPTH:
        raise URDFError(
            f"{source}: a chain of {depth} joints from the root; kinik loads at most MAX_DEPTH = {MAX_DEPTH} "
            "(Pinocchio's URDF parser recurses once per link and crashes near 4,000)"
        )
    if no_xyz:
        text = _default_axes(text, no_xyz, source)
    return text, [j.get("name") for j in joints]


# an <axis ...> start tag (or empty element) without an xyz attribute
_AXIS_WITHOUT_XYZ = re.compile(r"<axis(?![^>]*\bxyz\s*=)(\s[^>]*)?(/?)>")


def _default_axes(text: str, joints: list[str], source: str) -> str:
    """text with xyz="1 0 0" (URDF's default axis) written into each <axis> that has no xyz; checked
    by parsing it again (an axis the edit missed is refused, naming its joint)."""
    fixed = _AXIS_WITHOUT_XYZ.sub(lambda m: f'<axis xyz="1 0 0"{m.group(1) or ""}{m.group(2)}>', text)
    root = ET.fromstring(fixed)
    for joint in root.findall("joint"):
        axis = joint.find("axis")
        if joint.get("name") in joints and (axis is None or axis.get("xyz") is None):
            raise URDFError(f"{source}: joint {joint.get('name')!r} has an <axis> without xyz, which Pinocchio would "
                            "read as a zero axis; write the axis out, e.g. <axis xyz=\"1 0 0\"/> (URDF's default)")
    return fixed


def _find_cycle(links: list[str], parent_of: dict[str, str]) -> list[str]:
    """The links of a kinematic cycle, ordered parent first, starting from the one declared first;
    [] if none (each link has one parent at most, so following parents either ends at a root or loops)."""
    done: set[str] = set()  # links known to lead to a root
    order = {link: k for k, link in enumerate(links)}
    for link in links:
        path, on_path = [], set()
        node = link
        while node not in done and node in parent_of and node not in on_path:
            path.append(node)
            on_path.add(node)
            node = parent_of[node]
        if node in on_path:  # looped back: the cycle is the path from node on
            ring = path[path.index(node):]
            ring.reverse()  # (path runs child to parent; the ring, parent to child)
            first = min(range(len(ring)), key=lambda k: order[ring[k]])
            return ring[first:] + ring[:first]
        done.update(path)
    return []


def _check_mimics(mimics: list, joints: dict, lock: Mapping[str, float], source: str) -> None:
    """Refuse mimic joints unless the follower and its leader are both locked at consistent values.

    Pinocchio 4.1 models mimic joints only on request (mimic=True), and then its kinematic
    Hessians ("does not support Joint Mimic") and buildReducedModel refuse the model;
    without the request it makes the follower a free joint, which is wrong.
    """
    for follower, mimic in mimics:
        leader = mimic.get("joint")
        try:
            multiplier = float(mimic.get("multiplier", 1.0))  # follower = multiplier * leader + offset
            offset = float(mimic.get("offset", 0.0))
        except ValueError:
            raise URDFError(f"{source}: joint {follower!r} has a <mimic> with a non-numeric multiplier or offset") from None
        if follower in lock and leader in lock:
            expected = multiplier * lock[leader] + offset
            if abs(lock[follower] - expected) <= 1e-9:
                continue
            raise URDFError(
                f"{source}: joint {follower!r} mimics {leader!r} ({follower} = {multiplier!r} * {leader} + {offset!r}); "
                f"locked at {lock[follower]!r} and {lock[leader]!r}, which do not satisfy it (expected {expected!r})"
            )
        what = "a joint that does not exist" if leader not in joints else repr(leader)
        raise URDFError(
            f"{source}: joint {follower!r} mimics {what}: kinik does not support mimic joints yet "
            "(Pinocchio 4.1's kinematic Hessians and reduced models refuse them). Lock the follower and its leader "
            f"at load (lock={{{leader!r}: v, {follower!r}: {multiplier!r} * v + {offset!r}}}), or remove the <mimic> "
            "element to let the joint move on its own"
        )


def _depth(links: list[str], parent_of: dict[str, str]) -> int:
    """Joints on the longest path from a root link to a leaf (iterative: no recursion limit)."""
    depth: dict[str, int] = {}
    for link in links:
        path = []
        node = link
        while node not in depth and node in parent_of and len(path) <= len(links):
            path.append(node)
            node = parent_of[node]
        base = depth.get(node, 0)  # a root (or a loop, which urdfdom reports) counts 0
        for k, n in enumerate(reversed(path), start=1):
            depth[n] = base + k
        depth.setdefault(link, base)
    return max(depth.values(), default=0)
