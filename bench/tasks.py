"""python -m bench tasks: IK for real tasks (issue 26's benchmark), one section per question.

Each section is a function `(seed=, log=, **options) -> dict` and a markdown function `(dict) -> lines`,
registered in SECTIONS under its number; `run_tasks` runs the sections asked for and writes
bench/results/tasks.json and tasks.md. A run of some sections keeps the others' latest results in those
files (each section records its own command, date, versions and kinik commit).

- 1, `five_dof`: 5-DOF targets (the rotation about the world's z free) on the Kinova and the Panda,
  `kinik.solve(..., weights=, axes="world")` against RTB ik_LM with the same `mask`.
- 2, `posture`: the Panda with `posture=` against plain solves: success, time, the distance to the posture.
- 3, `ur5_against_eaik`: `kinik.solve_all(robot, T)` (its defaults) on example-robot-data's UR5 against
  EAIK's analytic branches, pose by pose (the measurement is bench/branches.py's `compare_branches`).
- 4, `kinova_branches_vs_time`: `kinik.solve_all` on the papers' Kinova j2n6s300, which EAIK cannot
  decompose: the distinct branches found (each checked here by Pinocchio's FK and the limits) as a
  function of `timeout=`, with the default `patience` and with patience unbounded (the clock alone
  stops the search); the reference is every branch any of the pose's runs found.
"""

from __future__ import annotations

import inspect
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .branches import branches_table, compare_branches, distinct, dumps

#: section 4's timeouts (s); solve_all's default is added when missing
TIMEOUTS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)

#: section 4's reference run per pose, for the known branches: this times the longest timeout, patience
#: unbounded, random starts from another seed
REFERENCE = 2.5

#: section 4's patience when the clock alone is to stop the search
UNBOUNDED = 10**9


# --------------------------------------------------------------------------- 1. 5-DOF targets against RTB's mask
#: 5-DOF: the rotation about the world's z is free (RTB's `mask`, its error in the world's axes)
MASK = (1.0, 1.0, 1.0, 1.0, 1.0, 0.0)


def _turned_about_z(T: np.ndarray, angle: float, world: bool) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = T.copy()
    out[:3, :3] = Rz @ T[:3, :3] if world else T[:3, :3] @ Rz
    return out


