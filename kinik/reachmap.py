"""Reachability maps: where an arm's frame can reach, and in how many orientations.

    m = kinik.reachability(robot, resolution=0.05)                 # position map: index 1 or 0 per voxel
    m = kinik.reachability(robot, resolution=0.1, orientations=16) # fraction of 16 orientations reached
    m.plot().savefig("reach.png"); m.save("reach.npz"); kinik.ReachabilityMap.load("reach.npz")

A voxel grid covers `bounds` (default: a box around the base holding the reach sphere, see
`reach_sphere`). A voxel whose centre lies outside the sphere is 0 without a solve. The others get
one position solve each (residual "position"); a voxel is reachable when the solver succeeded AND
its q is within the joint limits AND Pinocchio's FK of q puts the frame within `POSITION_TOL` (1e-5 m)
of the centre: every "reachable" voxel carries a q that proves it. With K orientations R_k (spread
over SO(3), `so3_grid`), every voxel reachable in position then gets K pose solves (R_k, centre),
checked the same way (plus the orientation, within `ORIENTATION_TOL`), and index = (poses reached) / K.
Voxels unreachable in position are not tried, so an orientation map nests inside the position map on
the same grid by construction (the map of Zacharias, Borst and Hirzinger, IROS 2007).

"Probably not" answers are cheap: unreachable voxels dominate the cost, and a seed-table start costs
several times a start from a nearby q. So (`_Solver.sweep`): 1. a lattice of seeds, every STRIDE-th
voxel along each axis, gets seed-table solves (SEED_RESTARTS restarts, MAX_ITER iterations a start,
the kernel's early abandonment on); 2. waves: an unsolved problem next to one solved in the last pass
(26 neighbours, the same orientation) starts from that neighbour's q, within a voxel of the answer
(WAVE_RESTARTS restarts, at most WAVE_TRIES such starts per problem); a wave follows while new ones
are solved; 3. what is left, mostly unreachable, gets one seed-table start (LEFTOVER_RESTARTS) and
4. waves again from whatever that solved. The workspace is connected (the continuous image of the
connected joint box), so its boundary, where seed-table starts miss most, is reached from inside.
The false negatives measured against exhaustive solvers are in bench/results/reach.md
(`python -m bench.reach`).

This module is `kinik.reachmap`; `kinik.reachability` is its function `reachability` (the module was
named `kinik.reachability` until kinik 0.1: `from kinik.reachability import ...` still works for one
release, with a DeprecationWarning).
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from .checks import check_margin, collisions_asked, read_npz, refuse_bool
from ._compat import keyword_only
from .errors import InvalidInputError, known_options
from .robot import Robot
from .scene import Scene

__all__ = ["reachability", "ReachabilityMap", "reach_sphere", "so3_grid", "show_reachability",
           "POSITION_TOL", "ORIENTATION_TOL"]

#: a voxel is reachable when FK(q) lies this close to its centre (m)
POSITION_TOL = 1e-5
#: ... and, for a pose, when the rotation angle of R(q)^T R_k is below this (rad)
ORIENTATION_TOL = 1e-5
#: q within [lower - LIMIT_TOL, upper + LIMIT_TOL] (rad or m)
LIMIT_TOL = 1e-9
#: the solver's settings (tuned for cheap failures; see bench/reach.py): iterations per start, tolerance (m or
#: the pose residual's norm); restarts of the lattice's seed-table solves, of a wave's solve from a neighbour's q,
#: and of the leftovers' seed-table solves (the "probably not" answers); the lattice's spacing (voxels)
MAX_ITER, SOLVE_TOL = 30, 1e-6
SEED_RESTARTS, WAVE_RESTARTS, LEFTOVER_RESTARTS = 5, 0, 0
#: a problem is started from a neighbour's q at most WAVE_TRIES times
STRIDE, WAVE_TRIES = 4, 2
#: the most voxels a map may have (its arrays take about 100 bytes a voxel for nq = 6)
MAX_VOXELS = 20_000_000
#: targets per solve_many call (the progress bar moves once per call)
CHUNK = 8192


# ----------------------------------------------------------------------------- geometry of the grid
def reach_sphere(robot: Robot, frame: str | int | None = None) -> tuple[np.ndarray, float]:
    """(centre (3,), radius) of a ball, m, that holds every position the frame can take.

    The centre is the origin of the deepest joint along the frame's supporting chain that no joint
    moves (found by FK at a few random configurations: e.g. the Kinova's shoulder, on joint 1's axis);
    the radius is the sum of |translation| of `model.jointPlacements` of the joints after it, plus the
    frame's placement in its joint, plus the travel max(|lower|, |upper|) of prismatic joints on the
    way: |p - c| <= sum of the link lengths (triangle inequality; rotations keep lengths).
    """
    model = robot.model
    fid = robot.frame_id(frame)
    chain = list(model.supports[model.frames[fid].parentJoint])[1:]  # joint ids, root first (0: the universe)
    data = model.createData()
    origins = []
    for q in [robot.neutral(), *robot.random_configurations(8, rng=1)]:
        pin.forwardKinematics(model, data, q)
        origins.append([data.oMi[j].translation.copy() for j in chain])
    origins = np.array(origins)  # (samples, joints, 3)
    fixed = np.abs(origins - origins[0]).max(axis=(0, 2)) < 1e-12  # (joints,): the origin never moved
    k = 0  # the deepest joint whose origin is fixed, when its predecessors' are too
    while k + 1 < len(chain) and fixed[k + 1]:
        k += 1
    centre = origins[0, k] if fixed[0] else np.zeros(3)
    first = k + 1 if fixed[0] else 0
    radius = float(np.linalg.norm(model.frames[fid].placement.translation))
    for i, j in enumerate(chain):
        if i >= first:  # joint j's placement: from its parent joint's frame to its own, m
            radius += float(np.linalg.norm(model.jointPlacements[j].translation))
        if model.joints[j].shortname() in ("JointModelPX", "JointModelPY", "JointModelPZ",
                                           "JointModelPrismaticUnaligned"):
            iq = model.joints[j].idx_q
            radius += float(max(abs(robot.lower[iq]), abs(robot.upper[iq])))
    return np.array(centre, dtype=float), radius


def so3_grid(k: int) -> np.ndarray:
    """k rotation matrices (k, 3, 3) spread uniformly over SO(3), the same for the same k: a
    super-Fibonacci spiral (M. Alexa, "Super-Fibonacci Spirals: Fast, Low-Discrepancy Sampling of
    SO(3)", CVPR 2022). Unit quaternions, s = i + 1/2, i = 0..k-1::

        (sqrt(s/k) sin(2 pi s/phi), sqrt(s/k) cos(2 pi s/phi),
         sqrt(1 - s/k) sin(2 pi s/psi), sqrt(1 - s/k) cos(2 pi s/psi)),

    with phi = sqrt(2), psi^4 = psi + 4 (psi = 1.5337...)."""
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or k < 0:
        raise InvalidInputError(f"orientations must be an integer >= 0 (the number of orientations K), got {k!r}")
    phi, psi = math.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(int(k)) + 0.5
    r, R = np.sqrt(s / k), np.sqrt(1.0 - s / k)
    alpha, beta = 2 * np.pi * s / phi, 2 * np.pi * s / psi
    x, y, z, w = r * np.sin(alpha), r * np.cos(alpha), R * np.sin(beta), R * np.cos(beta)
    # the rotation matrix of the unit quaternion (w, x, y, z)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2).reshape(int(k), 3, 3)


def _grid(bounds: np.ndarray, resolution: float) -> tuple[np.ndarray, tuple[int, int, int], np.ndarray]:
    """Voxel centres (M, 3) in C order over (ix, iy, iz), the shape, and the grid's own bounds:
    lower + n resolution per axis, n = ceil((upper - lower) / resolution)."""
    lo = bounds[0]
    n = np.maximum(1, np.ceil((bounds[1] - lo) / resolution - 1e-9)).astype(int)
    axes = [lo[i] + (np.arange(n[i]) + 0.5) * resolution for i in range(3)]  # centre = lower + (i + 1/2) resolution
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return centres, (int(n[0]), int(n[1]), int(n[2])), np.array([lo, lo + n * resolution])


def _grid_shape(bounds: np.ndarray, resolution: float) -> tuple[int, ...]:
    """The voxels per axis `_grid` makes, as Python ints (nothing of the grid's size allocated;
    math.inf on an axis whose count overflows a float)."""
    n = []
    for lo, hi in zip(bounds[0], bounds[1]):
        k = (float(hi) - float(lo)) / resolution - 1e-9
        n.append(max(1, math.ceil(k)) if math.isfinite(k) else math.inf)
    return tuple(n)


def _memory() -> int | None:
    """This machine's physical memory (bytes), where the system says (POSIX), else None."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _check_size(bounds: np.ndarray, resolution: float, nq: int, k: int) -> None:
    """InvalidInputError, saying the size it would take, unless the grid has at most MAX_VOXELS voxels and the
    map's own arrays fit in this machine's memory: per voxel its centre, index, manipulability and position
    index (6 float64), its q (nq float64), K reached flags and an inside flag (a lower bound of the need:
    the solves' arrays come on top)."""
    shape = _grid_shape(bounds, resolution)
    voxels = math.prod(shape)
    per_voxel = 8 * (6 + nq) + k + 1
    need = voxels * per_voxel
    memory = _memory()
    if voxels <= MAX_VOXELS and (memory is None or need <= memory):
        return
    dims = " x ".join(f"{n:,}" if n != math.inf else "inf" for n in shape)
    fits = min(MAX_VOXELS, memory // per_voxel if memory else MAX_VOXELS)
    coarser = resolution * (voxels / fits) ** (1 / 3) if voxels != math.inf else math.inf
    limit = f"at most {MAX_VOXELS:,} voxels" + (f" and {_bytes(memory)} of memory here" if memory else "")
    raise InvalidInputError(
        f"resolution={resolution:g} m gives {dims} = {_count(voxels)} voxels over these bounds, which would need "
        f"at least {_bytes(need)} of memory ({limit}): coarsen the resolution"
        + (f" (to about {coarser:.2g} m or more)" if math.isfinite(coarser) else "") + " or narrow the bounds")


def _count(n: float) -> str:
    return f"{n:,}" if n < 1e12 else f"{n:.2g}"


def _bytes(n: float) -> str:
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}" if n < 1e21 else f"{n / 1e18:.2g} EB"
    return f"{n / 1e3:.3g} kB"


def _default_bounds(centre: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """A box centre +- (n + 1/2) resolution, n = ceil(radius / resolution): the sphere inside, the centre a voxel's."""
    ratio = radius / resolution
    if not math.isfinite(ratio):  # (a resolution too fine to count in: the size check refuses this box)
        return np.array([centre - radius, centre + radius])
    half = (math.ceil(ratio) + 0.5) * resolution
    return np.array([centre - half, centre + half])


# ----------------------------------------------------------------------------- the map
@dataclass(eq=False)
class ReachabilityMap:
    """What `reachability` returns: one value per voxel of a grid, voxels in C order over (ix, iy, iz).

    Attributes:
        centers: (M, 3) voxel centres, m.
        index: (M,) in [0, 1]: 1/0 for a position map, else the fraction of the K orientations reached.
        q: (M, nq) a configuration whose FK reaches each reachable voxel's centre (the position solve),
            NaN rows elsewhere.
        manipulability: (M,) Yoshikawa's sqrt(det(J J^T)) at that q (J: the 6 x n frame Jacobian over the
            free joints; with n < 6, sqrt(det(J^T J))), NaN where there is no q.
        resolution: the voxels' edge, m.
        orientations: (K, 3, 3) the rotations tried (K = 0: a position map).
        bounds: (2, 3) the grid's lower and upper corners, m.
        shape: (nx, ny, nz).
        robot, frame: the robot's name and the frame mapped.
        sphere_center, sphere_radius: the reach sphere (m); voxels outside it were not solved.
        position_index: (M,) the position map the orientations were tried on (= index for K = 0).
        reached: (M, K) bool, which of the K orientations each voxel reached (index = reached.mean(axis=1)).
        solves: how many IK problems were solved (first solves and waves); time: wall time (s).
    """

    centers: np.ndarray
    index: np.ndarray
    q: np.ndarray
    manipulability: np.ndarray
    resolution: float
    orientations: np.ndarray
    bounds: np.ndarray
    shape: tuple
    robot: str
    frame: str
    sphere_center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sphere_radius: float = float("inf")
    position_index: np.ndarray | None = None
    reached: np.ndarray | None = None
    solves: int = 0
    time: float = 0.0

    def __post_init__(self):
        self.shape = tuple(int(n) for n in self.shape)
        if self.position_index is None:
            self.position_index = (self.index > 0).astype(float)
        if self.reached is None:
            self.reached = np.zeros((len(self.index), len(self.orientations)), bool)

    # ------------------------------------------------------------------ views
    @property
    def reachable(self) -> np.ndarray:
        """(M,) bool: index > 0."""
        return self.index > 0

    @property
    def fraction(self) -> float:
        """The fraction of the voxels (all of the grid) that are reachable."""
        return float(self.reachable.mean())

    def grid(self, field: str = "index") -> np.ndarray:
        """A field as an (nx, ny, nz) array (axis i along x_i), e.g. m.grid()[ix, iy, iz].
        field: "index", "manipulability", "position_index", or "q" ((nx, ny, nz, nq))."""
        fields = ("index", "manipulability", "position_index", "q")
        if field not in fields:
            raise InvalidInputError(f"field must be one of {', '.join(fields)}, got {field!r}")
        values = getattr(self, field)
        return values.reshape(self.shape + values.shape[1:])

    def axes(self) -> list[np.ndarray]:
        """The voxel centres' coordinates along x, y and z (m)."""
        return [self.bounds[0, i] + (np.arange(self.shape[i]) + 0.5) * self.resolution for i in range(3)]

    def summary(self) -> str:
        """One line: voxels, reachable %, mean index (over the reachable voxels), wall time."""
        inside = np.linalg.norm(self.centers - self.sphere_center, axis=1) <= self.sphere_radius
        reach = self.reachable
        mean = float(self.index[reach].mean()) if reach.any() else 0.0
        what = "position" if len(self.orientations) == 0 else f"{len(self.orientations)} orientations"
        return (f"{self.robot} ({self.frame}), {what}, {self.resolution:g} m: {self.index.size} voxels "
                f"({int(inside.sum())} in the reach sphere), {100 * reach.mean():.1f} % reachable "
                f"({100 * reach.sum() / max(1, inside.sum()):.1f} % of the sphere's), mean index {mean:.3f} over "
                f"the reachable, {self.solves} solves, {self.time:.2f} s")

    def __repr__(self) -> str:
        return f"ReachabilityMap({self.summary()})"

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the map to a .npz file (numpy arrays only, no pickle); `load` reads it back exactly."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        np.savez_compressed(path, centers=self.centers, index=self.index, q=self.q, manipulability=self.manipulability,
                            resolution=np.float64(self.resolution), orientations=self.orientations,
                            bounds=self.bounds, shape=np.array(self.shape), robot=np.str_(self.robot),
                            frame=np.str_(self.frame), sphere_center=self.sphere_center,
                            sphere_radius=np.float64(self.sphere_radius), position_index=self.position_index,
                            reached=self.reached, solves=np.int64(self.solves), time=np.float64(self.time))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "ReachabilityMap":
        """The map `save` wrote."""
        f = read_npz(path, "ReachabilityMap", ("centers", "index", "q", "manipulability", "resolution", "orientations",
                                                "bounds", "shape", "robot", "frame", "sphere_center", "sphere_radius",
                                                "position_index", "reached", "solves", "time"))
        return cls(centers=f["centers"], index=f["index"], q=f["q"], manipulability=f["manipulability"],
                   resolution=float(f["resolution"]), orientations=f["orientations"], bounds=f["bounds"],
                   shape=tuple(f["shape"]), robot=str(f["robot"]), frame=str(f["frame"]),
                   sphere_center=f["sphere_center"], sphere_radius=float(f["sphere_radius"]),
                   position_index=f["position_index"], reached=f["reached"], solves=int(f["solves"]),
                   time=float(f["time"]))

    # ------------------------------------------------------------------ pictures
    def plot(self, heights: Sequence[float] | int = 4, field: str = "index", title: str | None = None):
        """A matplotlib Figure: the vertical slices through the base axis (the planes y = c_y and
        x = c_x through the reach sphere's centre c), and horizontal slices at `heights` (m; or how many,
        spread over the reachable z range), coloured by `field` ("index" or "manipulability") with a
        colour bar; voxels without a value are pale grey, the reach sphere's outline dashed. Axes in m."""
        import matplotlib

        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg")  # (no display needed; an interactive session keeps its backend)
        import matplotlib.pyplot as plt

        if field not in ("index", "manipulability"):
            raise InvalidInputError(f"field must be 'index' or 'manipulability', got {field!r}")
        values = self.grid(field)
        values = np.where(self.grid("index") > 0, values, np.nan)  # unreachable: no colour
        (x, y, z), c = self.axes(), self.sphere_center
        ix, iy = int(np.argmin(abs(x - c[0]))), int(np.argmin(abs(y - c[1])))
        reach_z = z[self.grid("index").any(axis=(0, 1))]
        refuse_bool(heights, "heights", "a number of slices or a list of heights (m)")
        if isinstance(heights, (int, np.integer)):
            zs = (np.linspace(reach_z.min(), reach_z.max(), int(heights) + 2)[1:-1] if reach_z.size
                  else np.linspace(z.min(), z.max(), int(heights) + 2)[1:-1])
        else:
            zs = np.asarray(heights, dtype=float).ravel()
        izs = sorted({int(np.argmin(abs(z - h))) for h in zs})
        vmax = 1.0 if field == "index" else (np.nanmax(values) if np.isfinite(values).any() else 1.0)
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#e8e8e8")
        h = self.resolution / 2
        panels = [(values[:, iy, :].T, (x[0] - h, x[-1] + h, z[0] - h, z[-1] + h), "x (m)", "z (m)",
                   f"y = {y[iy]:.3f} m (through the base axis)", (c[0], c[2])),
                  (values[ix, :, :].T, (y[0] - h, y[-1] + h, z[0] - h, z[-1] + h), "y (m)", "z (m)",
                   f"x = {x[ix]:.3f} m (through the base axis)", (c[1], c[2]))]
        for k in izs:
            panels.append((values[:, :, k].T, (x[0] - h, x[-1] + h, y[0] - h, y[-1] + h), "x (m)", "y (m)",
                           f"z = {z[k]:.3f} m", (c[0], c[1]), z[k]))
        ncol = min(len(panels), 3)
        nrow = math.ceil(len(panels) / ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol + 1.0, 4.0 * nrow), squeeze=False,
                                layout="constrained")
        image = None
        for ax, panel in zip(axs.flat, panels):
            img, extent, xl, yl, label, centre = panel[:6]
            image = ax.imshow(img, origin="lower", extent=extent, cmap=cmap, vmin=0.0, vmax=vmax,
                              interpolation="nearest")
            r = self.sphere_radius
            if len(panel) > 6:  # a horizontal slice cuts the sphere in a circle of radius sqrt(r^2 - dz^2)
                dz = panel[6] - self.sphere_center[2]
                r = math.sqrt(max(r * r - dz * dz, 0.0))
            if math.isfinite(r) and r > 0:
                ax.add_patch(matplotlib.patches.Circle(centre, r, fill=False, ls="--", lw=0.8, color="0.4"))
            ax.set(xlabel=xl, ylabel=yl, title=label, aspect="equal")
        for ax in list(axs.flat)[len(panels):]:
            ax.axis("off")
        what = ("reachable (position)" if len(self.orientations) == 0
                else f"fraction of {len(self.orientations)} orientations reached")
        fig.colorbar(image, ax=axs, shrink=0.8, label=what if field == "index" else "manipulability sqrt(det(J J^T))")
        fig.suptitle(title or f"{self.robot}: reachability of {self.frame}, {self.resolution:g} m voxels "
                              f"({100 * self.fraction:.1f} % of the box reachable)")
        return fig


