"""The records the compiled functions take: the arm, its seed table, the problem, the options, the output,
and the workspace of one call. The arm, the table, the plan and the workspace are held by
reference (numba structrefs: a call hands on one reference, not each of their arrays); the problem, the
options and the output, made by Python at every call, are namedtuples (cheaper to make there).

    Arm       the chain (kinik.kernel.chain.Chain's arrays), the limits and the sampling ranges
    Table     the seed table: q (rows x nq), order, bounds (cluster row ranges), columns (its samples, float32),
              largest (the largest cluster's size)
    Problem   target (4x4), planes (m x 4: n_x n_y n_z offset), q0 (nq), clear (a Clear: the obstacles and
              pairs a converged start must be clear of, empty for none), margin (m), task (a Task); see
              `problem`
    Plan      what a solve keeps from call to call: the arm, the table and the Problem's planes, clear,
              margin and task (the solve entry takes it with the target and q0, by reference: the usual
              call hands on one made once); see `plan`
    Options   residual, method, seeded, pose_target, tol, max_iter, restarts, seed, record, first_start,
              last_start (see `options`)
    Out       q (nq), lam (m), info (rules.N_INFO), path (rows x nq), errors (rows): the best start so far;
              bound (pairs): the cover's bound on each pair's distance at a converged start (kernel.cover)
    Extra     an Out less its q, as the solve entry takes it (beside q): lam, info (empty: the entry's own,
              for a caller that reads only the result), path, errors, bound
    Clear     sphere covers of the arm's collision objects and the obstacles as primitives, the pairs to
              check (kernel.cover)
    Task      weights and tolerance (6 each) on the error's components and their axes (rules.UNSHAPED,
              TARGET_AXES, WORLD_AXES: kernel.residual.shape), reference (nq) and preference (nv) of the
              null-space posture objective (empty: none; kernel.nullspace), the seed query's mask (16),
              the null-space orientation objective's preferred pose (4x4, or 0 x 4: none) and weight, the
              manipulability objective's scale (0: none); see `task`
    Work      a call's scratch, made by `work`, reused by the next calls of its shapes (`workspace`)

Every array is float64 (int64 for indices, float32 for the table's columns, bool for masks) and
C-contiguous, and every scalar a Python int, float or bool: one set of types, so numba compiles one
version of each function.
"""

from __future__ import annotations

import threading
from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

from .jit import direct_call, kernel_jit
from .residual import size as residual_size
from .rules import BUDGET, N_CARRY, N_INFO, UNSHAPED

__all__ = ["Arm", "Table", "Problem", "Plan", "Options", "Out", "Extra", "Search", "Work", "Clear", "Task", "arm", "table",
           "no_table", "clear", "no_clear", "task", "no_task", "problem", "plan", "new_plan", "entry_arguments", "options",
           "search", "out", "work", "new_work", "workspace", "laid_out", "copy", "copy_matrix", "fill"]

Problem = namedtuple("Problem", "target planes q0 clear margin task")
Options = namedtuple("Options", "residual method seeded pose_target tol max_iter restarts seed record first_start "
                                "last_start")
Out = namedtuple("Out", "q lam info path errors bound")
Extra = namedtuple("Extra", "lam info path errors bound")
Search = namedtuple("Search", "randoms queue found info reference turn lower upper wrapped separation patience "
                              "state query scores ranks taken")
_WORK_FIELDS = ("target planes cs zo T T_new Jf r r_new J J_new q q_new q_best q_soc q_start g dq scratch soc M L S "
                "active c c_new lam lam_new A corr kkt carry twist stats path errors query32 scores32 block32 ranks taken poses "
                "centres task clear margin")