def five_dof(n: int = 300, seed: int = 0, budget: float = 0.005, log=None,
             robots=("kinova_j2n6s300", "panda")) -> dict:
    """Per robot, targets: FK of random configurations turned by a random angle about the world's z (so that
    only the 5-DOF task is reachable). kinik.solve(robot, T, weights=MASK, axes="world") against RTB ik_LM
    with mask=MASK (its error: the world's axes), target by target in a random order; and kinik with the
    tool's own z free (weights in the target's axes, targets turned about their z), a row of its own.
    Success, judged here: the position within 1e-5 m and the free axis's direction within 1e-5. kinik runs
    with its defaults (the call a user writes); budget: RTB's searches (s), its slimit calibrated to it."""
    import kinik

    from .peers import RTBPeer

    class MaskedRTB(RTBPeer):
        def solve(self, Tep):
            s = self._ik(Tep, q0=self.q0, ilimit=self.ilimit, slimit=self.slimit, tol=self.tol, mask=MASK,
                         joint_limits=self.joint_limits)
            return s.q, bool(s.success)

    out = {"n": n, "seed": seed, "budget s": budget, "mask": MASK, "robots": {}}
    for name in robots:
        robot = kinik.load(name)
        rtb = MaskedRTB()
        rtb.setup(robot, 0.5 * (robot.lower + robot.upper), budget, seed)
        rng, order = np.random.default_rng(seed), np.random.default_rng(seed + 1)
        qs = [robot.random_configuration(rng) for _ in range(n)]
        angles = rng.uniform(-np.pi, np.pi, n)
        world = [_turned_about_z(robot.fk(q).homogeneous, a, True) for q, a in zip(qs, angles)]
        tool = [_turned_about_z(robot.fk(q).homogeneous, a, False) for q, a in zip(qs, angles)]
        kinik.solve(robot, world[0], weights=MASK, axes="world", backend="compiled")  # (first-use caches)
        rows = {"kinik weights (world z free)": [], "rtb ik_LM mask (world z free)": [],
                "kinik weights (tool z free, target axes)": []}

        def ok(q, T, world_axes):
            M = robot.fk(q).homogeneous
            free = (M[2, :3] - T[2, :3]) if world_axes else (M[:3, 2] - T[:3, 2])
            return bool(np.linalg.norm(M[:3, 3] - T[:3, 3]) < 1e-5 and np.linalg.norm(free) < 1e-5)

        for i in range(n):
            for k in order.permutation(3):
                t = time.perf_counter()
                if k == 0:  # (the call a user writes: kinik's defaults)
                    q = kinik.solve(robot, world[i], weights=MASK, axes="world").q
                elif k == 1:
                    q = rtb.solve(world[i])[0]
                else:
                    q = kinik.solve(robot, tool[i], weights=MASK).q
                wall = time.perf_counter() - t
                key = list(rows)[k]
                rows[key].append((ok(q, world[i] if k < 2 else tool[i], k < 2), wall))
        table = {}
        for key, r in rows.items():
            wall = np.array([w for _, w in r]) * 1e6
            table[key] = {"success %": 100.0 * float(np.mean([o for o, _ in r])), "median us": float(np.median(wall)),
                          "p90 us": float(np.percentile(wall, 90))}
        ratio = table["kinik weights (world z free)"]["median us"] / table["rtb ik_LM mask (world z free)"]["median us"]
        out["robots"][name] = {"rows": table, "kinik / rtb median": ratio, "rtb settings": rtb.settings}
        if log:
            log(f"  {name}: kinik/RTB median {ratio:.2f}x")
    return out


def five_dof_markdown(r: dict) -> list[str]:
    lines = [f"{r['n']} targets per robot: FK of random configurations turned by a random angle about the world's z "
             f"(the tool's z for the last row); seed {r['seed']}; kinik with its defaults (20 restarts, no timeout), "
             f"RTB's slimit calibrated to {r['budget s'] * 1e3:g} ms of searches. Success: position within 1e-5 m and the free axis's direction "
             "within 1e-5, judged by the benchmark. The calls: `kinik.solve(robot, T, weights=(1, 1, 1, 1, 1, 0), "
             "axes=\"world\")` and RTB `ets.ik_LM(T, mask=(1, 1, 1, 1, 1, 0))`, in a random order per target.", "",
             "| robot | row | success | median µs | p90 µs |", "|---|---|---|---|---|"]
    for name, robot in r["robots"].items():
        for key, row in robot["rows"].items():
            lines.append(f"| {name} | {key} | {row['success %']:.1f} % | {row['median us']:.1f} | {row['p90 us']:.1f} |")
    lines.append("")
    for name, robot in r["robots"].items():
        kinik_ok = robot["rows"]["kinik weights (world z free)"]["success %"]
        ratio = robot["kinik / rtb median"]
        lines.append(f"- {name}: kinik's median / RTB's {ratio:.2f}x (≤ 0.25x: {_met(ratio <= 0.25)}); kinik's success "
                     f"{kinik_ok:.1f} % (100 %: {_met(kinik_ok == 100.0)}).")
    return lines + [""]


# --------------------------------------------------------------------------- 2. a posture in the null space
#: section 2's targets near the posture: FK of the posture moved by up to this much per joint (rad)
NEAR = 0.5

#: section 2's reference: the nearest to the posture of this many answers (the posture's start, random q0s)
CEILING_STARTS = 8

#: section 2's bound for full poses: on the first SEARCH_TARGETS targets, every answer kinik.solve_all finds in
#: SEARCH_TIMEOUT s (patience unbounded), each moved along its self-motion by posture= from there; the nearest
#: of them is as near the posture as the arm can be, as far as a search can tell
SEARCH_TARGETS, SEARCH_TIMEOUT = 60, 0.2

