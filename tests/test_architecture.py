"""The package's architecture, read from the source (AST): imports point down, sizes stay readable.

The layering rule (CONTRIBUTING.md): params -> chain -> modal/response/stepper -> fmu, motion,
cosim, hosts, bench -> cli.  :data:`RANK` writes it out for every top-level module and
subpackage; an import may go to a lower rank or stay inside its own component, never up, and
no import (also inside a function) closes a circle.  ``validation/`` is installed as
``torsionchain.validation`` and is checked the same way.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "fmu_src" / "torsionchain"
VALIDATION = ROOT / "validation"

#: the layering, bottom (0) to top; peers of one rank may not import each other
RANK = {
    "errors": -1,
    "__init__": 0, "timeresp": 0, "linalg": 0, "params": 0, "threads": 0, "kernels": 0, "files": 0.5,
    "chain": 1, "profiles": 1,
    "presets": 2, "modal": 2, "stepper": 2, "motor": 2,
    "response": 3, "nonlinear": 3, "servo": 3.2, "config": 3.5,
    "plots": 4, "paper": 4.5,
    "cluster": 4.9, "hosts": 5,
    "fmu": 6, "native": 6.5,
    "validation": 7, "sweep": 7,
    "cosim": 8, "motion": 8, "tolerance": 8.5,
    "bench": 9,
    "cli": 10,
}
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
#: a module longer than MAX_MODULE_LINES says why in its docstring with this phrase
LONG_MODULE_MARK = "This module is long because"


def _modules() -> dict[str, Path]:
    """``{"torsionchain.x.y": path}`` for every module of the installed layout."""
    out = {}
    for base, prefix in ((PACKAGE, "torsionchain"), (VALIDATION, "torsionchain.validation")):
        for path in base.rglob("*.py"):
            rel = path.relative_to(base).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"] if rel.name == "__init__" else list(rel.parts)
            if base is VALIDATION and not (VALIDATION / "__init__.py").exists():
                continue
            out[".".join([prefix, *parts]) if parts else prefix] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES.get(name, Path()).name == "__init__.py"


def _resolve(node, current: str) -> list[str]:
    """The torsionchain modules one import statement loads (the deepest existing module)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            base = current.split(".")
            base = base[: len(base) - node.level + (1 if _is_package(current) else 0)]
            mod = ".".join(base + ([node.module] if node.module else []))
        else:
            mod = node.module or ""
        names = [f"{mod}.{a.name}" for a in node.names] + [mod]
    found = []
    for name in names:
        if not name.startswith("torsionchain"):
            continue
        parts = name.split(".")
        while parts and ".".join(parts) not in MODULES:
            parts.pop()
        if parts:
            found.append(".".join(parts))
    return found


def _edges() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(d for d in _resolve(node, name) if d != name)
        graph[name] = deps
    return graph


GRAPH = _edges()


def _component(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_component_has_a_rank():
    missing = sorted({_component(m) for m in MODULES} - set(RANK))
    assert not missing, f"add these to RANK (and to CONTRIBUTING.md): {missing}"


def test_imports_point_down():
    up = []
    for src, deps in GRAPH.items():
        for dst in deps:
            a, b = _component(src), _component(dst)
            if a == b or b == "__init__":
                continue
            if RANK.get(b, 99) >= RANK.get(a, -1):
                up.append(f"{src} -> {dst} (rank {RANK.get(a)} -> {RANK.get(b)})")
    assert not up, "imports that do not point down:\n" + "\n".join(sorted(up))


def test_library_never_imports_the_cli():
    bad = sorted(f"{s} -> {d}" for s, deps in GRAPH.items() if _component(s) != "cli"
                 for d in deps if _component(d) == "cli")
    assert not bad, bad


def test_no_import_cycle():
    """Depth-first search over the module graph (imports inside functions included)."""
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(GRAPH.get(n, ())):
            # a package's __init__ importing its own submodules is how a package is built;
            # a submodule importing its package's __init__ back is a cycle
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(GRAPH):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_package_does_not_reach_into_the_checkout():
    """An installed wheel has no tests/ or validation/ next to it: no paths built from __file__ up to them."""
    bad = []
    for name, path in MODULES.items():
        text = path.read_text(encoding="utf-8")
        for needle in ('"tests"', "'tests'", "sys.path.insert", "sys.path.append"):
            if needle in text:
                bad.append(f"{name}: {needle}")
    assert not bad, bad


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_size(name):
    path = MODULES[name]
    text = path.read_text(encoding="utf-8")
    n = text.count("\n")
    if n > MAX_MODULE_LINES:
        doc = ast.get_docstring(ast.parse(text)) or ""
        assert LONG_MODULE_MARK in doc, (f"{path.relative_to(ROOT)}: {n} lines; split it or say why at its "
                                         f"top ('{LONG_MODULE_MARK} ...')")


def test_function_size():
    long = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "functions over %d lines:\n" % MAX_FUNCTION_LINES + "\n".join(sorted(long))


def test_the_checker_sees_an_upward_import():
    """The checker itself can fail: an upward import in a synthetic module is reported."""
    src = "torsionchain.chain"
    deps = _resolve(ast.parse("from .cli import main").body[0], src)
    assert deps and _component(deps[0]) == "cli"
    assert RANK[_component(deps[0])] > RANK[_component(src)]
