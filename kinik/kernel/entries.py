"""The entries Python calls: `loop.solve` with one step rule each (`steps`), and `batch.solve_rows` likewise.

Numba compiles a function once per argument types, and a step rule is a type of its own: each entry holds
only its method's code, and compiles on its first use (kinik.compiled says so on stderr). Each solve entry
releases the GIL for its solve and hands it to the next thread without a sleep (kernel.handoff).

(The loop and the step rules are named through their modules, `loop.solve` and `steps.lm_step`: numba
caches a function that hands on a dispatcher read off a module, but not one named as a global of the
calling module.)
"""

from __future__ import annotations

from . import batch, loop, steps
from .handoff import SPIN, enter, leave
from .jit import kernel_jit

__all__ = ["solve_lm", "solve_gn", "solve_newton", "solve_nr", "solve_constrained", "SOLVES",
           "rows_lm", "rows_gn", "rows_newton", "rows_nr", "ROWS"]


@kernel_jit(nogil=True)
def solve_lm(baton, arm, table, problem, options, out):
    """`loop.solve` with Levenberg-Marquardt steps (the default solve)."""
    enter(baton)
    result = loop.solve(arm, table, problem, options, out, steps.lm_step)
    leave(baton, SPIN)
    return result


@kernel_jit(nogil=True)
def solve_gn(baton, arm, table, problem, options, out):
    """`loop.solve` with Gauss-Newton steps."""
    enter(baton)
    result = loop.solve(arm, table, problem, options, out, steps.gn_step)
    leave(baton, SPIN)
    return result


@kernel_jit(nogil=True)
def solve_newton(baton, arm, table, problem, options, out):
    """`loop.solve` with exact Newton steps."""
    enter(baton)
    result = loop.solve(arm, table, problem, options, out, steps.newton_step)
    leave(baton, SPIN)
    return result


@kernel_jit(nogil=True)
def solve_nr(baton, arm, table, problem, options, out):
    """`loop.solve` with Newton-Raphson steps."""
    enter(baton)
    result = loop.solve(arm, table, problem, options, out, steps.nr_step)
    leave(baton, SPIN)
    return result


@kernel_jit(nogil=True)
def solve_constrained(baton, arm, table, problem, options, out):
    """`loop.solve` with KKT steps (any method, planes n . p = o)."""
    enter(baton)
    result = loop.solve(arm, table, problem, options, out, steps.constrained_step)
    leave(baton, SPIN)
    return result


@kernel_jit(nogil=True)
def rows_lm(arm, table, rows, options, solved):
    """`batch.solve_rows` with Levenberg-Marquardt steps."""
    batch.solve_rows(arm, table, rows, options, solved, steps.lm_step)


@kernel_jit(nogil=True)
def rows_gn(arm, table, rows, options, solved):
    """`batch.solve_rows` with Gauss-Newton steps."""
    batch.solve_rows(arm, table, rows, options, solved, steps.gn_step)


@kernel_jit(nogil=True)
def rows_newton(arm, table, rows, options, solved):
    """`batch.solve_rows` with exact Newton steps."""
    batch.solve_rows(arm, table, rows, options, solved, steps.newton_step)


@kernel_jit(nogil=True)
def rows_nr(arm, table, rows, options, solved):
    """`batch.solve_rows` with Newton-Raphson steps."""
    batch.solve_rows(arm, table, rows, options, solved, steps.nr_step)


#: the solve entry by method code (kernel.rules), and "constrained" for solves with planes
SOLVES = {0: solve_lm, 1: solve_gn, 2: solve_newton, 3: solve_nr, "constrained": solve_constrained}
#: the batch entry by method code
ROWS = {0: rows_lm, 1: rows_gn, 2: rows_newton, 3: rows_nr}
