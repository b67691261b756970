"""The default solver's lean loop: Levenberg-Marquardt, unconstrained, no locked joints.

It computes exactly what `solvers._run` computes for method="levenberg-marquardt"
(same damping, limits, active set and abandonment; a test checks that both give
the same iterates), with fewer Python and numpy calls per iteration, because
this is the path most users take:

    G = [J -F]^T [J -F]                    (J^T J, -J^T F and |F|^2 in one product)
    dq = -(J^T J + lambda I)^-1 J^T F,      lambda = 0.01 |F|^2 + 1e-9
    q <- clip(integrate(q, dq), lower, upper)

(J is the residual's `lm_evaluator` Jacobian; F is stored negated so that the solve gives dq itself.)

A joint on a limit that the step would push further out is frozen, and the step
solved again without it. When |F|^2 < 2 tol, the next step should converge (the rate is
quadratic, |F_new| ~ |F|^2 / 2): the loop then tests |F(q_new)| before it forms J there.
"""

from __future__ import annotations

import math
import time
from operator import lt as _lt

import numpy as np
import pinocchio as pin

__all__ = ["run_lm"]

LM_W, LM_MIN = 0.01, 1e-9  # damping lambda = LM_W |F|^2 + LM_MIN
#: a start stops after PATIENCE iterations that did not improve the best error by REL (on 36 hard
#: benchmark targets, 4 and 1 % took 0.30 / 0.45 ms on average against 0.39 / 0.72 ms for 8 and 0.1 %,
#: Kinova / Panda); while restarts remain, sooner (a fresh start is cheaper than a slow one), and
#: after ABANDON error increases
PATIENCE, REL = 4, 1e-2
PATIENCE_RESTARTING, REL_RESTARTING = 2, 0.05
ABANDON = 2
FREEZE = 1e12  # added to the diagonal of a joint frozen on a limit (its step becomes ~1e-12 of the others')


