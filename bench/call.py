"""Where the time of the default call goes: `kinik.solve(robot, T)` cut into stages, measured.

python -m bench call [--robot NAME ...] [-n N] [--rounds R] [--sweep MB] [--out DIR]

A compiled probe takes the solve entry's arguments (kernel.entries.solve's) and a stage count, and runs
that many of the entry's first stages with the kernel's own functions; each probe below runs one stage more
than the one before:

    boundary     the arguments in, a result tuple out (numba's unboxing and boxing; the GIL released)
    workspace    + the call's scratch (kernel.records.workspace: the thread's, reset) and the target's check (kernel.targets)
    seed query   + the first start's q (kernel.starts.start_q: the table's cluster centres, then the
                   best cluster's samples)
    evaluation   + one evaluation at that start (kernel.steps.evaluate: FK, residual, Jacobian)
    errors       + the start's final errors (kernel.loop.final_errors)

then the entry itself (every iteration and start) and the whole call. A stage's cost is the difference
of two probes; "iterations" is the entry's time less the errors probe's, and "Python" the call's less the
entry's (the records made, the result built). Each probe runs over the same N targets (FK poses of random
configurations) in its own pass; the passes take turns, R rounds; a row is the median over targets, and
the spread is over rounds. With --sweep MB, each timed call follows a sweep of that many MB (as `python -m
bench sweep`): where the time goes when the caches are cold, as between the calls of a program at work.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from numba import njit

import kinik
from kinik import solvers
from kinik.compiled import BATON, N_INFO, compile_kernels, kernel_arm
from kinik.kernel.entries import solve as solve_entry
from kinik.kernel.jit import direct_call
from kinik.kernel.loop import final_errors
from kinik.kernel.records import Out, Problem, workspace
from kinik.kernel.starts import start_q
from kinik.kernel.steps import evaluate
from kinik.kernel.targets import rigid_transform

from .ik import _kinik_source

ROBOTS = ("kinova_j2n6s300", "panda")
_NOTHING = (1, True, 0, 0, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0)  # (a result tuple of the entry's types)


@njit(nogil=True, cache=True)
def probe(baton, plan, target, q0, options, q, extra, ws, upto):
    """The solve entry's first `upto` stages (0: the boundary alone) with the kernel's own functions."""
    if upto == 0:
        return _NOTHING
    info = extra.info if extra.info.size > 0 else np.zeros(N_INFO)  # (as the entry makes its records)
    problem = Problem(target, plan.planes, q0, plan.clear, plan.margin, plan.task)
    out = Out(q, extra.lam, info, extra.path, extra.errors, extra.bound)
    arm, table = plan.arm, plan.table
    ws = workspace(ws, arm, table, problem, options, out)
    rigid_transform(problem.target, ws.target)
    if upto >= 2:
        start_q(arm, table, problem, options, ws, 0)
    if upto >= 3:
        evaluate(arm, options, ws, ws.q_start, ws.T, ws.r, ws.J)
    if upto >= 4:
        final_errors(options, ws)
    return _NOTHING


#: the probes, by name: how many stages each runs
PROBES = {"boundary": 0, "workspace": 1, "seed query": 2, "evaluation": 3, "errors": 4}
#: the stages, each the difference of two measured rows (the first: a row itself)
STAGES = (("boundary (arguments in, result out)", "boundary", None),
          ("workspace and target check", "workspace", "boundary"),
          ("seed-table query", "seed query", "workspace"),
          ("first evaluation (FK, residual, Jacobian)", "evaluation", "seed query"),
          ("final errors", "errors", "evaluation"),
          ("iterations and restarts", "kernel entry", "errors"),
          ("Python (records, checks, the result)", "kinik.solve", "kernel entry"))


def run_call(robot_name: str, n: int = 300, rounds: int = 9, seed: int = 0, sweep_mb: float = 0.0, log=print) -> dict:
    """The medians (µs) of every probe, the entry and the call over n targets, per round; the stages. With
    sweep_mb, each timed call follows a sweep of that many MB (every cache line of a buffer written, as
    `python -m bench sweep` does): the stages as a program that does other work between calls meets them."""
    robot = kinik.load(robot_name)
    compile_kernels(robot)
    targets = [robot.fk(q).homogeneous.copy() for q in robot.random_configurations(n, seed)]
    for T in targets[:20]:
        kinik.solve(robot, T)  # (the seed table built, everything loaded)
    arm = kernel_arm(robot, robot.frame_id())
    arm.table()
    plan, options = arm.direct_seeded[1], solvers._PLAIN_OPTIONS[True]

    def arguments(T):  # (as kinik.solvers.solve makes them for the usual call)
        return BATON, plan, T, arm._no_q0, options, np.empty(arm.nq), arm._no_extra, arm.workspace(True)

    example = arguments(targets[0])
    probed = direct_call(probe, (*example, 0))
    calls = {name: (probed, (upto,)) for name, upto in PROBES.items()}  # (the call, what follows the arguments)
    calls["kernel entry"] = (direct_call(solve_entry, example), ())
    iterations = [kinik.solve(robot, T).iterations_total for T in targets]
    medians: dict[str, list[float]] = {name: [] for name in [*calls, "kinik.solve"]}
    calls["kinik.solve"] = (lambda *args: kinik.solve(robot, args[2]), ())  # (args[2]: the target)
    buf = np.zeros(max(1, int(sweep_mb * 2**20) // 8)) if sweep_mb else None
    for _ in range(rounds):
        for name, (call, tail) in calls.items():
            ts = []
            for T in targets:
                args = arguments(T)
                if buf is not None:
                    buf += 1.0  # the other work: every cache line of the buffer written
                t = time.perf_counter()
                call(*args, *tail)
                ts.append(time.perf_counter() - t)
            medians[name].append(float(np.median(ts) * 1e6))
    result = {"robot": robot_name, "n": n, "rounds": rounds, "seed": seed, "sweep_mb": sweep_mb, "medians_us": medians,
              "iterations_mean": float(np.mean(iterations)), "iterations_median": float(np.median(iterations)),
              "stages": stages(medians)}
    log(json.dumps({"robot": robot_name, "stages": result["stages"]}))
    return result


def stages(medians: dict[str, list[float]]) -> list[dict]:
    """Each stage's cost (µs): the median over rounds of (row - previous row), with its min and max."""
    out = []
    for label, row, before in STAGES:
        d = np.array(medians[row]) - (np.array(medians[before]) if before else 0.0)
        out.append({"stage": label, "median_us": float(np.median(d)), "min_us": float(d.min()),
                    "max_us": float(d.max())})
    return out