class _RecordType(types.StructRef):
    """The numba type of a record held by reference (fields typed as given, literals widened)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


def _record(name: str, record_type, fields: str, doc: str):
    """A record held by reference (numba's structref) of the registered type `record_type`: a compiled call
    hands on one reference to it, where a namedtuple's arrays would each be passed, and counted, at every
    call. Its fields read as attributes, in compiled code and (for tests and checks: each field's reader
    compiles on first use) in Python. (The types are module-level classes: numba's disk cache finds a
    compiled function again by its argument types, pickled by name.)"""
    names = fields.split()
    proxy = type(name, (structref.StructRefProxy,), {"__doc__": doc, "__module__": __name__,
                                                     **{f: _field(f) for f in names}})
    structref.define_proxy(proxy, record_type, names)
    return proxy


def _field(name: str) -> property:
    """A Python property reading field `name` of a record (a small compiled reader, made when first read)."""
    reader = []

    def get(record):
        if not reader:
            namespace: dict = {}
            exec(f"def read(record):\n    return record.{name}\n", namespace)  # (numba reads a field by name only)
            reader.append(njit(namespace["read"]))
        return reader[0](record)

    return property(get, doc=f"the record's field {name!r}")


@structref.register
class ArmType(_RecordType):
    """The numba type of an Arm."""


@structref.register
class TableType(_RecordType):
    """The numba type of a Table."""


@structref.register
class ClearType(_RecordType):
    """The numba type of a Clear."""


@structref.register
class TaskType(_RecordType):
    """The numba type of a Task."""


@structref.register
class PlanType(_RecordType):
    """The numba type of a Plan."""


@structref.register
class WorkType(_RecordType):
    """The numba type of a Work."""


Arm = _record("Arm", ArmType, "kind axis placement iq iv path tool lower upper vq vv sample_lower sample_span nv",
              "A robot's chain to one frame for the kernel (see `arm`).")
Table = _record("Table", TableType, "q order bounds columns largest", "A seed table's arrays for the kernel (see `table`).")
Work = _record("Work", WorkType, _WORK_FIELDS, "A call's scratch (see `work` and `workspace`).")
Task = _record("Task", TaskType, "weights tolerance axes reference preference seed_mask orientation orientation_weight "
              "manipulability",
              "How a solve weighs its error and what it decreases in the null space (see `task`).")
Clear = _record("Clear", ClearType, "center radius link start around kind inverse size ball pairs",
                "What a converged start must be clear of (see `clear` and kinik.kernel.cover).")
Plan = _record("Plan", PlanType, "arm table planes clear margin task", "What a solve keeps from call to call (see `plan`).")


def arm(chain, sample_lower: np.ndarray, sample_span: np.ndarray, vq: np.ndarray, vv: np.ndarray) -> Arm:
    """The Arm of a checked chain: its arrays, the per-joint sampling ranges of random starts (kernel
    starts.random_configuration) and the q / v indices of the plain-coordinate joints (vq, vv)."""
    # (copies: a robot's read-only arrays and writable ones would each compile a version of the maker)
    f64, i64 = (lambda a: np.array(a, dtype=np.float64)), (lambda a: np.array(a, dtype=np.int64))
    return _new_arm(i64(chain.kind), f64(chain.axis), f64(chain.placement), i64(chain.iq), i64(chain.iv),
                    i64(chain.path), f64(chain.tool), (f64(chain.lower), f64(chain.upper)), (i64(vq), i64(vv)),
                    (f64(sample_lower), f64(sample_span), int(chain.nv)))


def table(q: np.ndarray, order: np.ndarray, bounds: np.ndarray, columns: np.ndarray) -> Table:
    """A seed table's arrays (see kinik.seeds and kernel.starts.seed_start), read-only views (the kernel reads
    them; a seed table's own are read-only, and one version of the maker compiles for both kinds)."""
    bounds = _read_only(bounds, np.int64)
    largest = int((bounds[:, 1] - bounds[:, 0]).max()) if bounds.size else 0
    return _new_table(_read_only(q, np.float64), _read_only(order, np.int64), bounds, _read_only(columns, np.float32),
                      largest)


def _read_only(a, dtype) -> np.ndarray:
    """A read-only C-contiguous view of a (a copy where its dtype or layout is another)."""
    view = np.ascontiguousarray(a, dtype=dtype).view()
    view.flags.writeable = False
    return view


# The records' types, field by field, and their makers: compiled once and kept in numba's disk cache
# (Arm(...) and Table(...) called from Python would compile their constructors again in every process).
_I1, _I2 = types.int64[::1], types.int64[:, ::1]
_F1, _F2, _F3, _S1 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1], types.float32[::1]
ARM_TYPE = ArmType([("kind", _I1), ("axis", _F2), ("placement", _F3), ("iq", _I1), ("iv", _I1), ("path", _I1),
                    ("tool", _F2), ("lower", _F1), ("upper", _F1), ("vq", _I1), ("vv", _I1),
                    ("sample_lower", _F1), ("sample_span", _F1), ("nv", types.int64)])
