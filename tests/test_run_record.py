"""A run's record (``run_info.json``) has one writer and one reader: every command writes it
through :class:`RunRecord`, and every reader refuses a record cut short the same way."""

from __future__ import annotations

import json

import pytest
from omegaconf import OmegaConf

from oversight_rl import compare
from oversight_rl.common.files import write_json
from oversight_rl.runs.record import RECORD_FILE, RunRecord, method_of
from oversight_rl.training.resume import auto_resume


def _summary(folder, method: str | None) -> None:
    stats = {"n_paths": 4, "invalid_paths": 0, "objective": {"mean": -1.0}}
    write_json(folder / "summary.json", {"status": {"valid": True}, "ai_start": stats})
    if method is not None:
        RunRecord.new(folder, 0, status="finished", method=method).write()


def test_the_record_holds_what_ran_and_where(tmp_path):
    RunRecord.new(tmp_path, 7, status="stopped", method="Hawkes-PPO", transitions=512).write()
    fields = json.loads((tmp_path / RECORD_FILE).read_text())
    assert (fields["seed"], fields["status"], fields["method"], fields["transitions"]) == (
        7, "stopped", "Hawkes-PPO", 512)
    assert {"commit", "command", "versions", "machine"} <= set(fields)


def test_the_method_of_a_folder_is_its_records_else_the_folder_name(tmp_path):
    named, bare = tmp_path / "a", tmp_path / "pure_ai_run"
    named.mkdir(), bare.mkdir()
    RunRecord.new(named, 0, status="finished", method="Oracle").write()
    assert method_of(named) == "Oracle"
    assert method_of(bare) == "pure_ai_run"
    assert RunRecord.read(bare) is None


@pytest.mark.parametrize("text", ["{\"status\": \"fini", "[1, 2]", "\xff\xfe"])
def test_a_record_cut_short_is_one_error_naming_the_file(tmp_path, text):
    (tmp_path / RECORD_FILE).write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match=rf"compare: .*{RECORD_FILE}"):
        RunRecord.read(tmp_path, "compare")


def test_every_reader_refuses_a_record_cut_short(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    _summary(run, "Hawkes-PPO")
    (run / RECORD_FILE).write_text('{"status": "finished", "meth')
    with pytest.raises(ValueError, match=rf"compare: {run / RECORD_FILE} is not valid JSON"):
        compare.collect([run])
    with pytest.raises(ValueError, match=rf"resume=auto: {run / RECORD_FILE} is not valid JSON"):
        auto_resume(OmegaConf.create({"resume": "auto"}), run)


def test_compare_labels_each_folder_by_its_records_method(tmp_path):
    first, second = tmp_path / "x", tmp_path / "y"
    first.mkdir(), second.mkdir()
    _summary(first, "Oracle")
    _summary(second, None)
    summaries, paths, trained = compare.collect([first, second])
    assert set(summaries) == {"Oracle", "y"} and paths == {4} and trained == {}
