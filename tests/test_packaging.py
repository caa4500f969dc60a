"""The package ships every subpackage and every Hydra config (non-editable installs too)."""

from __future__ import annotations

from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11 (the package itself supports 3.10)

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "oversight_rl").rglob("__init__.py")
    }
    assert found <= listed, (
        f"add to pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"
    )
    assert "oversight_rl.conf" in listed


def test_the_typed_marker_ships():
    """``py.typed`` (PEP 561): the annotated API reaches users' type checkers."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    data = setuptools["package-data"]
    assert "py.typed" in data["oversight_rl"] and (ROOT / "oversight_rl" / "py.typed").is_file()


def test_every_config_folder_is_shipped():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["oversight_rl.conf"]
    depth = max(p.count("/") for p in patterns)
    deepest = max(
        len(f.relative_to(ROOT / "conf").parts) - 1 for f in (ROOT / "conf").rglob("*.yaml")
    )
    assert deepest <= depth, "a yaml file sits deeper than the package-data patterns reach"


def _modules() -> list[str]:
    package = ROOT / "oversight_rl"
    names = []
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def test_every_module_imports_on_its_own():
    """Each project module imported first, with no other project module loaded (one fresh
    interpreter; the project's modules are dropped from ``sys.modules`` before each import, the
    third-party ones are kept for speed): an import circle, or a module that works only after
    another was imported, fails here."""
    import subprocess
    import sys

    script = (
        "import importlib, sys\n"
        "bad = []\n"
        f"for name in {_modules()!r}:\n"
        "    for loaded in [m for m in sys.modules if m.split('.')[0] == 'oversight_rl']:\n"
        "        del sys.modules[loaded]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as exc:\n"
        "        bad.append(f'{name}: {exc!r}')\n"
        "print('\\n'.join(bad))\n"
        "sys.exit(1 if bad else 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=False, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
