"""Resumable stages: finished outputs are skipped, unfinished ones made again, other settings refused."""

from __future__ import annotations

import subprocess
import sys

import pytest

from lerobot_umift.stages import (
    CHECK_FINISHED,
    CHECK_MISMATCH,
    CHECK_TO_MAKE,
    CHECK_TO_RESUME,
    StageSettingsError,
    check_stage,
    finish_stage,
    start_stage,
)


def _half_written_dataset(root):
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("{}")  # LeRobot writes it when the dataset is created


def test_an_interrupted_output_is_cleared_and_made_again(tmp_path, capsys):
    raw = tmp_path / "data" / "raw"
    _half_written_dataset(raw)
    assert check_stage(raw, "episodes=40") == CHECK_TO_MAKE
    assert not raw.exists()
    assert "left unfinished by an earlier run" in capsys.readouterr().err


def test_a_finished_output_is_skipped_and_one_with_other_settings_refused(tmp_path):
    raw = tmp_path / "raw"
    _half_written_dataset(raw)
    finish_stage(raw, "task=wipe  episodes=40\n")
    assert check_stage(raw, "task=wipe episodes=40") == CHECK_FINISHED  # whitespace does not count
    with pytest.raises(StageSettingsError, match=r"made with: task=wipe episodes=40\n  this run:  task=wipe episodes=2"):
        check_stage(raw, "task=wipe episodes=2")
    assert (raw / "meta" / "info.json").exists()  # a refusal deletes nothing


def test_a_started_training_resumes_only_under_the_same_settings(tmp_path):
    run = tmp_path / "train"
    start_stage(run, "steps=100")
    (run / "checkpoints").mkdir(parents=True)
    assert check_stage(run, "steps=100", resumable=True) == CHECK_TO_RESUME
    assert (run / "checkpoints").exists()
    assert check_stage(run, "steps=200", resumable=True) == CHECK_TO_MAKE  # another schedule starts over
    assert not run.exists() and not (tmp_path / "train.started").exists()
    start_stage(run, "steps=100")
    run.mkdir()
    finish_stage(run, "steps=100")
    assert not (tmp_path / "train.started").exists()
    assert check_stage(run, "steps=100", resumable=True) == CHECK_FINISHED


def test_finishing_an_output_that_was_never_written_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="wrote nothing"):
        finish_stage(tmp_path / "missing", "a=1")


def test_the_shell_entry_point_answers_in_exit_codes(tmp_path):
    def stage(*args):
        return subprocess.run([sys.executable, "-m", "lerobot_umift.stages", *args], capture_output=True, text=True)

    out = tmp_path / "eval"
    assert stage("check", str(out), "episodes=5").returncode == CHECK_TO_MAKE
    out.mkdir()
    assert stage("done", str(out), "episodes=5").returncode == 0
    assert stage("check", str(out), "episodes=5").returncode == CHECK_FINISHED
    refused = stage("check", str(out), "episodes=10")
    assert refused.returncode == CHECK_MISMATCH and "point the work folder at a new one" in refused.stderr
    assert stage("bogus", str(out), "x").returncode == CHECK_MISMATCH
