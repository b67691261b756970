"""The reachability map's measurements (issue 14): speed against an RTB loop, false negatives against
exhaustive solvers, FK proof of every reachable voxel, nesting, save/load, `kinik reach`.

    python -m bench.reach [--robot kinova_j2n6s300] [--resolution 0.05] [--repeats 3] [--sample 300]
                          [--fn-sample 200] [--orientations 16] [--orientation-resolution 0.1] [--out bench/results]

Writes reach.json and reach.md into --out. What it does, in order, each step printed as it goes:

1. `repeats` times, interleaved (the machine is shared: a ratio is taken within one round):
   the position map at `resolution` (wall time), then RTB's `ik_LM` on a random sample of `sample`
   in-sphere voxels of that map (the same loop a user would write: position mask [1,1,1,0,0,0],
   its defaults ilimit=30 and slimit=100 searches, tol=5e-13 on 1/2|e|^2, i.e. |e| < 1e-6 m like
   kinik's 1e-6, joint limits on, q0 the papers' start posture), extrapolated to all in-sphere voxels:
   mean time per voxel x voxels.
2. False negatives: `fn_sample` voxels the map calls unreachable, each given to RTB ik_LM with 100
   searches (slimit=100) and to kinik.solve with 200 restarts of 100 iterations; a voxel counts as
   reached only if the returned q is within the limits and Pinocchio's FK puts it within 1e-5 m.
3. Every reachable voxel's q re-checked by robot.fk (1e-5 m) and robot.within_limits.
4. The K-orientation map at `orientation_resolution` and the position map on the same grid: nesting.
5. save/load round trip; `kinik reach` run as a subprocess writes its three files.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import kinik
from kinik.reachmap import POSITION_TOL, ReachabilityMap

START = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])  # the papers' start posture (bench/ik.py's start too)
RTB_TOL = 5e-13  # RTB's tol bounds E = 1/2 |e|^2: |e| < 1e-6 m


def _reached(robot, q, p) -> bool:
    """q within the limits and FK(q) within POSITION_TOL of p (Pinocchio, through robot.fk)."""
    q = np.asarray(q, dtype=float)
    return bool(np.isfinite(q).all() and robot.within_limits(q, tol=1e-9)
                and np.linalg.norm(robot.fk(q).translation - p) <= POSITION_TOL)


def _pose_reached(robot, q, T: np.ndarray) -> bool:
    """q within the limits, FK(q) within 1e-5 m and 1e-5 rad of the pose T."""
    q = np.asarray(q, dtype=float)
    if not (np.isfinite(q).all() and robot.within_limits(q, tol=1e-9)):
        return False
    F = robot.fk(q)
    c = (np.trace(F.rotation.T @ T[:3, :3]) - 1.0) / 2.0
    return bool(np.linalg.norm(F.translation - T[:3, 3]) <= POSITION_TOL and np.arccos(np.clip(c, -1, 1)) <= 1e-5)


def rtb_solver(robot):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from .peers import rtb_ets

        ets = rtb_ets(robot)
    return ets


def rtb_ik(ets, p: np.ndarray, q0: np.ndarray, slimit: int = 100):
    T = np.eye(4)
    T[:3, 3] = p
    return ets.ik_LM(T, q0=q0, ilimit=30, slimit=slimit, tol=RTB_TOL, mask=[1, 1, 1, 0, 0, 0], joint_limits=True)


def in_sphere(m: ReachabilityMap) -> np.ndarray:
    return np.linalg.norm(m.centers - m.sphere_center, axis=1) <= m.sphere_radius


def run(robot_name: str, resolution: float, repeats: int, sample: int, fn_sample: int, orientations: int,
        orientation_resolution: float, seed: int, out: Path | None, command: str) -> dict:
    robot = kinik.load(robot_name)
    rng = np.random.default_rng(seed)
    ets = rtb_solver(robot)
    print(f"{robot_name}: warming up (seed table, kernel)", flush=True)
    kinik.reachability(robot, resolution=0.3)  # seed table built, kernel loaded: not timed
    rounds = []
    m = None
    for r in range(repeats):
        t = time.perf_counter()
        c = time.process_time()
        m = kinik.reachability(robot, resolution=resolution)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        inside = np.flatnonzero(in_sphere(m))
        pick = rng.choice(inside, size=min(sample, len(inside)), replace=False)
        times, ok, rtb_only = [], 0, 0
        for i in pick:
            t = time.perf_counter()
            sol = rtb_ik(ets, m.centers[i], START)
            times.append(time.perf_counter() - t)
            hit = _reached(robot, sol.q, m.centers[i])
            ok += hit
            rtb_only += hit and m.index[i] == 0  # RTB reached a voxel the map calls unreachable
        per = float(np.mean(times))
        rtb_total = per * len(inside)
        rounds.append(dict(map_wall_s=wall, map_cpu_s=cpu, solves=m.solves, in_sphere=len(inside),
                           reachable=int((m.index > 0).sum()), rtb_sample=len(pick), rtb_us_per_voxel=per * 1e6,
                           rtb_reached_in_sample=ok, map_reached_in_sample=int((m.index[pick] > 0).sum()),
                           rtb_only=int(rtb_only), rtb_extrapolated_s=rtb_total, ratio=wall / rtb_total))
        print(f"round {r + 1}: map {wall:.2f} s wall ({cpu:.2f} s cpu, {m.solves} solves), RTB {per * 1e6:.0f} us a "
              f"voxel on {len(pick)} -> {rtb_total:.1f} s for {len(inside)}: ratio {wall / rtb_total:.4f}", flush=True)

    # false negatives: voxels the (last) map calls unreachable, inside the sphere; all of them, and those on
    # the boundary (a reachable voxel among the 26 around), where a miss is likeliest
    inside = in_sphere(m)
    unreachable = np.flatnonzero(inside & (m.index == 0))
    reach_grid = m.grid() > 0
    near = np.zeros(m.shape, bool)
    for d in np.ndindex(3, 3, 3):
        near |= np.roll(reach_grid, shift=tuple(np.array(d) - 1), axis=(0, 1, 2))  # (the box's edges are unreachable)
    boundary = unreachable[near.ravel()[unreachable]]
    fn = {}
    for label, pool in (("all", unreachable), ("boundary", boundary)):
        pick = rng.choice(pool, size=min(fn_sample, len(pool)), replace=False)
        rtb_found, kinik_found, found_at = 0, 0, []
        t = time.perf_counter()
        for i in pick:
            p = m.centers[i]
            a = _reached(robot, rtb_ik(ets, p, START, slimit=100).q, p)
            b = _reached(robot, kinik.solve(robot, p, restarts=200, max_iter=100, rng=int(i)).q, p)
            rtb_found += a
            kinik_found += b
            if a or b:
                found_at.append([float(x) for x in p])
        fn[label] = dict(sample=len(pick), pool=len(pool), rtb_100_searches_reached=rtb_found,
                         rtb_rate=rtb_found / max(1, len(pick)), kinik_200_restarts_reached=kinik_found,
                         kinik_rate=kinik_found / max(1, len(pick)), either_reached_at=found_at,
                         seconds=time.perf_counter() - t)
        print(f"false negatives ({label}, {len(pool)} voxels): RTB (100 searches) reached {rtb_found}/{len(pick)}, "
              f"kinik.solve (200 restarts) {kinik_found}/{len(pick)} of the voxels the map calls unreachable",
              flush=True)

    # every reachable voxel's q, by FK
    reach = np.flatnonzero(m.index > 0)
    bad = [int(i) for i in reach if not _reached(robot, m.q[i], m.centers[i])]
    worst = max(float(np.linalg.norm(robot.fk(m.q[i]).translation - m.centers[i])) for i in reach)
    fk = dict(reachable=len(reach), failing=len(bad), worst_m=worst)
    print(f"FK check: {len(reach) - len(bad)}/{len(reach)} reachable voxels' q reach their centre "
          f"(worst {worst:.2e} m)", flush=True)

    # orientations: nesting on the same grid
    t = time.perf_counter()
    o = kinik.reachability(robot, resolution=orientation_resolution, orientations=orientations)
    o_wall = time.perf_counter() - t
    p_map = kinik.reachability(robot, resolution=orientation_resolution)
    outside = int(((o.index > 0) & (p_map.index == 0)).sum())
    nest = dict(orientations=orientations, resolution=orientation_resolution, wall_s=o_wall, solves=o.solves,
                position_reachable=int((p_map.index > 0).sum()), orientation_reachable=int((o.index > 0).sum()),
                mean_index=float(o.index[o.index > 0].mean()), not_nested=outside,
                same_position_map=bool(np.array_equal(o.position_index, p_map.index)))
    print(f"orientations: {orientations} at {orientation_resolution} m in {o_wall:.1f} s ({o.solves} solves): "
          f"{nest['orientation_reachable']} voxels reach one or more, {outside} outside the position map", flush=True)

    # orientation false negatives: (voxel, orientation) pairs the map did not reach, at voxels reachable in position
    pairs = np.argwhere(~o.reached & (o.position_index > 0)[:, None])
    pick = pairs[rng.choice(len(pairs), size=min(fn_sample, len(pairs)), replace=False)]
    rtb_found = kinik_found = 0
    t = time.perf_counter()
    for i, k in pick:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = o.orientations[k], o.centers[i]
        sol = ets.ik_LM(T, q0=START, ilimit=30, slimit=100, tol=RTB_TOL, joint_limits=True)
        rtb_found += _pose_reached(robot, sol.q, T)
        kinik_found += _pose_reached(robot, kinik.solve(robot, T, restarts=200, max_iter=100, rng=int(i)).q, T)
    nest["fn"] = dict(pool=len(pairs), sample=len(pick), rtb_100_searches_reached=int(rtb_found),
                      kinik_200_restarts_reached=int(kinik_found), seconds=time.perf_counter() - t)
    print(f"orientation false negatives ({len(pairs)} pairs unreached): RTB (100 searches) reached "
          f"{rtb_found}/{len(pick)}, kinik.solve (200 restarts) {kinik_found}/{len(pick)}", flush=True)

    # save/load, CLI
    with tempfile.TemporaryDirectory() as tmp:
        path = m.save(Path(tmp) / "map.npz")
        back = ReachabilityMap.load(path)
        exact = all(np.array_equal(getattr(m, f), getattr(back, f), equal_nan=True)
                    for f in ("centers", "index", "q", "manipulability", "orientations", "bounds", "position_index",
                              "reached"))
        exact &= all(getattr(m, f) == getattr(back, f) for f in ("resolution", "shape", "robot", "frame", "solves"))
        cmd = [sys.executable, "-m", "kinik.cli", "reach", robot_name, "--resolution", str(resolution),
               "--out", str(Path(tmp) / "cli"), "--quiet"]
        t = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
        cli_s = time.perf_counter() - t
        files = {n: (Path(tmp) / "cli" / n).stat().st_size if (Path(tmp) / "cli" / n).exists() else 0
                 for n in ("reachability.npz", "reachability.png", "reachability.html")}
    cli = dict(command="kinik reach " + " ".join(shlex.quote(a) for a in cmd[4:-3]) + " --out DIR",
               returncode=done.returncode, stdout=done.stdout.strip(), files=files, seconds=cli_s)
    print(f"save/load exact: {exact}; kinik reach: rc {done.returncode}, files {files}", flush=True)

    ratios = [r["ratio"] for r in rounds]
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parent).stdout.strip() or "?"
    except OSError:
        commit = "?"
    result = dict(robot=robot_name, resolution=resolution, command=command, date=time.strftime("%Y-%m-%d %H:%M"),
                  commit=commit,
                  machine=f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}",
                  solve_many=hasattr(kinik, "solve_many"), rounds=rounds,
                  ratio_min=min(ratios), ratio_median=float(np.median(ratios)), ratio_max=max(ratios),
                  false_negatives=fn, fk=fk, nesting=nest, save_load_exact=bool(exact), cli=cli)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "reach.json").write_text(json.dumps(result, indent=1))
        (out / "reach.md").write_text(markdown(result))
        print(f"wrote {out / 'reach.json'}, {out / 'reach.md'}")
    return result


def markdown(r: dict) -> str:
    fn, fk, ne, cli = r["false_negatives"], r["fk"], r["nesting"], r["cli"]
    lines = [
        f"## Reachability map: {r['robot']}, {r['resolution']} m voxels",
        "",
        f"`{r['command']}` ({r['date']}, commit {r.get('commit', '?')}, {r['machine']}; "
        + ("kinik.solve_many" if r["solve_many"] else "FALLBACK: a loop over kinik.solve (solve_many not on main yet)")
        + ").",
        "",
        "Position map vs a Robotics Toolbox `ik_LM` loop over the same in-sphere voxels (mask [1,1,1,0,0,0], "
        "ilimit 30, slimit 100, tol 5e-13 on 1/2|e|^2, joint limits, q0 the papers' start), the RTB time "
        "extrapolated from a random sample of voxels; rounds interleaved on a shared 2-core machine:",
        "",
        "| round | map wall s | map cpu s | solves | in-sphere voxels | reachable | RTB µs/voxel (sample) | "
        "reached in the sample: map / RTB / RTB only | RTB extrapolated s | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, x in enumerate(r["rounds"], 1):
        lines.append(f"| {i} | {x['map_wall_s']:.2f} | {x['map_cpu_s']:.2f} | {x['solves']} | {x['in_sphere']} | "
                     f"{x['reachable']} | {x['rtb_us_per_voxel']:.0f} ({x['rtb_sample']}) | "
                     f"{x['map_reached_in_sample']} / {x['rtb_reached_in_sample']} / {x['rtb_only']} | "
                     f"{x['rtb_extrapolated_s']:.1f} | {x['ratio']:.4f} (1/{1 / x['ratio']:.0f}) |")
    lines += [
        "",
        f"Ratio map / RTB: {r['ratio_min']:.4f} to {r['ratio_max']:.4f}, median {r['ratio_median']:.4f} "
        f"(1/{1 / r['ratio_median']:.0f}).",
        "",
        "False negatives (reached: q within the limits, FK within 1e-5 m), on voxels the map calls unreachable "
        "inside the sphere, RTB `ik_LM` with 100 searches and `kinik.solve` with 200 restarts of 100 iterations:",
        "",
        "| sample of | pool | sample | RTB reached | kinik.solve reached |",
        "|---|---|---|---|---|",
        *[f"| {k} unreachable{' (a reachable voxel among the 26 around)' if k == 'boundary' else ''} | {v['pool']} | "
          f"{v['sample']} | {v['rtb_100_searches_reached']} ({100 * v['rtb_rate']:.1f} %) | "
          f"{v['kinik_200_restarts_reached']} ({100 * v['kinik_rate']:.1f} %) |" for k, v in fn.items()],
        "",
        *[f"Reached by either ({k}): {v['either_reached_at']}." for k, v in fn.items() if v["either_reached_at"]],
        "",
        f"FK proof: {fk['reachable'] - fk['failing']} of {fk['reachable']} reachable voxels' q reach their centre "
        f"within 1e-5 m and the limits (worst {fk['worst_m']:.1e} m).",
        "",
        f"Nesting: the {ne['orientations']}-orientation map at {ne['resolution']} m ({ne['wall_s']:.1f} s, "
        f"{ne['solves']} solves): {ne['orientation_reachable']} voxels reach at least one orientation "
        f"(mean index {ne['mean_index']:.3f}), {ne['position_reachable']} reach the position; "
        f"{ne['not_nested']} outside the position map; same position map underneath: {ne['same_position_map']}. "
        f"Orientation false negatives: of {ne['fn']['sample']} (voxel, orientation) pairs sampled among the "
        f"{ne['fn']['pool']} the map did not reach (at voxels reachable in position), RTB `ik_LM` (full pose, 100 "
        f"searches) reached {ne['fn']['rtb_100_searches_reached']}, `kinik.solve` (200 restarts) "
        f"{ne['fn']['kinik_200_restarts_reached']} (within 1e-5 m and 1e-5 rad, limits kept).",
        "",
        f"save/load exact: {r['save_load_exact']}. `{cli['command']}`: exit {cli['returncode']}, files "
        + ", ".join(f"{k} {v / 1e3:.0f} kB" for k, v in cli["files"].items()) + f" ({cli['seconds']:.1f} s); "
        f"it printed: `{cli['stdout'].splitlines()[0] if cli['stdout'] else ''}`",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(prog="python -m bench.reach", description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="kinova_j2n6s300")
    p.add_argument("--resolution", type=float, default=0.05)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sample", type=int, default=300, help="in-sphere voxels timed with RTB per round")
    p.add_argument("--fn-sample", type=int, default=200, help="'unreachable' voxels checked exhaustively")
    p.add_argument("--orientations", type=int, default=16)
    p.add_argument("--orientation-resolution", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="bench/results")
    a = p.parse_args(argv)
    command = "python -m bench.reach " + " ".join(shlex.quote(x) for x in argv)
    run(a.robot, a.resolution, a.repeats, a.sample, a.fn_sample, a.orientations, a.orientation_resolution, a.seed,
        Path(a.out) if a.out else None, command.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
