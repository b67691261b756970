"""Where a cold compile's time goes: `python -m bench compile-events [--out DIR]`.

A fresh process with an empty numba cache runs `kinik.compiled.compile_kernels(parallel=False)` (every kernel,
one process) under numba's compile-event recorder (`numba.core.event.install_recorder("numba:compile")`).
numba compiles a callee inside its caller's compile, so the events nest: a function's inclusive time is
its start-to-end, its exclusive time that less its callees' compiles: its own type inference and lowering
(with the inline="always" callees it holds), and LLVM's passes over its module, into which numba links
every callee's code (bench/results/compile_events.md measures how much that is for an entry).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

_CHILD = """
import json, sys, time
from numba.core import event
t = time.perf_counter()
with event.install_recorder("numba:compile") as rec:
    from kinik.compiled import compile_kernels
    compile_kernels(parallel=False)
events = []
for ts, ev in rec.buffer:
    d = ev.data.get("dispatcher")
    f = getattr(d, "py_func", None)
    events.append([ts, ev.is_start, f"{f.__module__}.{f.__qualname__}" if f is not None else str(d)])
print(json.dumps({"total": time.perf_counter() - t, "events": events}))
"""


def exclusive_times(events: list) -> dict[str, tuple[float, float, int]]:
    """{function: (exclusive s, inclusive s, compiles)} from nested (timestamp, is_start, name) events."""
    stack, excl, incl, count = [], Counter(), Counter(), Counter()
    for ts, is_start, name in events:
        if is_start:
            stack.append([name, ts, 0.0])
            continue
        started_name, start, inner = stack.pop()
        duration = ts - start
        excl[started_name] += duration - inner
        incl[started_name] += duration
        count[started_name] += 1
        if stack:
            stack[-1][2] += duration
    return {name: (excl[name], incl[name], count[name]) for name in excl}


def run_compile_events(out: str | None, command: str, top: int = 25) -> dict:
    """Run the timed compile in a fresh process (empty caches), print the report of its `top` functions and
    write compile_events.json / .md to `out` (None: nowhere); returns the result."""
    with tempfile.TemporaryDirectory() as numba_cache, tempfile.TemporaryDirectory() as kinik_cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": numba_cache, "KINIK_CACHE_DIR": kinik_cache}
        done = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, env=env, check=True)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    times = exclusive_times(found["events"])
    result = {"command": command, "date": time.strftime("%Y-%m-%d %H:%M"), "total_s": found["total"],
              "functions": {k: {"exclusive_s": e, "inclusive_s": i, "compiles": c} for k, (e, i, c) in times.items()}}
    text = compile_events_markdown(result, top)
    print(text)
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        Path(out, "compile_events.json").write_text(json.dumps(result, indent=1))
        Path(out, "compile_events.md").write_text(text)
    return result


def compile_events_markdown(result: dict, top: int = 25) -> str:
    """The report: the total, and the `top` functions by exclusive time."""
    rows = sorted(result["functions"].items(), key=lambda kv: -kv[1]["exclusive_s"])
    total_excl = sum(v["exclusive_s"] for v in result["functions"].values())
    lines = [f"## Where a cold compile's time goes: `{result['command']}`", "",
             f"{result['date']}; every kernel in one process (`compile_kernels(parallel=False)`), numba's cache "
             f"empty: {result['total_s']:.1f} s, {total_excl:.1f} s of it in numba's compiles. The {top} functions "
             "whose own compile (exclusive: less their callees') took longest:", "",
             "| function | exclusive s | inclusive s | compiles |", "|---|---|---|---|"]
    for name, v in rows[:top]:
        lines.append(f"| `{name}` | {v['exclusive_s']:.2f} | {v['inclusive_s']:.2f} | {v['compiles']} |")
    return "\n".join(lines) + "\n"
