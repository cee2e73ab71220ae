"""``umift report RUN_DIR...``: lerobot-eval outputs -> the paper's tables, a bar chart and force plots.

A run is a folder holding ``eval_info.json`` (written by ``lerobot-eval``) and ``umift_run.json``
(``{"policy": "ACP", "task": ..., "scenario": ...}``, written by :func:`write_run_info`; without it
the folder layout ``.../<task>/<policy variant>/<scenario>/`` is used). A ``forces.npz`` beside them
(:class:`~lerobot_umift.evaluation.rollout.ForceTrace`) adds that policy's force plot.

The in-the-wild study (SPEC 7) is told apart by two optional keys of ``umift_run.json``:
``"scene"`` (the surroundings it was evaluated in, default ``lab``) and ``"training_data"`` (what
the policy was trained on, default ``lab``). Runs in the lab scene on lab data fill the paper's
per-task tables; every other run goes to the in-the-wild table, one row per training data. Where
that table has a lab-scene column (the in-the-wild policy evaluated in the lab too), its lab-data
cell is the main tables' run of the same policy and scenario.

Several runs of one policy on one scenario (``lerobot-eval`` at two ``--seed`` values into two
folders, say) are pooled: their episodes and successes add up (:func:`pool_runs`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

from lerobot_umift.evaluation.paper import (
    PAPER_RESULTS,
    PAPER_WILD_RESULTS,
    POLICY_ORDER,
    VARIANT_LABELS,
)
from lerobot_umift.evaluation.stats import fisher_one_sided, wilson_interval

LAB = "lab"


class ReportError(ValueError):
    """No usable runs; the message says what a run folder must hold."""


@dataclass
class EvalRun:
    """One policy evaluated on one scenario."""

    folder: Path
    policy: str
    task: str
    scenario: str
    successes: int
    episodes: int
    video: str | None = None
    scene: str = LAB
    training_data: str = LAB
    episode_rewards: tuple[float, ...] = ()  # each episode's summed reward, in order (lerobot-eval's per_task)

    @property
    def in_lab(self) -> bool:
        """A run of the paper's main tables: lab data, lab scene."""
        return self.scene == LAB and self.training_data == LAB

    @property
    def forces(self) -> Path | None:
        """The force trace saved beside the run, if any."""
        path = self.folder / "forces.npz"
        return path if path.exists() else None


def write_run_info(
    folder: str | Path, policy_variant: str, task: str, scenario: str, scene: str = LAB, training_data: str = LAB
) -> Path:
    """Label a lerobot-eval output folder so :func:`read_run` knows what it evaluated."""
    path = Path(folder) / "umift_run.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    label = {"policy": VARIANT_LABELS.get(policy_variant, policy_variant), "task": task, "scenario": scenario}
    if scene != LAB or training_data != LAB:
        label |= {"scene": scene, "training_data": training_data}
    path.write_text(json.dumps(label))
    return path


RUN_LAYOUT = "<task>/<acp|dp_force|dp>/<scenario>"
"""The folder layout a run without ``umift_run.json`` is read from (its last three parts)."""


def layout_of(folder: Path) -> tuple[str, str, str]:
    """(task, policy variant, scenario) of a run folder laid out as :data:`RUN_LAYOUT`; a part that is not
    a task, a variant or one of that task's scenarios raises :class:`ReportError` naming the layout."""
    from lerobot_umift.sim.tasks import UnknownNameError, task_class

    parts = folder.resolve().parts[-3:]
    fix = (
        f"write lerobot-eval outputs to --output_dir=<root>/{RUN_LAYOUT} (e.g. outputs/eval/WhiteboardWipe-v0/acp/normal; "
        "a second --seed goes under another <root>), or label the folder with evaluation.report.write_run_info"
    )
    if len(parts) < 3:
        raise ReportError(f"{folder} is not laid out as {RUN_LAYOUT}: {fix}")
    task, variant, scenario = parts
    try:
        scenarios = task_class(task).scenarios
    except UnknownNameError as error:
        raise ReportError(f"{folder}: {error}; {fix}") from None
    if variant not in VARIANT_LABELS:
        raise ReportError(f"{folder}: {variant!r} is not a policy variant ({', '.join(VARIANT_LABELS)}); {fix}")
    if scenario not in scenarios:
        raise ReportError(f"{folder}: {scenario!r} is not a scenario of {task} ({', '.join(scenarios)}); {fix}")
    return task, variant, scenario


