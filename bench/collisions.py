"""python -m bench collisions: collision-free IK in a work cell, kinik with the scene against check-and-retry loops.

Two arms: the Panda (self-collision, example-robot-data's SRDF) in a cell of a table, a shelf of two boards
and random boxes; the papers' Kinova j2n6s300 (its DH URDF's cylinders and spheres) beside a wall and a table.
Targets: FK poses of random configurations clear of everything by 1 cm, in two sets: "uniform", and "near"
(some link within 5 cm of an obstacle). Each solver gets BUDGET seconds per target for its restarts.

Success is the benchmark's own verdict on the returned q: FK within 1e-5 of the target (position and angle),
within the limits, and no pair closer than MARGIN by coal, through a Pinocchio GeometryModel built here (the
robot's collision objects, the obstacles, the same self-collision pairs as kinik's: the SRDF's, else the
always-touching rule), each pair checked with a security margin.

Rows (interleaved target by target in a random order: a call after another solver's finds cold caches):
- kinik.solve(robot, T, scene=, self_collision=True, margin=, timeout=budget, restarts=10**6): the call a user makes;
- the same call without the scene: the reference for what the scene costs (its answers judged alike);
- kinik.solve(robot, T, timeout=...) without the scene, in a check-and-retry loop (what users do today);
- RTB ik_LM and TRAC-IK in a check-and-retry loop (MoveIt's way with TRAC-IK): each attempt from a random
  start, the returned q checked, until a clear one or the budget;
- pink with its collision barrier (`SelfCollisionBarrier` over every pair the verdict checks, the obstacles
  included, d_min = the margin): differential IK steps (QP) from the neutral q, then random starts, each
  answer checked, until a clear one or the budget (what its steps and configuration updates cost is
  reported: an update computes every pair's distance, so few steps fit in the budget).
"in collision as claimed" counts the first attempts a peer reported as a success that were in collision
(what a user without the loop would have got).

A third set, "warm start": the near set's targets, each solved from a q0 whose posture would hit the cell:
another answer of the same pose (the solve, without the scene, from the target's configuration moved
WARM_NOISE rad per joint, normal), in collision with an obstacle, moved 0.02 rad (normal) off it, as a
controller's current q: the answer nearest q0 is in collision, and a clear one exists. kinik with
the scene and q0 (its start from q0 is steered out of collision within the task), kinik from q0 in a
check-and-retry loop, and RTB ik_LM likewise; reported with how far the answer is from q0 (max over the
joints) and how many stay within NEAR_Q0 rad of it.
"""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

BUDGET = 0.005  # s per target
MARGIN = 0.01  # m
NEAR = 0.05  # m: a "near" target has a link within this of an obstacle
TOL = 1e-5
WARM_NOISE = 0.6  # rad: how far a warm start's posture is first moved from its target's configuration
NEAR_Q0 = 0.5  # rad: an answer that stays near q0 (max over the joints)


def _box(center, size, name):
    import kinik

    T = np.eye(4)
    T[:3, 3] = center
    return kinik.Box(size, T, name=name)


def panda_cell(seed: int = 0):
    """A table top (z <= 0), a shelf of two boards in front, and 6 random boxes away from the base."""
    import kinik

    rng = np.random.default_rng(seed)
    shapes = [kinik.HalfSpace((0, 0, 1), 0.0, name="table"),
              _box((0.6, 0.0, 0.3), (0.3, 0.8, 0.02), "shelf_low"), _box((0.6, 0.0, 0.65), (0.3, 0.8, 0.02), "shelf_high")]
    while len(shapes) < 9:
        c = rng.uniform([-0.7, -0.7, 0.05], [0.7, 0.7, 0.9])
        if np.linalg.norm(c[:2]) > 0.35:  # (clear of the base and the first links)
            shapes.append(_box(c, rng.uniform(0.05, 0.15, 3), f"box_{len(shapes) - 3}"))
    return kinik.Scene(shapes)


def kinova_cell():
    """A wall behind the arm (x <= -0.35) and a table top 10 cm below its base (z <= -0.1)."""
    import kinik

    return kinik.Scene([kinik.HalfSpace((1, 0, 0), -0.35, name="wall"), kinik.HalfSpace((0, 0, 1), -0.1, name="table")])


