"""The numbers, codes and messages both IK implementations follow, declared once.

kinik.solvers (the Pinocchio path) imports them from here, as the compiled loop does; nothing
re-declares them.
"""

import math

from .jit import kernel_jit

# ----------------------------------------------------------------------------- codes
POSITION, POSE, MATRIX = 0, 1, 2
RESIDUAL_CODES = {"position": POSITION, "pose": POSE, "matrix": MATRIX}
LM, GN, NEWTON, NR = 0, 1, 2, 3
#: kinik.solvers' method names, in the order of the codes above
METHODS = ("levenberg-marquardt", "gauss-newton", "newton", "newton-raphson")
METHOD_CODES = {name: code for code, name in enumerate(METHODS)}

#: message codes (the text; kinik.solvers adds the numbers)
MESSAGES = ("converged", "max_iter", "stalled: the residual cannot be reduced further (local minimum)",
            "stalled: the step is not finite", "stalled: error rose twice; restarting", "stalled: no progress",
            "line search failed", "timeout", "infeasible: contradictory", "infeasible: out of reach",
            "infeasible: stalled", "converged (KKT point)", "in collision")
CONVERGED, MAX_ITER, LOCAL_MIN, NOT_FINITE, ROSE, NO_PROGRESS, LS_FAILED, TIMEOUT = 0, 1, 2, 3, 4, 5, 6, 7
CONTRADICTORY, OUT_OF_REACH, STALLED_C, KKT_POINT = 8, 9, 10, 11
IN_COLLISION = 12  # (set by Python, never by the kernel: a converged answer coal found in collision)
GO_ON = -1  # a step rule's code: an iterate was taken, the loop goes on

#: fields of a solve's info vector (the best start so far), float64
INFO = {"converged": 0, "f": 1, "iterations": 2, "message": 3, "starts": 4, "total": 5, "violation": 6,
        "position_error": 7, "orientation_error": 8, "error": 9, "path_length": 10, "patience": 11,
        "objective_start": 12, "objective_end": 13}
N_INFO = 14
#: what a compiled solve returns: the call's status (1 over, 0 starts remain, CHECK, or -code: a refused target
#: (codes 1-3 of kernel.targets.rigid_transform) or q0 (BAD_Q0), or a target or q0 laid out otherwise than
#: the kernel reads it (LAYOUT)), then the info as Python takes it
RESULT = ("status", "converged", "iterations", "total", "message", "starts", "violation", "position_error",
          "orientation_error", "error", "path_length", "patience")
BAD_Q0 = 4  # a q0 with NaN or inf entries, or a continuous joint's (cos, sin) not a unit pair
LAYOUT = 5  # a target or q0 not C-contiguous or not aligned on 8 bytes (the caller hands on a copy)
CHECK = 2  # a solve's status: a start converged that the sphere covers cannot tell clear (kernel.loop.solve)
#: how far from 1 a continuous joint's c^2 + s^2 may be in a q0 (the kernel's check and Robot.check_q's)
UNIT_TOL = 1e-6
#: whole turns (rad); an angle within LIMIT_SLACK (rad or m) past a limit is on it (a value shifted by whole turns,
#: or given at a limit, off it by a rounding); a reflection of an angle nearer it than REFLECTION_MIN (rad) is no
#: other start (kernel.turns and kinik.branches)
TURN, LIMIT_SLACK, REFLECTION_MIN = 2.0 * math.pi, 1e-12, 1e-6

#: how the pose error's components are weighed (Problem.axes): not at all (weights 1, tolerance 0), or
#: weights and tolerance on the error in the target's axes, or in the world's (kernel.residual.shape)
UNSHAPED, TARGET_AXES, WORLD_AXES = 0, 1, 2
AXES_CODES = {"target": TARGET_AXES, "world": WORLD_AXES}

#: what a constrained start carries from step to step (kernel Work.carry): the merit's weight mu, the
#: regularisation rho, the infeasibility watch (best violation, its iteration), whether lambda is set
MU, RHO, VIOL_BEST, VIOL_IT, HAVE_LAM = 0, 1, 2, 3, 4
N_CARRY = 5

