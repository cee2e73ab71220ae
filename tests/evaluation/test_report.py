"""`umift report`: lerobot-eval output folders -> the paper's tables, the in-the-wild table, figures."""

from __future__ import annotations

import json

import pytest

from lerobot_umift.cli import main as umift
from lerobot_umift.evaluation.report import (
    ReportError,
    find_runs,
    traced_runs,
    write_report,
    write_run_info,
)


def _eval_output(folder, successes: int, episodes: int):
    """What lerobot-eval writes: eval_info.json with the aggregate under "overall"."""
    folder.mkdir(parents=True, exist_ok=True)
    overall = {"pc_success": 100.0 * successes / episodes, "n_episodes": episodes, "video_paths": []}
    (folder / "eval_info.json").write_text(json.dumps({"per_episode": [], "overall": overall}))
    return folder


def test_tables_follow_the_paper_layout_and_the_wild_study_is_separate(tmp_path, capsys):
    runs = tmp_path / "eval"
    task = "SkewerZucchini-v0"
    # Folder layout <task>/<variant>/<scenario> names the run without a label file.
    _eval_output(runs / task / "acp" / "normal", 4, 5)
    _eval_output(runs / task / "acp" / "fork", 1, 5)
    _eval_output(runs / task / "dp" / "normal", 0, 5)
    for data, k in (("lab", 1), ("in-the-wild", 3)):
        folder = _eval_output(tmp_path / "wild" / data, k, 5)
        write_run_info(folder, "acp", task, "normal", scene="wild_test", training_data=data)

    assert umift(["report", str(runs), str(tmp_path / "wild"), "--output", str(tmp_path / "report")]) == 0
    markdown = (tmp_path / "report" / "results.md").read_text()
    assert capsys.readouterr().out.startswith(markdown.strip()[:40])
    main, wild = markdown.split("### In the wild")
    # Scenarios in the task's order (normal before fork); overall = all successes / all episodes.
    assert "| | normal | fork | Overall | Paper overall |" in main
    assert "| ACP | 4/5 | 1/5 | 50 % | 80 % |" in main
    assert "| DP | 0/5 | - | 0 % | 30 % |" in main
    assert main.index("| ACP |") < main.index("| DP |")
    assert "wild_test" not in main  # the wild runs never enter the lab table
    # Under the table: each overall rate with its 95 % interval, and the paper's ordering tested on the
    # scenarios both policies have (normal only: 4/5 vs 0/5, p = 6/252), the paper's own counts beside
    # it (skewering normal, ACP 5/5 vs DP 2/5: p = 0.083).
    assert "Overall with 95 % Wilson intervals: ACP 50 % (24-76), DP 0 % (0-43)." in main
    assert "ACP > DP: 4/5 vs 0/5, p = 0.024 (shown; paper 5/5 vs 2/5, p = 0.083)" in main
    # In-the-wild: lab-data row first, each with the paper's figure beside it.
    assert "| ACP | lab | 1/5 | 4/20 |" in wild and "| ACP | in-the-wild | 3/5 | 20/20 |" in wild
    assert wild.index("| lab |") < wild.index("| in-the-wild |")
    assert (tmp_path / "report" / "success.png").stat().st_size > 5_000


def test_the_wild_table_takes_the_lab_data_row_of_a_lab_scene_column_from_the_main_table(tmp_path):
    """In-the-wild data evaluated in the lab scene too: its lab-data cell is the main table's run; the paper's figure stays the held-out scene's."""
    task = "SkewerZucchini-v0"
    _eval_output(tmp_path / "eval" / task / "acp" / "normal", 6, 10)  # lab data, lab scene: the main table's run
    _eval_output(tmp_path / "eval" / task / "dp" / "normal", 0, 10)  # another policy: not in the wild table
    for data, scene, k in (("lab", "wild_test", 1), ("in-the-wild", "wild_test", 4), ("in-the-wild", "lab", 5)):
        write_run_info(_eval_output(tmp_path / "wild" / data / scene, k, 10), "acp", task, "normal", scene=scene, training_data=data)

    _, markdown = write_report([tmp_path / "eval", tmp_path / "wild"], tmp_path / "report")
    main, wild = markdown.split("### In the wild")
    assert "| ACP | 6/10 | 60 % | 80 % |" in main  # still in the main table
    header = next(line for line in wild.splitlines() if line.startswith("| Policy"))
    assert header.index("in wild_test") < header.index("in lab")  # the study's scene first
    assert "| ACP | lab | 1/10 | 6/10 | 4/20 |" in wild
    assert "| ACP | in-the-wild | 4/10 | 5/10 | 20/20 |" in wild
    assert "| DP |" not in wild


