"""The numbers and codes both IK implementations follow: kinik.solvers (the Pinocchio path) reads them
from here, as the kernel does (kinik.kernel.solve, kinik.kernel.lm)."""

POSITION, POSE, MATRIX = 0, 1, 2
RESIDUAL_CODES = {"position": POSITION, "pose": POSE, "matrix": MATRIX}
LM, GN, NEWTON, NR = 0, 1, 2, 3

#: fields of the info array `solve_one` fills (float64)
INFO = {"converged": 0, "f": 1, "iterations": 2, "message": 3, "starts": 4, "total": 5, "violation": 6,
        "position_error": 7, "orientation_error": 8, "error": 9, "path_length": 10, "patience": 11}
N_INFO = 12
#: solve_packed's code for a q0 it refuses (NaN or inf entries, a continuous joint's (cos, sin) not a unit pair)
BAD_Q0 = 4
#: solve_packed_lm's code for a solve that is not plain LM (another method, or constraints): nothing solved
NOT_PLAIN_LM = 5
#: how far from 1 a continuous joint's c^2 + s^2 may be in a q0 (the kernel's check and Robot.check_q's)
UNIT_TOL = 1e-6
#: what solve_packed returns: the call's status (1 over, 0 starts remain, -code a refused target (codes 1-3,
#: kernel.targets.rigid_transform), a refused q0 (BAD_Q0) or, from solve_packed_lm, a solve that is not
#: plain LM (NOT_PLAIN_LM)), then the
#: info as Python takes it (ints as ints, converged as a bool): one boxed tuple, no array to read
RESULT = ("status", "converged", "iterations", "total", "message", "starts", "violation", "position_error",
          "orientation_error", "error", "path_length", "patience")
#: message codes (the text; kinik.solvers adds the numbers)
MESSAGES = ("converged", "max_iter", "stalled: the residual cannot be reduced further (local minimum)",
            "stalled: the step is not finite", "stalled: error rose twice; restarting", "stalled: no progress",
            "line search failed", "timeout", "infeasible: contradictory", "infeasible: out of reach",
            "infeasible: stalled", "converged (KKT point)")
CONVERGED, MAX_ITER, LOCAL_MIN, NOT_FINITE, ROSE, NO_PROGRESS, LS_FAILED, TIMEOUT = 0, 1, 2, 3, 4, 5, 6, 7
CONTRADICTORY, OUT_OF_REACH, STALLED_C, KKT_POINT = 8, 9, 10, 11

# the rules
LM_W, LM_MIN = 0.01, 1e-9  # lambda = LM_W |F|^2 + LM_MIN
ARMIJO_C, MAX_HALVINGS, MAX_STEP = 1e-4, 30, 1.0
PATIENCE_LM, REL_LM = 4, 1e-2  # LM: a start stops after 4 iterations without 1 % progress ...
PATIENCE_LM_RESTARTING, REL_LM_RESTARTING = 2, 0.05  # ... sooner while restarts remain and it may be abandoned
ABANDON = 2  # LM: error increases before an abandonable start is dropped
PATIENCE, PATIENCE_NR, REL = 15, 30, 1e-3  # the other methods
CTOL, PAPER_EPS, STALL = 1e-10, 1e-4, 8  # constraints: |c| < min(tol, CTOL); step 2.3; infeasibility watch
SEED_RESTARTS, PATIENT_SEEDS = 4, 35  # restarts: the table's next candidates (4 quick, 35 patient), then random