TABLE_TYPE = TableType([("q", _F2), ("order", _I1), ("bounds", _I2), ("columns", _S1), ("largest", types.int64)])
TASK_TYPE = TaskType([("weights", _F1), ("tolerance", _F1), ("axes", types.int64), ("reference", _F1),
                      ("preference", _F1), ("seed_mask", _F1), ("orientation", _F2), ("orientation_weight", types.float64),
                      ("manipulability", types.float64)])
CLEAR_TYPE = ClearType([("center", _F2), ("radius", _F1), ("link", _I1), ("start", _I1), ("around", _I1),
                        ("kind", _I1), ("inverse", _F3), ("size", _F2), ("ball", _F2), ("pairs", _I2)])
PLAN_TYPE = PlanType([("arm", ARM_TYPE), ("table", TABLE_TYPE), ("planes", _F2), ("clear", CLEAR_TYPE),
                      ("margin", types.float64), ("task", TASK_TYPE)])


@kernel_jit()
def _new_arm(kind, axis, placement, iq, iv, path, tool, limits, indices, sampling):
    a = structref.new(ARM_TYPE)
    a.kind, a.axis, a.placement, a.iq, a.iv, a.path, a.tool = kind, axis, placement, iq, iv, path, tool
    a.lower, a.upper = limits
    a.vq, a.vv = indices
    a.sample_lower, a.sample_span, a.nv = sampling
    return a


@kernel_jit()
def _new_table(q, order, bounds, columns, largest):
    t = structref.new(TABLE_TYPE)
    t.q, t.order, t.bounds, t.columns, t.largest = q, order, bounds, columns, largest
    return t


@kernel_jit()
def _new_task(weights, tolerance, axes, posture, seed_mask, orientation, manipulability):
    t = structref.new(TASK_TYPE)
    t.weights, t.tolerance, t.axes = weights, tolerance, axes
    t.reference, t.preference = posture
    t.seed_mask = seed_mask
    t.orientation, t.orientation_weight = orientation
    t.manipulability = manipulability
    return t


def task(weights: np.ndarray | None = None, tolerance: np.ndarray | None = None, axes: int = UNSHAPED,
         reference: np.ndarray | None = None, preference: np.ndarray | None = None,
         seed_mask: np.ndarray | None = None, orientation: np.ndarray | None = None,
         orientation_weight: float = 1.0, manipulability: float = 0.0) -> Task:
    """A Task: the error's weights and tolerance (6 each; None: 1 and 0) in `axes`, the null-space posture
    objective's reference (nq) and per-joint preference (nv) (None: none), the seed table query's mask
    (16: its entries kept, 1, or dropped, 0; None: every one kept; kinik.tasks.seed_mask), and the null-space
    orientation objective's preferred pose (4x4: its rotation counts; None: none) and weight, and the
    manipulability objective's scale (0: none; kernel.nullspace)."""
    def f64(a, default):  # (1-D: the maker is called without numba's type checks)
        return default if a is None else np.ascontiguousarray(a, dtype=np.float64).reshape(-1)

    rotation = np.zeros((0, 4)) if orientation is None else np.ascontiguousarray(orientation, np.float64).reshape(-1, 4)
    return _made(_new_task, f64(weights, np.ones(6)), f64(tolerance, np.zeros(6)), int(axes),
                 (f64(reference, np.zeros(0)), f64(preference, np.zeros(0))), f64(seed_mask, np.ones(16)),
                 (rotation, float(orientation_weight)), float(manipulability))


_MAKERS: dict = {}  # a record's compiled maker -> its direct call (`_made`)
_MAKERS_LOCK = threading.Lock()


def _made(maker, *args):
    """maker(*args) through its direct call (kernel.jit.direct_call), found once, under a lock: numba's
    dispatcher types every argument at every call, which costs a record made per solve (a Task, a Plan)
    about as much again as the call itself. The caller hands on arguments of the maker's types only."""
    call = _MAKERS.get(maker)
    if call is None:
        with _MAKERS_LOCK:
            call = _MAKERS.get(maker)
            if call is None:
                call = _MAKERS[maker] = direct_call(maker, args)
    return call(*args)


_NO_TASK: list = []


def no_task() -> Task:
    """The Task of a plain solve (weights 1, tolerance 0, no objective; made once, never written)."""
    if not _NO_TASK:
        _NO_TASK.append(task())
    return _NO_TASK[0]