class Verdict:
    """The benchmark's own check of a q: FK, limits, and coal on every pair with the margin."""

    def __init__(self, robot, scene, margin: float):
        self.robot, self.margin = robot, margin
        geometry = robot.collision_model.copy()
        geometry.removeAllCollisionPairs()
        n = geometry.ngeoms
        for obj in scene.geometry_objects():
            geometry.addGeometryObject(obj.copy())
        links = [robot.model.frames[g.parentFrame].name for g in robot.collision_model.geometryObjects]
        checked = set(robot.collision_pairs().checked)
        for a in range(n):  # self pairs: those kinik's report lists as checked, by link
            for b in range(a + 1, n):
                if (links[a], links[b]) in checked or (links[b], links[a]) in checked:
                    geometry.addCollisionPair(pin.CollisionPair(a, b))
        for a in range(n):
            if geometry.geometryObjects[a].parentJoint != 0:
                for k in range(len(scene)):
                    geometry.addCollisionPair(pin.CollisionPair(a, n + k))
        self.geometry, self.gdata = geometry, geometry.createData()
        for request in self.gdata.collisionRequests:
            request.security_margin = margin
        self.data = robot.model.createData()

    def clear(self, q) -> bool:
        return not pin.computeCollisions(self.robot.model, self.data, self.geometry, self.gdata, q, True)

    def success(self, q, T: pin.SE3) -> bool:
        if q is None or not np.all(np.isfinite(q)) or not self.robot.within_limits(q, 1e-9):
            return False
        M = self.robot.fk(q)
        if np.linalg.norm(pin.log6(M.inverse() * T).vector) > TOL:
            return False
        return self.clear(q)


def _cover_passes(arm, Q, clear, margin, poses, centres, bound) -> int:
    """kinik.kernel.cover.bounds at each row of Q, in one compiled loop (the pass as a solve runs it: no call
    from Python between configurations); the pairs under the margin, summed."""
    return _compiled_cover_passes()(arm, Q, clear, margin, poses, centres, bound)


@functools.cache
def _compiled_cover_passes():
    """The compiled loop, made on first use (numba and the kernel imported then, not by `python -m bench --help`)."""
    from numba import njit

    from kinik.kernel.cover import bounds

    @njit(cache=True, nogil=True)
    def passes(arm, Q, clear, margin, poses, centres, bound):
        under = 0
        for i in range(Q.shape[0]):
            under += bounds(arm, Q[i], clear, margin, poses, centres, bound)
        return under
    return passes


def targets(robot, scene, n: int, seed: int):
    """(uniform, near): n FK poses each, of random configurations clear by MARGIN (near: within NEAR)."""
    rng = np.random.default_rng(seed)
    uniform, near = [], []
    while len(uniform) < n or len(near) < n:
        q = robot.random_configuration(rng)
        if robot.in_collision(q, scene, self_collision=True, margin=MARGIN):
            continue
        close = robot.in_collision(q, scene, self_collision=False, margin=NEAR)
        if len(uniform) < n:
            uniform.append(robot.fk(q))
        if close and len(near) < n:
            near.append(robot.fk(q))
    return uniform, near


def warm_starts(robot, scene, n: int, seed: int, tries: int = 50) -> tuple[list, list]:
    """(targets, q0s): up to n near-set poses (clear configurations within NEAR of an obstacle), each with a
    q0 near another answer of the pose that is in collision with the scene (see the module's docstring)."""
    import kinik

    rng = np.random.default_rng([seed, 3])
    Ts, q0s = [], []
    for _ in range(tries * n):
        if len(Ts) == n:
            break
        q = robot.random_configuration(rng)
        if robot.in_collision(q, scene, self_collision=True, margin=MARGIN) or \
                not robot.in_collision(q, scene, self_collision=False, margin=NEAR):
            continue
        T = robot.fk(q)
        other = kinik.solve(robot, T, np.clip(q + rng.normal(0.0, WARM_NOISE, q.size), robot.lower, robot.upper),
                            restarts=0)
        if other.success and robot.in_collision(other.q, scene) and \
                not robot.in_collision(other.q, None, self_collision=True):
            Ts.append(T)
            q0s.append(np.clip(other.q + rng.normal(0.0, 0.02, q.size), robot.lower, robot.upper))
    return Ts, q0s