# ----------------------------------------------------------------------------- computing it
@known_options("kinik.reachability option")
@keyword_only("resolution", "orientations")
def reachability(
    robot: Robot,
    *,
    resolution: float = 0.05,
    orientations: int = 0,
    bounds: Sequence[Sequence[float]] | np.ndarray | None = None,
    frame: str | int | None = None,
    locked: Mapping[str | int, float] | None = None,
    workers: int | None = None,
    executor: Any = None,
    progress: bool | Callable[[int, int], None] | None = None,
    rng: int | np.random.Generator | None = None,
    scene: Scene | None = None,
    self_collision: bool = False,
    margin: float = 0.0,
) -> ReachabilityMap:
    """The reachability map of `frame` over a voxel grid (see the module's docstring for the method).

    Args:
        robot: the robot.
        resolution: the voxels' edge (m), > 0.
        orientations: K, the number of orientations tried per voxel (0: a position map, index 1 or 0);
            K > 0 spreads them over SO(3) (`so3_grid`); index = the fraction reached.
        bounds: ((x0, y0, z0), (x1, y1, z1)), m: the box to map; default a box around the base holding the
            reach sphere (`reach_sphere`: radius = the sum of |translation| of `model.jointPlacements` along the
            frame's supporting joints plus the frame's placement; centre = the base, or the deepest joint origin
            no joint moves), the centre on a voxel centre. Voxels outside the sphere are 0 without a solve.
        frame: the frame to place (default the robot's end effector).
        locked: {joint: value} held fixed ("broken" joints), as in `kinik.solve`; q stays full-size.
        workers, executor: passed to `kinik.solve_many` (threads, or a concurrent.futures executor such as
            a Dask client's `get_executor()`).
        progress: True for a progress bar on stderr, or a callable(done, total) called as problems finish.
        rng: seed or Generator of the solver's random restarts (default seed 0: repeatable).
        scene, self_collision, margin: as for `kinik.solve`: a voxel (or pose) is reached only by a q clear of
            the scene's obstacles (and of self-collision) by `margin` (m): the map of a work cell.
    """
    start = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InvalidInputError(f"robot must be a kinik.Robot (kinik.load(...)), got {type(robot).__name__}")
    if isinstance(resolution, (bool, np.bool_)) or not isinstance(resolution, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(resolution) and resolution > 0):
        raise InvalidInputError(f"resolution must be a positive number of metres (e.g. 0.05), got {resolution!r}")
    resolution = float(resolution)
    rotations = so3_grid(orientations)
    fid = robot.frame_id(frame)
    centre, radius = reach_sphere(robot, fid)
    if bounds is None:
        box = _default_bounds(centre, radius, resolution)
    else:
        refuse_bool(bounds, "bounds", "((x0, y0, z0), (x1, y1, z1)) in m, numbers")
        try:
            box = np.asarray(bounds, dtype=float).reshape(2, 3)
        except (TypeError, ValueError):
            raise InvalidInputError(f"bounds must be ((x0, y0, z0), (x1, y1, z1)) in m, got {bounds!r}") from None
        if not (np.isfinite(box).all() and (box[1] > box[0]).all()):
            raise InvalidInputError(f"bounds must be finite with upper > lower on every axis, got {box.tolist()}")
    _check_size(box, resolution, robot.nq, len(rotations))  # before anything of the grid's size is allocated
    centres, shape, box = _grid(box, resolution)
    M = len(centres)
    inside = np.linalg.norm(centres - centre, axis=1) <= radius
    clear = None
    if collisions_asked(scene, self_collision, margin):
        clear = dict(scene=scene, self_collision=self_collision, margin=check_margin(margin))
        robot._collision_model(scene, self_collision)  # (checks them now, before any solve)
    checker = _Checker(robot, fid, locked, clear)
    bar = _Progress(progress)
    solver = _Solver(robot, checker, frame=robot.frame_name(fid), locked=locked, workers=workers, executor=executor,
                     rng=rng, bar=bar, clear=clear or {})

    # the position map: one problem per voxel inside the sphere
    ok_in, q_in = solver.sweep(centres[inside], shape, np.flatnonzero(inside))
    position = np.zeros(M)
    q = np.full((M, robot.nq), np.nan)
    position[np.flatnonzero(inside)[ok_in]] = 1.0
    q[np.flatnonzero(inside)[ok_in]] = q_in[ok_in]
    index = position.copy()
    reached = np.zeros((M, len(rotations)), bool)

    if len(rotations):  # K pose problems per voxel reachable in position, k-major
        cells = np.flatnonzero(position > 0)
        K = len(rotations)
        T = np.zeros((K, len(cells), 4, 4))
        T[:, :, :3, :3] = rotations[:, None]
        T[:, :, :3, 3] = centres[cells][None]
        T[:, :, 3, 3] = 1.0
        ok_pose, _ = solver.sweep(T.reshape(-1, 4, 4), shape, np.tile(cells, K), K=K)
        reached[cells] = ok_pose.reshape(K, len(cells)).T
        index[cells] = reached[cells].mean(axis=1)  # the fraction of the K poses reached
    bar.close()
    return ReachabilityMap(centers=centres, index=index, q=q, manipulability=checker.manipulability(q),
                           resolution=resolution, orientations=rotations, bounds=box, shape=shape,
                           robot=robot.name, frame=robot.frame_name(fid), sphere_center=centre,
                           sphere_radius=radius, position_index=position, reached=reached, solves=solver.solves,
                           time=time.perf_counter() - start)