@kernel_jit()
def _new_clear(cover, obstacles, pairs):
    c = structref.new(CLEAR_TYPE)
    c.center, c.radius, c.link, c.start, c.around = cover
    c.kind, c.inverse, c.size, c.ball = obstacles
    c.pairs = pairs
    return c


def clear(cover, obstacles, pairs: np.ndarray) -> Clear:
    """The Clear of a cover (kernel.cover.Cover), obstacles (kernel.cover.Obstacles) and pairs (p x 2)."""
    f64, i64 = (lambda a: np.ascontiguousarray(a, dtype=np.float64)), (lambda a: np.ascontiguousarray(a, np.int64))
    return _new_clear((f64(cover.center).reshape(-1, 3), f64(cover.radius), i64(cover.link), i64(cover.start),
                       i64(cover.around)),
                      (i64(obstacles.kind), f64(obstacles.inverse).reshape(-1, 3, 4), f64(obstacles.size).reshape(-1, 4),
                       f64(obstacles.ball).reshape(-1, 4)),
                      i64(pairs).reshape(-1, 2))


@kernel_jit(inline="always")
def empty_clear():
    """An empty Clear, in compiled code (a batch's rows: nothing to be clear of)."""
    return _new_clear((np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64), np.zeros(1, np.int64),
                       np.zeros(0, np.int64)), (np.zeros(0, np.int64), np.zeros((0, 3, 4)), np.zeros((0, 4)), np.zeros((0, 4))),
                      np.zeros((0, 2), np.int64))


_NO_CLEAR: list = []


def no_clear() -> Clear:
    """The Clear of a solve with nothing to be clear of (empty arrays of the same types; made once)."""
    if not _NO_CLEAR:
        _NO_CLEAR.append(clear(_EmptyCover, _EmptyObstacles, np.zeros((0, 2))))
    return _NO_CLEAR[0]


class _EmptyCover:
    center, radius, link, start, around = np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(1), np.zeros(0)


class _EmptyObstacles:
    kind, inverse, size, ball = np.zeros(0), np.zeros((0, 3, 4)), np.zeros((0, 4)), np.zeros((0, 4))


def problem(target: np.ndarray, planes: np.ndarray, q0: np.ndarray, clear: Clear | None = None,
            margin: float = 0.0, task: Task | None = None) -> Problem:
    """A Problem: the 4x4 target, the planes (m x 4), q0 (nq), what a converged start must be clear of
    by `margin` (m) (None: nothing) and its Task (None: the plain one)."""
    return Problem(target, planes, q0, no_clear() if clear is None else clear, float(margin),
                   no_task() if task is None else task)


@kernel_jit()
def new_plan(arm, table, planes, clear, margin, task):
    """A Plan of its parts (made in compiled code too: a batch's rows share one)."""
    p = structref.new(PLAN_TYPE)
    p.arm, p.table, p.planes, p.clear, p.margin, p.task = arm, table, planes, clear, margin, task
    return p


def plan(arm: Arm, table: Table, planes: np.ndarray | None = None, clear: Clear | None = None, margin: float = 0.0,
         task: Task | None = None) -> Plan:
    """A Plan: the arm, the seed table (`no_table` for a solve from q0), the planes (m x 4; None: none), what a
    converged start must be clear of by `margin` (m) (None: nothing) and the Task (None: the plain one)."""
    rows = np.zeros((0, 4)) if planes is None else np.ascontiguousarray(planes, dtype=np.float64).reshape(-1, 4)
    return _made(new_plan, arm, table, rows, no_clear() if clear is None else clear, float(margin),
                 no_task() if task is None else task)


def entry_arguments(arm: Arm, table: Table, problem: Problem, options: Options, out: Out) -> tuple:
    """The solve entry's arguments after the baton for an Arm, a Table, a Problem, Options and an Out: (plan,
    target, q0, options, q, extra, ws); out's arrays are the entry's, so that it writes them, and ws a
    workspace made for them (`new_work`)."""
    return (plan(arm, table, problem.planes, problem.clear, problem.margin, problem.task), problem.target, problem.q0,
            options, out.q, Extra(out.lam, out.info, out.path, out.errors, out.bound),
            new_work(arm, table, problem, options, out))


