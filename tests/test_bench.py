"""The benchmark harness runs end to end (so it cannot rot), and judges success itself.

No timing is asserted here: speed targets are ratios against a peer in the same run.
"""

from __future__ import annotations

import gc
import importlib.util
import inspect
import json
import os
import sys

import numpy as np
import pinocchio as pin
import pytest

import kinik
from bench import ik
from bench.__main__ import main
from bench.peers import DEFAULT_ROW, PEER_GROUPS, SE3_ROW, Attempt, KinikPeer, Peer, PeerUnavailable, make_peers

ROBOTS = ["kinova_j2n6s300", "panda"]
N = 5

#: the module each peer needs; a peer that is not importable is skipped, saying so
PEER_MODULES = {"rtb": "roboticstoolbox", "tracik": "pytracik", "pink": "pink", "ikpy": "ikpy"}


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return kinik.load(request.param)


class Liar(Peer):
    """Claims success every time and returns a wrong q (the target's q, one joint moved)."""

    def __init__(self):
        super().__init__(name="liar")

    def setup(self, robot, start, budget, seed):
        self.robot = robot

    def prepare(self, T):
        return T

    def solve(self, target):
        q = self.robot.random_configuration(np.random.default_rng(1))
        return Attempt(q, True, 1, 1)


class Oracle(Peer):
    """Returns each target's own q but claims failure; or the same pose outside the limits."""

    def __init__(self, targets, outside=False):
        super().__init__(name="oracle-outside" if outside else "oracle")
        self.by_id = {id(t.T): t.q for t in targets}
        self.outside = outside

    def setup(self, robot, start, budget, seed):
        self.robot = robot

    def prepare(self, T):
        return T

    def solve(self, T):
        q = self.by_id[id(T)].copy()
        if self.outside:  # joint 0 of the Kinova turns +-2 pi: the same pose, beyond the limit
            q[0] += 2 * np.pi if q[0] > 0 else -2 * np.pi
        return Attempt(q, False, None, None)


def test_success_comes_from_the_benchmarks_own_check():
    robot = kinik.load("kinova_j2n6s300")
    assert np.isclose(robot.upper[0], 2 * np.pi) and np.isclose(robot.lower[0], -2 * np.pi)
    targets = ik.make_targets(robot, N, seed=3)
    check = ik.Checker(robot)
    for peer in (Liar(), Oracle(targets), Oracle(targets, outside=True)):
        peer.setup(robot, ik.start_configuration(robot), 0.005, 0)
        row = ik.summarize(ik.run_solver(peer, targets, check))
        if peer.name == "liar":
            assert row["successes"] == 0 and row["claimed"] == N and row["false_claims"] == N
            assert row["fail_pose"] == N
        elif peer.name == "oracle":  # right answers, "failed" claims: counted as successes
            assert row["successes"] == N and row["claimed"] == 0 and row["false_claims"] == 0
        else:  # right pose, outside the limits: failures, for the limits alone
            assert row["successes"] == 0 and row["fail_limits_only"] == N and row["fail_pose"] == 0


def test_checker_uses_pinocchio_fk(robot):
    check = ik.Checker(robot)
    q = robot.random_configuration(np.random.default_rng(5))
    T = robot.fk(q)
    assert check(q, T)[0] and check(q, T)[1] < 1e-12
    ok, err, inside = check(q + 1e-3, T)
    assert not ok and err > 1e-5
    assert check(None, T) == (False, float("inf"), False)
    assert not check(np.full(robot.nq, np.nan), T)[0]


def test_targets_are_seeded_and_within_limits(robot):
    a, b = ik.make_targets(robot, 4, 7), ik.make_targets(robot, 4, 7)
    for s, t in zip(a, b):
        assert np.array_equal(s.q, t.q) and robot.within_limits(s.q)
    assert robot.within_limits(ik.start_configuration(robot))


def test_kinova_starts_at_the_papers_q0():
    assert np.allclose(ik.start_configuration(kinik.load("kinova_j2n6s300")), ik.PAPER_Q0)


