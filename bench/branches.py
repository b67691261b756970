"""python -m bench branches: kinik.solve_all against EAIK's analytic branches on example-robot-data's UR5.

Per pose (FK of a random configuration within the limits): EAIK's branches within the limits (their FK
checked here, its end frame mapped to kinik's tool0 by a fixed offset found from one pose), and kinik's
`solve_all(robot, T)` with its defaults. Reported: the share of EAIK's branches kinik finds (the same
within 1e-3 rad, every angle modulo 2 pi), kinik's branches failing FK (pose error over 1e-5, by the
benchmark's own Pinocchio check) or outside the limits, and the median and p90 time of each (EAIK and
kinik interleaved pose by pose, taking turns at going first).

`compare_branches` is the measurement; `python -m bench tasks` (section 3, bench/tasks.py) runs it too.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np

#: two configurations are one branch when every angle differs by less than this, modulo 2 pi (rad)
SAME = 1e-3

#: EAIK's answers kept: pose error below this (its least-squares answers to unreachable sub-problems are not)
EAIK_TOL = 1e-6


def _wrapped(a, b) -> float:
    """The largest joint difference, every angle modulo 2 pi (the UR5's and the Kinova's joints are all revolute)."""
    d = (np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi
    return float(np.abs(d).max())


def distinct(qs, same: float = SAME) -> list[np.ndarray]:
    """The configurations of qs that differ from every earlier one by at least `same` (modulo 2 pi)."""
    out: list[np.ndarray] = []
    for q in qs:
        if all(_wrapped(q, p) >= same for p in out):
            out.append(np.asarray(q, dtype=float))
    return out


def eaik_urdf_robot(urdf_robot, share, urdf: str):
    """EAIK's `urdf_robot` (eaik.IK_URDF.UrdfRobot) of example-robot-data's `urdf` under `share`. Its URDF names
    meshes by package:// URIs, which urchin (EAIK's reader) resolves on ROS_PACKAGE_PATH alone: the share
    folder is put there while it reads."""
    before = os.environ.get("ROS_PACKAGE_PATH")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (str(share), before) if p)
    try:
        return urdf_robot(str(share / "example-robot-data" / "robots" / urdf))
    finally:
        if before is None:
            del os.environ["ROS_PACKAGE_PATH"]
        else:
            os.environ["ROS_PACKAGE_PATH"] = before


class EaikUR5:
    """EAIK's analytic IK of example-robot-data's UR5 URDF, in kinik's frames: `self(T)` -> EAIK's raw
    configurations for kinik's tool0 pose T (4x4). EAIK's end frame differs from tool0 by a fixed offset,
    found from one configuration's FK in both."""

    def __init__(self, robot, seed: int = 0):
        from eaik.IK_URDF import UrdfRobot
        from kinik.loading import ERD_ROBOTS, erd_share_dir

        self.bot = eaik_urdf_robot(UrdfRobot, erd_share_dir(), ERD_ROBOTS["ur5"].urdf)
        q = robot.random_configuration(seed + 12345)
        offset = np.linalg.inv(self.bot.fwdKin(q)) @ robot.fk(q).homogeneous
        self.inverse = np.linalg.inv(offset)

    def __call__(self, T: np.ndarray) -> list[np.ndarray]:
        return list(self.bot.IK(T @ self.inverse).Q)


def _sigma_min(robot, q) -> float:
    """The smallest singular value of the end frame's Jacobian at q (near 0: near a singularity, where
    a pose error within tol leaves a joint error far larger)."""
    return float(np.linalg.svd(robot.jacobian(q), compute_uv=False)[-1])