#: section 2's bound for positions (a solution set of 4 dimensions, which solve_all does not list): on the
#: first SEARCH_TARGETS targets, the nearest to the posture of this many answers with posture= (its start, then
#: random q0s)
BOUND_STARTS = 64


def posture(n: int = 200, seed: int = 0, log=None, robot_name: str = "panda", search_n: int = SEARCH_TARGETS) -> dict:
    """The Panda near its posture (robot.neutral()): per target, kinik.solve plain and with posture=, in a
    random order; four kinds of target: the pose, the pose with the tool's z free (weights), the position
    (FK of random configurations within the limits), and the pose near the posture (FK of the posture moved
    by up to NEAR rad per joint: an arm at work around its home). Success (the task within 1e-6, judged
    here), median time and the mean joint distance |q - posture| (rad)."""
    import kinik

    robot = kinik.load(robot_name)
    ref = robot.neutral()
    rng, order = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    kinds = {"pose": {}, "pose, tool z free": {"weights": MASK}, "position": {}, "pose near the posture": {}}
    targets = [robot.fk(robot.random_configuration(rng)) for _ in range(n)]
    near = [robot.fk(np.clip(ref + rng.uniform(-NEAR, NEAR, robot.nq), robot.lower, robot.upper)) for _ in range(n)]
    kinik.solve(robot, targets[0].homogeneous, posture=ref, backend="compiled")  # (first-use caches)
    out = {"n": n, "seed": seed, "robot": robot_name, "posture": ref.tolist(), "kinds": {}}
    rng_ceiling = np.random.default_rng(seed + 2)
    for kind, options in kinds.items():
        rows = {"plain": [], "posture=": []}
        ceiling = []
        for T in near if kind == "pose near the posture" else targets:
            goal = T.translation.copy() if kind == "position" else T.homogeneous
            for k in order.permutation(2):
                extra = {"posture": ref} if k == 1 else {}
                t = time.perf_counter()
                res = kinik.solve(robot, goal, **options, **extra)
                wall = time.perf_counter() - t
                M = robot.fk(res.q)
                if kind == "position":
                    ok = np.linalg.norm(M.translation - goal) < 1e-6
                elif "weights" not in options:  # a full pose
                    ok = np.linalg.norm((M.inverse() * T).homogeneous - np.eye(4)) < 1e-5
                else:  # the tool's z free
                    ok = (np.linalg.norm(M.translation - T.translation) < 1e-6
                          and np.linalg.norm(M.rotation[:, 2] - T.rotation[:, 2]) < 1e-5)
                rows["posture=" if k == 1 else "plain"].append((bool(ok and res.success), wall,
                                                                 float(np.linalg.norm(res.q - ref))))
            ceiling.append(_nearest_answer(robot, goal, ref, CEILING_STARTS, rng_ceiling, options))  # (the reference)
        table = {key: {"success %": 100.0 * float(np.mean([o for o, _, _ in r])),
                       "median us": float(np.median([w for _, w, _ in r])) * 1e6,
                       "mean distance to the posture rad": float(np.mean([d for _, _, d in r]))} for key, r in rows.items()}
        table["ratio"] = table["plain"]["mean distance to the posture rad"] / table["posture="]["mean distance to the posture rad"]
        table[f"the nearest of {CEILING_STARTS} starts"] = {"mean distance to the posture rad": float(np.nanmean(ceiling)),
                                                          "targets without an answer": int(np.isnan(ceiling).sum())}
        table["ceiling ratio"] = (table["plain"]["mean distance to the posture rad"]
                                  / table[f"the nearest of {CEILING_STARTS} starts"]["mean distance to the posture rad"])
        plain = [d for _, _, d in rows["plain"][:search_n]]
        if kind == "pose":
            table["searched"] = _searched_nearest(robot, targets[:search_n], ref, plain)
        elif kind == "position":
            table["searched"] = _started_nearest(robot, [T.translation.copy() for T in targets[:search_n]], ref, plain,
                                                 np.random.default_rng(seed + 3))
        out["kinds"][kind] = table
        if log:
            log(f"  {kind}: the posture's distance {table['ratio']:.2f}x smaller")
    return out