def test_runs_of_one_policy_and_scenario_in_several_folders_are_pooled(tmp_path):
    """Two eval seeds written to two folders count as one run of all their episodes."""
    task = "SkewerZucchini-v0"
    _eval_output(tmp_path / "seed1000" / task / "acp" / "normal", 1, 10)
    _eval_output(tmp_path / "seed2000" / task / "acp" / "normal", 5, 20)
    _eval_output(tmp_path / "seed2000" / task / "acp" / "fork", 2, 20)
    _, markdown = write_report([tmp_path / "seed1000", tmp_path / "seed2000"], tmp_path / "report")
    assert "| ACP | 6/30 | 2/20 | 16 % | 80 % |" in markdown
    assert "ACP 16 % (" in markdown


def test_a_folder_without_eval_outputs_or_with_a_bad_label_is_refused(tmp_path):
    with pytest.raises(ReportError, match="lerobot-eval"):
        write_report([tmp_path], tmp_path / "report")
    folder = _eval_output(tmp_path / "x", 1, 5)
    (folder / "umift_run.json").write_text(json.dumps({"policy": "ACP"}))
    with pytest.raises(ReportError, match="write_run_info"):
        write_report([tmp_path], tmp_path / "report")


@pytest.mark.parametrize(
    ("parts", "message"),
    [
        (("eval_wipe_acp",), "unknown task"),
        (("WhiteboardWipe-v0", "ACP", "normal"), "'ACP' is not a policy variant"),
        (("WhiteboardWipe-v0", "acp", "board-height"), "'board-height' is not a scenario of WhiteboardWipe-v0"),
        (("WhiteboardWipe-v0", "acp", "normal", "seed1000"), "unknown task .acp."),
    ],
    ids=["flat", "variant", "scenario typo", "seed folder below"],
)
def test_a_folder_not_laid_out_as_task_policy_scenario_is_refused_naming_the_layout(tmp_path, parts, message):
    _eval_output(tmp_path.joinpath("eval", *parts), 1, 5)
    with pytest.raises(ReportError, match=message) as refused:
        write_report([tmp_path / "eval"], tmp_path / "report")
    assert "<task>/<acp|dp_force|dp>/<scenario>" in str(refused.value)


def test_the_report_of_the_run_folder_itself_and_its_command_line_errors(tmp_path, monkeypatch, capsys):
    folder = _eval_output(tmp_path / "WhiteboardWipe-v0" / "dp" / "normal", 2, 5)
    monkeypatch.chdir(folder)
    (run,) = find_runs(["."])
    assert (run.task, run.policy, run.scenario) == ("WhiteboardWipe-v0", "DP", "normal")
    assert umift(["report", str(tmp_path / "missing"), "--output", str(tmp_path / "report")]) == 2
    assert "missing does not exist" in capsys.readouterr().err


def test_force_plots_follow_the_table_order(tmp_path):
    import numpy as np

    from lerobot_umift.evaluation.rollout import ForceTrace

    task = "WhiteboardWipe-v0"
    for variant, outcome in (("dp", "step_limit"), ("acp", "success"), ("dp_force", "too_many_wipes")):
        folder = _eval_output(tmp_path / "eval" / task / variant / "normal", 1, 5)
        ForceTrace(np.arange(3.0), np.ones(3), np.ones(3), outcome == "success", 3, outcome).save(folder / "forces.npz")
    _eval_output(tmp_path / "eval" / task / "acp" / "board_height", 0, 5)  # no trace: not plotted
    assert [run.policy for run in traced_runs(find_runs([tmp_path / "eval"]))] == ["ACP", "DP w/ F", "DP"]
    write_report([tmp_path / "eval"], tmp_path / "report")
    assert (tmp_path / "report" / f"forces_{task}.png").stat().st_size > 5_000