def new_work(arm: Arm, table: Table, problem: Problem, options: Options, out: Out) -> "Work":
    """`work` called from Python (through its direct call): a workspace for calls of these records' shapes, which
    the solve entry reuses (`workspace`). Every array of the records writable (read-only ones are other types)."""
    return _made(work, arm, table, problem, options, out)


def no_table(nq: int) -> Table:
    """The Table of a solve from a given q0 (no seed table: empty arrays of the same types)."""
    return table(np.zeros((0, nq)), np.zeros(0), np.zeros((0, 2)), np.zeros(0))


def options(residual: int, method: int, seeded: bool, pose_target: bool, tol: float, max_iter: int,
            restarts: int, seed: int, record: bool, first_start: int = 0, last_start: int = -1) -> Options:
    """The Options of a solve: residual and method codes (kernel.rules), whether starts come from the seed
    table, whether the target is a pose, tol (|F|), max_iter (per start), restarts, the random stream's
    seed (int64), whether to record the path, and the starts of this call (last_start -1: every start)."""
    last = restarts + 1 if last_start < 0 else last_start
    return Options(int(residual), int(method), bool(seeded), bool(pose_target), float(tol), int(max_iter),
                   int(restarts), int(seed), bool(record), int(first_start), int(last))


def search(reference: np.ndarray, turn: np.ndarray, lower: np.ndarray, upper: np.ndarray, wrapped: np.ndarray,
           separation: float, patience: int, capacity: int, clusters: int, budget: int) -> Search:
    """A Search (kernel.entries.search_branches) from its start: reference, lower, upper (nq), turn (the
    revolute joints' q indices), wrapped (nv bools: angles modulo a turn); room for `capacity` branches (each
    with the info, rules.INFO, of the start that found it) and their reflections, the scores of the table's `clusters`; `budget` starts a call; no random starts yet."""
    nq = reference.size
    # (copies: a robot's read-only limits would compile another version of the branch search than `kinik compile`'s)
    reference, turn, lower, upper = (np.array(a, dtype=d) for a, d in ((reference, np.float64), (turn, np.int64),
                                                                         (lower, np.float64), (upper, np.float64)))
    state = np.zeros(8, dtype=np.int64)
    state[BUDGET] = budget
    return Search(np.zeros((0, nq)), np.zeros((2 * capacity * max(turn.size, 1), nq)), np.zeros((capacity, nq)),
                  np.zeros((capacity, N_INFO)), reference, turn, lower, upper, np.array(wrapped, dtype=np.bool_),
                  float(separation), int(patience), state,
                  np.zeros(16, np.float32), np.zeros(clusters, np.float32), np.full(clusters, -1, np.int64),
                  np.zeros(clusters, np.bool_))


def out(nq: int, m: int, rows: int, pairs: int = 0) -> Out:
    """An Out for a solve with m constraints, recording `rows` iterates (0: none), checking `pairs` pairs."""
    return Out(np.empty(nq), np.zeros(m), np.zeros(N_INFO), np.zeros((rows, nq)), np.zeros(rows), np.zeros(pairs))


