"""The README's Python examples run as written: the blocks of one file in order, in one namespace
(a later block uses what an earlier one defined), in a fresh working folder. Only the budgets
below are cut, so that the examples run in seconds; everything else is the text users copy."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
# (text in the example, what the test runs instead): training budgets and path counts only
FASTER = (
    ("model.learn(2_359_296)", "model.learn(4096)"),
    ("Evaluator(spec, paths=4096, seed=2024)", "Evaluator(spec, paths=64, seed=2024)"),
    ("Evaluator(EnvSpec(), paths=4096, seed=2024)", "Evaluator(EnvSpec(), paths=64, seed=2024)"),
)


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.DOTALL)


def _faster(block: str) -> str:
    for text, instead in FASTER:
        block = block.replace(text, instead)
    return block


def test_the_readme_has_examples():
    assert len(python_blocks(ROOT / "README.md")) >= 3


def test_the_readme_examples_run(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    seen: dict[str, dict] = {}  # what each example's comments promise, checked after it ran
    for i, block in enumerate(python_blocks(ROOT / "README.md")):
        exec(compile(_faster(block), f"README.md block {i + 1}", "exec"), namespace)  # noqa: S102 - the README's own examples
        if "make_network_env(" in block:
            seen["network"] = {"td": namespace["td"]}
        elif "TurbulentOversightEnv(params" in block:
            seen["env"] = {"td": namespace["td"]}
    td = seen["env"]["td"]
    assert tuple(td["next", "observation"].shape) == (1024, 46)
    components = td["next", "info", "reward_components"]
    assert tuple(components.shape) == (1024, 8)
    assert torch.allclose(components.sum(-1, keepdim=True), td["next", "reward"])
    assert set(namespace["summary"]["ai_start"]["objective"]) >= {"mean", "ci_low", "ci_high"}
    net = seen["network"]["td"]
    assert tuple(net["agents", "observation"].shape) == (64, 4, 46)
    assert tuple(net["free_supervisors"].shape) == (64, 1)
    assert tuple(net["agents", "info", "refused"].shape[:2]) == (64, 4)
    assert int(net["agents", "info", "refused"].sum()) > 0  # nu = 2 for four agents, m = 1


def test_ci_runs_the_readmes_test_command():
    """The README's two set-up commands: the first installs and trains, the second is what
    ``.ci/run`` runs after its install (so CI checks what the README promises)."""
    block = (ROOT / "README.md").read_text().split("```bash\n", 1)[1].split("```", 1)[0]
    install, test = block.strip().splitlines()
    assert install.startswith("python3 -m venv .venv && .venv/bin/pip install -e '.[dev]' && ")
    assert install.endswith(".venv/bin/python -m oversight_rl.train")
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines()
          if ln and not ln.startswith("#")]
    assert ci[-1] == test
    assert "ruff check ." in test and "pytest" in test


def test_the_docs_python_examples_run(tmp_path, monkeypatch):
    """The Python blocks of docs/*.md run as written (the calibration's reads the example log
    that ``calibrate example=incidents.csv`` writes, as its page says)."""
    from oversight_rl.calibration.simulate import EXAMPLE

    monkeypatch.chdir(tmp_path)
    shutil.copyfile(EXAMPLE, "incidents.csv")
    blocks = {page.name: python_blocks(page) for page in sorted((ROOT / "docs").glob("*.md"))}
    assert blocks["calibration.md"], "the calibration page's Python example"
    namespaces: dict[str, dict] = {}
    for name, page_blocks in blocks.items():
        namespace = namespaces[name] = {"__name__": "docs"}
        for i, block in enumerate(page_blocks):
            code = compile(block, f"docs/{name} block {i + 1}", "exec")
            exec(code, namespace)  # noqa: S102 - the docs' own examples
    fit = namespaces["calibration.md"]["fit"]
    assert fit.params is not None and fit.estimates["excitation_ss"].low < 0.4
