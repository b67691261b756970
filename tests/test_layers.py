"""kinik's import graph: no import circles, and the compiled kernel stands on its own (kinik.errors
alone from outside it); no compiled function takes more than 10 parameters.

The graph is read from the source with `ast` (nothing is imported): every `import kinik.x`, `from kinik.x
import y` and relative `from .x import y` / `from . import x`, at module level and inside functions,
is an edge. Imports under `if TYPE_CHECKING:` are left out: they never run.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "kinik"


def module_names(package: Path = PACKAGE) -> dict[str, Path]:
    """{dotted module name: file} of every module of the package (a package is its __init__.py)."""
    names = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def _type_checking_only(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import / ImportFrom node of the tree, at any depth, but not under `if TYPE_CHECKING:`."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        if _type_checking_only(node):
            yield from (n for child in node.orelse for n in _imports(ast.Module(body=[child], type_ignores=[])))
            continue
        yield from _imports(node)


@functools.lru_cache(maxsize=None)
def parsed(path: Path) -> ast.Module:
    """A module's syntax tree, parsed once a test session (the tests here read every module)."""
    return ast.parse(path.read_text(encoding="utf-8"))


def imports_of(name: str, source: str | ast.Module, is_package: bool, modules: dict[str, Path]) -> set[str]:
    """The kinik modules that module `name` (its source, or its tree) imports (`from pkg import sub`: the
    submodule where it is one)."""
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in _imports(ast.parse(source) if isinstance(source, str) else source):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{alias.name}" if f"{module}.{alias.name}" in modules else module
                       for alias in node.names]
        found.update(t for t in targets if t in modules and t != name)
    return found


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    modules = module_names(package)
    return {name: imports_of(name, parsed(path), path.name == "__init__.py", modules) for name, path in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def in_kernel(name: str) -> bool:
    return name == "kinik.kernel" or name.startswith("kinik.kernel.")


def kernel_outward(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """{kernel module: the kinik modules outside the kernel it imports}, for those that import any."""
    return {m: {t for t in targets if not in_kernel(t)} for m, targets in graph.items()
            if in_kernel(m) and any(not in_kernel(t) for t in targets)}


# ----------------------------------------------------------------------------- the reader itself
def test_the_reader_sees_every_kind_of_import():
    modules = {n: Path() for n in ("kinik", "kinik.a", "kinik.b", "kinik.c", "kinik.d", "kinik.e", "kinik.kernel",
                                   "kinik.kernel.k")}
    source = """
from __future__ import annotations
from typing import TYPE_CHECKING
import numpy
from .a import thing                 # relative, module level
import kinik.b                       # absolute
from . import c                      # a submodule by name
if TYPE_CHECKING:
    from .e import Only              # annotations: never runs
else:
    from .kernel import k
def f():
    from kinik.d import other        # inside a function
"""
    assert imports_of("kinik.x", source, False, modules) == {"kinik.a", "kinik.b", "kinik.c", "kinik.d",
                                                             "kinik.kernel.k"}
    assert imports_of("kinik.kernel.k2", "from ..a import y\nfrom . import k\n", False, modules) == \
        {"kinik.a", "kinik.kernel.k"}
    assert imports_of("kinik.kernel", "from .k import z\n", True, modules) == {"kinik.kernel.k"}


def test_the_cycle_finder_finds_a_circle_and_only_circles():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set(), "d": {"a", "c"}}) == []


def test_the_graph_of_kinik_has_its_known_edges():
    graph = import_graph()
    assert "kinik.viewer" in graph["kinik.cli"]  # (a function-level import)
    assert "kinik.kernel.batch" in graph["kinik.batch"]  # (relative, into a subpackage)
    assert "kinik.errors" in graph["kinik.dh"]  # (absolute)
    assert "kinik.trajectory" in graph["kinik"]  # (from . import trajectory)


# ----------------------------------------------------------------------------- the layers
def test_reachmap_does_not_import_the_viewer():
    assert "kinik.viewer" not in import_graph()["kinik.reachmap"]


def test_cli_code_lives_in_cli():
    """argparse and the command functions are the CLI's (kinik.viewer's meshcat server script reads sys.argv
    of its own subprocess, and is no command)."""
    graph = import_graph()
    importers = [m for m in graph if m != "kinik.cli" and "kinik.cli" in graph[m]]
    assert importers == []
    for name, path in module_names().items():
        if name == "kinik.cli":
            continue
        tree = parsed(path)
        imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert "argparse" not in imported, name
        defined = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert not {n for n in defined if n.endswith("_command")}, name