class _Checker:
    """The verdict on a returned q, by Pinocchio's FK: within the limits and at the target (and, with a scene
    or self_collision, clear of collisions by coal)."""

    def __init__(self, robot: Robot, fid: int, locked: Mapping | None, clear: dict | None = None):
        self.robot, self.fid = robot, fid
        self.clear = None if clear is None else (robot._collision_model(clear["scene"], clear["self_collision"]),
                                                 clear["margin"])
        self.model, self.data = robot.model, robot.model.createData()
        free = np.ones(robot.nv, bool)
        for name in (locked or {}):
            j = robot.model.joints[robot.joint_id(name)]
            free[j.idx_v:j.idx_v + j.nv] = False
        self.free = free

    def check(self, q: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(N,) bool: q[i] finite, within the limits, and FK(q[i]) within POSITION_TOL (m) of the target's
        position (targets (N, 3)) or, for poses (N, 4, 4), also within ORIENTATION_TOL (rad) of its rotation."""
        r, model, data, fid = self.robot, self.model, self.data, self.fid
        good = np.isfinite(q).all(axis=1)
        good &= np.all((q >= r.lower - LIMIT_TOL) & (q <= r.upper + LIMIT_TOL), axis=1)
        rows = np.flatnonzero(good)
        T = np.empty((len(rows), 4, 4))
        for n, i in enumerate(rows):  # Pinocchio's FK of each q
            pin.forwardKinematics(model, data, q[i])
            T[n] = pin.updateFramePlacement(model, data, fid).homogeneous
        pose = targets.ndim == 3
        aim = targets[rows, :3, 3] if pose else targets[rows]
        near = np.linalg.norm(T[:, :3, 3] - aim, axis=1) <= POSITION_TOL  # |p(q) - p*|, m
        if pose:  # the angle of R(q)^T R*: acos((tr(R(q)^T R*) - 1) / 2), rad
            c = (np.einsum("nij,nij->n", T[:, :3, :3], targets[rows, :3, :3]) - 1.0) / 2.0
            near &= np.arccos(np.clip(c, -1.0, 1.0)) <= ORIENTATION_TOL
        good[rows] = near
        if self.clear is not None:
            model, margin = self.clear
            for i in np.flatnonzero(good):
                good[i] = not model.in_collision(q[i], margin)
        return good

    def manipulability(self, q: np.ndarray) -> np.ndarray:
        """Yoshikawa's w = sqrt(det(J J^T)) (J: 6 x n over the free joints; with n < 6, sqrt(det(J^T J)),
        the product of J's singular values), NaN for a NaN row of q."""
        w = np.full(len(q), np.nan)
        rows = np.flatnonzero(np.isfinite(q).all(axis=1))
        J = np.empty((len(rows), 6, int(self.free.sum())))
        for n, i in enumerate(rows):
            J[n] = pin.computeFrameJacobian(self.model, self.data, q[i], self.fid,
                                            pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)[:, self.free]
        Jt = np.swapaxes(J, 1, 2)
        gram = J @ Jt if J.shape[2] >= 6 else Jt @ J
        w[rows] = np.sqrt(np.maximum(np.linalg.det(gram), 0.0))  # (det >= 0 up to rounding)
        return w


# the 26 neighbours of a voxel, the 6 face neighbours first (the nearest q wins)
_NEIGHBOURS = sorted(((a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)),
                     key=lambda d: abs(d[0]) + abs(d[1]) + abs(d[2]))


class _Solver:
    """Solves a set of problems on the grid: a short first solve each, then waves from solved neighbours."""

    def __init__(self, robot: Robot, checker: _Checker, *, frame, locked, workers, executor, rng, bar, clear):
        self.robot, self.checker, self.bar = robot, checker, bar
        self.options = dict(frame=frame, locked=locked, workers=workers, executor=executor, rng=rng, **clear)
        self.solves = 0

    def solve(self, targets: np.ndarray, q0: np.ndarray | None, restarts: int) -> tuple[np.ndarray, np.ndarray]:
        """(ok (N,), q (N, nq)) of `solve_many` on targets, checked by FK; in chunks (the progress bar)."""
        n = len(targets)
        ok, q = np.zeros(n, bool), np.full((n, self.checker.robot.nq), np.nan)
        for a in range(0, n, CHUNK):
            b = min(n, a + CHUNK)
            res = _solve_many(self.robot, targets[a:b], None if q0 is None else q0[a:b], restarts=restarts,
                              **self.options)
            q[a:b] = res.q
            ok[a:b] = np.asarray(res.success, bool) & self.checker.check(res.q, targets[a:b])
            self.solves += b - a
            self.bar.update(b - a)
        return ok, q

    def sweep(self, targets: np.ndarray, shape, cells: np.ndarray, K: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(ok, q) of P problems: K orientation blocks (k-major) of the voxels `cells` (flat grid indices).

        1. a lattice of seeds (every STRIDE-th voxel along each axis): seed-table starts, SEED_RESTARTS;
        2. waves: a problem next to one solved in the last pass starts from that neighbour's q;
        3. the problems left (mostly unreachable): seed-table starts, LEFTOVER_RESTARTS; 4. waves again."""
        P = len(targets)
        ix, iy, iz = np.unravel_index(cells, shape)
        lattice = np.flatnonzero((ix % STRIDE == 0) & (iy % STRIDE == 0) & (iz % STRIDE == 0))
        ok, q = np.zeros(P, bool), np.full((P, self.checker.robot.nq), np.nan)
        # the problems on a (K, nx, ny, nz) grid: where each one sits, -1 where there is none
        slot = np.full((K,) + tuple(shape), -1, dtype=np.int64)
        slot.reshape(K, -1)[np.repeat(np.arange(K), P // K), cells] = np.arange(P)
        seeded = np.zeros(P, bool)  # given a seed-table start already
        tries = np.zeros(P, np.int64)  # starts from a neighbour's q so far
        for first, restarts in ((lattice, SEED_RESTARTS), (None, LEFTOVER_RESTARTS)):
            first = np.flatnonzero(~ok & ~seeded) if first is None else first
            seeded[first] = True
            self.bar.add(len(first))
            ok_f, q_f = self.solve(targets[first], None, restarts)
            ok[first[ok_f]], q[first[ok_f]] = True, q_f[ok_f]
            fresh = np.zeros(P, bool)
            fresh[first[ok_f]] = True
            while fresh.any():  # a wave from the problems solved in the last pass
                todo, src = _next_to(slot, fresh, ok | (tries >= WAVE_TRIES))
                if len(todo) == 0:
                    break
                self.bar.add(len(todo))
                tries[todo] += 1
                ok_w, q_w = self.solve(targets[todo], q[src], WAVE_RESTARTS)
                fresh = np.zeros(P, bool)
                fresh[todo[ok_w]] = True
                ok[todo[ok_w]], q[todo[ok_w]] = True, q_w[ok_w]
        return ok, q


def _next_to(slot: np.ndarray, fresh: np.ndarray, done: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(problems, sources): every problem not `done` with a `fresh` neighbour (26 around it, in the same
    orientation block of `slot`), and one such neighbour for each (a face neighbour where there is one)."""
    P = len(done)
    src = np.full(P, -1, dtype=np.int64)
    live = np.where(slot >= 0, fresh[np.maximum(slot, 0)], False)  # the fresh problems on the grid
    shape = slot.shape[1:]
    for d in _NEIGHBOURS:
        # nb[v] = the problem at v + d, where it is fresh (no wrap-around at the edges)
        dst = (slice(None),) + tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(d, shape))
        org = (slice(None),) + tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(d, shape))
        here, there = slot[dst], np.where(live[org], slot[org], -1)
        pair = (here >= 0) & (there >= 0)
        p, s = here[pair], there[pair]
        take = ~done[p] & (src[p] < 0)
        src[p[take]] = s[take]
    todo = np.flatnonzero(src >= 0)
    return todo, src[todo]


