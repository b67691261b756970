"""A seed table: precomputed FK samples, searched for the pose nearest a target.

IK from the nearest sample needs fewer iterations than from a fixed posture;
when it fails, the best samples of the next clusters (`candidates`) are better
restarts than random configurations: more of them converge where the nearest failed
(bench/results/design_measurements.md).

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
table. The default 100,000 samples (14 MB) put the median start fewer LM iterations from the target than
20,000 do (bench/results/design_measurements.md; `python -m bench call` has what a query costs).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import stat
import tempfile
import time
import warnings
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Iterator

import numba
import numpy as np
import pinocchio as pin

from .checks import refuse_bool
from .errors import KernelError, SeedTableError
from .kernel.chain import build_chain
from .kernel.rules import UNIT_TOL
from .kernel.jit import call_or_recompile
from .kernel.samples import frame_samples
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
    kernel where it takes the robot, else Pinocchio's FK (an order of magnitude slower)."""
    n, model = len(Q), robot.model
    H = np.empty((n, 16))  # each sample's pose, flattened row by row
    log_m = np.empty(n)  # log sqrt(det(J J^T)), J the frame Jacobian (6 x nv)
    try:
        arm = build_chain(model, fid).arm()
    except KernelError:  # a joint the kernel lacks: Pinocchio's FK below
        arm = None
    if arm is not None:
        call_or_recompile(frame_samples, arm, np.ascontiguousarray(Q, dtype=np.float64), H, log_m)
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
        made_in: how long `default_table` took to read or build it (s; 0.0 for a table made directly): a
            caller whose lookup took at least as long made it (IKResult.setup_time).
    """

    made_in = 0.0

    def __init__(self, robot: Robot, frame: str | int | None = None, n: int = 100_000, clusters: int = 256,
                 orientation_weight: float = 0.0625, manipulability_weight: float = 0.01, limit_weight: float = 0.005,
                 seed: int = 0x6B696E696B):
        for name, x in (("n", n), ("clusters", clusters), ("orientation_weight", orientation_weight),
                        ("manipulability_weight", manipulability_weight), ("limit_weight", limit_weight)):
            refuse_bool(x, name, "a number")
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
        # better conditioned (fewer first starts fail: bench/results/design_measurements.md); a position query
        # does not (there it cost iterations)
        X[:, 12] = m * np.maximum(self.log_manipulability, _LOG_MANIPULABILITY_FLOOR)
        # ... and l log(limit margin): samples away from the joint limits (fewer first-start failures again)
        self.limit_margin = _limit_margin(robot, self.q)
        X[:, 12] += lw * np.log(np.maximum(self.limit_margin, _MARGIN_FLOOR))
        # float32 rows: half the memory a query reads (from RAM, mostly: a cluster is tens of KB), and the
        # kernel scores them in float32 too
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
    def save(self, path: str | Path | BinaryIO) -> None:
        """Write the table to `path` (a file name or a binary file; numpy's .npz, uncompressed, with the file
        format's version and a sha256 digest of the arrays); `SeedTable.load` reads it back, the same bit for bit."""
        arrays = self._stored()
        np.savez(path, format=np.array(FILE_FORMAT, np.int64), digest=_digest(arrays), **arrays)

    def _stored(self) -> dict[str, np.ndarray]:
        """The arrays a file holds, by name, each C-contiguous in the dtype `_LAYOUT` gives it."""
        arrays = {"q": self.q, "log_manipulability": self.log_manipulability, "limit_margin": self.limit_margin,
                  "X": self._X, "order": self._order, "centres": self._centres,
                  "bounds": np.array(self._clusters, dtype=np.int64).reshape(-1, 2),
                  "weights": np.array([self.w, self.m, self.l])}
        return {name: np.ascontiguousarray(arrays[name], dtype=_LAYOUT[name][0]) for name in _CONTENT}

    @classmethod
    def load(cls, path: str | Path, *, robot: Robot | None = None, frame: str | int | None = None) -> "SeedTable":
        """The table `save` wrote to `path`, checked before use: a regular file (a FIFO or a device is refused
        unread), numpy's .npz with every array of the expected dtype and shape, this kinik's file format, the
        digest, finite values, row indices and cluster bounds within range; with `robot`, every q within its
        limits and of its size, and (with `frame` too) a few samples' poses against Pinocchio's FK.
        FileNotFoundError if there is no such file; SeedTableError (a ValueError) saying what is wrong otherwise."""
        try:
            return _read_table(Path(path), robot, None if robot is None or frame is None else robot.frame_id(frame))
        except FileNotFoundError:
            raise
        except (_Doubt, OSError) as doubt:  # (an OSError: e.g. no permission to read it)
            for_robot = "" if robot is None else f" for robot {robot.name!r}"
            raise SeedTableError(f"{path} is not a kinik seed table{for_robot}: {_one_line(doubt)}; delete it, or "
                                 "write one with SeedTable.save") from None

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

    def nearest(self, target: pin.SE3 | np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """The stored q whose pose is nearest the target (SE3), or whose position is nearest (3-vector); mask
        (16 entries of 0 or 1) drops entries of the query (kinik.tasks.seed_mask: the axes a task frees)."""
        v = self._query(target, mask)
        k = self._centres.dot(v).argmax()  # (ndarray.dot and .argmax: cheaper calls than @ and np.argmax)
        return self.q[self._order[self._clusters[k][0] + self._blocks[k].dot(v).argmax()]].copy()

    @property
    def n_clusters(self) -> int:
        """How many clusters the samples are grouped in (what `candidates` can give at most)."""
        return len(self._clusters)

    def candidates(self, target: pin.SE3 | np.ndarray, k: int = 5, mask: np.ndarray | None = None) -> Iterator[np.ndarray]:
        """The best sample of each of the k best-scoring clusters, best first (the first is `nearest`),
        made one at a time: starts in other regions of the workspace, for restarts when the nearest fails."""
        v = self._query(target, mask)
        for c in np.argsort(-self._centres.dot(v), kind="stable")[:k]:  # (ties: the lower index, as the kernel)
            yield self.q[self._order[self._clusters[c][0] + self._blocks[c].dot(v).argmax()]].copy()

    @staticmethod
    def _query(target, mask: np.ndarray | None = None) -> np.ndarray:
        v = SeedTable._vector(target)
        return v if mask is None else v * mask.astype(np.float32)

    @staticmethod
    def _vector(target) -> np.ndarray:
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
    this very model, limits, frame and kinik source, else built and stored there. The file is checked
    before use (`SeedTable.load`); one that fails a check is rebuilt and replaced, and a cache that cannot be
    written is done without: each with a one-line RuntimeWarning naming the file. Never an error."""
    start = time.perf_counter()
    table = _default_table(robot, frame)
    table.made_in = time.perf_counter() - start
    return table


def _default_table(robot: Robot, frame: str | int | None) -> SeedTable:
    folder = cache_dir()
    fid = robot.frame_id(frame)
    if folder is None:
        return SeedTable(robot, fid)
    path = folder / "seed-tables" / f"{_table_key(robot, fid)}.npz"
    try:
        table = _read_table(path, robot, fid)
    except (FileNotFoundError, NotADirectoryError):  # none yet (or no folder for it): build it
        doubt = None
    except _Doubt as err:
        doubt = str(err)
    except OSError as err:  # e.g. no permission to read it
        doubt = _one_line(err)
    else:
        with contextlib.suppress(OSError):
            os.utime(path)  # (used now: the pruning below keeps the most recently used)
        return table
    table = SeedTable(robot, fid)
    failure = _store(table, path)
    if doubt is not None and failure is None:
        warnings.warn(f"kinik: the seed-table cache file {path} was not usable ({doubt}); rebuilt and replaced it",
                      RuntimeWarning, stacklevel=2)
    elif doubt is not None:
        warnings.warn(f"kinik: the seed-table cache file {path} is not usable ({doubt}) and cannot be replaced "
                      f"({failure}); working without the disk cache", RuntimeWarning, stacklevel=2)
    elif failure is not None:
        warnings.warn(f"kinik: cannot write the seed-table cache file {path} ({failure}); working without the disk "
                      "cache (set KINIK_CACHE_DIR to a writable folder, or to '' to turn it off)",
                      RuntimeWarning, stacklevel=2)
    return table


def _store(table: SeedTable, path: Path) -> str | None:
    """Write `table` to `path` atomically: into a temporary file in the same folder, then renamed over `path`
    (a reader never sees half a file; a failed write leaves nothing behind). None, or why it failed."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, part = tempfile.mkstemp(dir=path.parent, prefix=f"{path.stem}.", suffix=".part.npz")
    except OSError as err:
        return _one_line(err)
    try:
        with os.fdopen(fd, "wb") as fh:
            table.save(fh)
        os.replace(part, path)
    except BaseException as err:  # (a full disk, a folder in the file's place; an interrupt too: then re-raised)
        with contextlib.suppress(OSError):
            os.unlink(part)
        if isinstance(err, OSError):
            return _one_line(err)
        raise
    _prune(path.parent, CACHED_TABLES)
    return None


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


#: how many seed tables the disk cache keeps (14 MB each for a 6-7 joint arm): the most recently used
CACHED_TABLES = 32


def _prune(folder: Path, keep: int) -> None:
    """Delete all but the `keep` most recently used tables in folder (a new kinik or an edited robot
    leaves its old tables behind); best effort: a file another process removed first, or anything but a
    regular file, is passed over."""
    tables = []
    for p in folder.glob("*.npz"):
        if ".part" in p.suffixes:  # (not another process's file being written)
            continue
        with contextlib.suppress(OSError):
            st = p.lstat()
            if stat.S_ISREG(st.st_mode):
                tables.append((st.st_mtime, p))
    tables.sort(key=lambda t: t[0], reverse=True)
    for _, old in tables[keep:]:
        with contextlib.suppress(OSError):
            old.unlink()


# ----------------------------------------------------------------------------- reading a file, checked
#: the version of the file layout below: a file of another is rebuilt
FILE_FORMAT = 2

#: every array a file holds: dtype and number of dimensions
_LAYOUT = {"q": ("<f8", 2), "log_manipulability": ("<f8", 1), "limit_margin": ("<f8", 1), "X": ("<f4", 2),
           "order": ("<i8", 1), "centres": ("<f4", 2), "bounds": ("<i8", 2), "weights": ("<f8", 1),
           "format": ("<i8", 0), "digest": ("|u1", 1)}
_CONTENT = ("q", "log_manipulability", "limit_margin", "X", "order", "centres", "bounds", "weights")  # (digested)
_SPOT_CHECKS = 8  # samples whose stored pose is compared with Pinocchio's FK on load


class _Doubt(Exception):
    """Why a seed-table file is not used (one line)."""


def _digest(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """sha256 of the file format and of each content array's name, dtype, shape and bytes, as 32 uint8."""
    h = hashlib.sha256(f"kinik seed table file {FILE_FORMAT}".encode())
    for name in _CONTENT:
        a = arrays[name]
        h.update(f"{name} {a.dtype.str} {a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return np.frombuffer(h.digest(), np.uint8).copy()


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _not_regular(mode: int) -> str | None:
    if stat.S_ISREG(mode):
        return None
    return "not a regular file but " + next((what for test, what in _KINDS if test(mode)), "a special file")


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of the .npz at `path`, each header checked (dtype, dimensions, a size the file holds) before
    its data is read: a damaged or foreign file never makes it allocate more than the file's size."""
    why = _not_regular(os.stat(path).st_mode)  # (FileNotFoundError passes on)
    if why:  # refused unopened: opening a FIFO blocks, reading a device may never end
        raise _Doubt(why)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # (and if it was swapped meanwhile:)
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        why = _not_regular(st.st_mode)
        if why:
            raise _Doubt(why)
        if st.st_size == 0:
            raise _Doubt("the file is empty")
        try:
            with zipfile.ZipFile(fh) as z:
                names = {info.filename: info for info in z.infolist()}
                wanted = {f"{name}.npy" for name in _LAYOUT}
                if set(names) != wanted:
                    missing, extra = sorted(wanted - set(names)), sorted(set(names) - wanted)
                    raise _Doubt(f"its arrays are not a seed table's (missing {missing or 'none'}, "
                                 f"unexpected {extra or 'none'})")
                return {name: _read_member(z, names[f"{name}.npy"], name, st.st_size) for name in _LAYOUT}
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, OSError) as err:
            raise _Doubt(f"not a readable .npz file ({_one_line(err)})") from None


def _read_member(z: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, file_size: int) -> np.ndarray:
    dtype, ndim = _LAYOUT[name]
    if info.compress_type != zipfile.ZIP_STORED or info.file_size > file_size:
        raise _Doubt(f"array {name!r} is compressed or larger than the file")
    with z.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dt = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dt = np.lib.format.read_array_header_2_0(f)
        else:
            raise _Doubt(f"array {name!r} has an unknown .npy version {version}")
        if dt.str != dtype or len(shape) != ndim or fortran:
            raise _Doubt(f"array {name!r} is {dt.str} of {len(shape)} dimensions{' (Fortran order)' if fortran else ''}, "
                         f"expected {dtype} of {ndim}")
        nbytes = math.prod(shape) * dt.itemsize
        if nbytes > info.file_size:
            raise _Doubt(f"array {name!r} claims shape {shape}, more than the file holds")
        data = f.read(nbytes + 1)  # (zipfile checks the CRC on reaching the end)
    if len(data) != nbytes:
        raise _Doubt(f"array {name!r} holds {len(data)} bytes, its shape {shape} needs {nbytes}")
    return np.frombuffer(data, dt).reshape(shape)  # (read-only: the table never writes its arrays)


def _read_table(path: Path, robot: Robot | None, fid: int | None) -> SeedTable:
    """The table at `path`, every check of `SeedTable.load` passed; _Doubt saying which failed."""
    a = _read_arrays(path)
    if int(a["format"]) != FILE_FORMAT:
        raise _Doubt(f"file format {int(a['format'])}, this kinik reads {FILE_FORMAT}")
    if not np.array_equal(a["digest"], _digest(a)):
        raise _Doubt("its sha256 digest does not match its content (damaged or changed since written)")
    q, X, order, centres, bounds = a["q"], a["X"], a["order"], a["centres"], a["bounds"]
    n, k = len(q), len(bounds)
    shapes = {"log_manipulability": (n,), "limit_margin": (n,), "X": (n, 16), "order": (n,), "centres": (k, 16),
              "bounds": (k, 2), "weights": (3,)}
    for name, shape in shapes.items():
        if a[name].shape != shape:
            raise _Doubt(f"array {name!r} has shape {a[name].shape}, expected {shape} (q: {q.shape})")
    if n == 0 or k == 0:
        raise _Doubt(f"it holds no samples ({n}) or no clusters ({k})")
    for name in ("q", "X", "centres", "limit_margin", "weights"):
        if not np.isfinite(a[name]).all():
            raise _Doubt(f"array {name!r} has NaN or inf entries")
    if X[:, 13:15].any() or centres[:, 13:15].any():  # (no pose entry there: the kernel does not read them)
        raise _Doubt("arrays 'X' and 'centres' have entries in columns 13 and 14, which a seed table leaves 0")
    lm = a["log_manipulability"]
    if np.isnan(lm).any() or (lm == np.inf).any():  # (-inf: a singular sample)
        raise _Doubt("array 'log_manipulability' has NaN or +inf entries")
    if not ((a["limit_margin"] >= 0) & (a["limit_margin"] <= 0.5)).all() or not (a["weights"] >= 0).all():
        raise _Doubt("limit margins outside [0, 0.5] or negative weights")
    if not (order.min() >= 0 and order.max() < n and (np.bincount(order, minlength=n) == 1).all()):
        raise _Doubt(f"its row order is not a permutation of the {n} samples")
    starts, ends = bounds[:, 0], bounds[:, 1]
    if not (starts[0] == 0 and ends[-1] == n and (starts < ends).all() and (starts[1:] == ends[:-1]).all()):
        raise _Doubt(f"its cluster bounds are not consecutive non-empty row ranges covering rows 0..{n - 1}")
    if robot is not None:
        _check_samples(robot, fid, q, X, order, float(a["weights"][0]))
    table = SeedTable.__new__(SeedTable)
    table.q, table.log_manipulability, table.limit_margin = q, lm, a["limit_margin"]
    table._X, table._order, table._centres = X, order, centres
    table.w, table.m, table.l = a["weights"].tolist()
    table._set_clusters(bounds)
    return table


def _check_samples(robot: Robot, fid: int | None, q: np.ndarray, X: np.ndarray, order: np.ndarray, w: float) -> None:
    """Every q of robot's size, within its limits (1e-9), continuous joints' (cos, sin) pairs unit; with a frame,
    a few samples' stored poses (as scored: float32) equal to Pinocchio's FK of their q."""
    if q.shape[1] != robot.nq:
        raise _Doubt(f"its samples have {q.shape[1]} coordinates, robot {robot.name!r} has nq = {robot.nq}")
    vq = robot.vector_indices[0]
    low, high = q[:, vq] < robot.lower[vq] - 1e-9, q[:, vq] > robot.upper[vq] + 1e-9
    if low.any() or high.any():
        s, j = np.argwhere(low | high)[0]
        i = vq[j]
        raise _Doubt(f"sample {s} has q[{i}] = {float(q[s, i])!r}, outside the limits [{float(robot.lower[i]):.6g}, "
                     f"{float(robot.upper[i]):.6g}]")
    model = robot.model
    for joint in model.joints[1:]:
        if joint.nq == 2 and joint.nv == 1:  # continuous: (cos t, sin t)
            i = joint.idx_q
            if (np.abs(q[:, i] ** 2 + q[:, i + 1] ** 2 - 1.0) > UNIT_TOL).any():
                raise _Doubt(f"q[{i}:{i + 2}] is not a unit (cos, sin) pair in every sample")
    if fid is None:
        return
    data = model.createData()
    for row in np.linspace(0, len(q) - 1, min(_SPOT_CHECKS, len(q))).astype(int):
        pin.forwardKinematics(model, data, q[order[row]])
        H = pin.updateFramePlacement(model, data, fid).homogeneous.ravel()
        stored = np.r_[X[row, _POSITION] / 2, X[row, _ROTATION] / w if w > 0 else H[_ROTATION]]
        if not np.allclose(stored, np.r_[H[_POSITION], H[_ROTATION]], rtol=1e-5, atol=1e-5):
            raise _Doubt(f"sample {order[row]}'s stored pose is not the FK of its q (a table of another robot or frame?)")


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
