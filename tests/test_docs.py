"""docs/model.md documents the model: its parameter table must agree with ModelParams."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from oversight_rl.physics import parameter_table as pt
from oversight_rl.physics.params import ModelParams

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "model.md"
FIX = "run `python -m oversight_rl.physics.parameter_table` to regenerate it"


def check_document_table(expected: str, path: Path = DOC) -> None:
    """Fail unless the table between the markers of ``path`` is ``expected``."""
    assert pt.document_table(path) == expected, (
        f"the parameter table of {path} disagrees with ModelParams; {FIX}"
    )


def test_every_field_has_a_description():
    names = [f.name for f in dataclasses.fields(ModelParams)]
    missing = [n for n in names if n not in pt.DESCRIPTIONS]
    unknown = sorted(set(pt.DESCRIPTIONS) - set(names))
    assert not missing, f"ModelParams fields without a description in DESCRIPTIONS: {missing}"
    assert not unknown, f"DESCRIPTIONS names fields that ModelParams does not have: {unknown}"
    assert all(d.strip() for d in pt.DESCRIPTIONS.values())


def test_table_lists_every_field_in_order():
    rows = pt.parameter_table().splitlines()[2:]
    names = [row.split("|")[1].strip().strip("`") for row in rows]
    assert names == [f.name for f in dataclasses.fields(ModelParams)]


def test_document_table_matches_the_code():
    assert DOC.is_file(), f"{DOC} is missing"
    check_document_table(pt.parameter_table())


def test_a_changed_default_is_caught(monkeypatch):
    other = ModelParams().delta + 0.02  # 0.2 at the baseline
    changed = pt.parameter_table(ModelParams(delta=other))
    assert changed != pt.document_table(DOC)
    with pytest.raises(AssertionError, match="parameter_table"):
        check_document_table(changed)

    # the same through a changed *default*, without touching params.py
    @dataclasses.dataclass
    class ChangedDefaults(ModelParams):
        delta: float = other

    monkeypatch.setattr(pt, "ModelParams", ChangedDefaults)
    assert pt.parameter_table() == changed
    with pytest.raises(AssertionError, match="parameter_table"):
        check_document_table(pt.parameter_table())


def test_update_document_rewrites_only_the_table(tmp_path):
    copy = tmp_path / "model.md"
    copy.write_text(DOC.read_text(encoding="utf-8"), encoding="utf-8")
    odd = ModelParams(delta=0.123)
    assert pt.update_document(copy, odd) is True
    assert pt.update_document(copy, odd) is False
    assert pt.document_table(copy) == pt.parameter_table(odd)
    assert "| `0.123` |" in copy.read_text(encoding="utf-8")
    pt.update_document(copy)
    assert pt.document_table(copy) == pt.parameter_table()

    def outside(path: Path) -> list[str]:
        text = path.read_text(encoding="utf-8")
        return [text.split(pt.START_MARKER)[0], text.split(pt.END_MARKER)[1]]

    assert outside(copy) == outside(DOC)


def test_update_document_needs_the_markers(tmp_path):
    doc = tmp_path / "model.md"
    doc.write_text(f"# title\n{pt.START_MARKER}\nno end marker\n", encoding="utf-8")
    with pytest.raises(ValueError, match="exactly once"):
        pt.update_document(doc)


def test_main_locates_the_document(tmp_path, monkeypatch, capsys):
    import oversight_rl

    if Path(oversight_rl.__file__).resolve().parents[1] == REPO:  # an editable install
        assert pt.default_document() == DOC
    missing = tmp_path / "docs" / "model.md"
    monkeypatch.setattr(pt, "default_document", lambda: missing)
    with pytest.raises(SystemExit, match="does not exist"):
        pt.main()
    missing.parent.mkdir()
    missing.write_text(f"{pt.START_MARKER}\n{pt.END_MARKER}\n", encoding="utf-8")
    pt.main()
    assert "updated" in capsys.readouterr().out
    assert pt.document_table(missing) == pt.parameter_table()