def test_no_import_circle():
    assert cycles(import_graph()) == []


def test_the_kernel_imports_only_the_kernel_and_the_errors():
    """Nothing under kinik/kernel/ imports a kinik module outside it but kinik.errors (the base errors)."""
    outward = kernel_outward(import_graph())
    assert {m: t - {"kinik.errors"} for m, t in outward.items() if t - {"kinik.errors"}} == {}


def test_the_rule_checkers_can_fail():
    graph = {"kinik.kernel.loop": {"kinik.kernel.steps", "kinik.residuals"}, "kinik.kernel.chain": {"kinik.errors"},
             "kinik.residuals": {"kinik.kernel.loop"}}
    assert kernel_outward(graph) == {"kinik.kernel.loop": {"kinik.residuals"}, "kinik.kernel.chain": {"kinik.errors"}}
    assert cycles(graph) == [["kinik.kernel.loop", "kinik.residuals"]]


def kernel_dispatchers():
    """{module.name: dispatcher} of every numba function defined in a kinik.kernel module."""
    import importlib

    from numba.core.registry import CPUDispatcher

    found = {}
    for name in module_names():
        if not in_kernel(name):
            continue
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == name:
                found[f"{name}.{attr}"] = value
    return found


def test_no_kernel_function_takes_more_than_ten_parameters():
    """The records (kernel.records) carry the arrays: no compiled function takes more than 10 parameters."""
    import inspect

    found = kernel_dispatchers()
    assert len(found) > 50 and "kinik.kernel.loop.solve" in found and "kinik.kernel.kkt.kkt_step" in found
    too_many = {name: len(inspect.signature(f.py_func).parameters) for name, f in found.items()
                if len(inspect.signature(f.py_func).parameters) > 10}
    assert too_many == {}


def literal_calls(dispatchers: dict) -> list[str]:
    """Calls from a kernel function to another (not inlined) that pass a literal int or bool, or leave out
    a defaulted argument: numba compiles the callee once per literal value (and once for an omitted
    default), so each such call is a second compile of the same code. Read with `ast` from each
    function's source; inlined callees (inline="always") are typed in their caller and do not count."""
    import inspect
    import textwrap

    from numba.core.registry import CPUDispatcher

    found = []
    for full, f in dispatchers.items():
        names = f.py_func.__globals__  # (a call resolves as the function's own module resolves it)
        tree = ast.parse(textwrap.dedent(inspect.getsource(f.py_func)))
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            if isinstance(node.func, ast.Name):
                name, callee = node.func.id, names.get(node.func.id)
            elif isinstance(node.func, ast.Attribute) and isinstance(node.func.value, ast.Name):
                name = f"{node.func.value.id}.{node.func.attr}"
                callee = getattr(names.get(node.func.value.id), node.func.attr, None)
            else:
                continue
            if isinstance(callee, CPUDispatcher):
                if callee.targetoptions.get("inline", "never") == "always":
                    continue
                literal = [ast.unparse(a) for a in node.args
                           if isinstance(a, ast.Constant) and type(a.value) in (bool, int)]
                parameters = inspect.signature(callee.py_func).parameters
                omitted = len(parameters) - len(node.args) - len(node.keywords)
                if literal or omitted > 0:
                    found.append(f"{full} line {node.lineno}: {name}({', '.join(literal)}"
                                 f"{'; a default left out' if omitted > 0 else ''})")
    return found


def test_no_kernel_call_passes_a_literal():
    """One compiled version of each kernel function: a constant goes in as bool(True) or int(0)."""
    assert literal_calls(kernel_dispatchers()) == []


def _callee(x, flag, k=0):
    return x


def _caller(x):
    return _callee(x, True, 2) + _callee(x, bool(True), int(2)) + _callee(x, bool(False))


def test_the_literal_reader_can_fail():
    from numba import njit

    global _callee, _caller
    plain = (_callee, _caller)
    _callee, _caller = njit(_callee), njit(_caller)
    try:
        assert sorted(literal_calls({"m.callee": _callee, "m.caller": _caller})) == [
            "m.caller line 2: _callee(; a default left out)", "m.caller line 2: _callee(True, 2)"]
    finally:
        _callee, _caller = plain
