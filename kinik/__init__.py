"""kinik: robot-arm kinematics on Pinocchio.

DH tables to URDF, exact forward kinematics, frame Jacobians and kinematic
Hessians, and Newton-family inverse kinematics.

    import kinik
    robot = kinik.load("kinova_j2n6s300")
    T = robot.fk([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])     # pinocchio.SE3
"""

import importlib
import importlib.util

from .errors import (
    BatchError,
    CollisionError,
    ConstraintError,
    DHError,
    InvalidInputError,
    KernelError,
    KinikError,
    LockError,
    RobotFileNotFoundError,
    SceneError,
    SeedTableError,
    UnknownNameError,
    UnknownOptionError,
    URDFError,
)
from .loading import available_robots, load, load_urdf, load_urdf_string
from .robot import Robot
from .scene import Box, Capsule, Cylinder, HalfSpace, Mesh, Scene, Sphere
from .residuals import make_residual
from .solvers import IKResult, solve
from .tasks import Orientation, Pointing, Posture, Preferring, pointing, preferring
from .batch import BatchResult, solve_many
from .solutions import Solutions, solve_all, solve_all_many
from .constraints import Coordinate, FunctionConstraint, Plane
from . import trajectory
from .trajectory import Trajectory
from .reachmap import ReachabilityMap, reachability
from ._compat import moved_module

# The layout: the top level holds what a user calls (functions, classes); a module is a namespace whose name
# no function takes (kinik.trajectory.line, kinik.reachmap.reach_sphere). The module kinik.reachmap was
# kinik.reachability until 0.1, a name its function kept: `from kinik.reachability import ...` still works.
moved_module("kinik.reachability", "kinik.reachmap")

__version__ = "0.2.0.dev0"

__all__ = [
    "Robot",
    "Viewer",
    "Scene",
    "Box",
    "Sphere",
    "Capsule",
    "Cylinder",
    "HalfSpace",
    "Mesh",
    "solve",
    "solve_many",
    "BatchResult",
    "solve_all",
    "solve_all_many",
    "Solutions",
    "pointing",
    "Pointing",
    "preferring",
    "Preferring",
    "Posture",
    "Orientation",
    "Plane",
    "Coordinate",
    "FunctionConstraint",
    "trajectory",
    "Trajectory",
    "reachability",
    "ReachabilityMap",
    "IKResult",
    "make_residual",
    "load",
    "load_urdf",
    "load_urdf_string",
    "available_robots",
    "KinikError",
    "KernelError",
    "BatchError",
    "InvalidInputError",
    "UnknownNameError",
    "UnknownOptionError",
    "DHError",
    "URDFError",
    "RobotFileNotFoundError",
    "LockError",
    "ConstraintError",
    "SeedTableError",
    "SceneError",
    "CollisionError",
]


def __getattr__(name):
    """kinik.Viewer, and kinik's modules by attribute (kinik.dh.parse_dh, kinik.paper.run), imported on first
    use: `import kinik` does not import meshcat, the viewer or the paper's experiment (PEP 562)."""
    if name == "Viewer":
        from .viewer import Viewer

        return Viewer
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