def _read_json(path: Path, fix: str) -> dict:
    """A JSON object from ``path``; a cut-off or foreign file is a :class:`ReportError` naming it and the fix."""
    try:
        value = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ReportError(f"{path} is not valid JSON ({error.msg} at line {error.lineno}): {fix}") from None
    if not isinstance(value, dict):
        raise ReportError(f"{path} holds a JSON {type(value).__name__}, not an object: {fix}")
    return value


def read_run(folder: str | Path) -> EvalRun:
    """Read one run folder."""
    folder = Path(folder)
    info_path = folder / "eval_info.json"
    if not info_path.exists():
        raise ReportError(f"{folder} has no eval_info.json: pass folders written by lerobot-eval --output_dir=...")
    info = _read_json(info_path, "is it a finished lerobot-eval run? Evaluate again with lerobot-eval --output_dir=...")
    overall = info.get("overall", info.get("aggregated", {}))
    episodes = overall.get("n_episodes", len(info.get("per_episode") or []) or None)  # older LeRobot: no count
    if episodes is None or "pc_success" not in overall:
        raise ReportError(
            f"{info_path} holds no success rate and episode count (overall.pc_success, overall.n_episodes): "
            "is it a finished lerobot-eval run? Evaluate again with lerobot-eval --output_dir=..."
        )
    episodes = int(episodes)
    successes = round(float(overall["pc_success"]) / 100.0 * episodes)
    label_path = folder / "umift_run.json"
    scene = training_data = LAB
    if label_path.exists():
        label = _read_json(label_path, "write it again with evaluation.report.write_run_info")
        missing = [key for key in ("policy", "task", "scenario") if key not in label]
        if missing:
            raise ReportError(f"{label_path} lacks {missing}: write it with evaluation.report.write_run_info")
        policy, task, scenario = label["policy"], label["task"], label["scenario"]
        scene, training_data = label.get("scene", LAB), label.get("training_data", LAB)
    else:
        task, variant, scenario = layout_of(folder)
        policy = VARIANT_LABELS[variant]
    videos = overall.get("video_paths") or []
    rewards = tuple(float(r) for entry in info.get("per_task") or [] for r in entry.get("metrics", {}).get("sum_rewards", []))
    return EvalRun(folder, policy, task, scenario, successes, episodes, videos[0] if videos else None, scene, training_data, rewards)


def find_runs(paths: list[str | Path]) -> list[EvalRun]:
    """Every run under the given folders."""
    folders: dict[Path, Path] = {}  # a folder under two of the paths counts once
    for path in paths:
        if not Path(path).exists():
            raise ReportError(f"{path} does not exist: pass the --output_dir folders of lerobot-eval (or a folder holding them)")
        for info in sorted(Path(path).rglob("eval_info.json")):
            folders.setdefault(info.parent.resolve(), info.parent)
    runs = [read_run(folder) for folder in folders.values()]
    if not runs:
        raise ReportError(f"no eval_info.json under {', '.join(map(str, paths))}: run lerobot-eval with --output_dir inside them")
    return runs


def pool_runs(runs: list[EvalRun]) -> list[EvalRun]:
    """One run per (policy, task, scenario, scene, training data), episodes and successes summed.

    The pooled run keeps the first folder with a force trace (else the first folder) and the first video.
    """
    groups: dict[tuple[str, str, str, str, str], list[EvalRun]] = defaultdict(list)
    for run in runs:
        groups[(run.policy, run.task, run.scenario, run.scene, run.training_data)].append(run)
    pooled = []
    for (policy, task, scenario, scene, training_data), members in groups.items():
        _refuse_repeated_episodes(members)
        folder = next((run.folder for run in members if run.forces is not None), members[0].folder)
        video = next((run.video for run in members if run.video), None)
        successes, episodes = sum(run.successes for run in members), sum(run.episodes for run in members)
        pooled.append(EvalRun(folder, policy, task, scenario, successes, episodes, video, scene, training_data))
    return pooled