def _searched_nearest(robot, targets, ref, plain: list[float]) -> dict:
    """The nearest to `ref` of every answer solve_all finds for each target (SEARCH_TIMEOUT s, patience unbounded),
    each refined by posture= from there: how near the posture a full pose lets the arm be, against the plain
    solves' distances (`plain`, the same targets)."""
    import kinik

    nearest, answers = [], []
    for T in targets:
        found = kinik.solve_all(robot, T.homogeneous, timeout=SEARCH_TIMEOUT, patience=10**9)
        best = np.inf
        for q in found.q:
            res = kinik.solve(robot, T.homogeneous, q0=q, posture=ref, restarts=0)
            if res.success:
                best = min(best, float(np.linalg.norm(res.q - ref)))
        nearest.append(best)
        answers.append(len(found))
    return {"targets": len(targets), "search timeout s": SEARCH_TIMEOUT, "answers per target (median)": float(np.median(answers)),
            "plain mean distance rad": float(np.mean(plain)), "mean distance rad": float(np.mean(nearest)),
            "ratio": float(np.mean(plain) / np.mean(nearest))}


def _nearest_answer(robot, goal, ref, starts: int, rng, options: dict) -> float:
    """The least |q - ref| (rad) of `starts` single-start answers with posture= (its start, then random q0s) that
    succeed; nan if none does."""
    import kinik

    answers = [kinik.solve(robot, goal, **options, posture=ref, q0=q0, restarts=0)
               for q0 in [None] + [robot.random_configuration(rng) for _ in range(starts - 1)]]
    return min((float(np.linalg.norm(r.q - ref)) for r in answers if r.success), default=np.nan)


def _started_nearest(robot, goals, ref, plain: list[float], rng) -> dict:
    """The nearest to `ref` of BOUND_STARTS answers with posture= for each goal (`_nearest_answer`): how near the
    posture a position lets the arm be, against the plain solves' distances (`plain`, the same goals)."""
    nearest = [_nearest_answer(robot, goal, ref, BOUND_STARTS, rng, {}) for goal in goals]
    return {"targets": len(goals), "starts": BOUND_STARTS, "plain mean distance rad": float(np.mean(plain)),
            "mean distance rad": float(np.nanmean(nearest)), "ratio": float(np.mean(plain) / np.nanmean(nearest))}


