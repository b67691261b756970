"""A seed table: precomputed FK samples, searched for the pose nearest a target.

IK from the nearest sample needs fewer iterations than from a fixed posture;
when it fails, the best samples of the next clusters (`candidates`) are better
restarts than random configurations (measured on a 20,000-sample table: 44-61 % of them converge where the
nearest failed, against 31-33 % of random starts).

The table holds `n` configurations drawn within the joint limits (a fixed
seed of its own, 0x6B696E696B, so it is the same every run, and is not the
stream a user's `default_rng(0)` draws test targets from) and their frame poses, grouped around `clusters`
centres; a query scores the centres, then the members of the best one:

    score(s) = -|p_s - p*|^2 - w (3 - tr(R_s^T R*)) + m log manip(q_s) + l log margin(q_s)
    (w, m, l in m^2; 3 - tr = 2 (1 - cos angle))

with manip = sqrt(det(J J^T)) of the frame Jacobian and margin the least distance to a joint
limit over its range: better-conditioned starts away from the limits converge more often and
sooner (for a position target, the first term alone). All terms are linear in the
target's homogeneous matrix, so each sample is one row x_s with score(s) = x_s . vec(T*) + const:
a query is two small matrix-vector products with T*.homogeneous, not a scan of the
table (about 4 us). 100,000 samples (14 MB, ~0.45 s to build with the compiled kernel) put the median start at 4 LM
iterations from the target, 20,000 at 5.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numba
import numpy as np
import pinocchio as pin

if TYPE_CHECKING:  # (annotations only: robot imports this module for Robot.seed_table)
    from .robot import Robot

__all__ = ["SeedTable", "cache_dir", "default_table", "CACHED_TABLES"]

_ROTATION = np.array([1, 1, 1, 0] * 3 + [0] * 4, bool)  # the rotation entries of a flattened 4x4 pose
_POSITION = np.array([0, 0, 0, 1] * 3 + [0] * 4, bool)  # ... and the translation entries
_LOG_MANIPULABILITY_FLOOR = -30.0  # singular samples: still scores, just poor ones
_MARGIN_FLOOR = 1e-6  # (the same for samples on a limit)


def _limit_margin(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Per row of q: min over the joints with finite limits of the distance to the nearer limit, over the
    range (0 on a limit, 0.5 mid-range; 0.5 for a robot without such joints)."""
    vq = robot.vector_indices[0]
    iq = vq[np.isfinite(robot.lower[vq]) & np.isfinite(robot.upper[vq])]
    if len(iq) == 0:
        return np.full(len(q), 0.5)
    u = (q[:, iq] - robot.lower[iq]) / (robot.upper[iq] - robot.lower[iq])
    return np.minimum(u, 1.0 - u).min(axis=1)


def _frame_samples(robot: Robot, fid: int, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, log manipulability) of the samples Q (n x nq): H[s] the frame's pose at Q[s], flattened row by
    row; log sqrt(det(J J^T)) of its frame Jacobian (6 x nv; -inf when singular). With the compiled
    kernel where it takes the robot (about 0.15 s for 100,000 samples), else Pinocchio's FK (about 2 s)."""
    from .kernel.arm import kernel_arm  # (the kernel imports robot, like this module)
    from .kernel.samples import frame_samples

    n, model = len(Q), robot.model
    H = np.empty((n, 16))  # each sample's pose, flattened row by row
    log_m = np.empty(n)  # log sqrt(det(J J^T)), J the frame Jacobian (6 x nv)
    arm = kernel_arm(robot, fid)
    if not isinstance(arm, str):  # (a str: why the kernel cannot take this robot)
        c = arm.chain
        frame_samples(c.kind, c.axis, c.placement, c.iq, c.iv, c.path, c.tool, model.nv, Q, H, log_m)
        return H, log_m
    data = model.createData()
    J = np.empty((min(n, 10_000), 6, model.nv))  # (in chunks: bounded memory)
    for i, q in enumerate(Q):
        pin.computeJointJacobians(model, data, q)
        H[i] = pin.updateFramePlacement(model, data, fid).homogeneous.ravel()
        J[i % len(J)] = pin.getFrameJacobian(model, data, fid, pin.LOCAL).reshape(6, model.nv)  # ((6,) when nv = 1)
        if i % len(J) == len(J) - 1 or i == n - 1:  # a chunk of c Jacobians is full (or the last)
            c = i % len(J) + 1
            sign, logdet = np.linalg.slogdet(np.einsum("kij,klj->kil", J[:c], J[:c]))
            log_m[i + 1 - c: i + 1] = np.where(sign > 0, 0.5 * logdet, -np.inf)
    return H, log_m