def test_kinik_rows_write_json_and_markdown(robot, tmp_path):
    res = ik.run_robot(robot.name, n=N, seed=0, peers=["kinik"], out=tmp_path, warmup=1, log=lambda s: None,
                      call_loops=10)
    data = json.loads((tmp_path / f"{robot.name}.json").read_text())
    md = (tmp_path / f"{robot.name}.md").read_text()
    names = [r["name"] for r in data["rows"]]
    assert len(names) == len(PEER_GROUPS["kinik"]())
    assert data["reference_row"] == ik.REFERENCE_ROW
    for row in data["rows"]:
        assert row["available"] and row["n_targets"] == N
        assert 0 <= row["success_pct"] <= 100 and row["time_us"]["median"] > 0
        assert row["successes"] + row["fail_pose"] + row["fail_no_answer"] + row["fail_limits_only"] == N
        assert row["name"] in md
    ref = data["rows"][0]
    assert ref["name"] == DEFAULT_ROW and ref["ratio"]["time_us_median"] == pytest.approx(1.0)
    assert set(data["headline"]) == set(names)  # rtb absent: ratios None, the rows still listed
    assert data["headline"][DEFAULT_ROW]["median_over_rtb_ik_LM"] is None
    assert "| solver |" in md and "Single calls" in md
    assert res["single_call_us"]["pinocchio FK (forwardKinematics + updateFramePlacement)"] > 0


def test_default_rows_call_kinik_solve_with_nothing_but_T(robot):
    """The headline rows pass no keyword at all (the default call), T as a 4x4 array / an SE3; the
    timed loop runs with the garbage collector on, except in the row labelled GC off."""
    seen = []

    def spy(rob, T, **kwargs):
        seen.append((type(T), getattr(T, "shape", None), kwargs, gc.isenabled()))
        return kinik.solve(rob, T, **kwargs)

    rows = {p.name: p for p in PEER_GROUPS["kinik"]()}
    targets = ik.make_targets(robot, 2, seed=1)
    check = ik.Checker(robot)
    expect = {DEFAULT_ROW: (np.ndarray, True), SE3_ROW: (type(targets[0].T), True),
              "kinik.solve(robot, T), T 4x4, GC off": (np.ndarray, False)}
    for name, (kind, gc_on) in expect.items():
        peer = rows[name]
        peer.setup(robot, ik.start_configuration(robot), 0.005, 0)
        peer._solve = spy
        seen.clear()
        raw = ik.run_solver(peer, targets, check)
        assert [s[0] for s in seen] == [kind, kind] and all(s[2] == {} for s in seen), seen
        assert all(s[3] is gc_on for s in seen)
        if kind is np.ndarray:
            assert all(s[1] == (4, 4) for s in seen)
        assert raw["ok"].all()
    assert rows[DEFAULT_ROW].settings["call"] == "kinik.solve(robot, T)"
    timed = rows["kinik.solve(robot, T, timeout=budget, restarts=10**6), T 4x4"]
    timed.setup(robot, ik.start_configuration(robot), 0.004, 0)
    assert timed.kwargs == {"timeout": 0.004, "restarts": 10**6}


def test_headline_ratios_are_over_rtb_ik_lm():
    def row(name, median, p90, n=10, success=100.0):
        return {"name": name, "available": True, "n_targets": n, "success_pct": success,
                "time_us": {"median": median, "p90": p90, "mean": median}}

    result = {"n_targets": 10, "rows": [row(DEFAULT_ROW, 20.0, 50.0), row(SE3_ROW, 30.0, 40.0),
                                        row("kinik variant", 1.0, 1.0), row("rtb ik_LM", 80.0, 45.0),
                                        row("ikpy", 1.0, 1.0, n=2)]}
    h = ik.headline(result)
    assert h[DEFAULT_ROW]["median_over_rtb_ik_LM"] == pytest.approx(0.25)
    assert h[SE3_ROW]["median_over_rtb_ik_LM"] == pytest.approx(0.375)
    # ikpy ran on fewer targets, and kinik's own variants are not competitors: neither is compared
    assert not h[DEFAULT_ROW]["best_p90"] and h[SE3_ROW]["best_p90"]
    assert "rtb ik_LM" not in h
    assert "0.250x RTB ik_LM" in ik.headline_markdown(result)