def _solve_many(robot: Robot, targets: np.ndarray, q0: np.ndarray | None, *, restarts: int, frame, locked, workers,
                executor, rng, **clear):
    """`kinik.solve_many` with the map's settings (its own progress bar off: the map has one)."""
    from .batch import solve_many

    return solve_many(robot, targets, q0, residual="position" if targets.ndim == 2 else "pose", tol=SOLVE_TOL,
                      max_iter=MAX_ITER, restarts=restarts, frame=frame, locked=locked, workers=workers,
                      executor=executor, progress=False, rng=rng, **clear)


class _Progress:
    """A progress bar over a total that grows (each wave adds its problems); True: tqdm on stderr."""

    def __init__(self, progress):
        if progress is not None and not isinstance(progress, bool) and not callable(progress):
            raise InvalidInputError(f"progress must be True, False, None or a callable(done, total), got {progress!r}")
        self.callback = progress if callable(progress) else None
        self.done = self.total = 0
        self.tqdm = None
        if progress is True:
            try:
                from tqdm import tqdm
                self.tqdm = tqdm(total=0, unit="solve", desc="reachability", file=sys.stderr, smoothing=0.1)
            except ImportError:  # a plain line instead
                self.callback = lambda done, total: print(f"\rreachability: {done}/{total} solves", end="",
                                                          file=sys.stderr, flush=True)

    def add(self, n: int) -> None:
        self.total += n
        if self.tqdm is not None:
            self.tqdm.total = self.total
            self.tqdm.refresh()

    def update(self, n: int) -> None:
        self.done += n
        if self.tqdm is not None:
            self.tqdm.update(n)
        if self.callback is not None:
            self.callback(self.done, self.total)

    def close(self) -> None:
        if self.tqdm is not None:
            self.tqdm.close()


# ----------------------------------------------------------------------------- the viewer
def show_reachability(viewer, m: ReachabilityMap, **kwargs) -> str:
    """Deprecated: use ``viewer.show_reachability(m, ...)`` (`kinik.Viewer.show_reachability`, same options).

    (This module knows no viewer: the viewer draws the map it is given.)"""
    warnings.warn("kinik.reachability.show_reachability(viewer, m) is deprecated; use viewer.show_reachability(m)",
                  DeprecationWarning, stacklevel=2)
    return viewer.show_reachability(m, **kwargs)
