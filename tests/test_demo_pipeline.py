"""The main job at toy scale through the real commands: sim-record -> label -> lerobot-train -> lerobot-eval -> report."""

from __future__ import annotations

import json

from lerobot_umift.cli import main as umift


def test_demo_pipeline_at_toy_scale(tmp_path, hf_home, capsys):
    workdir = tmp_path / "demo"
    interrupted = workdir / "data" / "wipe_raw" / "meta"
    interrupted.mkdir(parents=True)
    (interrupted / "info.json").write_text("{}")  # what a recording stopped after its first episode leaves
    args = ["demo", "--workdir", str(workdir), "--episodes", "2", "--train-steps", "2", "--batch-size", "2",
            "--eval-episodes", "1", "--eval-max-steps", "6", "--image-size", "32"]
    assert umift(args) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert "success" in out and "eval video:" in out
    assert "[1/5] recording 2 expert demonstrations" in out and "left unfinished by an earlier run" in captured.err

    eval_dir = workdir / "eval" / "WhiteboardWipe-v0" / "acp" / "normal"
    info = json.loads((eval_dir / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert list(eval_dir.rglob("*.mp4")), "lerobot-eval wrote no video"
    assert (workdir / "report" / "forces_WhiteboardWipe-v0.png").stat().st_size > 10_000
    results = (workdir / "report" / "results.md").read_text()
    assert "| ACP | 0/1 |" in results or "| ACP | 1/1 |" in results
    assert "Paper overall" in results and "92 %" in results  # the paper's ACP wiping figure beside ours

    # A second run finds every stage done and only rebuilds the report.
    assert umift(args) == 0
    assert "[1/5]" not in capsys.readouterr().out
    # Other settings in the same work folder are refused, naming both, and nothing is lost.
    other = list(args)
    other[other.index("--episodes") + 1] = "3"
    assert umift(other) == 2
    assert "made with: task=WhiteboardWipe-v0 scenario=normal episodes=2" in capsys.readouterr().err
    assert (eval_dir / "eval_info.json").exists()


def test_umift_deploy_runs_the_trained_policy_on_the_sim_robot(tmp_path, hf_home, capsys):
    workdir = tmp_path / "demo"
    assert umift(["demo", "--workdir", str(workdir), "--episodes", "1", "--train-steps", "2", "--batch-size", "2",
                  "--eval-episodes", "1", "--eval-max-steps", "2", "--image-size", "32"]) == 0
    checkpoint = workdir / "train" / "checkpoints" / "last" / "pretrained_model"
    capsys.readouterr()
    code = umift(["deploy", "--robot.type=umi_ft", "--robot.backend=sim", "--robot.image_height=32", "--robot.image_width=32",
                  f"--policy.path={checkpoint}", "--duration=0.5"])
    out = capsys.readouterr().out
    # An untrained policy may well trip a safety limit (exit 2, reported); it must never fail silently.
    assert code in (0, 2), out
    assert "deployed 5 steps" in out or "STOPPED" in out
    assert "control rate 500.0 Hz" in out or "STOPPED" in out


def test_printed_policy_flags_build_the_demo_policy_config(capsys):
    """examples/reproduce_sim.sh trains with exactly these lines; each must parse into the config."""
    import draccus
    from lerobot_policy_acp_umift import AcpUmiftConfig

    from lerobot_umift.demo import CPU_POLICY_FLAGS, cpu_policy_kwargs

    assert umift(["demo", "--print-policy-flags", "--image-size", "64"]) == 0
    lines = capsys.readouterr().out.split()
    assert all(line.startswith("--policy.") for line in lines)
    config = draccus.parse(AcpUmiftConfig, args=[line.replace("--policy.", "--", 1) for line in lines])
    assert config.image_size == 64 and config.pretrained_backbone is False
    typed = cpu_policy_kwargs(64)
    assert {key: getattr(config, key) for key in typed} == typed
    assert set(typed) == {*CPU_POLICY_FLAGS, "image_size"}
    assert typed["vision_pool"] == "spatial_softmax" and typed["prediction_type"] == "sample"