def posture_markdown(r: dict) -> list[str]:
    lines = [f"The {r['robot']}, {r['n']} targets of each kind (FK of random configurations within the limits; near "
             f"the posture: of the posture moved by up to {NEAR} rad per joint), seed {r['seed']}; posture = "
             f"robot.neutral() = {np.round(r['posture'], 3).tolist()}. `kinik.solve(robot, target)` against "
             "`kinik.solve(robot, target, posture=q_ref)`, in a random order per target; success: the task within "
             "1e-6 (pose: |T^-1 T*  - I| < 1e-5), judged by the benchmark.", "",
             "| target | row | success | median µs | mean |q - posture| (rad) |", "|---|---|---|---|---|"]
    for kind, t in r["kinds"].items():
        for key in ("plain", "posture="):
            row = t[key]
            lines.append(f"| {kind} | {key} | {row['success %']:.1f} % | {row['median us']:.0f} | "
                         f"{row['mean distance to the posture rad']:.3f} |")
        ref = t[f"the nearest of {CEILING_STARTS} starts"]
        lines.append(f"| {kind} | reference: the nearest of {CEILING_STARTS} answers with posture= (its start, then random "
                     f"q0s; not a call) | | | {ref['mean distance to the posture rad']:.3f} |")
        searched = t.get("searched")
        if searched:
            how = (f"every answer solve_all finds in {searched['search timeout s']:g} s (median "
                   f"{searched['answers per target (median)']:.0f} a target), each refined with posture="
                   if "starts" not in searched else
                   f"{searched['starts']} answers with posture= (its start, then random q0s)")
            lines.append(f"| {kind} (the first {searched['targets']}) | bound: the nearest of {how}; not a call | | | "
                         f"{searched['mean distance rad']:.3f} (plain: {searched['plain mean distance rad']:.3f}) |")
    lines.append("")
    for kind, t in r["kinds"].items():
        searched = t.get("searched")
        if searched and "starts" not in searched:
            lines.append(f"- {kind}: on the first {searched['targets']} targets, the nearest of every answer the searches found is "
                         f"{searched['ratio']:.2f}x nearer the posture than the plain solve, on average: on full poses of "
                         "random configurations the Panda's one degree of redundancy leaves no 2x to win (the "
                         "criterion is met on the targets near the posture).")
        elif searched:
            lines.append(f"- {kind}: on the first {searched['targets']} targets, the nearest of {searched['starts']} answers is "
                         f"{searched['ratio']:.2f}x nearer the posture than the plain solve, on average: as near as that "
                         "many starts come, for positions of random configurations.")
        same = t["plain"]["success %"] == t["posture="]["success %"]
        lines.append(f"- {kind}: {t['ratio']:.2f}x nearer the posture (≥ 2x: {_met(t['ratio'] >= 2.0)}), the same success "
                     f"rate: {_met(same)}; the nearest of {CEILING_STARTS} answers: {t['ceiling ratio']:.2f}x.")
    return lines + [""]


# --------------------------------------------------------------------------- 3. the UR5 against EAIK
def ur5_against_eaik(n: int = 1000, seed: int = 0, log=None) -> dict:
    """Issue 26's criterion is measured on 1,000 random UR5 poses: at least 99.5 % of EAIK's branches within
    the limits found, none failing FK, a median of at most 2 ms."""
    return compare_branches(n=n, seed=seed, log=log)


def ur5_markdown(r: dict) -> list[str]:
    found, bad, median = r["eaik branches kinik found %"], r["kinik branches failing FK"], r["kinik median ms"]
    lines = [f"{r['n']} poses (FK of random configurations within the limits), seed {r['seed']}; EAIK and kinik "
             "take turns going first, pose by pose. A branch is found when one of kinik's answers that passes the "
             "benchmark's FK check (|log6| < 1e-5, within the limits) is within 1e-3 rad of it, every angle "
             "modulo 2 pi.", "", *branches_table(r),
             f"Issue 26's criterion (on 1,000 poses): found {found:.2f} % (≥ 99.5 %: {_met(found >= 99.5)}), "
             f"failing FK {bad} (none: {_met(bad == 0)}), median {median:.2f} ms (≤ 2 ms: {_met(median <= 2.0)})"
             + ("" if r["n"] >= 1000 else f"; this run has {r['n']} poses") + ".", ""]
    if r["missed"]:
        lines += ["EAIK's branches kinik missed (the JSON has each one's q and kinik's answers for the pose):", "",
                  "| pose | EAIK's / kinik's branches | kinik's starts | nearest kinik answer (rad) | σ_min(J) at EAIK's q |",
                  "|---|---|---|---|---|"]
        lines += [f"| {m['pose']} | {m['eaik branches']} / {m['kinik branches']} | {m['kinik starts']} | "
                  f"{m['nearest kinik branch (rad, modulo 2 pi)']:.2g} | {m['smallest singular value of J at eaik q']:.2g} |"
                  for m in r["missed"][:20]]
        lines += ([f"| ... {len(r['missed']) - 20} more | | | | |"] if len(r["missed"]) > 20 else []) + [""]
    return lines


def _met(ok: bool) -> str:
    return "met" if ok else "**not met**"


