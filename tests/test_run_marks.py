"""A folder with any trace of a run is refused as a finished one is (issue 33): each of
:data:`~oversight_rl.runs.folder.RUN_MARKS` alone (only the record ``run_info.json``, only the
Hydra folder, ...) makes :func:`holds_run` name it, :func:`claim` refuse the folder and a fresh
run's Hydra output go to a ``refused-`` subfolder; an empty folder is free."""

from __future__ import annotations

import pytest

from oversight_rl.runs.folder import REFUSED, RUN_MARKS, claim, holds_run, output_subdir

TRACES = {"run_info.json": "file", "summary.json": "file", "checkpoints": "dir", ".hydra": "dir"}


def test_the_marks_are_every_trace_of_a_run():
    assert set(RUN_MARKS) == set(TRACES)


@pytest.mark.parametrize("mark", list(TRACES))
def test_a_folder_with_one_trace_of_a_run_is_refused(tmp_path, mark):
    folder = tmp_path / "run"
    folder.mkdir()
    if TRACES[mark] == "file":
        (folder / mark).write_text("{}")
    else:
        (folder / mark).mkdir()
    assert holds_run(folder) == mark
    with pytest.raises(ValueError, match=rf"already holds a run \({mark}\).*choose elsewhere"):
        claim(folder, "elsewhere")
    assert output_subdir(None, "2026-01-01", str(folder)) == f".hydra/{REFUSED}2026-01-01"
    assert sorted(p.name for p in folder.iterdir()) == [mark]  # nothing written beside it


def test_an_empty_folder_is_free_and_claimed_once(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "train.log").write_text("")
    assert holds_run(folder) is None
    claim(folder)
    assert output_subdir(None, "s", str(folder)) == ".hydra"  # claimed: the .hydra is made
    assert output_subdir(None, "t", str(folder)) == f".hydra/{REFUSED}t"
