"""The import layers, read from every module's source (imports inside functions count):
the planner's stages import only the stages before them, the planner imports none of
the other packages, flighttest imports neither logs nor scenarios (nor logs scenarios),
nothing imports the console-script layer, and no modules import each other in a circle."""
from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planner", "flighttest", "logs", "scenarios")
LEAVES = {"errors", "constraints", "jsontext", "outfile", "plan"}
# what each part of the planner may import (planner/__init__.py and each stage's docstring)
ALLOWED = {
    "errors": set(), "constraints": set(), "jsontext": set(), "outfile": set(), "plan": {"geometry"},
    "geometry": {"errors", "constraints"},
    "maps": {"geometry"} | LEAVES,
    "construction": {"geometry"} | LEAVES,
    "coverage": {"geometry"} | LEAVES,
    "route": {"geometry"} | LEAVES,
    "viewpoints": {"geometry", "construction", "coverage", "route"} | LEAVES,
    "learning": {"geometry", "maps", "construction", "coverage", "viewpoints"} | LEAVES,
    "vehicle": {"jsontext"},   # its files are read bounded (planner/jsontext.py)
    "mission": {"geometry", "route", "vehicle"} | LEAVES,
    "pipeline": {"geometry", "maps", "construction", "coverage", "route", "viewpoints", "vehicle", "mission"} | LEAVES,
    "operations": {"geometry", "maps", "construction", "coverage", "route", "viewpoints", "vehicle", "mission",
                   "pipeline"} | LEAVES,
}


def _modules() -> dict[str, tuple[Path, bool]]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


@functools.cache   # one parse of every module for all the tests here
def _imports() -> dict[str, set[str]]:
    """module -> the modules of this repository it imports."""
    modules = _modules()

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    edges = {}
    for name, (path, is_package) in modules.items():
        here = name.split(".") if is_package else name.split(".")[:-1]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {known(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(here[:len(here) - node.level + 1] + ([node.module] if node.module else []))
                found |= {known(f"{base}.{a.name}") for a in node.names}
        edges[name] = {m for m in found if m and m != name}
    return edges


def _part(module: str) -> str | None:
    """The planner part a planner module belongs to: its stage or its top-level module."""
    parts = module.split(".")
    return parts[1] if parts[0] == "planner" and len(parts) > 1 else None


def test_each_planner_stage_imports_only_the_stages_before_it():
    wrong = []
    for module, targets in _imports().items():
        part = _part(module)
        if part is None:
            continue
        for target in targets:
            other = _part(target)
            if other is None and target != "planner":
                wrong.append(f"{module} -> {target} (the planner imports no other package)")
            elif other not in (None, part) and other not in ALLOWED[part]:
                wrong.append(f"{module} -> {target}")
    assert not wrong, wrong


def test_the_planners_stages_are_subpackages_and_its_top_level_is_small():
    top = sorted(p.stem for p in (ROOT / "planner").glob("*.py") if p.stem != "__init__")
    stages = sorted(p.parent.name for p in (ROOT / "planner").glob("*/__init__.py"))
    assert set(top) == set(ALLOWED) - set(stages), top
    assert len(top) <= 12 and len(stages) >= 4


def test_nothing_imports_the_console_script_layer():
    wrong = [f"{module} -> {target}" for module, targets in _imports().items() for target in targets
             if target.startswith("flighttest.cli") and not module.startswith("flighttest.cli")]
    assert not wrong, wrong


def test_flighttest_imports_neither_logs_nor_scenarios_outside_its_console_script_layer():
    """The packages stack planner < flighttest < logs < scenarios; only the console-script
    layer imports them all (what flighttest needs drawn by logs, such as `--live rerun`, it
    is handed from there: flighttest.live.SINKS)."""
    wrong = [f"{module} -> {target}" for module, targets in _imports().items() for target in targets
             if module.startswith("flighttest") and not module.startswith("flighttest.cli")
             and target.split(".")[0] in ("logs", "scenarios")]
    assert not wrong, wrong
    wrong = [f"{module} -> {target}" for module, targets in _imports().items() for target in targets
             if module.startswith("logs") and target.split(".")[0] == "scenarios"]
    assert not wrong, wrong


def test_no_modules_import_each_other_in_a_circle():
    edges = _imports()
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v: str) -> None:   # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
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
                circles.append(sorted(component))

    for module in edges:
        if module not in index:
            visit(module)
    assert not circles, circles