class SeedTable:
    """Nearest-pose lookup over `n` random configurations of `robot` (frame poses in the world).

    Attributes:
        q: (n, nq) configurations, within the limits.
        log_manipulability: (n,) log sqrt(det(J J^T)) of each sample's frame Jacobian (-inf: singular).
        limit_margin: (n,) each sample's least distance to a joint limit, over the joint's range (0 to 0.5).
        w, m, l: the orientation, manipulability and limit-margin weights (m^2) of the score.
    """

    def __init__(self, robot: Robot, frame: str | int | None = None, n: int = 100_000, clusters: int = 256,
                 orientation_weight: float = 0.0625, manipulability_weight: float = 0.01, limit_weight: float = 0.005,
                 seed: int = 0x6B696E696B):
        if not (isinstance(n, (int, np.integer)) and n >= 1 and isinstance(clusters, (int, np.integer)) and clusters >= 1):
            raise ValueError(f"n and clusters must be positive integers, got n={n!r}, clusters={clusters!r}")
        if not all(x >= 0 for x in (orientation_weight, manipulability_weight, limit_weight)):  # (NaN fails too)
            raise ValueError("the weights must be >= 0 (m^2), got orientation_weight="
                             f"{orientation_weight!r}, manipulability_weight={manipulability_weight!r}, limit_weight={limit_weight!r}")
        rng = np.random.default_rng(seed)
        fid = robot.frame_id(frame)
        self.q = robot.random_configurations(n, rng)
        H, self.log_manipulability = _frame_samples(robot, fid, self.q)
        self.w, self.m, self.l = w, m, lw = float(orientation_weight), float(manipulability_weight), float(limit_weight)
        # score(s) = 2 p_s.p* + w tr(R_s^T R*) - |p_s|^2 (+ const) = x_s . vec(T*), with vec(T*) = T*.homogeneous
        # flattened: (R*_0, p*_0, R*_1, p*_1, R*_2, p*_2, 0, 0, 0, 1), so x_s = (w R_s0, 2 p_s0, ..., 0, 0, 0, -|p_s|^2)
        X = np.zeros((n, 16))
        X[:, _ROTATION] = w * H[:, _ROTATION]
        X[:, _POSITION] = 2 * H[:, _POSITION]
        X[:, 15] = -np.einsum("ij,ij->i", H[:, _POSITION], H[:, _POSITION])
        # a pose query (v[12] = 1, see _query) adds m log manipulability: between samples about as near, the
        # better conditioned (measured on 1,000 benchmark targets: the first start fails for 8-16 % of
        # targets instead of 14-20 %); a position query does not (there it cost iterations)
        X[:, 12] = m * np.maximum(self.log_manipulability, _LOG_MANIPULABILITY_FLOOR)
        # ... and l log(limit margin): samples away from the joint limits (first-start failures: 8 -> 6 %
        # on the Panda, 16 -> 13 % on the Kinova)
        self.limit_margin = _limit_margin(robot, self.q)
        X[:, 12] += lw * np.log(np.maximum(self.limit_margin, _MARGIN_FLOOR))
        # float32 rows: half the memory a query reads (from RAM, mostly: a cluster is 25 KB), which showed on
        # this shared VM: kinik's median over RTB's 0.83 against 0.90 with float64 (mean of six runs each)
        X = X.astype(np.float32)
        # clusters: centres are random samples; each sample joins the centre it scores best against
        centres = rng.choice(n, size=min(clusters, n), replace=False)
        label = np.argmax(H.astype(np.float32) @ X[centres].T, axis=1)  # (H[:, 12] = 0: by pose alone)
        order = np.argsort(label, kind="stable")  # the samples, cluster by cluster
        counts = np.bincount(label, minlength=len(centres))
        ends = np.cumsum(counts)
        self._X = X[order]  # the rows, cluster by cluster ...
        self._order = order  # ... and their samples (row i is sample order[i])
        kept = counts > 0  # (samples that all share one pose, e.g. a frame fixed to the base, leave clusters empty)
        self._centres = X[centres][kept]
        self._centres[:, 12] = 0.0  # clusters are chosen by pose alone
        self._set_clusters(np.stack([np.r_[0, ends[:-1]], ends], axis=1)[kept])

    def _set_clusters(self, bounds: np.ndarray) -> None:
        self._clusters = [(a, b) for a, b in bounds.tolist()]  # each cluster's first and last-plus-one row
        self._blocks = [self._X[a:b] for a, b in self._clusters]  # views, one per cluster

    # ------------------------------------------------------------- stored on disk
    _ARRAYS = ("q", "log_manipulability", "limit_margin", "_X", "_order", "_centres")

    def save(self, path: str | Path) -> None:
        """Write the table to `path` (numpy's .npz); `SeedTable.load` reads it back, the same bit for bit."""
        arrays = {name.lstrip("_"): getattr(self, name) for name in self._ARRAYS}
        np.savez(path, bounds=np.array(self._clusters, dtype=np.int64).reshape(-1, 2),
                 weights=np.array([self.w, self.m, self.l]), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "SeedTable":
        """The table `save` wrote to `path` (FileNotFoundError if there is none; ValueError if it is not one)."""
        table = cls.__new__(cls)
        try:
            with np.load(path) as f:
                for name in cls._ARRAYS:
                    setattr(table, name, f[name.lstrip("_")])
                bounds, (table.w, table.m, table.l) = f["bounds"], f["weights"].tolist()
        except (KeyError, ValueError, OSError, zipfile.BadZipFile) as err:
            if isinstance(err, FileNotFoundError):
                raise
            raise ValueError(f"{path} is not a kinik seed table ({err}); delete it, or write one with SeedTable.save") from None
        n = len(table.q)
        if not (table._X.shape == (n, 16) and table._order.shape == (n,) and bounds.ndim == 2
                and bounds.shape[1:] == (2,) and table._centres.shape == (len(bounds), 16)
                and (n == 0 or bounds.max() <= n)):
            raise ValueError(f"{path} holds inconsistent seed-table arrays; delete it")
        table._set_clusters(bounds)
        return table

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a compiled query needs, read-only: (q (n, nq), order (n,): the sample of each row,
        rows (n, 16) float32 cluster by cluster, centres (clusters, 16) float32, bounds (clusters, 2):
        each cluster's first and last-plus-one row). A row's score is rows[i] . v (see `_query`)."""
        bounds = np.array(self._clusters, dtype=np.int64).reshape(-1, 2)
        out = (self.q, self._order.astype(np.int64), self._X, self._centres, bounds)
        for a in out:
            a.flags.writeable = False
        return out

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) frame positions (m), in the order of `q` (as scored: float32, to ~1e-7 m)."""
        out = np.empty((len(self.q), 3))
        out[self._order] = self._X[:, _POSITION] / 2
        return out

    @property
    def rotations(self) -> np.ndarray:
        """(n, 3, 3) frame rotations, in the order of `q` (as scored: float32, to ~1e-7)."""
        out = np.empty((len(self.q), 9))
        out[self._order] = self._X[:, _ROTATION] / self.w
        return out.reshape(-1, 3, 3)

    def nearest(self, target: pin.SE3 | np.ndarray) -> np.ndarray:
        """The stored q whose pose is nearest the target (SE3), or whose position is nearest (3-vector)."""
        v = self._query(target)
        k = self._centres.dot(v).argmax()  # (ndarray.dot and .argmax: cheaper calls than @ and np.argmax)
        return self.q[self._order[self._clusters[k][0] + self._blocks[k].dot(v).argmax()]].copy()

    def candidates(self, target: pin.SE3 | np.ndarray, k: int = 5) -> Iterator[np.ndarray]:
        """The best sample of each of the k best-scoring clusters, best first (the first is `nearest`),
        made one at a time: starts in other regions of the workspace, for restarts when the nearest fails."""
        v = self._query(target)
        for c in np.argsort(-self._centres.dot(v))[:k]:
            yield self.q[self._order[self._clusters[c][0] + self._blocks[c].dot(v).argmax()]].copy()

    @staticmethod
    def _query(target) -> np.ndarray:
        """vec(T*): the target's homogeneous matrix, flattened, with v[12] = 1 (the manipulability term); for
        a position p*, the translation entries and v[15] = 1 alone (no orientation nor manipulability term)."""
        if type(target) is pin.SE3:
            v = target.homogeneous.ravel().astype(np.float32)
            v[12] = 1.0
            return v
        v = np.zeros(16, np.float32)
        v[_POSITION] = target
        v[15] = 1.0
        return v


# ----------------------------------------------------------------------------- the disk cache
def cache_dir() -> Path | None:
    """Where a robot's default seed tables are kept between processes: $KINIK_CACHE_DIR, else
    $XDG_CACHE_HOME/kinik (default ~/.cache/kinik); None (no disk cache) when KINIK_CACHE_DIR is set empty."""
    own = os.environ.get("KINIK_CACHE_DIR")
    if own is not None:
        return Path(own) if own else None
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "kinik"


def default_table(robot: Robot, frame: str | int | None = None) -> SeedTable:
    """`SeedTable(robot, frame)` (the defaults): read from the disk cache (`cache_dir`) when it holds the table of
    this very model, limits, frame and kinik source, else built (about 0.5 s) and stored there. A cache that
    cannot be read or written is rebuilt or skipped, never an error."""
    folder = cache_dir()
    fid = robot.frame_id(frame)
    if folder is None:
        return SeedTable(robot, fid)
    path = folder / "seed-tables" / f"{_table_key(robot, fid)}.npz"
    try:
        table = SeedTable.load(path)
        if table.q.shape[1:] == (robot.nq,):
            os.utime(path)  # (used now: the pruning below keeps the most recently used)
            return table
    except (OSError, ValueError):  # none yet, or unreadable: build it
        pass
    table = SeedTable(robot, fid)
    try:  # (written beside, then renamed: a reader never sees half a file)
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f"{path.stem}.{os.getpid()}.part.npz")
        table.save(part)
        os.replace(part, path)
        _prune(path.parent, CACHED_TABLES)
    except OSError:
        pass
    return table


#: how many seed tables the disk cache keeps (14 MB each for a 6-7 joint arm): the most recently used
CACHED_TABLES = 32


def _prune(folder: Path, keep: int) -> None:
    """Delete all but the `keep` most recently used tables in folder (a new kinik or an edited robot
    leaves its old tables behind)."""
    tables = [p for p in folder.glob("*.npz") if ".part" not in p.suffixes]  # (not another process's file being written)
    tables.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    for old in tables[keep:]:
        old.unlink(missing_ok=True)


def _table_key(robot: Robot, fid: int) -> str:
    """A digest of everything the default table depends on: the model (Pinocchio's serialisation: joints,
    placements, frames), the limits, the frame, kinik's source, numpy's and numba's versions."""
    h = hashlib.sha256(b"kinik seed table 1")
    for name in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(name.read_bytes())
    h.update(f"{np.__version__} {numba.__version__} {fid}".encode())
    h.update(robot.model.saveToString().encode())
    h.update(np.ascontiguousarray(robot.lower).tobytes() + np.ascontiguousarray(robot.upper).tobytes())
    return h.hexdigest()[:32]