def run_warm(robot, scene, verdict, targets, q0s, budget, seed) -> dict:
    """The warm-start set: each row from q0, interleaved target by target in a random order."""
    import kinik

    def kinik_scene(T, q0, rng):
        res = kinik.solve(robot, T.homogeneous, q0, scene=scene, self_collision=True, margin=MARGIN, timeout=budget,
                          restarts=10**6)
        return res.q, bool(res.success)

    loops = [kinik_plain(robot, budget)]
    try:
        loops.append(rtb_lm(robot, budget))
    except Exception:  # (a missing peer: its row left out)
        pass

    def looped(row):
        def run(T, q0, rng):
            row.first_start = q0
            q, claimed, _ = row.run(T, verdict, rng)
            return q, claimed
        return run

    rows = {"kinik.solve(robot, T, q0, scene=, self_collision=True, margin=0.01, timeout=budget, restarts=10**6)":
            kinik_scene, **{row.name.replace("+ check", "from q0 + check"): looped(row) for row in loops}}
    stats = {name: {"ok": 0, "times": [], "moved": []} for name in rows}
    order = np.random.default_rng([seed, 9])
    names = list(rows)
    for i, (T, q0) in enumerate(zip(targets, q0s)):
        for name in [names[k] for k in order.permutation(len(names))]:
            rng = np.random.default_rng([seed, i])
            t = time.perf_counter()
            q, claimed = rows[name](T, q0, rng)
            dt = time.perf_counter() - t
            s = stats[name]
            s["times"].append(dt)
            if verdict.success(q, T):
                s["ok"] += 1
                s["moved"].append(float(np.abs(q - q0).max()))
    table = {}
    for name, s in stats.items():
        moved = np.array(s["moved"]) if s["moved"] else np.array([np.inf])
        if not q0s:
            continue
        table[name] = {"success %": 100.0 * s["ok"] / len(q0s), "median ms": float(np.median(s["times"]) * 1e3),
                       "p90 ms": float(np.percentile(s["times"], 90) * 1e3),
                       "median |q - q0| rad": float(np.median(moved)),
                       f"within {NEAR_Q0} rad of q0 %": 100.0 * float(np.sum(moved <= NEAR_Q0)) / len(q0s)}
    return {"targets": len(q0s), "rows": table}


class KinikScene:
    name = "kinik.solve(robot, T, scene=, self_collision=True, margin=0.01, timeout=budget, restarts=10**6)"

    def __init__(self, robot, scene, budget):
        import kinik

        self.robot, self.scene, self.budget, self._solve = robot, scene, budget, kinik.solve

    def run(self, T, verdict, rng):
        res = self._solve(self.robot, T.homogeneous, scene=self.scene, self_collision=True, margin=MARGIN,
                          timeout=self.budget, restarts=10**6)
        return res.q, bool(res.success), None


class KinikPlain:
    """The same call without the scene: the reference for what the scene costs (its answers are judged by
    the same verdict, so its success counts the answers that happen to be clear)."""

    name = "kinik.solve(robot, T, timeout=budget, restarts=10**6), no scene (reference)"

    def __init__(self, robot, budget):
        import kinik

        self.robot, self.budget, self._solve = robot, budget, kinik.solve

    def run(self, T, verdict, rng):
        res = self._solve(self.robot, T.homogeneous, timeout=self.budget, restarts=10**6)
        return res.q, bool(res.success), None  # (its claims in collision: counted from the verdict, untimed)


class CheckAndRetry:
    """attempt(T, q_start, time left) -> (q or None, claimed) in a loop: the first attempt from the peer's
    default start, then random starts, until a q passes the collision check or the budget is spent."""

    def __init__(self, name, robot, attempt, budget, first_start=None):
        self.name, self.robot, self.attempt, self.budget, self.first_start = name, robot, attempt, budget, first_start

    def run(self, T, verdict, rng):
        t0 = time.perf_counter()
        q_start, first_claim_in_collision = self.first_start, None
        best = None
        while True:
            left = self.budget - (time.perf_counter() - t0)
            if left <= 0:
                return best, False, first_claim_in_collision
            q, claimed = self.attempt(T, q_start, left)
            clear = claimed and q is not None and verdict.clear(q)
            if first_claim_in_collision is None:
                first_claim_in_collision = bool(claimed and q is not None and not clear)
            if clear:
                return q, True, first_claim_in_collision
            best = q if best is None else best
            q_start = self.robot.random_configuration(rng)


def kinik_plain(robot, budget):
    import kinik

    def attempt(T, q_start, left):
        res = kinik.solve(robot, T.homogeneous, q_start, timeout=left, restarts=10**6 if q_start is None else 0)
        return res.q, bool(res.success)

    return CheckAndRetry("kinik.solve(robot, T, timeout=left) + check-and-retry", robot, attempt, budget)


