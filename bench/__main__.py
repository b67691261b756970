"""python -m bench [--robot NAME ...] [-n N] [--seed S] [--budget SECONDS] [--peers a,b] [--out DIR] [--quick]
python -m bench paper [--out DIR]
python -m bench readme [--results DIR]   (quote results/*.md in bench/README.md)
python -m bench methods | iterations | spread ...   (kinik's methods x residuals; see bench/README.md)
python -m bench batch [--robot NAME] [-n N] [--runs R] [--peers rtb,tracik,torch] [--out DIR]
python -m bench batch --memory [-n 1000000]   (peak RSS of solve_many, in a subprocess)
python -m bench threads [--robot NAME] [-n N] [--rounds R] [--out DIR]   (1 vs 2 threads on one Robot)
python -m bench first [--robot NAME] [--runs R] [--caches warm|table|cold] [--compile] [--python EXE] [--out DIR]   (a fresh process's first solve, or kinik compile)
python -m bench sweep [--robot NAME] [-n N] [--sizes 0,4,32] [--out DIR]   (cold caches between calls, vs RTB)
python -m bench collisions [-n N] [--seed S] [--budget SECONDS] [--out DIR]   (collision-free IK in a work cell)
python -m bench branches [-n N] [--seed S] [--out DIR]   (kinik.solve_all against EAIK on the UR5)
python -m bench call [--robot NAME ...] [-n N] [--rounds R] [--sweep MB] [--out DIR]   (where the default call's time goes)
python -m bench compile-events [--top K] [--out DIR]   (where a cold compile's time goes, function by function)
python -m bench tasks [--sections 3,4] [--ur5-n N] [--kinova-n N] [--timeouts 0.005,...] [--seed S] [--out DIR]   (issue 26's tasks)"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from .ik import iteration_costs, markdown_table, methods_check, paper_case, run_robot, spread, update_readme
from . import ik as ik_md
from .peers import PEER_GROUPS


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = "python -m bench " + " ".join(shlex.quote(a) for a in argv)
    if argv[:1] == ["paper"]:
        p = argparse.ArgumentParser(prog="python -m bench paper", description="The paper's position-only case.")
        p.add_argument("--robot", default="kinova_j2n6s300")
        p.add_argument("--repeats", type=int, default=30, help="timed repeats per solver (median)")
        p.add_argument("--out", default=None, help="folder for paper.json / paper.md")
        a = p.parse_args(argv[1:])
        paper_case(a.robot, repeats=a.repeats, out=a.out, command=command)
        return 0
    if argv[:1] in (["methods"], ["iterations"], ["spread"]):
        return kinik_commands(argv, command)
    if argv[:1] == ["call"]:
        from .call import ROBOTS, main as call_main

        p = argparse.ArgumentParser(prog="python -m bench call", description="where the default call's time goes.")
        p.add_argument("--robot", action="append", help="a kinik.load name (repeatable); default: "
                       + " and ".join(ROBOTS))
        p.add_argument("-n", type=int, default=300)
        p.add_argument("--rounds", type=int, default=9)
        p.add_argument("--sweep", type=float, default=0.0, help="MB of other work (a buffer written) before each "
                       "timed call: the stages with cold caches (written to call_sweepMB.json / .md)")
        p.add_argument("--out", default="bench/results", help="folder for call.json / call.md ('' for none)")
        a = p.parse_args(argv[1:])
        return call_main(a.robot or ROBOTS, a.n, a.rounds, a.out or None, command, a.sweep)
    if argv[:1] == ["compile-events"]:
        from .compile_events import run_compile_events

        p = argparse.ArgumentParser(prog="python -m bench compile-events",
                                    description="where a cold compile's time goes, function by function.")
        p.add_argument("--top", type=int, default=25, help="functions listed")
        p.add_argument("--out", default="bench/results", help="folder for compile_events.json / .md ('' for none)")
        a = p.parse_args(argv[1:])
        run_compile_events(a.out or None, command, a.top)
        return 0
    if argv[:1] == ["sweep"]:
        from .sweep import run_sweep, sweep_markdown

        p = argparse.ArgumentParser(prog="python -m bench sweep", description="calls after a cache-cold sweep.")
        p.add_argument("--robot", default="panda")
        p.add_argument("-n", type=int, default=300)
        p.add_argument("--sizes", default="0,4,32", help="sweep sizes in MB, comma-separated")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", default="bench/results", help="folder for sweep_ROBOT.json / .md ('' for none)")
        a = p.parse_args(argv[1:])
        res = run_sweep(a.robot, n=a.n, sizes=[float(x) for x in a.sizes.split(",")], seed=a.seed,
                        out=a.out or None, command=command)
        print(sweep_markdown(res))
        return 0
    if argv[:1] == ["branches"]:
        from .branches import branches_markdown, run_branches

        p = argparse.ArgumentParser(prog="python -m bench branches", description="solve_all against EAIK (UR5).")
        p.add_argument("-n", type=int, default=200)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", default="bench/results", help="folder for branches.json / .md ('' for none)")
        a = p.parse_args(argv[1:])
        print(branches_markdown(run_branches(n=a.n, seed=a.seed, out=a.out or None, command=command)))
        return 0
    if argv[:1] == ["tasks"]:
        return tasks_command(argv, command)
    if argv[:1] == ["collisions"]:
        from .collisions import collisions_markdown, run_collisions

        p = argparse.ArgumentParser(prog="python -m bench collisions", description="collision-free IK in a work cell.")
        p.add_argument("-n", type=int, default=200, help="targets per set (uniform, near) and robot")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--budget", type=float, default=0.005, help="seconds per target (default 0.005)")
        p.add_argument("--robot", action="append", help="panda and/or kinova_j2n6s300 (default both)")
        p.add_argument("--out", default="bench/results", help="folder for collisions.json / .md ('' for none)")
        a = p.parse_args(argv[1:])
        res = run_collisions(n=a.n, seed=a.seed, budget=a.budget, out=a.out or None, command=command,
                             robots=tuple(a.robot or ("panda", "kinova_j2n6s300")), log=lambda s: print(s, flush=True))
        print(collisions_markdown(res))
        return 0
    if argv[:1] == ["batch"]:
        from .batch import measure_memory, run_batch

        p = argparse.ArgumentParser(prog="python -m bench batch", description="solve_many throughput vs loops of peers.")
        p.add_argument("--robot", default="kinova_j2n6s300")
        p.add_argument("-n", type=int, default=None, help="targets (default 2000; with --memory 1,000,000)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--runs", type=int, default=5, help="interleaved runs of every solver (default 5)")
        p.add_argument("--peers", default="rtb,tracik,torch", help="comma-separated subset of rtb,tracik,torch")
        p.add_argument("--out", default="bench/results", help="folder for batch.json / batch.md ('' for none)")
        p.add_argument("--memory", action="store_true", help="measure solve_many's peak RSS instead (Kinova positions)")
        a = p.parse_args(argv[1:])
        if a.memory:
            m = measure_memory(a.n or 1_000_000)
            if a.out:
                Path(a.out).mkdir(parents=True, exist_ok=True)
                (Path(a.out) / "batch_memory.json").write_text(json.dumps(dict(m, command=command), indent=1) + "\n")
            return 0
        peers = [s.strip() for s in a.peers.split(",") if s.strip()]
        res = run_batch(a.robot, n=a.n or 2000, seed=a.seed, runs=a.runs, peers=peers, out=a.out or None,
                        command=command, log=lambda s: print(s, flush=True))
        from .batch import batch_markdown

        print(batch_markdown(res))
        return 0
    if argv[:1] == ["threads"]:
        from .threads import run_threads

        p = argparse.ArgumentParser(prog="python -m bench threads", description="kinik.solve from 1 and 2 threads.")
        p.add_argument("--robot", default="kinova_j2n6s300")
        p.add_argument("-n", type=int, default=2000)
        p.add_argument("--rounds", type=int, default=6)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", default="bench/results", help="folder for threads_{robot}.json / .md ('' for none)")
        a = p.parse_args(argv[1:])
        run_threads(a.robot, n=a.n, rounds=a.rounds, seed=a.seed, out=a.out or None)
        return 0
    if argv[:1] == ["first"]:
        from .first import run_first

        p = argparse.ArgumentParser(prog="python -m bench first", description="The first solve in a fresh process.")
        p.add_argument("--robot", default="kinova_j2n6s300")
        p.add_argument("--runs", type=int, default=5)
        p.add_argument("--caches", choices=("warm", "table", "cold"), default="warm",
                       help="warm: kernel and seed table on disk; table: the table built; cold: nothing on disk")
        p.add_argument("--python", default=None, help="the interpreter to time (default: this one)")
        p.add_argument("--out", default="bench/results", help="folder for first_{caches}.json / .md ('' for none)")
        p.add_argument("--compile", action="store_true", help="time `kinik compile` instead (compile_{caches}.*)")
        a = p.parse_args(argv[1:])
        run_first(a.robot, runs=a.runs, caches=a.caches, python=a.python, out=a.out or None, compile=a.compile)
        return 0
    if argv[:1] == ["readme"]:
        p = argparse.ArgumentParser(prog="python -m bench readme", description="Quote results/*.md in bench/README.md.")
        p.add_argument("--results", default="bench/results")
        a = p.parse_args(argv[1:])
        print("updated:", ", ".join(update_readme(a.results)) or "nothing")
        return 0
    p = argparse.ArgumentParser(prog="python -m bench", description="IK benchmark, TRAC-IK's protocol (see bench/README.md).")
    p.add_argument("--robot", action="append", help="a kinik.load name or URDF path (repeatable); "
                   "default: kinova_j2n6s300 and panda")
    p.add_argument("-n", type=int, default=1000, help="random targets per robot (default 1000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--budget", type=float, default=0.005, help="seconds per solve, spent on restarts (default 0.005)")
    p.add_argument("--peers", default=",".join(PEER_GROUPS), help=f"comma-separated, from {','.join(PEER_GROUPS)}")
    p.add_argument("--ikpy-n", type=int, default=100, help="ikpy runs on the first N targets only (it is slow)")
    p.add_argument("--out", default="bench/results", help="folder for {robot}.json / {robot}.md ('' for none)")
    p.add_argument("--quick", action="store_true", help="5 targets per robot, ikpy on 2 (a smoke test)")
    a = p.parse_args(argv)
    robots = a.robot or ["kinova_j2n6s300", "panda"]
    n, ikpy_n = (5, 2) if a.quick else (a.n, a.ikpy_n)
    peers = [s.strip() for s in a.peers.split(",") if s.strip()]
    for name in robots:
        print(f"{name}: {n} targets, seed {a.seed}, budget {a.budget * 1e3:g} ms, peers {', '.join(peers)}", flush=True)
        res = run_robot(name, n=n, seed=a.seed, budget=a.budget, peers=peers, out=a.out or None,
                        max_targets={"ikpy": ikpy_n}, command=command, call_loops=20 if a.quick else 2000,
                        log=lambda s: print(s, flush=True))
        print()
        print(markdown_table(res))
        for k, v in res["single_call_us"].items():
            print(f"  {k}: {v:.2f} us" if isinstance(v, float) else f"  {k}: {v}")
        for k, v in res["us_per_iteration (time / iterations, whole run)"].items():
            print(f"  one iteration of {k}: {v:.2f} us")
        print(flush=True)
    return 0


def tasks_command(argv: list[str], command: str) -> int:
    """IK for real tasks (bench/tasks.py): each section a function; the ones asked for run, the others'
    latest results stay in tasks.json / tasks.md."""
    from .tasks import SECTIONS, option_default, run_tasks, tasks_markdown

    p = argparse.ArgumentParser(prog="python -m bench tasks", description=tasks_command.__doc__)
    p.add_argument("--sections", default=",".join(map(str, SECTIONS)),
                   help="comma-separated, from " + "; ".join(f"{k}: {s.title}" for k, s in SECTIONS.items()))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n5", type=int, default=None, help=f"section 1's targets per robot (default {option_default(1, 'n')})")
    p.add_argument("--posture-n", type=int, default=None, help=f"section 2's targets (default {option_default(2, 'n')})")
    p.add_argument("--ur5-n", type=int, default=None, help=f"section 3's UR5 poses (default {option_default(3, 'n')})")
    p.add_argument("--kinova-n", type=int, default=None, help=f"section 4's Kinova poses (default {option_default(4, 'n')})")
    p.add_argument("--timeouts", default=None, help="section 4's timeouts in s, comma-separated (default "
                   + ",".join(f"{t:g}" for t in option_default(4, "timeouts")) + ")")
    p.add_argument("--out", default="bench/results", help="folder for tasks.json / tasks.md ('' for none)")
    a = p.parse_args(argv[1:])
    try:
        sections = [int(s) for s in a.sections.split(",") if s.strip()]
    except ValueError:
        p.error(f"--sections takes numbers, from {','.join(map(str, SECTIONS))}")
    if not sections or any(k not in SECTIONS for k in sections):
        p.error(f"--sections: from {','.join(map(str, SECTIONS))}, got {a.sections!r}")
    options = {1: {"n": a.n5}, 2: {"n": a.posture_n}, 3: {"n": a.ur5_n}, 4: {"n": a.kinova_n,
                                       "timeouts": a.timeouts and [float(t) for t in a.timeouts.split(",")]}}
    options = {k: {key: v for key, v in o.items() if v is not None} for k, o in options.items()}
    res = run_tasks(sections, seed=a.seed, out=a.out or None, command=command, options=options,
                    log=lambda s: print(s, flush=True))
    print(tasks_markdown({"sections": {str(k): res["sections"][str(k)] for k in sections}}))
    return 0


def kinik_commands(argv: list[str], command: str) -> int:
    """methods: every method x residual within the budget; iterations: µs per iteration, kernel and
    Pinocchio path; spread: kinik over RTB ik_LM across run folders."""
    p = argparse.ArgumentParser(prog=f"python -m bench {argv[0]}", description=kinik_commands.__doc__)
    if argv[0] == "spread":
        p.add_argument("folders", nargs="+", help="run folders, each with {robot}.json")
        p.add_argument("--out", default="bench/results/spread.md")
        a = p.parse_args(argv[1:])
        spread(a.folders, out=a.out or None)
        print(open(a.out).read() if a.out else "", end="")
        return 0
    p.add_argument("--robot", action="append", help="default: kinova_j2n6s300 and panda")
    p.add_argument("-n", type=int, default=500 if argv[0] == "methods" else 40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--budget", type=float, default=0.005, help="methods: seconds of restarts per solve")
    p.add_argument("--rounds", type=int, default=5, help="iterations: interleaved rounds")
    p.add_argument("--out", default="bench/results")
    a = p.parse_args(argv[1:])
    for name in a.robot or ["kinova_j2n6s300", "panda"]:
        print(name, flush=True)
        if argv[0] == "methods":
            r = methods_check(name, n=a.n, seed=a.seed, budget=a.budget, out=a.out or None, command=command)
            print(ik_md.methods_markdown(r))
        else:
            r = iteration_costs(name, n=a.n, rounds=a.rounds, seed=a.seed, out=a.out or None, command=command)
            print(ik_md.iterations_markdown(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
