"""The layout the README states, measured from the code's own imports (anywhere in a module, lazy
ones included; doctest examples excepted):

* the package root holds the commands and nothing else;
* each library package imports only the packages listed above it in the README's layout, and
  never a command;
* no module imports itself back through others (no import circle, lazy imports included).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import oversight_rl

ROOT = Path(oversight_rl.__file__).parent
README = ROOT.parent / "README.md"
COMMANDS = {"train", "evaluate", "solve", "compare", "study", "maps", "calibrate", "bench"}


def _layout() -> str:
    return README.read_text().split("## Layout", 1)[1].split("```")[1]


def _layers() -> list[str]:
    return re.findall(r"^  (\w+)/ ", _layout(), flags=re.MULTILINE)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in ROOT.rglob("*.py")}


def _imports(path: Path) -> set[str]:
    """The project modules (or packages) a module imports, resolved to the longest known name."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES
                     else node.module for a in node.names]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        found |= {n for n in names if n.split(".")[0] == "oversight_rl"}
    return found


def _top(name: str) -> str:
    """The top-level part of ``oversight_rl`` that a module belongs to (``physics``, ``train``)."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_root_holds_the_commands_and_nothing_else():
    root_modules = {p.stem for p in ROOT.glob("*.py")} - {"__init__"}
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"conf"}
    assert root_modules | (packages & COMMANDS) == COMMANDS
    assert set(_layers()) == packages - COMMANDS, "the README's layout lists every library package"


def test_each_package_imports_only_the_packages_above_it_and_no_command():
    layers = _layers()
    rank = {package: i for i, package in enumerate(layers)}
    wrong = []
    for name, path in sorted(MODULES.items()):
        top = _top(name)
        if top in COMMANDS or not top:
            continue  # a command may import anything; the root __init__ re-exports the params
        for other in _imports(path):
            other_top = _top(other)
            if other_top in COMMANDS:
                wrong.append(f"{name} imports the command {other}")
            elif other_top and rank[other_top] > rank[top]:
                wrong.append(f"{name} imports {other}, a layer below it")
    assert not wrong, wrong


def test_no_import_circle():
    graph = {name: {o for o in _imports(path) if o in MODULES and o != name}
             for name, path in MODULES.items()}
    circles = []

    def visit(node: str, stack: list[str], done: set[str]) -> None:
        if node in stack:
            circles.append(stack[stack.index(node):] + [node])
            return
        if node in done:
            return
        stack.append(node)
        for other in sorted(graph[node]):
            visit(other, stack, done)
        stack.pop()
        done.add(node)

    done: set[str] = set()
    for name in sorted(graph):
        visit(name, [], done)
    assert not circles, circles


def test_the_layer_rule_catches_an_upward_import(tmp_path):
    """The rule fails on a module of a lower layer that imports a higher one."""
    module = tmp_path / "probe.py"
    module.write_text("def f():\n    from oversight_rl.training.loop import Trainer\n")
    assert _imports(module) == {"oversight_rl.training.loop"}
    assert _layers().index("training") > _layers().index("physics")