def rtb_lm(robot, budget):
    from .peers import RTBPeer

    peer = RTBPeer("LM")
    peer.setup(robot, robot.neutral(), budget, 0)

    def attempt(T, q_start, left):
        q0 = peer.q0 if q_start is None else q_start
        s = peer._ik(np.ascontiguousarray(T.homogeneous), q0=q0, ilimit=peer.ilimit, slimit=1, tol=peer.tol,
                     joint_limits=peer.joint_limits)
        return (np.asarray(s.q, dtype=float), bool(s.success))

    return CheckAndRetry("rtb ik_LM (one search per attempt) + check-and-retry", robot, attempt, budget)


def tracik(robot, budget):
    from .peers import TracIKPeer

    peer = TracIKPeer()
    peer.setup(robot, robot.neutral(), budget, 0)

    def attempt(T, q_start, left):
        seed = peer.seed_q if q_start is None else np.ascontiguousarray(q_start, dtype=float)
        peer._pt.set_timeout(peer.solver, float(left)) if hasattr(peer._pt, "set_timeout") else None
        r = peer._pt.ik(peer.solver, seed, *peer.prepare(T))
        ok = r[0] >= 0
        return (np.asarray(r[1:], dtype=float) if ok else None), bool(ok)

    return CheckAndRetry("tracik + check-and-retry", robot, attempt, budget)


def pink_barrier(robot, budget, verdict, max_iter: int = 40, tol: float = 1e-6):
    """pink: a FrameTask and a SelfCollisionBarrier on the verdict's geometry (self pairs and obstacles)."""
    import pink
    from pink.barriers import SelfCollisionBarrier
    from pink.exceptions import NoSolutionFound
    from pink.limits import ConfigurationLimit
    from pink.tasks import FrameTask

    task = FrameTask(robot.ee, position_cost=1.0, orientation_cost=1.0)
    limits = [ConfigurationLimit(robot.model)]
    geometry = verdict.geometry
    # (with its default safe_displacement_gain of 1 the QP hardly moves the arm here: no target was reached)
    barrier = SelfCollisionBarrier(n_collision_pairs=min(len(geometry.collisionPairs), 8), d_min=MARGIN,
                                   safe_displacement_gain=0.0)
    data, gdata = robot.model.createData(), geometry.createData()

    # (each differential step's time, the QPs with no solution, and each configuration update's time: pink
    # computes every collision pair's distance when a Configuration is made or integrated)
    steps = {"seconds": [], "refused": 0, "updates": []}

    def attempt(T, q_start, left):
        deadline = time.perf_counter() + left
        task.set_target(T)
        q = robot.neutral() if q_start is None else q_start
        t = time.perf_counter()
        conf = pink.Configuration(robot.model, data, q, collision_model=geometry, collision_data=gdata)
        steps["updates"].append(time.perf_counter() - t)
        for _ in range(max_iter):
            t = time.perf_counter()
            try:
                v = pink.solve_ik(conf, [task], 1.0, solver="daqp", limits=limits, barriers=[barrier],
                                  safety_break=False)
            except (NoSolutionFound, ValueError):
                steps["refused"] += 1
                break
            finally:
                steps["seconds"].append(time.perf_counter() - t)
            t = time.perf_counter()
            conf.integrate_inplace(v, 1.0)
            steps["updates"].append(time.perf_counter() - t)
            if float(np.linalg.norm(task.compute_error(conf))) < tol:
                return conf.q.copy(), True
            if time.perf_counter() > deadline:
                break
        return conf.q.copy(), False

    row = CheckAndRetry("pink + SelfCollisionBarrier (d_min = margin, safe_displacement_gain 0) + check-and-retry",
                        robot, attempt, budget)
    row.steps = steps
    return row