def _refuse_repeated_episodes(members: list[EvalRun]) -> None:
    """Two folders with the same per-episode rewards hold the same episodes (one ``--seed`` evaluated
    twice): pooled, they would count each episode twice and make every test look surer than it is."""
    seen: dict[tuple[float, ...], Path] = {}
    for run in members:
        if len(run.episode_rewards) < 2:
            continue
        if run.episode_rewards in seen:
            raise ReportError(
                f"{seen[run.episode_rewards]} and {run.folder} hold the same {len(run.episode_rewards)} episodes of "
                f"{run.policy} on {run.task} [{run.scenario}] (the same --seed evaluated twice?): leave one out, or "
                "evaluate again with another --seed"
            )
        seen[run.episode_rewards] = run.folder


def _scenarios(task: str, runs: list[EvalRun]) -> list[str]:
    try:
        from lerobot_umift.sim.tasks.base import task_class

        known = list(task_class(task).scenarios)
    except Exception:  # a task this install does not know: keep the runs' order
        known = []
    present = {run.scenario for run in runs}
    return [s for s in known if s in present] + sorted(present - set(known))


def task_table(task: str, runs: list[EvalRun]) -> str:
    """A markdown table in the paper's layout, our numbers with the paper's beside them."""
    scenarios = _scenarios(task, runs)
    by_policy: dict[str, dict[str, EvalRun]] = defaultdict(dict)
    for run in runs:
        by_policy[run.policy][run.scenario] = run
    policies = [p for p in POLICY_ORDER if p in by_policy] + sorted(set(by_policy) - set(POLICY_ORDER))
    paper = PAPER_RESULTS.get(task, {})
    header = "| | " + " | ".join(scenarios) + " | Overall | Paper overall |"
    lines = [f"### {task}", "", header, "|" + "---|" * (len(scenarios) + 3)]
    for policy in policies:
        cells, k_total, n_total = [], 0, 0
        for scenario in scenarios:
            run = by_policy[policy].get(scenario)
            if run is None:
                cells.append("-")
                continue
            cells.append(f"{run.successes}/{run.episodes}")
            k_total, n_total = k_total + run.successes, n_total + run.episodes
        overall = f"{100.0 * k_total / n_total:.0f} %" if n_total else "-"
        paper_rows = paper.get(policy)
        paper_overall = "-"
        if paper_rows:
            k = sum(v[0] for v in paper_rows.values())
            n = sum(v[1] for v in paper_rows.values())
            paper_overall = f"{100.0 * k / n:.0f} %"
        lines.append(f"| {policy} | " + " | ".join(cells) + f" | {overall} | {paper_overall} |")
    return "\n".join(lines + [""] + ordering_lines(by_policy, scenarios, policies, paper))


SIGNIFICANCE = 0.05


def _totals(runs: dict[str, EvalRun], scenarios: list[str]) -> tuple[int, int]:
    chosen = [runs[s] for s in scenarios if s in runs]
    return sum(r.successes for r in chosen), sum(r.episodes for r in chosen)