def run_lm(robot, res, evaluate, q, tol: float, max_iter: int, deadline: float | None, record_path: bool,
           can_abandon: bool, inside: bool = False):
    """One start. `evaluate` is `res.lm_evaluator(-1.0)`: it fills res.r = -F(q) and res.J = J_lm(q).
    inside: q is strictly within the limits (a seed-table sample or a random draw), no need to test.
    Returns (q, f, iterations, message, converged, path, errors, current): q is the converged
    iterate, or else the best one; f = 1/2 |F(q)|^2; current: res.r was last evaluated at q."""
    model, nv, lower, upper, lo, hi, vq, vv, plain, clear = robot._lm_constants  # plain: q, v indices coincide
    # Jr = [J_lm | -F]; G = Jr^T Jr, written in place by gram(Jr, out=G); M, g, diag: views of G;
    # e2 = G.item(k) = G[nv, nv] = |F|^2, a Python float (cheaper arithmetic than numpy scalars)
    Jr, G, M, g, diag, gram, llt, k = res.lm_buffers
    integrate, clock, inf, w, lam_min = pin.integrate, time.perf_counter, math.inf, LM_W, LM_MIN
    error, jacobian, r = evaluate.error, evaluate.jacobian, res.r  # evaluate = error, then jacobian
    tol2, near = tol * tol, 2.0 * tol  # near: |F|^2 < 2 tol predicts convergence in one step (quadratic rate)
    if deadline is None:
        deadline = inf
    evaluate(q)
    gram(Jr, out=G)  # [[J^T J, -J^T F], [-F^T J, |F|^2]]
    e2 = G.item(k)
    at_bound, side = False, None
    if not inside:
        ql = q.tolist()
        at_bound = not (all(map(_lt, lo, ql)) and all(map(_lt, ql, hi)))  # (Python's list comparisons: cheaper
        if at_bound:                                                        # than numpy's on a few numbers)
            low, high = q <= lower, q >= upper
            side = low.astype(float) - high if plain else _side(low, high, vq, vv, nv)
    path, errors = ([q.copy()], [e2**0.5]) if record_path else (None, None)
    increases, best_e2, best_it = 0, e2, 0  # best_e2: the last error that improved on the one before by REL
    min_q, min_e2 = q, e2  # the best iterate, returned when the start fails
    patience, shrink = (PATIENCE_RESTARTING, 1 - REL_RESTARTING) if can_abandon else (PATIENCE, 1 - REL)
    for it in range(1, max_iter + 1):
        if e2 < tol2:
            return q, 0.5 * e2, it - 1, "converged", True, path, errors, True
        diag += w * e2 + lam_min  # M = J^T J + lambda I
        llt.compute(M)
        dq = llt.solve(g)  # the step: dq = -(J^T J + lambda I)^-1 J^T F, since g = -J^T F here
        if at_bound:  # joints on a limit that the step pushes outward are frozen, and the step solved again
            out = side * dq < 0  # side: +1 on a lower limit, -1 on an upper one (tangent indices)
            if out.tobytes() != clear:
                diag += FREEZE * out  # a huge diagonal: no step there
                g[out] = 0.0
                llt.compute(M)
                dq = llt.solve(g)
                dq[out] = 0.0  # exactly: a frozen joint stays on its limit
        q_new = integrate(model, q, dq)
        ql = q_new.tolist()
        at_bound = not (all(map(_lt, lo, ql)) and all(map(_lt, ql, hi)))  # some q <= lower or q >= upper
        if at_bound:  # project onto the limits
            low, high = q_new <= lower, q_new >= upper
            np.maximum(q_new, lower, out=q_new)
            np.minimum(q_new, upper, out=q_new)
            side = low.astype(float) - high if plain else _side(low, high, vq, vv, nv)
        if e2 < near:  # this step should converge (|F_new| ~ |F|^2 / 2 < tol): test |F_new| before forming J
            error(q_new)
            e2_new = r.dot(r).item()
            if e2_new < tol2:
                if record_path:
                    path.append(q_new.copy())
                    errors.append(e2_new**0.5)
                return q_new, 0.5 * e2_new, it, "converged", True, path, errors, True
            jacobian()
        else:
            evaluate(q_new)
        gram(Jr, out=G)
        e2_new = G.item(k)
        if e2_new < min_e2:  # progress (the usual case)
            min_q, min_e2 = q_new, e2_new
            if e2_new < best_e2 * shrink:
                best_e2, best_it = e2_new, it
        elif not e2_new < inf:
            return min_q, 0.5 * min_e2, it - 1, "stalled: the step is not finite", False, path, errors, False
        if record_path:
            path.append(q_new.copy())
            errors.append(e2_new**0.5)
        if e2_new > e2:
            increases += 1
            if increases >= ABANDON and can_abandon:
                return min_q, 0.5 * min_e2, it, "stalled: error rose twice; restarting", False, path, errors, False
        q, e2 = q_new, e2_new
        if it - best_it >= patience:
            return min_q, 0.5 * min_e2, it, f"stalled: no progress in {patience} iterations", False, path, errors, False
        if clock() > deadline:
            if e2 < tol2:
                return q, 0.5 * e2, it, "converged", True, path, errors, True
            return min_q, 0.5 * min_e2, it, "timeout", False, path, errors, False
    if e2 < tol2:
        return q, 0.5 * e2, max_iter, "converged", True, path, errors, True
    return min_q, 0.5 * min_e2, max_iter, "max_iter", False, path, errors, False


def _side(low, high, vq, vv, nv) -> np.ndarray:
    """Per tangent index: +1 for a joint on its lower limit, -1 on its upper limit, 0 elsewhere
    (low, high: q <= lower, q >= upper; vq, vv: q and v indices of the vector-space joints)."""
    side = np.zeros(nv)
    side[vv] = low[vq].astype(float) - high[vq]
    return side