# --------------------------------------------------------------------------- 4. the Kinova: branches against time
def kinova_branches_vs_time(n: int = 50, seed: int = 0, timeouts=TIMEOUTS, log=None) -> dict:
    """Per pose (FK of a random configuration within the limits), `solve_all` with each timeout, with the
    default patience and with patience unbounded, and a reference run (REFERENCE x the longest timeout,
    patience unbounded, another seed for the random starts), the runs in a random order per pose;
    solve_all's default timeout is run as the call a user writes, `kinik.solve_all(robot, T)`. A pose's
    known branches: every branch any of its runs found."""
    import kinik
    import pinocchio as pin
    from kinik.compiled import compile_kernels

    from .ik import Checker, machine_probe_ms

    probe = machine_probe_ms()
    signature = inspect.signature(kinik.solve_all).parameters
    default_timeout, default_patience = signature["timeout"].default, signature["patience"].default
    timeouts = sorted({float(t) for t in timeouts} | {default_timeout})
    robot = kinik.load("kinova_j2n6s300")
    if robot.nq != robot.nv or not all(j.shortname().startswith("JointModelR") for j in robot.model.joints[1:]):
        raise ValueError("the modulo-2-pi comparison assumes revolute joints only")  # (the Kinova's are)
    compile_kernels(robot)
    robot.seed_table()
    check = Checker(robot)
    kinik.solve_all(robot, robot.fk(robot.random_configuration(seed + 12345)).homogeneous)  # (first-use caches)
    runs = [(p, t) for p in ("default", "unbounded") for t in timeouts] + [("reference", REFERENCE * timeouts[-1])]
    rng, order_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    rows = {run: {k: [] for k in ("branches", "returned", "wall ms", "starts", "before timeout")} for run in runs}
    failing = {run: [0, 0, 0] for run in runs}  # failing FK, outside the limits, equal to another
    union_sizes = []
    for i in range(n):
        T = robot.fk(robot.random_configuration(rng)).homogeneous
        goal = pin.SE3(T)
        valid_of = {}
        for k in order_rng.permutation(len(runs)):
            patience, t = runs[k]
            kwargs = {} if t == default_timeout else {"timeout": t}
            if patience != "default":
                kwargs["patience"] = UNBOUNDED
            if patience == "reference":
                kwargs["rng"] = seed + 7
            start = time.perf_counter()
            sols = kinik.solve_all(robot, T, **kwargs)
            wall = time.perf_counter() - start
            valid = []
            for q in sols.q:
                ok, err, inside = check(q, goal)
                failing[runs[k]][0] += int(err >= check.tol)
                failing[runs[k]][1] += int(not inside)
                if ok:
                    valid.append(q)
            failing[runs[k]][2] += len(sols.q) - len(distinct(sols.q))
            valid_of[runs[k]] = distinct(valid)
            row = rows[runs[k]]
            for key, v in zip(row, (len(valid_of[runs[k]]), len(sols.q), round(wall * 1e3, 3), sols.starts, sols.time < t)):
                row[key].append(v)
        union_sizes.append(len(distinct([q for qs in valid_of.values() for q in qs])))
        if log and (i + 1) % 10 == 0:
            log(f"  {i + 1}/{n} poses")
    union = np.array(union_sizes)
    table = []
    for patience, t in runs:
        row = rows[(patience, t)]
        b = np.array(row["branches"])
        table.append({"run": patience, "patience": default_patience if patience == "default" else UNBOUNDED,
                      "timeout s": t, "rng": seed + 7 if patience == "reference" else None,
                      "default call": patience == "default" and t == default_timeout,
                      "branches mean": float(b.mean()), "branches median": float(np.median(b)),
                      "branches min": int(b.min()), "branches max": int(b.max()),
                      "share of the known branches mean %": 100.0 * float(np.mean(b / np.maximum(union, 1))),
                      "poses with every known branch %": 100.0 * float(np.mean(b == union)),
                      "wall ms median": float(np.median(row["wall ms"])), "wall ms max": float(np.max(row["wall ms"])),
                      "starts median": float(np.median(row["starts"])),
                      "ended before the timeout %": 100.0 * float(np.mean(row["before timeout"])),
                      "failing FK": failing[(patience, t)][0], "outside the limits": failing[(patience, t)][1],
                      "equal to another": failing[(patience, t)][2], "per pose": [int(x) for x in b]})
    base = np.array(rows[("default", default_timeout)]["branches"])
    longest = {p: np.array(rows[(p, timeouts[-1])]["branches"]) for p in ("default", "unbounded")}
    return {"n": n, "seed": seed, "timeouts s": timeouts, "default timeout s": default_timeout,
            "default patience": default_patience, "unbounded patience": UNBOUNDED,
            "known branches per pose (every run's, merged)": [int(x) for x in union],
            "known branches mean": float(union.mean()), "known branches median": float(np.median(union)),
            "known branches histogram": {str(k): int((union == k).sum()) for k in range(int(union.max()) + 1)},
            **{f"poses where the longest timeout ({timeouts[-1]:g} s, {p} patience) found more than the default call %":
               100.0 * float(np.mean(longest[p] > base)) for p in ("default", "unbounded")},
            **{f"poses where the longest timeout ({timeouts[-1]:g} s, {p} patience) found fewer than the default call %":
               100.0 * float(np.mean(longest[p] < base)) for p in ("default", "unbounded")},
            "machine_probe_ms_start_end": [probe, machine_probe_ms()], "rows": table}