def compare_branches(n: int = 200, seed: int = 0, log=None) -> dict:
    """kinik.solve_all(robot, T) with its defaults against EAIK on n random UR5 poses: the totals, the
    per-pose counts and times, and every EAIK branch kinik missed (its pose's index and q)."""
    import kinik
    import pinocchio as pin
    from kinik.compiled import compile_kernels

    from .ik import Checker, machine_probe_ms

    probe = machine_probe_ms()
    robot = kinik.load("ur5")
    compile_kernels(robot)
    robot.seed_table()
    eaik = EaikUR5(robot, seed)
    check = Checker(robot)
    q = robot.random_configuration(seed + 12345)
    kinik.solve_all(robot, robot.fk(q).homogeneous)  # (one untimed call of each: first-use caches)
    eaik(robot.fk(q).homogeneous)
    rng = np.random.default_rng(seed)
    pose = {k: [] for k in ("eaik", "kinik", "found", "eaik us", "kinik ms", "kinik starts")}
    eaik_raw = bad = outside = duplicates = extra = 0
    missed = []
    for i in range(n):
        q_true = robot.random_configuration(rng)
        T = robot.fk(q_true).homogeneous
        goal = pin.SE3(T)
        for turn in ((0, 1) if i % 2 == 0 else (1, 0)):  # (who goes first alternates)
            t = time.perf_counter()
            if turn == 0:
                sol = eaik(T)
                t_eaik = time.perf_counter() - t
            else:
                ours = kinik.solve_all(robot, T)
                t_kinik = time.perf_counter() - t
        within = []
        for x in sol:
            ok, err, inside = check(x, goal)
            if inside and err < EAIK_TOL:
                within.append(np.asarray(x, dtype=float))
        theirs = distinct(within)
        eaik_raw += len(within)
        valid = []
        for y in ours.q:
            ok, err, inside = check(y, goal)
            bad += int(err >= check.tol)
            outside += int(not inside)
            if ok:
                valid.append(y)
        duplicates += len(ours.q) - len(distinct(ours.q))
        hit = 0
        for x in theirs:
            gap = min((_wrapped(x, y) for y in valid), default=math.inf)
            if gap < SAME:
                hit += 1
            else:
                missed.append({"pose": i, "q target": q_true.tolist(), "eaik q": x.tolist(),
                               "nearest kinik branch (rad, modulo 2 pi)": gap,
                               "smallest singular value of J at eaik q": _sigma_min(robot, x),
                               "eaik branches": len(theirs), "kinik branches": len(ours.q), "kinik starts": ours.starts,
                               "kinik q": ours.q.tolist()})
        extra += sum(min((_wrapped(x, y) for x in theirs), default=math.inf) >= SAME for y in valid)
        for k, v in zip(pose, (len(theirs), len(ours.q), hit, t_eaik * 1e6, t_kinik * 1e3, ours.starts)):
            pose[k].append(round(v, 2) if isinstance(v, float) else v)
        if log and (i + 1) % 100 == 0:
            log(f"  {i + 1}/{n} poses: {sum(pose['found'])} of EAIK's {sum(pose['eaik'])} branches found")
    theirs_total, t_eaik, t_kinik = sum(pose["eaik"]), np.array(pose["eaik us"]), np.array(pose["kinik ms"])
    return {"n": n, "seed": seed,
            "eaik branches within limits": theirs_total, "eaik answers within limits (before merging equal ones)": eaik_raw,
            "kinik branches": sum(pose["kinik"]),
            "eaik branches kinik found %": 100.0 * sum(pose["found"]) / max(theirs_total, 1),
            "eaik branches kinik missed": theirs_total - sum(pose["found"]),
            "poses with every eaik branch found %": 100.0 * float(np.mean(np.array(pose["found"]) == np.array(pose["eaik"]))),
            "kinik branches failing FK": bad, "kinik branches outside the limits": outside,
            "kinik branches equal to another of the same pose": duplicates, "kinik branches eaik lacks": int(extra),
            "eaik median us": float(np.median(t_eaik)), "eaik p90 us": float(np.percentile(t_eaik, 90)),
            "kinik median ms": float(np.median(t_kinik)), "kinik p90 ms": float(np.percentile(t_kinik, 90)),
            "kinik starts median": float(np.median(pose["kinik starts"])),
            "machine_probe_ms_start_end": [probe, machine_probe_ms()],
            "missed": missed, "per pose": pose}


def dumps(result: dict) -> str:
    """JSON with each list of numbers on one line (the per-pose lists stay readable)."""
    text = json.dumps(result, indent=1)
    return re.sub(r"\[[-0-9.e,\s]+\]", lambda m: re.sub(r"\s+", " ", m.group(0)).replace("[ ", "[").replace(" ]", "]"),
                  text) + "\n"


def run_branches(n: int = 200, seed: int = 0, out: str | None = "bench/results", command: str = "", log=None) -> dict:
    import importlib.metadata

    from .ik import _versions

    result = {"command": command, **compare_branches(n, seed, log=log)}
    result["versions"] = {**_versions(), "eaik": importlib.metadata.version("eaik")}
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "branches.json").write_text(dumps(result))
        (Path(out) / "branches.md").write_text(branches_markdown(result))
    return result


def branches_table(r: dict) -> list[str]:
    """The markdown table of a `compare_branches` result, and the lines under it."""
    lines = [
        "| | branches (within the limits) | found of EAIK's | failing FK | outside the limits | median | p90 |",
        "|---|---|---|---|---|---|---|",
        f"| EAIK (analytic) | {r['eaik branches within limits']} | – | – | – | {r['eaik median us']:.0f} µs | {r['eaik p90 us']:.0f} µs |",
        f"| `kinik.solve_all(robot, T)` | {r['kinik branches']} | {r['eaik branches kinik found %']:.2f} % | "
        f"{r['kinik branches failing FK']} | {r.get('kinik branches outside the limits', '–')} | "
        f"{r['kinik median ms']:.2f} ms | {r['kinik p90 ms']:.2f} ms |", ""]
    if "poses with every eaik branch found %" in r:
        lines += [f"Poses where kinik found every one of EAIK's branches: {r['poses with every eaik branch found %']:.1f} %; "
                  f"EAIK's branches missed: {r['eaik branches kinik missed']}; kinik's branches EAIK lacks: "
                  f"{r['kinik branches eaik lacks']}; kinik's branches equal to another of the same pose (within "
                  f"{SAME:g} rad): {r['kinik branches equal to another of the same pose']}.", ""]
    lines += [f"kinik's median number of single starts per pose: {r['kinik starts median']:.0f}.", ""]
    return lines


def branches_markdown(r: dict) -> str:
    return "\n".join([
        f"# Every branch of the UR5: `{r['command'] or 'python -m bench branches'}`", "",
        f"{r['n']} poses (FK of random configurations), seed {r['seed']}, kinik {r['versions'].get('git commit')}.", "",
        *branches_table(r)])