@kernel_jit(nogil=True, error_model="numpy")
def work(arm, table, problem, options, out):
    """The scratch of one call: a few allocations, one per kind of array (a start reuses them; allocating
    and freeing each array apart cost more than a short solve's iterations). Without a recorded path the
    current start's path is `out`'s empty one."""
    nq, nv, m = problem.q0.size, arm.nv, problem.planes.shape[0]
    n_res = residual_size(options.residual)
    n_path = max(arm.path.size, 1)
    clusters = table.bounds.shape[0] if options.seeded else 0
    largest = table.largest if options.seeded else 0
    Ts = np.zeros((2, 4, 4))
    Rs = np.zeros((2, n_res))
    Js = np.zeros((2, n_res, nv))
    Qs = np.zeros((5, nq))
    Vs = np.zeros((4, nv))
    Ms = np.zeros((3, nv, nv))
    # the small vectors, one after the other: target (4x4), kkt (8), carry, twist (6), stats (N_INFO)
    small = np.zeros(16 + 8 + N_CARRY + 6 + N_INFO)
    a, b, c = 16 + 8, 16 + 8 + N_CARRY, 16 + 8 + N_CARRY + 6
    # the constraints' arrays: c, c_new, lam, lam_new (m each), A (m x nv), corr (nv x m)
    cons = np.zeros(4 * m + 2 * m * nv)
    Cs, A, corr = cons[:4 * m].reshape((4, m)), cons[4 * m:4 * m + m * nv].reshape((m, nv)), cons[4 * m + m * nv:]
    # the seed table's query, the clusters' scores, then a cluster's samples' scores
    scores = np.zeros(16 + clusters + largest, dtype=np.float32)
    path, errors = out.path, out.errors  # (empty, never written, unless recording)
    poses = np.zeros((n_path if problem.clear.pairs.shape[0] > 0 else 0, 3, 4))  # (the cover's scratch)
    centres = np.zeros((problem.clear.radius.shape[0], 3))
    if options.record:
        path, errors = np.zeros((options.max_iter + 1, nq)), np.zeros(options.max_iter + 1)
    return Work(small[:16].reshape((4, 4)), problem.planes, np.zeros((n_path, 2)), np.zeros((n_path, 6)), Ts[0],
                Ts[1], np.zeros((6, nv)), Rs[0], Rs[1], Js[0], Js[1], Qs[0], Qs[1], Qs[2], Qs[3], Qs[4], Vs[0],
                Vs[1], Vs[2], Vs[3], Ms[0], Ms[1], Ms[2], np.zeros(nv, dtype=np.bool_), Cs[0], Cs[1], Cs[2], Cs[3],
                A, corr.reshape((nv, m)), small[16:a], small[a:b], small[b:c], small[c:], path, errors,
                scores[:16], scores[16:16 + clusters], scores[16 + clusters:], np.full(clusters, -1, dtype=np.int64),
                np.zeros(clusters, dtype=np.bool_), poses, centres, problem.task, problem.clear, problem.margin)


@kernel_jit(nogil=True, error_model="numpy")
def workspace(ws, arm, table, problem, options, out):
    """ws, where it has every shape `work` makes for this call, else a new `work`: a caller reuses one workspace
    for its calls (each thread its own, kinik.compiled), because making one (its arrays and the record's
    references) costs as much as a short solve's iterations. A start writes every field it reads first; what a
    call keeps between its starts, the seed table's ranks, is reset here, and the problem's references
    (planes, task, clear, margin) are this call's."""
    nq, nv, m = problem.q0.size, arm.nv, problem.planes.shape[0]
    clusters = table.bounds.shape[0] if options.seeded else 0
    largest = table.largest if options.seeded else 0
    pairs = problem.clear.pairs.shape[0] > 0
    fit = (ws.q.size == nq and ws.dq.size == nv and ws.r.size == residual_size(options.residual) and ws.c.size == m
           and ws.cs.shape[0] == max(arm.path.size, 1) and ws.ranks.size == clusters and ws.block32.size >= largest
           and ws.poses.shape[0] == (ws.cs.shape[0] if pairs else 0)
           and ws.centres.shape[0] == problem.clear.radius.shape[0]
           and (not options.record or ws.path.shape[0] == options.max_iter + 1))
    if not fit:
        return work(arm, table, problem, options, out)
    ws.planes, ws.task, ws.clear, ws.margin = problem.planes, problem.task, problem.clear, problem.margin
    ranks, taken = ws.ranks, ws.taken  # (the ranks the last call took: a prefix, kernel.starts._ranked)
    k = 0
    while k < ranks.size and ranks[k] >= 0:
        taken[ranks[k]] = False
        ranks[k] = -1
        k += 1
    return ws


@kernel_jit(nogil=True, inline="always")
def laid_out(a):
    """Whether the array a (1-D or 2-D float64) is C-contiguous and its data aligned on 8 bytes, as the kernel
    reads it: numba hands over a caller's array with the strides it has, and the compiled code assumes these."""
    if a.ctypes.data % 8 != 0:
        return False
    step = 8
    for k in range(a.ndim - 1, -1, -1):
        if a.shape[k] > 1 and a.strides[k] != step:
            return False
        step *= a.shape[k]
    return True


# (a[:] = b in numba compiles numpy's broadcasting and its shape errors; the arrays here always match)
@kernel_jit(nogil=True, inline="always")
def copy(src, dst):
    """dst = src, entry by entry (two 1-D arrays of one size)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@kernel_jit(nogil=True, inline="always")
def copy_matrix(src, dst):
    """dst = src, entry by entry (two 2-D arrays of one shape)."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@kernel_jit(nogil=True, inline="always")
def fill(dst, value):
    """Every entry of the 1-D array dst = value."""
    for i in range(dst.shape[0]):
        dst[i] = value