def run_collisions(n: int = 200, seed: int = 0, budget: float = BUDGET, out: str | None = "bench/results",
                   command: str = "", robots=("panda", "kinova_j2n6s300"), log=print) -> dict:
    import kinik
    from kinik.compiled import compile_kernels

    from .ik import _kinik_source, _versions

    result = {"command": command, "n": n, "seed": seed, "budget_s": budget, "margin_m": MARGIN, "near_m": NEAR,
              "tol": TOL, "versions": {**_versions(), **_kinik_source()}, "robots": {}}
    for name in robots:
        robot = kinik.load(name)
        scene = panda_cell(seed) if name == "panda" else kinova_cell()
        compile_kernels(robot)
        robot.seed_table()
        verdict = Verdict(robot, scene, MARGIN)
        sets = dict(zip(("uniform", "near"), targets(robot, scene, n, seed)))
        rows = [KinikScene(robot, scene, budget), KinikPlain(robot, budget), kinik_plain(robot, budget)]
        for make in (rtb_lm, tracik, lambda r, b: pink_barrier(r, b, verdict)):
            try:
                rows.append(make(robot, budget))
            except Exception as err:  # (a peer that is missing or refuses the robot: said in the report)
                log(f"{name}: {getattr(make, '__name__', 'pink')} not run: {err}")
        for row in rows:  # (one warm-up target each: first calls build caches)
            row.run(sets["uniform"][0], verdict, np.random.default_rng(0))
        # the in_collision query a user makes, and the time of the benchmark's own check
        qs = robot.random_configurations(500, seed)
        t = time.perf_counter()
        for q in qs:
            robot.in_collision(q, scene, self_collision=True)
        in_collision_us = (time.perf_counter() - t) / len(qs) * 1e6
        # the kernel's sphere-cover pass alone (every pair's lower bound): as a solve runs it, in the kernel (a
        # compiled loop over the configurations), and as in_collision calls it, from Python
        model = robot._collision_model(scene, True)
        arm, clear, call = model._cover
        poses, centres, bound = (np.empty((max(len(arm.path), 1), 3, 4)), np.empty((clear.radius.shape[0], 3)),
                                 np.empty(len(model.pairs)))
        Q = np.ascontiguousarray(qs, dtype=np.float64)
        _cover_passes(arm, Q[:1], clear, MARGIN, poses, centres, bound)  # (compiled or loaded first)
        t = time.perf_counter()
        _cover_passes(arm, Q, clear, MARGIN, poses, centres, bound)
        in_kernel_us = (time.perf_counter() - t) / len(qs) * 1e6
        t = time.perf_counter()
        for q in qs:
            call(arm, q, clear, MARGIN, poses, centres, bound)
        cover_us = (time.perf_counter() - t) / len(qs) * 1e6
        per_robot = {"scene": list(scene.names), "in_collision_us": in_collision_us, "cover_pass_us": cover_us,
                     "cover_pass_in_kernel_us": in_kernel_us,
                     "pairs": len(model.pairs), "spheres": int(clear.radius.shape[0]), "sets": {}}
        for set_name, Ts in sets.items():
            stats = {row.name: {"ok": 0, "times": [], "claimed_in_collision": 0, "claimed_ok": 0} for row in rows}
            order = np.random.default_rng([seed, 7])
            for i, T in enumerate(Ts):
                # interleaved in a new random order per target: each row follows each other as often (a rotation
                # would keep the cyclic order, so one row would always follow the same, cache-clearing one)
                for row in [rows[k] for k in order.permutation(len(rows))]:
                    rng = np.random.default_rng([seed, i])  # (made before the clock starts)
                    t = time.perf_counter()
                    q, claimed, first_bad = row.run(T, verdict, rng)
                    dt = time.perf_counter() - t
                    s = stats[row.name]
                    s["times"].append(dt)
                    ok = verdict.success(q, T)
                    s["ok"] += ok
                    s["claimed_ok"] += bool(claimed)
                    if claimed and not ok:
                        s["claimed_in_collision"] += 1
                    if first_bad or (first_bad is None and isinstance(row, KinikPlain) and claimed and not ok):
                        s.setdefault("first_attempt_claimed_in_collision", 0)
                        s["first_attempt_claimed_in_collision"] += 1
            table = {}
            plain = float(np.median(stats[KinikPlain.name]["times"]))
            for row_name, s in stats.items():
                times = np.array(s["times"]) * 1e3
                table[row_name] = {"success %": 100.0 * s["ok"] / len(Ts), "median ms": float(np.median(times)),
                                   "median / no-scene median": float(np.median(times)) / (plain * 1e3),
                                   "p90 ms": float(np.percentile(times, 90)),
                                   "claimed success, failing the check": s["claimed_in_collision"],
                                   "first attempt claimed success in collision": s.get(
                                       "first_attempt_claimed_in_collision", 0)}
            per_robot["sets"][set_name] = table
            log(f"{name} {set_name}: " + "; ".join(f"{k.split('(')[0]}: {v['success %']:.1f} %, "
                                                    f"{v['median ms']:.3f} ms" for k, v in table.items()))
        for row in rows:  # pink's differential steps: what one costs, and how often its QP has no solution
            if hasattr(row, "steps") and row.steps["seconds"]:
                per_robot["pink steps"] = {"steps": len(row.steps["seconds"]),
                                           "median step ms": float(np.median(row.steps["seconds"])) * 1e3,
                                           "median update ms": float(np.median(row.steps["updates"])) * 1e3,
                                           "no solution %": 100.0 * row.steps["refused"] / len(row.steps["seconds"])}
        per_robot["warm start"] = run_warm(robot, scene, verdict, *warm_starts(robot, scene, n, seed), budget, seed)
        log(f"{name} warm start: " + "; ".join(f"{k.split('(')[0]}: {v['success %']:.1f} %, {v['median ms']:.3f} ms, "
                                                f"{v[f'within {NEAR_Q0} rad of q0 %']:.1f} % near q0"
                                                for k, v in per_robot["warm start"]["rows"].items()))
        result["robots"][name] = per_robot
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "collisions.json").write_text(json.dumps(result, indent=1) + "\n")
        (Path(out) / "collisions.md").write_text(collisions_markdown(result))
    return result