def _with_episodes(folder, rewards: list[float]):
    """Add lerobot-eval's per-episode rewards (per_task[*].metrics.sum_rewards) to an eval_info.json."""
    path = folder / "eval_info.json"
    info = json.loads(path.read_text())
    info["per_task"] = [{"task_group": "umift", "task_id": 0, "metrics": {"sum_rewards": rewards}}]
    path.write_text(json.dumps(info))
    return folder


def test_the_same_episodes_are_never_counted_twice(tmp_path):
    task = "SkewerZucchini-v0"
    folder = _with_episodes(_eval_output(tmp_path / "seed1000" / task / "acp" / "normal", 1, 3), [0.5, 1.2, 0.7])
    # a folder reached through two of the paths given counts once
    _, markdown = write_report([tmp_path / "seed1000", tmp_path / "seed1000" / task], tmp_path / "report")
    assert "| ACP | 1/3 |" in markdown
    # the same seed evaluated into a second folder: the same episodes, refused with the fix
    copy = _eval_output(tmp_path / "again" / task / "acp" / "normal", 1, 3)
    (copy / "eval_info.json").write_text((folder / "eval_info.json").read_text())
    with pytest.raises(ReportError, match="the same 3 episodes .* another --seed"):
        write_report([tmp_path / "seed1000", tmp_path / "again"], tmp_path / "report")
    # another seed's episodes pool as before
    _with_episodes(copy, [0.1, 1.9, 0.3])
    _, markdown = write_report([tmp_path / "seed1000", tmp_path / "again"], tmp_path / "report")
    assert "| ACP | 2/6 |" in markdown


def test_an_eval_info_without_counts_is_refused_not_read_as_zero(tmp_path):
    folder = tmp_path / "eval" / "SkewerZucchini-v0" / "acp" / "normal"
    folder.mkdir(parents=True)
    (folder / "eval_info.json").write_text(json.dumps({"overall": {"avg_sum_reward": 1.0}}))
    with pytest.raises(ReportError, match="no success rate and episode count .* lerobot-eval --output_dir"):
        find_runs([tmp_path / "eval"])
    # an older LeRobot's layout: the count is the per-episode list's length
    (folder / "eval_info.json").write_text(json.dumps({"per_episode": [{}, {}, {}, {}], "aggregated": {"pc_success": 50.0}}))
    (run,) = find_runs([tmp_path / "eval"])
    assert (run.successes, run.episodes) == (2, 4)


def test_the_paper_figure_stands_beside_the_held_out_scene_only(tmp_path):
    task = "SkewerZucchini-v0"
    for scene, k in (("wild_03", 4), ("wild_test", 2)):
        folder = _eval_output(tmp_path / "wild" / scene, k, 5)
        write_run_info(folder, "acp", task, "normal", scene=scene, training_data="in-the-wild")
    _, markdown = write_report([tmp_path / "wild"], tmp_path / "report")
    row = next(line for line in markdown.splitlines() if line.startswith("| ACP | in-the-wild"))
    assert row == "| ACP | in-the-wild | 4/5 | 2/5 | 20/20 |"  # was "20/20, 20/20": the training scene's column too


def test_a_cut_off_eval_info_or_label_is_named_with_its_fix(tmp_path):
    folder = _eval_output(tmp_path / "eval" / "SkewerZucchini-v0" / "acp" / "normal", 1, 5)
    whole = (folder / "eval_info.json").read_text()
    (folder / "eval_info.json").write_text(whole[: len(whole) // 2])  # an evaluation killed while writing it
    with pytest.raises(ReportError, match=r"eval_info.json is not valid JSON .* Evaluate again with lerobot-eval"):
        find_runs([tmp_path / "eval"])
    (folder / "eval_info.json").write_text(whole)
    (folder / "umift_run.json").write_text("[1, 2]")
    with pytest.raises(ReportError, match=r"umift_run.json holds a JSON list, not an object: write it again"):
        find_runs([tmp_path / "eval"])
