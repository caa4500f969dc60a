"""The layer rule the README states: each package of ``oversight_rl`` imports only the packages
listed above it in the README's layout (doctest examples excepted)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import oversight_rl

ROOT = Path(oversight_rl.__file__).parent
README = ROOT.parent / "README.md"


def _layers() -> list[str]:
    layout = README.read_text().split("## Layout", 1)[1].split("```")[1]
    return re.findall(r"^  (\w+)/ ", layout, flags=re.MULTILINE)


def _imported_packages(path: Path) -> set[str]:
    """The ``oversight_rl`` sub-packages a module imports (anywhere in it, not in docstrings)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "oversight_rl" and len(parts) > 1:
                found.add(parts[1])
    return found


def test_the_readme_lists_every_package():
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"conf"}
    assert set(_layers()) == packages


def test_each_package_imports_only_the_packages_above_it():
    layers = _layers()
    wrong = []
    for rank, package in enumerate(layers):
        below = set(layers[rank + 1:])
        for path in sorted((ROOT / package).rglob("*.py")):
            for other in _imported_packages(path) & below:
                wrong.append(f"{path.relative_to(ROOT)} imports oversight_rl.{other}")
    assert not wrong, wrong
