"""examples/reproduce_sim.sh: its knobs are checked before anything runs, and a work folder is never mixed."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "examples" / "reproduce_sim.sh"
TOY = {"TASKS": "WhiteboardWipe-v0", "EPISODES": "2", "STEPS": "2", "EVAL_EPISODES": "5", "WILD": "0", "JOBS": "2"}


def _run(work: Path, results: Path, **knobs: str) -> subprocess.CompletedProcess:
    env = {**os.environ, **TOY, "WORK": str(work), "RESULTS": str(results), **knobs}
    return subprocess.run(["bash", str(SCRIPT)], env=env, capture_output=True, text=True, timeout=3000)


@pytest.mark.parametrize(
    ("knob", "value", "message"),
    [
        ("EVAL_EPISODES", "3", "EVAL_EPISODES must be a whole number of at least 5, got '3'"),
        ("STEPS", "0", "STEPS must be a whole number of at least 1"),
        ("STEPS", "1k", "got '1k'"),
        ("TASKS", "WhiteboardWipe-v0 Foo-v0", "unknown task 'Foo-v0' in TASKS"),
        ("TASKS", " ", "TASKS is empty"),
        ("WILD", "true", "WILD must be 1 (run the in-the-wild study) or 0 (skip it)"),
        ("JOBS", "0", "JOBS must be a whole number of at least 1"),
        ("EXECUTION_NOISE_DEG", "five", "EXECUTION_NOISE_DEG must be a number of at least 0"),
    ],
)
def test_a_bad_knob_is_refused_before_anything_is_written(tmp_path, knob, value, message):
    result = _run(tmp_path / "work", tmp_path / "results.md", **{knob: value})
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert not (tmp_path / "work").exists()


def _settings(**knobs: str) -> str:
    """WORK/settings.txt as the script writes it on a CPU."""
    k = {**TOY, "SEED": "0", "BATCH": "16", "EXECUTION_NOISE_MM": "0", "EXECUTION_NOISE_DEG": "0", **knobs}
    return (f"EPISODES={k['EPISODES']} STEPS={k['STEPS']} BATCH={k['BATCH']} SEED={k['SEED']} "
            f"EVAL_EPISODES={k['EVAL_EPISODES']} EXECUTION_NOISE_MM={k['EXECUTION_NOISE_MM']} "
            f"EXECUTION_NOISE_DEG={k['EXECUTION_NOISE_DEG']} DEVICE=cpu")


def _finished_recording(work: Path, episodes: int) -> Path:
    raw = work / "data" / "WhiteboardWipe-v0" / "raw"
    (raw / "meta").mkdir(parents=True)
    (raw / "meta" / "info.json").write_text("{}")
    made_with = f"task=WhiteboardWipe-v0 episodes={episodes} scene=lab seed=0 execution_noise_mm=0 execution_noise_deg=0"
    (raw.parent / "raw.done").write_text(made_with + "\n")
    return raw


def test_a_work_folder_made_with_other_settings_is_refused_up_front_and_kept(tmp_path):
    work = tmp_path / "work"
    raw = _finished_recording(work, 40)
    (work / "settings.txt").write_text(_settings(EPISODES="40", STEPS="3000") + "\n")
    result = _run(work, tmp_path / "results.md")
    assert result.returncode == 2
    assert "was made with other settings" in result.stderr
    assert "made with: EPISODES=40 STEPS=3000 " in result.stderr and "this run:  EPISODES=2 STEPS=2 " in result.stderr
    assert (raw / "meta" / "info.json").exists() and not (work / "train").exists()
    # A folder with outputs but no settings (another tool's, or older) is refused as well.
    (work / "settings.txt").unlink()
    unknown = _run(work, tmp_path / "results.md")
    assert unknown.returncode == 2 and "holds files but no settings.txt" in unknown.stderr
    assert (raw / "meta" / "info.json").exists()


def test_a_stage_finished_with_other_settings_is_refused_naming_both(tmp_path):
    """The stage markers catch what the folder's settings do not hold (here a recording's episode count)."""
    work = tmp_path / "work"
    raw = _finished_recording(work, 40)
    (work / "settings.txt").write_text(_settings() + "\n")
    result = _run(work, tmp_path / "results.md")
    assert result.returncode == 2, result.stderr
    assert "made with: task=WhiteboardWipe-v0 episodes=40 " in result.stderr
    assert "this run:  task=WhiteboardWipe-v0 episodes=2 " in result.stderr
    assert (raw / "meta" / "info.json").exists() and not (work / "train").exists()


@pytest.mark.slow
def test_toy_run_remakes_an_interrupted_recording_resumes_as_a_no_op_and_refuses_other_steps(tmp_path):
    work, results = tmp_path / "work", tmp_path / "results.md"
    interrupted = work / "data" / "WhiteboardWipe-v0" / "raw" / "meta"
    interrupted.mkdir(parents=True)
    (interrupted / "info.json").write_text("{}")  # what a recording stopped after its first episode leaves
    (work / "settings.txt").write_text(_settings() + "\n")  # written by the run that was stopped
    first = _run(work, results)
    assert first.returncode == 0, first.stderr[-4000:]
    assert "left unfinished by an earlier run" in first.stderr
    page = results.read_text()
    assert "| ACP |" in page and "| DP w/ F |" in page and "| DP |" in page and "Paper overall" in page
    assert 'TASKS="WhiteboardWipe-v0" EPISODES=2 WILD=0' in page and "lerobot-train --policy.type=acp_umift" in page
    assert page.count("lerobot-eval --policy.path=") == 15  # 3 policies x 5 scenarios
    commands = (work / "commands.txt").read_text()

    again = _run(work, results)
    assert again.returncode == 0, again.stderr[-4000:]
    assert (work / "commands.txt").read_text() == commands  # nothing ran again

    other = _run(work, results, STEPS="3")
    assert other.returncode == 2 and "made with other settings" in other.stderr
    assert (work / "train" / "WhiteboardWipe-v0" / "acp" / "checkpoints").exists()


def test_a_relative_work_folder_is_the_callers_and_the_default_page_the_repositorys(tmp_path):
    work = tmp_path / "rel"
    work.mkdir()
    (work / "settings.txt").write_text(_settings(STEPS="3000") + "\n")
    env = {key: value for key, value in os.environ.items() if key != "RESULTS"}
    env.update(TOY, WORK="rel")
    result = subprocess.run(["bash", str(SCRIPT)], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 2
    assert f"WORK={work} was made with other settings" in result.stderr
    assert f"page {REPO}/docs/results.md" in result.stdout  # the default stays in the repository