def ordering_lines(
    by_policy: dict[str, dict[str, EvalRun]],
    scenarios: list[str],
    policies: list[str],
    paper: dict[str, dict[str, tuple[int, int]]] | None = None,
) -> list[str]:
    """Under a task table: each policy's overall rate with its 95 % interval, and the paper's ordering tested.

    Each neighbouring pair of the paper's rows (ACP over DP w/ F, DP w/ F over DP) is compared on the
    scenarios both were evaluated on, with a one-sided Fisher exact test; the same test on the paper's
    own counts for those scenarios (``paper``: policy -> scenario -> (k, n)) is printed beside it.
    """
    intervals = []
    for policy in policies:
        k, n = _totals(by_policy[policy], scenarios)
        if n:
            low, high = wilson_interval(k, n)
            intervals.append(f"{policy} {100 * k / n:.0f} % ({100 * low:.0f}-{100 * high:.0f})")
    lines = ["Overall with 95 % Wilson intervals: " + ", ".join(intervals) + "."] if intervals else []
    ordered = [p for p in POLICY_ORDER if p in by_policy]
    tests = []
    for better, worse in pairwise(ordered):
        shared = [s for s in scenarios if s in by_policy[better] and s in by_policy[worse]]
        if not shared:
            continue
        (k_a, n_a), (k_b, n_b) = _totals(by_policy[better], shared), _totals(by_policy[worse], shared)
        p = fisher_one_sided(k_a, n_a, k_b, n_b)
        verdict = "shown" if p < SIGNIFICANCE else "not shown"
        test = f"{better} > {worse}: {k_a}/{n_a} vs {k_b}/{n_b}, p = {p:.2g} ({verdict}"
        paper_a, paper_b = (paper or {}).get(better, {}), (paper or {}).get(worse, {})
        if all(s in paper_a and s in paper_b for s in shared):
            (pk_a, pn_a), (pk_b, pn_b) = ([sum(rows[s][i] for s in shared) for i in (0, 1)] for rows in (paper_a, paper_b))
            test += f"; paper {pk_a}/{pn_a} vs {pk_b}/{pn_b}, p = {fisher_one_sided(pk_a, pn_a, pk_b, pn_b):.2g}"
        tests.append(test + ")")
    if tests:
        lines.append(f"The paper's ordering, one-sided Fisher exact test at {SIGNIFICANCE:g}: " + "; ".join(tests) + ".")
    return lines


def wild_table(runs: list[EvalRun], lab_runs: list[EvalRun] = ()) -> str:
    """The in-the-wild study: one row per (policy, training data), one column per (task, scenario, scene).

    A column in the lab scene (the in-the-wild data's policy evaluated where the lab data was
    recorded, as a reference) takes its lab-data cell from ``lab_runs``, the main tables' runs of the
    same policy, task and scenario. The paper's figure is that of the held-out scene only.
    """
    from lerobot_umift.sim.scenes_wild import TEST_SCENE

    lab_columns = {(r.task, r.scenario) for r in runs if r.scene == LAB}
    policies = {run.policy for run in runs}
    references = [r for r in lab_runs if (r.task, r.scenario) in lab_columns and r.policy in policies]
    runs = [*runs, *references]
    columns = sorted({(run.task, run.scenario, run.scene) for run in runs}, key=lambda c: (c[0], c[1], c[2] == LAB, c[2]))
    rows = sorted({(run.policy, run.training_data) for run in runs}, key=lambda r: (r[1] != LAB, r))
    header = "| Policy | Training data | " + " | ".join(f"{t} [{s}] in {scene}" for t, s, scene in columns) + " | Paper |"
    lines = ["### In the wild", "", header, "|" + "---|" * (len(columns) + 3)]
    for policy, data in rows:
        cells = []
        for column in columns:
            match = [r for r in runs if (r.policy, r.training_data) == (policy, data) and (r.task, r.scenario, r.scene) == column]
            cells.append(f"{match[0].successes}/{match[0].episodes}" if match else "-")
        paper = [PAPER_WILD_RESULTS.get(task, {}).get(data) for task, _, scene in columns if scene == TEST_SCENE]
        paper_cell = ", ".join(f"{k}/{n}" for k, n in (p for p in paper if p)) or "-"
        lines.append(f"| {policy} | {data} | " + " | ".join(cells) + f" | {paper_cell} |")
    return "\n".join(lines)


