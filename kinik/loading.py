"""Loading robots: kinik's own (robots/), example-robot-data's by name, any URDF file.

    robot = kinik.load("kinova_j2n6s300")        # the papers' arm, from its DH table
    robot = kinik.load("panda")                  # example-robot-data, meshes resolved
    robot = kinik.load_urdf("arm.urdf", ee="tool0", package_dirs=["..."])
"""

from __future__ import annotations

import importlib.metadata
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import pinocchio as pin

from .errors import RobotFileNotFoundError, UnknownNameError, URDFError
from .robot import Robot

__all__ = ["load", "load_urdf", "load_urdf_string", "available_robots", "robots_dir", "erd_share_dir"]


@dataclass(frozen=True)
class _ERDRobot:
    """An example-robot-data robot: its URDF under robots/, end effector, joints locked at load."""

    urdf: str
    ee: str
    lock: dict = field(default_factory=dict)  # e.g. the Panda's fingers: not part of the arm


#: example-robot-data arms known by name (the grippers' joints are locked open/closed)
ERD_ROBOTS = {
    "panda": _ERDRobot("panda_description/urdf/panda.urdf", "panda_hand_tcp",
                       {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
    "kinova": _ERDRobot("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "ur3": _ERDRobot("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": _ERDRobot("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": _ERDRobot("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "xarm7": _ERDRobot("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "z1": _ERDRobot("z1_description/urdf/z1.urdf", "gripperStator", {"jointGripper": 0.0}),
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


def erd_share_dir() -> Path:
    """example-robot-data's share folder (the `package_dirs` entry that resolves `package://example-robot-data/...`)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise RobotFileNotFoundError("example-robot-data is not installed: pip install example-robot-data") from None
    share = Path(dist.locate_file("cmeel.prefix/share"))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotFileNotFoundError(f"example-robot-data's robots are not under {share}; reinstall example-robot-data")
    return share


def available_robots() -> list[str]:
    """The names `load` knows: kinik's own robots, then example-robot-data's."""
    own = sorted(p.stem for p in robots_dir().glob("*.urdf"))
    return own + sorted(ERD_ROBOTS)


def load(name: str | os.PathLike, ee: str | None = None) -> Robot:
    """A robot by name (see `available_robots`), or from a path to a .urdf or a DH .toml file."""
    if not isinstance(name, (str, os.PathLike)):
        raise UnknownNameError("robot", name, available_robots(), "give a robot name or a path to a .urdf or DH .toml file")
    path = Path(name)
    if path.suffix in (".urdf", ".toml", ".xml") or path.is_file():  # a folder named like a robot is not a path
        if path.suffix == ".toml":
            return _load_dh_file(path, ee)
        return load_urdf(path, ee=ee)
    if not isinstance(name, str):
        raise UnknownNameError("robot", name, available_robots())
    own = robots_dir() / f"{name}.urdf"
    if own.is_file():
        return load_urdf(own, ee=ee or BUILTIN_EE.get(name), name=name)
    if name in ERD_ROBOTS:
        spec = ERD_ROBOTS[name]
        share = erd_share_dir()
        robot = load_urdf(share / "example-robot-data" / "robots" / spec.urdf, ee=ee or spec.ee,
                          package_dirs=[share], name=name)
        if spec.lock:
            robot = robot.lock(spec.lock, name=name)
        return robot
    raise UnknownNameError("robot", name, available_robots(), "or give a path to a .urdf or DH .toml file")


def _load_dh_file(path: Path, ee: str | None) -> Robot:
    from .dh import dh_to_urdf, load_dh  # dh is light, but only needed here

    table = load_dh(path)
    return load_urdf_string(dh_to_urdf(table), ee=ee or "end_effector", name=table.name, source=str(path))


def load_urdf(
    path: str | os.PathLike,
    ee: str | None = None,
    package_dirs: Sequence[str | os.PathLike] | None = None,
    name: str | None = None,
) -> Robot:
    """A Robot from a URDF file.

    ee: end-effector frame; default: the last link of the longest kinematic chain.
    package_dirs: folders that resolve `package://` mesh paths; the file's own
    folder, its parents and example-robot-data's share folder are always tried.
    Errors say which check failed: no such file, not XML, not a valid robot.
    """
    path = Path(path)
    if not path.is_file():
        raise RobotFileNotFoundError(f"URDF file {str(path)!r} does not exist" + (" (it is a folder)" if path.is_dir() else ""))
    text = path.read_text(encoding="utf-8", errors="replace")
    _check_urdf_xml(text, str(path))
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as err:
        raise URDFError(f"{path} is not a valid robot description: {str(err).splitlines()[0]}") from None
    dirs = [str(d) for d in (package_dirs or [])] + _default_package_dirs(path)

    def geometry():
        try:
            visual = pin.buildGeomFromUrdf(model, str(path), pin.VISUAL, package_dirs=dirs)
            collision = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION, package_dirs=dirs)
        except ValueError as err:
            raise URDFError(f"{path}: {err}; pass package_dirs=[the folder that holds the package] to load_urdf") from None
        return visual, collision

    return Robot(model, ee=ee, name=name or path.stem, source=str(path), urdf=text, geometry_loader=geometry)


def load_urdf_string(text: str, ee: str | None = None, name: str | None = None, source: str | None = None) -> Robot:
    """A Robot from URDF text (primitive geometry only; meshes need a file and `load_urdf`)."""
    _check_urdf_xml(text, source or "<string>")
    try:
        model = pin.buildModelFromXML(text)
    except (ValueError, RuntimeError) as err:
        raise URDFError(f"{source or 'URDF text'} is not a valid robot description: {str(err).splitlines()[0]}") from None

    def geometry():
        return (pin.buildGeomFromUrdfString(model, text, pin.VISUAL),
                pin.buildGeomFromUrdfString(model, text, pin.COLLISION))

    return Robot(model, ee=ee, name=name or model.name, source=source, urdf=text, geometry_loader=geometry)


def _default_package_dirs(path: Path) -> list[str]:
    dirs = [str(p) for p in list(path.resolve().parents)[:4]]
    try:
        dirs.append(str(erd_share_dir()))
    except RobotFileNotFoundError:
        pass
    return dirs


def _check_urdf_xml(text: str, source: str) -> None:
    """Say precisely what is wrong before Pinocchio does (it only says 'not a valid URDF')."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise URDFError(f"{source} is not XML: {err}") from None
    if root.tag != "robot":
        raise URDFError(f"{source} is XML but not a URDF: its root element is <{root.tag}>, not <robot>")
    links = [link.get("name") for link in root.findall("link")]
    if not links:
        raise URDFError(f"{source} is not a valid robot: it has no <link>")
    seen = set()
    for link in links:
        if link in seen:
            raise URDFError(f"{source} is not a valid robot: link {link!r} is defined twice")
        seen.add(link)
    children = set()
    for joint in root.findall("joint"):
        jname = joint.get("name")
        for tag in ("parent", "child"):
            elem = joint.find(tag)
            ref = elem.get("link") if elem is not None else None
            if ref is None:
                raise URDFError(f"{source} is not a valid robot: joint {jname!r} has no <{tag} link=...>")
            if ref not in seen:
                raise URDFError(f"{source} is not a valid robot: joint {jname!r} names {tag} link {ref!r}, which does not exist")
        child = joint.find("child").get("link")
        if child in children:
            raise URDFError(f"{source} is not a valid robot: link {child!r} is the child of two joints")
        children.add(child)