def call_markdown(results: list[dict], command: str, commit: str) -> str:
    lines = ["## Where the time of the default call goes: `python -m bench call`", "",
             f"`{command}`, {time.strftime('%Y-%m-%d %H:%M')}, kinik {commit}; the shared 2-core VM. "
             "`kinik.solve(robot, T)`, T a 4x4 array (FK of random configurations), cut into stages by "
             "compiled probes (bench/call.py); each stage's median over targets, its spread (min-max) over rounds.",
             ""]
    for res in results:
        whole = float(np.median(res["medians_us"]["kinik.solve"]))
        swept = f", each call after a {res['sweep_mb']:g} MB sweep" if res.get("sweep_mb") else ""
        lines += [f"### {res['robot']}: {res['n']} targets, {res['rounds']} rounds{swept}; the call {whole:.1f} µs, "
                  f"{res['iterations_mean']:.1f} iterations on average (median {res['iterations_median']:.0f})", "",
                  "| stage | µs | min-max | share |", "|---|---|---|---|"]
        for s in res["stages"]:
            lines.append(f"| {s['stage']} | {s['median_us']:.1f} | {s['min_us']:.1f}-{s['max_us']:.1f} | "
                         f"{s['median_us'] / whole:.0%} |")
        lines.append("")
    return "\n".join(lines)


def main(robots, n: int, rounds: int, out: str | None, command: str, sweep_mb: float = 0.0) -> int:
    source = _kinik_source()  # (the commit, and whether kinik/ had uncommitted changes)
    commit = (source.get("git commit") or "?") + (" (with uncommitted changes to kinik/)"
                                                  if source.get("kinik/ uncommitted changes") else "")
    results = [run_call(name, n=n, rounds=rounds, sweep_mb=sweep_mb) for name in robots]
    md = call_markdown(results, command, commit)
    print(md)
    if out:
        name = f"call_sweep{sweep_mb:g}" if sweep_mb else "call"
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"{name}.json").write_text(json.dumps({"command": command, "commit": commit, "results": results},
                                                           indent=1) + "\n")
        (Path(out) / f"{name}.md").write_text(md)
    return 0