def bar_chart(runs: list[EvalRun], path: Path) -> Path:
    """Success rate per policy and scenario, one panel per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = sorted({run.task for run in runs})
    figure, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), squeeze=False)
    for axis, task in zip(axes[0], tasks):
        task_runs = [run for run in runs if run.task == task]
        scenarios = _scenarios(task, task_runs)
        policies = [p for p in POLICY_ORDER if any(r.policy == p for r in task_runs)] + sorted({r.policy for r in task_runs} - set(POLICY_ORDER))
        width = 0.8 / max(1, len(policies))
        for i, policy in enumerate(policies):
            rates = []
            for scenario in scenarios:
                match = [r for r in task_runs if r.policy == policy and r.scenario == scenario]
                rates.append(100.0 * match[0].successes / max(1, match[0].episodes) if match else 0.0)
            axis.bar(np.arange(len(scenarios)) + i * width, rates, width, label=policy)
        axis.set_xticks(np.arange(len(scenarios)) + width * (len(policies) - 1) / 2, scenarios, rotation=20)
        axis.set_ylim(0, 105)
        axis.set_ylabel("success (%)")
        axis.set_title(task)
        axis.legend()
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def traced_runs(runs: list[EvalRun]) -> list[EvalRun]:
    """The runs with a saved force trace, in the table's order: the paper's policies first, then by scenario."""
    rank = {policy: i for i, policy in enumerate(POLICY_ORDER)}
    traced = [run for run in runs if run.forces is not None]
    return sorted(traced, key=lambda run: (rank.get(run.policy, len(rank)), run.policy, run.scenario))


def force_plot(runs: list[EvalRun], path: Path) -> Path | None:
    """External contact force and grasp force over time, one row per policy with a saved trace."""
    from lerobot_umift.evaluation.rollout import ForceTrace

    traced = traced_runs(runs)
    if not traced:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(traced), 1, figsize=(8, 2.6 * len(traced)), squeeze=False, sharex=True)
    for axis, run in zip(axes[:, 0], traced):
        trace = ForceTrace.load(run.forces)
        axis.plot(trace.time_s, trace.contact_force_n, label="contact force |F| at the TCP (N)")
        axis.plot(trace.time_s, trace.grasp_force_n, label="grasp force (N)")
        ending = trace.outcome or ("success" if trace.is_success else "failure")  # old traces carry no outcome
        axis.set_title(f"{run.policy} on {run.task} [{run.scenario}]: {ending}")
        axis.set_ylabel("N")
        axis.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def write_report(paths: list[str | Path], output: str | Path) -> tuple[Path, str]:
    """Write results.md (+ success.png, forces_<task>.png) into ``output``; returns (markdown path, markdown)."""
    all_runs = pool_runs(find_runs(paths))
    runs = [run for run in all_runs if run.in_lab]
    wild = [run for run in all_runs if not run.in_lab]
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    sections = []
    for task in sorted({run.task for run in runs}):
        task_runs = [run for run in runs if run.task == task]
        sections.append(task_table(task, task_runs))
        plot = force_plot(task_runs, output / f"forces_{task}.png")
        if plot is not None:
            sections.append(f"\n![forces]({plot.name})")
    if wild:
        sections.append(wild_table(wild, runs))
    markdown = "\n\n".join(sections)
    if runs:
        chart = bar_chart(runs, output / "success.png")
        markdown += f"\n\n![success rates]({chart.name})"
    markdown += "\n"
    path = output / "results.md"
    path.write_text(markdown)
    return path, markdown


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift report``."""
    try:
        path, markdown = write_report(args.runs, args.output)
    except ReportError as error:
        print(f"umift report: {error}", file=sys.stderr)
        return 2
    print(markdown)
    print(f"wrote {path}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift report``."""
    parser = subparsers.add_parser("report", help="tables, bar chart and force plots from lerobot-eval outputs")
    parser.add_argument("runs", nargs="+", help="lerobot-eval output folders (or folders containing them)")
    parser.add_argument("--output", default="outputs/report", help="where results.md and the figures go")
    parser.set_defaults(func=run)