# ----------------------------------------------------------------------------- the rules
LM_W, LM_MIN = 0.01, 1e-9  # Levenberg-Marquardt: lambda = LM_W |F|^2 + LM_MIN (with constraints: LM_W err)
GN_RCOND = 1e-10  # Gauss-Newton's pseudo-inverse drops singular values below GN_RCOND s_max (NR: numpy's)
FLAT_G2 = 1e-28  # |g|^2 below this: a local minimum of f (no descent direction left)
PD_FLOOR = 1e-8  # Newton: eigenvalues of J^T J + S floored at PD_FLOOR max(1, max |l|) (modified Newton)
ARMIJO_C, MAX_HALVINGS, MAX_STEP = 1e-4, 30, 1.0  # backtracking: f decrease c alpha g.dq; halvings; step cap (rad)
PATIENCE_LM, REL_LM = 4, 1e-2  # LM: a start stops after 4 iterations without 1 % progress ...
PATIENCE_LM_RESTARTING, REL_LM_RESTARTING = 2, 0.05  # ... sooner while restarts remain and it may be abandoned
ABANDON = 2  # LM: error increases before an abandonable start is dropped
PATIENCE, PATIENCE_NR, REL = 15, 30, 1e-3  # the other methods
# constraints: |c| < min(tol, CTOL); the paper's step 2.3, |g.dq| + sum |lambda c| < PAPER_EPS tol; the
# infeasibility watch (STALL iterations without a 0.1 % lower violation while far)
CTOL, PAPER_EPS, STALL = 1e-10, 1e-4, 8
VIOL_PROGRESS = 1e-3  # (the watch's "0.1 % lower": violation < best (1 - VIOL_PROGRESS))
# the KKT step's numbers (kernel.kkt, kinik.solvers' _kkt_step and _kkt_stop): the multipliers' least squares
# drop singular values below MULTIPLIER_RCOND s_max; A's rank counts those above KKT_RANK_REL max(1, s_max);
# dependent rows disagree where c's part off A's range exceeds max(CTOL, KKT_INCONSISTENT_REL |c|); the
# violation is at a local minimum where |A^T c| <= KKT_STATIONARY_REL max |c|
MULTIPLIER_RCOND, KKT_RANK_REL, KKT_INCONSISTENT_REL, KKT_STATIONARY_REL = 1e-10, 1e-10, 1e-6, 1e-7
PSD_DROP = 1e-12  # psd_solve: eigenvalues below PSD_DROP max(1, max) dropped (the minimum-norm solution)
EPS = 2.220446049250313e-16  # float64's machine epsilon (Eigen's NumTraits<double>::epsilon())
KKT_REG, KKT_CAP = 1.0, 1e-2  # KKT: tangential regularisation delta = min(KKT_REG * KKT error, KKT_CAP)
MU_MIN, MU_MARGIN = 1e-3, 1.1  # the l1 merit's weight: mu >= MU_MARGIN max |lambda| + MU_MIN
RHO_DOWN, RHO_UP, RHO_MIN, RHO_MAX = 0.1, 10.0, 1e-6, 1.0  # KKT: the adaptive regularisation's schedule
# the null-space phase (kernel.nullspace): at most NULL_ITER steps, each brought back onto the task by at most
# NULL_CORRECTIONS Gauss-Newton steps and halved at most NULL_HALVINGS times until the task is within tol and
# the objective has decreased; it stops when a step gains less than NULL_REL of the objective (NULL_REL_COMPARE
# for the answers a solve compares: the one it keeps then goes on to NULL_REL)
NULL_ITER, NULL_CORRECTIONS, NULL_HALVINGS, NULL_REL, NULL_REL_COMPARE = 50, 4, 8, 1e-6, 1e-3
SEED_RESTARTS, PATIENT_SEEDS = 4, 35  # restarts: the table's next candidates (4 quick, 35 patient), then random
# a solve with a null-space objective and no q0 refines the first OBJECTIVE_ANSWERS starts that converge (to
# NULL_REL_COMPARE) and returns the one whose objective ends lowest, refined on (the objective has local minima:
# one answer is often not the best)
OBJECTIVE_ANSWERS = 3
# what the null-space phase decreases (kernel.nullspace.refine's goal): the task's objective, or the clearance
# (kernel.clearance): a converged start in collision steered out of it within the task, aiming CLEAR_EXTRA (m)
# past the margin so that its sphere covers, not only coal, find it clear
GOAL_OBJECTIVE, GOAL_CLEARANCE, CLEAR_EXTRA = 0, 1, 1e-3
# the steering stops once no sphere pair is under the margin (coal then decides), or when a step gains less
# than CLEAR_REL of phi, or after CLEAR_ITER steps of at most CLEAR_HALVINGS halvings: a start it cannot clear
# soon is cheaper restarted. It steers only the start from q0 (restarting would leave the configuration the
# caller gave) and a last start (none left to try): otherwise the next start is cheaper (bench collisions)
CLEAR_ITER, CLEAR_REL, CLEAR_HALVINGS = 8, 1e-2, 4
# the clearance's gradient against an obstacle: central differences of its distance, step CLEAR_FD (m)
CLEAR_FD = 1e-6


NEVER = 2**62  # a patience that never runs out

# kernel.entries.search_branches (kinik.branches' search in the kernel): its state's entries (records.Search.state:
# the next cluster rank, branches found, starts in a row that found nothing new, the reflections queue's head and
# tail, starts tried, the next random start, the starts a call may take) and what a call returns (its starts spent:
# call again; the search over, by its patience; the random starts used up: give more; its rows for branches full)
NEXT_CLUSTER, FOUND, MISSES, HEAD, TAIL, TRIED, NEXT_RANDOM, BUDGET = range(8)
SEARCH_GO_ON, SEARCH_DONE, SEARCH_NEED_RANDOMS, SEARCH_FULL = 0, 1, 2, 3


@kernel_jit()  # (the GIL kept: the Pinocchio path calls it from Python, and it is shorter than a hand-over)
def start_rules(method, constrained, abandonable):
    """(patience, rel, abandon) of a start: it stops after `patience` iterations without a relative decrease
    `rel` of f, or after `abandon` increases of f (0: never). An LM start that may be abandoned (restarts
    remain, not a patient start) gives up sooner; a constrained start never stops for patience."""
    if constrained:
        return NEVER, REL, 0
    if method == LM:
        if abandonable:
            return PATIENCE_LM_RESTARTING, REL_LM_RESTARTING, ABANDON
        return PATIENCE_LM, REL_LM, 0
    return (PATIENCE_NR if method == NR else PATIENCE), REL, 0