def kinova_markdown(r: dict) -> list[str]:
    last = r["timeouts s"][-1]
    lines = [f"{r['n']} poses (FK of random configurations within the limits), seed {r['seed']}. Branches: the "
             "distinct answers (1e-3 rad apart, modulo 2 pi) that pass the benchmark's FK check (|log6| < 1e-5, "
             "within the limits). Known: every branch any of the pose's runs found (EAIK cannot decompose this arm: "
             "there is no analytic count). The runs of a pose are in a random order.", "",
             f"Known branches per pose: mean {r['known branches mean']:.2f}, median {r['known branches median']:g}; "
             "poses with k known: " + ", ".join(f"{k}: {v}" for k, v in r["known branches histogram"].items() if v) + ".", ""]
    for run in ("default", "unbounded"):
        name = (f"default patience ({r['default patience']} starts in a row finding nothing new)" if run == "default"
                else "patience unbounded: the timeout alone stops the search")
        lines += [f"**{name}**", "",
                  "| timeout | branches mean | median | min–max | share of the known (mean) | poses with every known | "
                  "median ms | median starts | ended before the timeout | failing FK / outside limits |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for row in r["rows"]:
            if row["run"] != run and not (run == "unbounded" and row["run"] == "reference"):
                continue
            label = f"{row['timeout s'] * 1e3:g} ms" + (" (`kinik.solve_all(robot, T)`)" if row["default call"] else "")
            if row["run"] == "reference":
                label += f" (the reference: random starts from seed {row['rng']})"
            lines.append(f"| {label} | {row['branches mean']:.2f} | {row['branches median']:g} | {row['branches min']}–"
                         f"{row['branches max']} | {row['share of the known branches mean %']:.1f} % | "
                         f"{row['poses with every known branch %']:.0f} % | {row['wall ms median']:.2f} | "
                         f"{row['starts median']:.0f} | {row['ended before the timeout %']:.0f} % | "
                         f"{row['failing FK']} / {row['outside the limits']} |")
        lines.append("")
    for p in ("default", "unbounded"):
        more = r[f"poses where the longest timeout ({last:g} s, {p} patience) found more than the default call %"]
        fewer = r[f"poses where the longest timeout ({last:g} s, {p} patience) found fewer than the default call %"]
        lines.append(f"- {last * 1e3:g} ms with {p} patience against the default call: more branches on {more:.0f} % of "
                     f"the poses, fewer on {fewer:.0f} %.")
    return lines + [""]


# --------------------------------------------------------------------------- the sections and the files
@dataclass(frozen=True)
class Section:
    title: str
    run: Callable[..., dict]
    markdown: Callable[[dict], list[str]]


SECTIONS: dict[int, Section] = {
    1: Section("5-DOF targets: `weights` against RTB ik_LM's `mask`", five_dof, five_dof_markdown),
    2: Section("A posture kept in the null space: the Panda with `posture=`", posture, posture_markdown),
    3: Section("Every branch of the UR5: `kinik.solve_all` against EAIK", ur5_against_eaik, ur5_markdown),
    4: Section("Every branch of the Kinova j2n6s300 (no analytic solver): branches found against the time given",
               kinova_branches_vs_time, kinova_markdown),
}


def run_tasks(sections=None, *, seed: int = 0, out: str | Path | None = "bench/results", command: str = "",
              options: dict[int, dict] | None = None, log=print) -> dict:
    """Run the sections asked for (default: every one), options[k] the keywords of section k's function;
    write out/tasks.json and tasks.md, keeping there the latest results of the sections not run."""
    import importlib.metadata

    from .ik import _versions

    sections = sorted(SECTIONS) if sections is None else [int(k) for k in sections]
    unknown = [k for k in sections if k not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown section(s) {unknown}: the sections are {sorted(SECTIONS)}")
    try:
        eaik = importlib.metadata.version("eaik")
    except importlib.metadata.PackageNotFoundError:
        eaik = None
    results = {}
    for k in sections:
        sec = SECTIONS[k]
        log(f"section {k}: {sec.title}")
        started = time.time()
        r = sec.run(seed=seed, log=log, **(options or {}).get(k, {}))
        results[str(k)] = {"section": k, "title": sec.title, "command": command,
                           "date": time.strftime("%Y-%m-%d %H:%M", time.localtime(started)),
                           "wall s": round(time.time() - started, 1), "versions": {**_versions(), "eaik": eaik},
                           "load_average_1_5_15min_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
                           **r}
    combined = {"sections": results}
    if out:
        path = Path(out) / "tasks.json"
        if path.is_file():
            try:
                kept = json.loads(path.read_text()).get("sections", {})
            except (ValueError, AttributeError):
                kept = {}
            combined = {"sections": {**{k: v for k, v in kept.items() if k not in results}, **results}}
        combined["sections"] = dict(sorted(combined["sections"].items(), key=lambda kv: int(kv[0])))
        Path(out).mkdir(parents=True, exist_ok=True)
        path.write_text(dumps(combined))
        (Path(out) / "tasks.md").write_text(tasks_markdown(combined))
    return combined


def tasks_markdown(combined: dict) -> str:
    lines = ["# IK for real tasks: `python -m bench tasks`", "",
             "Each section is the latest run of it: its command, date and kinik commit are under its title; "
             "every time is the wall time of the call, on a shared 2-core VM unless said otherwise.", ""]
    for k, r in combined["sections"].items():
        sec = SECTIONS.get(int(k))
        v = r.get("versions", {})
        dirty = " (with uncommitted changes to kinik/)" if v.get("kinik/ uncommitted changes") else ""
        lines += [f"## {k}. {r.get('title', '')}", "",
                  f"`{r.get('command') or 'python -m bench tasks'}`, {r.get('date')}, kinik {v.get('git commit')}{dirty}, "
                  f"EAIK {v.get('eaik')}, Pinocchio {v.get('pin')}; {r.get('wall s')} s; load average at the end "
                  f"{np.round(r.get('load_average_1_5_15min_at_end') or [], 2).tolist()}.", ""]
        lines += sec.markdown(r) if sec else ["(a section this version of bench/tasks.py does not know: see tasks.json)", ""]
    return "\n".join(lines)


def option_default(k: int, name: str):
    """Section k's default for keyword `name` (the function's signature: one place for the CLI's help)."""
    p = inspect.signature(SECTIONS[k].run).parameters.get(name)
    return None if p is None else p.default