def test_methods_check_and_iteration_costs_run(tmp_path):
    res = ik.methods_check("kinova_j2n6s300", n=2, seed=0, out=tmp_path, log=lambda s: None)
    assert len(res["rows"]) == len(ik.KINIK_METHODS) * len(ik.RESIDUALS)
    assert all(r["backend"] == "compiled" and 0 <= r["success_pct"] <= 100 for r in res["rows"])
    assert "| newton-raphson |" in (tmp_path / "methods_kinova_j2n6s300.md").read_text()
    cost = ik.iteration_costs("kinova_j2n6s300", n=2, rounds=1, max_iter=3, out=tmp_path, log=lambda s: None)
    assert {r["backend"] for r in cost["rows"]} == {"compiled", "pinocchio"}
    assert all(r["us_per_iteration"]["median"] > 0 and r["iterations_per_set"] > 0 for r in cost["rows"])
    assert "Ratio pinocchio / compiled" in (tmp_path / "iterations_kinova_j2n6s300.md").read_text()


def test_position_residual_is_judged_on_the_position():
    robot = kinik.load("kinova_j2n6s300")
    t = ik.make_targets(robot, 1, seed=4)[0]
    check = ik.Checker(robot)
    q = robot.random_configuration(np.random.default_rng(3))
    T_same_point = pin.SE3(robot.fk(q).rotation @ pin.utils.rotate("z", 0.5), robot.fk(q).translation)
    assert ik._position_check(robot, check, q, T_same_point)[0] and not check(q, T_same_point)[0]
    assert not ik._position_check(robot, check, q, t.T)[0]


def test_spread_reads_run_folders(tmp_path):
    for k, median in enumerate((20.0, 40.0)):
        folder = tmp_path / f"run{k}"
        folder.mkdir()
        rows = [{"name": DEFAULT_ROW, "available": True, "n_targets": 4, "success_pct": 100.0,
                 "time_us": {"median": median, "p90": 50.0, "mean": median}},
                {"name": "rtb ik_LM", "available": True, "n_targets": 4, "success_pct": 99.0,
                 "time_us": {"median": 80.0, "p90": 90.0, "mean": 80.0}}]
        data = {"robot": "panda", "n_targets": 4, "rows": rows, "versions": {"git commit": "abc"},
                "load_average_1_5_15min_at_end": [1.0, 1.0, 1.0]}
        data["headline"] = ik.headline(data)
        (folder / "panda.json").write_text(json.dumps(data))
        methods = {"robot": "panda", "n_targets": 4, "rows": [{"method": "newton", "success_pct": 99.0}]}
        (folder / "methods_panda.json").write_text(json.dumps(methods))  # (another command's file: skipped)
    res = ik.spread([tmp_path / "run0", tmp_path / "run1"], out=tmp_path / "spread.md")
    assert [e["4x4"]["median_over_rtb_ik_LM"] for e in res["panda"]] == [pytest.approx(0.25), pytest.approx(0.5)]
    assert "range 0.250–0.500" in (tmp_path / "spread.md").read_text()


@pytest.mark.parametrize("group", sorted(PEER_MODULES))
def test_each_installed_peer_runs(group, robot, tmp_path):
    module = PEER_MODULES[group]
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"peer {group!r} is not installed (no module {module!r}): pip install -e '.[bench]'")
    res = ik.run_robot(robot.name, n=N, seed=0, peers=[group], out=tmp_path, warmup=1,
                       max_targets={"ikpy": 2}, log=lambda s: None, call_loops=10)
    rows = res["rows"]
    assert rows, f"no rows for {group}"
    for row in rows:
        assert row["available"], f"{row['name']} did not set up: {row.get('reason')}"
        assert row["n_targets"] == (2 if group == "ikpy" else N)
        assert "ratio" in row
        if "fk error vs pinocchio" in row["settings"]:  # the setup's FK agreement check ran
            assert row["settings"]["fk error vs pinocchio"] <= 1e-9


