"""The package ships every subpackage and every Hydra config (non-editable installs too)."""

from __future__ import annotations

from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11 (the package itself supports 3.10)

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "oversight_rl").rglob("__init__.py")
    }
    assert found <= listed, f"add to pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"
    assert "oversight_rl.conf" in listed


def test_every_config_folder_is_shipped():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["oversight_rl.conf"]
    depth = max(p.count("/") for p in patterns)
    deepest = max(len(f.relative_to(ROOT / "conf").parts) - 1 for f in (ROOT / "conf").rglob("*.yaml"))
    assert deepest <= depth, "a yaml file sits deeper than the package-data patterns reach"
