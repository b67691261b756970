"""kinik: robot-arm kinematics on Pinocchio.

DH tables to URDF, exact forward kinematics, frame Jacobians and kinematic
Hessians, and Newton-family inverse kinematics.

    import kinik
    robot = kinik.load("kinova_j2n6s300")
    T = robot.fk([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])     # pinocchio.SE3
"""

from .errors import (
    BatchError,
    ConstraintError,
    DHError,
    InvalidInputError,
    KernelError,
    KinikError,
    LockError,
    RobotFileNotFoundError,
    SeedTableError,
    UnknownNameError,
    URDFError,
)
from .loading import available_robots, load, load_urdf, load_urdf_string
from .robot import Robot
from .residuals import make_residual
from .solvers import IKResult, solve
from .batch import BatchResult, solve_many
from .constraints import Coordinate, FunctionConstraint, Plane
from . import trajectory
from .reachability import ReachabilityMap, reachability

__version__ = "0.1.0"

__all__ = [
    "Robot",
    "Viewer",
    "solve",
    "solve_many",
    "BatchResult",
    "Plane",
    "Coordinate",
    "FunctionConstraint",
    "trajectory",
    "reachability", "ReachabilityMap",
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
    "DHError",
    "URDFError",
    "RobotFileNotFoundError",
    "LockError",
    "ConstraintError",
    "SeedTableError",
]


def __getattr__(name):  # kinik.Viewer without importing meshcat at `import kinik`
    if name == "Viewer":
        from .viewer import Viewer

        return Viewer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