def collisions_markdown(result: dict) -> str:
    lines = [f"# Collision-free IK: `{result['command'] or 'python -m bench collisions'}`", "",
             f"{result['n']} targets per set, seed {result['seed']}, {result['budget_s'] * 1e3:g} ms per target, margin "
             f"{result['margin_m'] * 1e3:g} mm, 'near': a link within {result['near_m'] * 1e3:g} mm of an obstacle; "
             f"success judged by the benchmark's own coal check. kinik {result['versions'].get('git commit')}.", ""]
    for name, r in result["robots"].items():
        lines += [f"## {name}", "", f"Scene: {', '.join(r['scene'])}. `robot.in_collision(q, scene, "
                  f"self_collision=True)`: {r['in_collision_us']:.1f} us per call (random q); the kernel's "
                  f"sphere-cover pass alone ({r['pairs']} pairs, {r['spheres']} spheres): "
                  + (f"{r['cover_pass_in_kernel_us']:.1f} us in the kernel (as a solve runs it), " if "cover_pass_in_kernel_us" in r else "")
                  + f"{r['cover_pass_us']:.1f} us called from Python (as in_collision calls it).", ""]
        for set_name, table in r["sets"].items():
            lines += [f"### {set_name}", "", "| solver | success % | median ms | (/ no scene) | p90 ms | claimed success, "
                      "failing the check | first attempt claimed success in collision |", "|---|---|---|---|---|---|---|"]
            for row, v in table.items():
                lines.append(f"| {row} | {v['success %']:.1f} | {v['median ms']:.3f} | "
                             f"{v['median / no-scene median']:.2f} | {v['p90 ms']:.3f} | "
                             f"{v['claimed success, failing the check']} | "
                             f"{v['first attempt claimed success in collision']} |")
            lines.append("")
        if "pink steps" in r:
            p = r["pink steps"]
            lines += [f"pink: {p['steps']} differential steps, a median {p['median step ms']:.2f} ms each (the QP with "
                      f"the barrier), and {p['median update ms']:.2f} ms for each configuration made or integrated "
                      f"(pink computes every pair's distance then); {p['no solution %']:.1f} % of the steps found no "
                      "solution (the attempt then ends). Warm-up included.", ""]
        if "warm start" in r and not r["warm start"]["targets"]:
            lines += ["### warm start: the nearest answer in collision", "",
                      "No target: no other answer of a near-set pose was found in collision (an arm of six joints "
                      "has a few isolated answers per pose, no posture to swing).", ""]
        elif "warm start" in r:
            lines += ["### warm start: the nearest answer in collision", "",
                      f"{r['warm start']['targets']} of the near set's targets, each from a q0 near another answer "
                      "of its pose, in collision with an obstacle (the module's docstring).", "",
                      f"| solver | success % | median ms | p90 ms | median \\|q - q0\\| rad (successes) | "
                      f"within {NEAR_Q0} rad of q0 % |", "|---|---|---|---|---|---|"]
            for row, v in r["warm start"]["rows"].items():
                lines.append(f"| {row} | {v['success %']:.1f} | {v['median ms']:.3f} | {v['p90 ms']:.3f} | "
                             f"{v['median |q - q0| rad']:.3f} | {v[f'within {NEAR_Q0} rad of q0 %']:.1f} |")
            lines.append("")
    return "\n".join(lines) + "\n"