def test_unavailable_peer_is_reported_not_dropped(tmp_path):
    class Missing(Peer):
        def __init__(self):
            super().__init__(name="missing")

        def setup(self, robot, start, budget, seed):
            raise PeerUnavailable("not installed (test)")

    res = ik.run_robot("panda", n=2, peers=[KinikPeer(), Missing()], out=tmp_path, warmup=0, log=lambda s: None,
                       call_loops=10)
    row = next(r for r in res["rows"] if r["name"] == "missing")
    assert row["available"] is False and "not installed" in row["reason"]
    assert "not available: not installed (test)" in (tmp_path / "panda.md").read_text()


def test_make_peers_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown peer"):
        make_peers(["kinik", "nope"])
    assert make_peers(["rtb", "kinik"])[0].name.startswith("kinik")


def test_cli_quick(tmp_path, capsys):
    assert main(["--robot", "panda", "--quick", "--peers", "kinik", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "panda.json").is_file() and (tmp_path / "panda.md").is_file()
    assert "kinik levenberg-marquardt" in capsys.readouterr().out


def test_paper_case_runs(tmp_path):
    res = ik.paper_case(repeats=1, tols=(1e-3,), out=tmp_path, log=lambda s: None)
    kin = [r for r in res["rows"] if r["solver"].startswith("kinik")]
    assert len(kin) == 4 and all(r["iterations"] is not None for r in kin)
    assert (tmp_path / "paper.md").read_text().count("| kinik") == 4


def test_readme_quotes_the_results(tmp_path):
    (tmp_path / "panda.md").write_text("## panda: a table\n\n| a |\n")
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- results:panda -->\nold\n<!-- /results:panda -->\n<!-- results:none -->\n<!-- /results:none -->\n")
    assert ik.update_readme(tmp_path, readme) == ["panda"]
    text = readme.read_text()
    assert "#### panda: a table" in text and "old" not in text and text.startswith("intro\n")


def test_threads_command_compares_one_and_two_threads(tmp_path):
    """`python -m bench threads`: both thread counts solve the same targets, the answers are compared bit for
    bit, and the ratio is one thread's time over two threads' (written as JSON and markdown)."""
    assert main(["threads", "-n", "20", "--rounds", "2", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "threads_kinova_j2n6s300.json").read_text())
    assert res["answers_equal"] is True and res["n"] == 20 and len(res["ratio"]) == 2
    for ratio, one, two in zip(res["ratio"], res["one_thread_us"], res["two_threads_us"]):
        assert ratio == pytest.approx(one / two)
    # the machine's own 2-thread ratio (the control) and solve_many's, measured in the same rounds
    assert len(res["control_ratio"]) == len(res["solve_many_ratio"]) == 2
    assert all(np.isfinite(x) and x > 0 for x in res["control_ratio"] + res["solve_many_ratio"])  # (their size is
    # the machine's, which other processes share: the benchmark reports it, a test cannot bound it)
    assert "2 threads / 1 thread" in (tmp_path / "threads_kinova_j2n6s300.md").read_text()


def test_first_command_gives_each_timed_process_the_caches_asked_for(tmp_path, monkeypatch, capsys):
    """`python -m bench first`: the timed script answers (run here, in this process: the suite runs no
    benchmark in a subprocess), and each run's fresh process gets caches of its own as asked: a seed-table
    cache ("table"), numba's too ("cold"), or the shared ones, filled by a run not recorded ("warm")."""
    from bench import first

    monkeypatch.setattr(sys, "argv", ["-c", "kinova_j2n6s300"])
    exec(first._SCRIPT, {})  # (what each fresh process runs)
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert row["success"] is True and row["backend_once_ready"] == "compiled"
    assert row["import_s"] >= 0 and row["first_solve_s"] > 0 and row["second_solve_us"] > 0
    monkeypatch.undo()
    envs = []
    monkeypatch.setattr(first, "_run", lambda python, robot, env, script=first._SCRIPT: envs.append(env) or dict(row))
    for caches, runs_made in (("table", 2), ("cold", 2), ("warm", 3)):
        envs.clear()
        assert main(["first", "--runs", "2", "--caches", caches, "--out", str(tmp_path)]) == 0
        assert len(envs) == runs_made
        res = json.loads((tmp_path / f"first_{caches}.json").read_text())
        assert res["caches"] == caches and len(res["runs"]) == 2
        own = [{k: env.get(k) for k in ("KINIK_CACHE_DIR", "NUMBA_CACHE_DIR")} for env in envs[-2:]]
        if caches == "warm":
            assert all(o == {k: os.environ.get(k) for k in o} for o in own)
        else:
            assert own[0]["KINIK_CACHE_DIR"] != own[1]["KINIK_CACHE_DIR"]
            assert (own[0]["NUMBA_CACHE_DIR"] != own[1]["NUMBA_CACHE_DIR"]) == (caches == "cold")
        assert "first `kinik.solve`" in (tmp_path / f"first_{caches}.md").read_text()
    with pytest.raises(ValueError, match="caches must be"):
        first.run_first(caches="hot", out=None)


def test_tasks_command_runs_the_sections_asked_for_and_keeps_the_others(tmp_path):
    """`python -m bench tasks`: each section writes its own entry of tasks.json (a run of one keeps the
    other's), solve_all's default timeout is always among section 4's, and every branch is checked."""
    pytest.importorskip("eaik", reason="pip install -e '.[bench]'")
    assert main(["tasks", "--sections", "3", "--ur5-n", "2", "--out", str(tmp_path)]) == 0
    assert main(["tasks", "--sections", "4", "--kinova-n", "2", "--timeouts", "0.001,0.002", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "tasks.json").read_text())["sections"]
    assert list(res) == ["3", "4"] and res["3"]["n"] == res["4"]["n"] == 2
    assert res["3"]["kinik branches failing FK"] == 0 and res["3"]["versions"]["git commit"]
    assert len(res["3"]["per pose"]["eaik"]) == 2
    default = inspect.signature(kinik.solve_all).parameters["timeout"].default
    rows = res["4"]["rows"]
    assert [r["timeout s"] for r in rows if r["run"] == "default"] == sorted({0.001, 0.002, default})
    assert all(r["failing FK"] == 0 and r["outside the limits"] == 0 for r in rows)
    md = (tmp_path / "tasks.md").read_text()
    assert "## 3." in md and "## 4." in md and "(`kinik.solve_all(robot, T)`)" in md
    with pytest.raises(SystemExit):
        main(["tasks", "--sections", "9", "--out", ""])


def test_call_stages_are_differences_of_consecutive_rows():
    """`python -m bench call`: each stage is its row less the row before (the first is a row itself), its
    median over rounds, min and max; the stages chain every probe, the entry and the call once."""
    from bench.call import PROBES, STAGES, stages

    medians = {"boundary": [2.0, 3.0, 2.5], "workspace": [5.0, 5.5, 6.5], "seed query": [8.0, 9.0, 9.5],
               "evaluation": [9.0, 10.0, 10.0], "errors": [9.5, 10.0, 11.0], "kernel entry": [20.0, 21.0, 25.0],
               "kinik.solve": [26.0, 27.0, 30.0]}
    got = {s["stage"]: (s["median_us"], s["min_us"], s["max_us"]) for s in stages(medians)}
    assert got["boundary (arguments in, result out)"] == (2.5, 2.0, 3.0)
    assert got["workspace and target check"] == (3.0, 2.5, 4.0)
    assert got["Python (records, checks, the result)"] == (6.0, 5.0, 6.0)
    rows = [row for _, row, _ in STAGES]
    assert rows == [*PROBES, "kernel entry", "kinik.solve"]
    assert [before for _, _, before in STAGES] == [None, *rows[:-1]]


def test_compile_events_time_each_function_less_the_compiles_nested_in_it():
    """`python -m bench compile-events`: numba compiles a callee inside its caller's compile; a function's
    exclusive time is its span less its callees' spans, summed over its compiles."""
    from bench.compile_events import compile_events_markdown, exclusive_times

    events = [(0.0, True, "entry"), (1.0, True, "loop"), (2.0, True, "step"), (5.0, False, "step"),
              (6.0, False, "loop"), (6.5, True, "step"), (7.0, False, "step"), (10.0, False, "entry")]
    times = exclusive_times(events)
    assert times == {"step": (3.5, 3.5, 2), "loop": (2.0, 5.0, 1), "entry": (4.5, 10.0, 1)}
    result = {"command": "python -m bench compile-events", "date": "d", "total_s": 11.0,
              "functions": {k: {"exclusive_s": e, "inclusive_s": i, "compiles": c} for k, (e, i, c) in times.items()}}
    md = compile_events_markdown(result, top=2)
    assert "10.0 s of it in numba's compiles" in md
    assert md.index("`entry` | 4.50") < md.index("`step` | 3.50") and "`loop`" not in md


def test_the_collision_benchmark_s_in_kernel_cover_pass_is_the_kernel_s_bounds_row_by_row():
    """bench collisions times the sphere-cover pass in one compiled loop: the loop runs kernel.cover.bounds at
    each configuration, as in_collision's bounds do (the pairs under the margin, counted)."""
    from bench.collisions import MARGIN, _cover_passes, kinova_cell

    robot = kinik.load("kinova_j2n6s300")
    scene = kinova_cell()
    model = robot._collision_model(scene, True)
    arm, clear, call = model._cover
    Q = np.ascontiguousarray(robot.random_configurations(40, rng=2), dtype=np.float64)
    scratch = (np.empty((max(len(arm.path), 1), 3, 4)), np.empty((clear.radius.shape[0], 3)), np.empty(len(model.pairs)))
    expected = sum(call(arm, q, clear, MARGIN, *scratch) for q in Q)  # (one call from Python per configuration)
    assert expected > 0  # (some pairs are near at some configurations: the count is exercised)
    assert _cover_passes(arm, Q, clear, MARGIN, *scratch) == expected


def test_the_collision_benchmark_s_warm_starts_begin_near_an_answer_in_collision():
    """bench collisions' warm-start set: each target is the pose of a clear configuration near an obstacle, and
    its q0 lies near another answer of that pose which is in collision with the cell."""
    from bench.collisions import MARGIN, panda_cell, warm_starts

    robot, scene = kinik.load("panda"), panda_cell(0)
    Ts, q0s = warm_starts(robot, scene, 2, 0)
    assert len(Ts) == len(q0s) == 2
    for T, q0 in zip(Ts, q0s):
        plain = kinik.solve(robot, T, q0, restarts=0)  # (the answer nearest q0, the scene ignored)
        assert plain.success and robot.in_collision(plain.q, scene)
        clear = kinik.solve(robot, T, scene=scene, self_collision=True, margin=MARGIN, restarts=500)
        assert clear.success  # (a clear answer exists: the pose is a clear configuration's)
        assert robot.within_limits(q0) and np.abs(q0 - plain.q).max() < 0.2


def test_the_collision_benchmark_counts_pink_s_steps_and_updates():
    """The pink row records each differential step's time, each configuration update's (pink computes every
    pair's distance then) and the steps whose QP found no solution; the report says them."""
    pytest.importorskip("pink", reason="pip install -e '.[bench]'")
    from bench.collisions import BUDGET, MARGIN, Verdict, collisions_markdown, kinova_cell, pink_barrier

    robot, scene = kinik.load("kinova_j2n6s300"), kinova_cell()
    verdict = Verdict(robot, scene, MARGIN)
    row = pink_barrier(robot, BUDGET, verdict)
    row.run(robot.fk(robot.random_configuration(4)), verdict, np.random.default_rng(0))
    steps = row.steps
    assert len(steps["seconds"]) >= 1 and len(steps["updates"]) >= 1 and 0 <= steps["refused"] <= len(steps["seconds"])
    assert all(t > 0 for t in steps["seconds"] + steps["updates"])
    report = {"command": "", "n": 1, "seed": 0, "budget_s": BUDGET, "margin_m": MARGIN, "near_m": 0.05,
              "versions": {}, "robots": {"kinova": {"scene": ["wall"], "in_collision_us": 1.0, "cover_pass_us": 1.0,
                                                    "pairs": 1, "spheres": 1, "sets": {},
                                                    "pink steps": {"steps": 3, "median step ms": 2.5,
                                                                   "median update ms": 0.25, "no solution %": 33.3}}}}
    assert "pink: 3 differential steps, a median 2.50 ms each" in collisions_markdown(report)
    assert "0.25 ms for each configuration made or integrated" in collisions_markdown(report)
