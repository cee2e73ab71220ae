"""``umift demo`` (``make demo``): the whole UMI-FT pipeline in simulation on a CPU.

record (scripted compliant expert, handheld-format dataset) -> label (ACP stiffness and virtual
targets, SPEC 5) -> train (``lerobot-train --policy.type=acp_umift``, small CPU config) -> evaluate
(``lerobot-eval --env.type=umift``) -> a force trace of one rollout and the report. Every stage runs
the real command a user would, and is skipped when it has finished before with the same settings
(``lerobot_umift.stages``): an interrupted stage is made again, and a work folder made with other
settings is refused (use another ``--workdir``, or delete it).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from lerobot_umift.stages import CHECK_FINISHED, StageSettingsError, check_stage, finish_stage

TASK = "WhiteboardWipe-v0"

# The small CPU configuration of acp_umift (random-init tiny conv encoders, narrow fusion and UNet,
# 8 DDIM steps). The paper-size network is the policy's default.
CPU_POLICY_FLAGS = {
    # A 30k-parameter random-init ConvNeXt; its stride-8 map (12 x 12 at 96 px) is read by a spatial
    # soft-argmax, which keeps where the eraser or spike is in the image. After 3000 steps on 30
    # wiping demos its executed actions were 7 mm from the labels (1000 steps: 18 mm); the tiny ViT
    # (test_vit, vision_pool=backbone) fitted as well at 3000 steps (docs/results.md, run B).
    "vision_backbone": "test_convnext",
    "vision_pool": "spatial_softmax",
    "vision_feature_stage": 1,
    "pretrained_backbone": "false",  # and so the backbones train at the main learning rate
    "d_model": 128,
    "n_heads": 4,
    "dim_feedforward": 256,
    "obs_feature_dim": 256,
    "down_dims": "[32,64,128]",
    "diffusion_step_embed_dim": 64,
    "num_inference_steps": 8,
    # Denoising to the clean chunk instead of the noise: on 2 cores it learns in a few hundred steps
    # what epsilon prediction (the paper's) had not after thousands (examples/reproduce_sim.sh).
    "prediction_type": "sample",
    # The head predicts the spring force k x (virtual - reference), not the virtual target's position:
    # with the pose, 60 wiping demos and 6000 steps, every rollout asked for 85-125 N at the lift
    # (k ~1500 N/m times a 6 cm offset; the labels never exceed 11 N) and tripped a CoinFT limit there.
    # The same run with the force encoding: 0.26 N of spring-force error on its training frames
    # against 11 N, and rollouts that carry the eraser and wipe (docs/results.md, run C).
    "virtual_target_encoding": "spring_force",
}


def cpu_policy_kwargs(image_size: int = 96) -> dict:
    """``CPU_POLICY_FLAGS`` (+ ``image_size``) as typed ``AcpUmiftConfig`` keyword arguments, parsed the
    way lerobot-train parses the flags (for benchmarks and tests that build the policy in-process)."""
    import draccus
    from lerobot_policy_acp_umift import AcpUmiftConfig

    config = draccus.parse(AcpUmiftConfig, args=[flag.replace("--policy.", "--", 1) for flag in policy_flags(image_size)])
    return {key: getattr(config, key) for key in (*CPU_POLICY_FLAGS, "image_size")}


def _bin(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


# lerobot-train on a CPU: one BLAS thread per process and two loader workers. On 2 cores this is
# twice as fast as two BLAS threads contending with one worker (0.38 s against 0.75 s a step).
CPU_TRAIN_ENV = {"OMP_NUM_THREADS": "1"}
CPU_TRAIN_WORKERS = 2


def _run(command: list[str], log: Path, extra_env: dict[str, str] | None = None) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    print(f"$ {' '.join(command)}", flush=True)
    env = {**os.environ, "WANDB_MODE": "disabled", "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1"), **(extra_env or {})}
    with log.open("w") as handle:
        result = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, env=env)
    if result.returncode != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"{command[0]} failed (exit {result.returncode}); log: {log}\n{tail}")


@contextlib.contextmanager
def _output_to(log: Path):
    """Send everything written to stdout/stderr, C libraries (FFmpeg, torchcodec) included, to ``log``."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with log.open("a") as handle:
        os.dup2(handle.fileno(), 1)
        os.dup2(handle.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def policy_flags(image_size: int, steps: int | None = None) -> list[str]:
    """``--policy.*`` flags of the CPU policy; with ``steps``, a warm-up of a tenth of them."""
    flags = {**CPU_POLICY_FLAGS, "image_size": image_size}
    if steps is not None:
        flags["scheduler_warmup_steps"] = max(1, steps // 10)
    return [f"--policy.{key}={value}" for key, value in flags.items()]


def run_demo(
    workdir: Path,
    episodes: int = 20,
    train_steps: int = 1000,
    batch_size: int = 16,
    eval_episodes: int = 5,
    image_size: int = 96,
    seed: int = 0,
    eval_max_steps: int | None = None,
) -> dict:
    """Run (or resume) every stage; returns the paths and figures it printed."""
    from lerobot_umift.data.sim_record import sim_record
    from lerobot_umift.evaluation.report import write_report, write_run_info
    from lerobot_umift.evaluation.rollout import rollout_forces
    from lerobot_umift.labels.dataset import label_dataset

    workdir = Path(workdir)
    raw, labelled = workdir / "data" / "wipe_raw", workdir / "data" / "wipe_labelled"
    train_dir, eval_dir = workdir / "train", workdir / "eval" / TASK / "acp" / "normal"
    timings: dict[str, float] = {}

    # Each stage's settings include the earlier stages': a later output made from other inputs is refused, not reused.
    record_settings = f"task={TASK} scenario=normal episodes={episodes} seed={seed} image_size={image_size}"
    label_settings = f"{record_settings} | label defaults"
    train_settings = f"{label_settings} | steps={train_steps} batch={batch_size} {' '.join(policy_flags(image_size, train_steps))}"
    eval_settings = f"{train_settings} | eval episodes={eval_episodes} seed={seed + 1000} max_steps={eval_max_steps}"

    started = time.monotonic()
    if check_stage(raw, record_settings) != CHECK_FINISHED:
        print(f"[1/5] recording {episodes} expert demonstrations of {TASK} ...", flush=True)
        with _output_to(workdir / "logs" / "record.log"):
            summary, _ = sim_record(TASK, "normal", episodes, "local/umift_demo_raw", str(raw), image_size=image_size, seed=seed, progress=False)
        print("      " + "; ".join(summary.lines()[:3]))
        finish_stage(raw, record_settings)
    timings["record"] = time.monotonic() - started

    started = time.monotonic()
    if check_stage(labelled, label_settings) != CHECK_FINISHED:
        print("[2/5] labelling (ACP stiffness, virtual targets, grasp force) ...", flush=True)
        with _output_to(workdir / "logs" / "label.log"):
            label_dataset("local/umift_demo_raw", raw, "local/umift_demo", labelled)
        finish_stage(labelled, label_settings)
    timings["label"] = time.monotonic() - started

    started = time.monotonic()
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
    if check_stage(train_dir, train_settings) != CHECK_FINISHED:
        print(f"[3/5] training a small ACP for {train_steps} steps (batch {batch_size}) ...", flush=True)
        _run(
            [
                _bin("lerobot-train"), "--policy.type=acp_umift", "--policy.push_to_hub=false", "--policy.device=cpu",
                "--dataset.repo_id=local/umift_demo", f"--dataset.root={labelled}", f"--steps={train_steps}",
                f"--batch_size={batch_size}", f"--num_workers={CPU_TRAIN_WORKERS}", f"--save_freq={train_steps}",
                "--log_freq=50", f"--output_dir={train_dir}", "--wandb.enable=false", f"--seed={seed}",
                *policy_flags(image_size, train_steps),
            ],
            workdir / "logs" / "train.log",
            CPU_TRAIN_ENV,
        )
        finish_stage(train_dir, train_settings)
    timings["train"] = time.monotonic() - started

    started = time.monotonic()
    if check_stage(eval_dir, eval_settings) != CHECK_FINISHED:
        print(f"[4/5] evaluating on {eval_episodes} episodes with lerobot-eval ...", flush=True)
        _run(
            [
                _bin("lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=umift", f"--env.task={TASK}",
                "--env.scenario=normal", f"--env.observation_height={image_size}", f"--env.observation_width={image_size}",
                f"--eval.n_episodes={eval_episodes}", "--eval.batch_size=1", "--eval.use_async_envs=false",
                "--policy.device=cpu", f"--output_dir={eval_dir}", f"--seed={seed + 1000}",
                *([f"--env.episode_length={eval_max_steps}"] if eval_max_steps else []),
            ],
            workdir / "logs" / "eval.log",
        )
        write_run_info(eval_dir, "acp", TASK, "normal")
        finish_stage(eval_dir, eval_settings)
    timings["eval"] = time.monotonic() - started

    started = time.monotonic()
    print("[5/5] force trace of one rollout, report ...", flush=True)
    with _output_to(workdir / "logs" / "report.log"):
        if not (eval_dir / "forces.npz").exists():
            trace = rollout_forces(checkpoint, TASK, "normal", seed=seed + 1000, image_size=image_size, max_steps=eval_max_steps)
            trace.save(eval_dir / "forces.npz")
        report_path, _ = write_report([workdir / "eval"], workdir / "report")
    timings["report"] = time.monotonic() - started

    info = json.loads((eval_dir / "eval_info.json").read_text())["overall"]
    videos = info.get("video_paths") or []
    result = {
        "success_rate_pct": float(info["pc_success"]),
        "episodes": int(info["n_episodes"]),
        "video": videos[0] if videos else None,
        "force_plot": str(workdir / "report" / f"forces_{TASK}.png"),
        "report": str(report_path),
        "checkpoint": str(checkpoint),
        "timings_s": timings,
    }
    return result


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift demo``."""
    if args.print_policy_flags:  # one flag per line, for scripts (examples/reproduce_sim.sh)
        print("\n".join(policy_flags(args.image_size)))
        return 0
    started = time.monotonic()
    try:
        result = run_demo(
            Path(args.workdir), args.episodes, args.train_steps, args.batch_size, args.eval_episodes, args.image_size,
            args.seed, args.eval_max_steps,
        )
    except StageSettingsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print()
    print(f"ACP on {TASK} [normal] after {args.train_steps} CPU training steps: "
          f"success {result['success_rate_pct']:.0f} % of {result['episodes']} episodes")
    print(f"eval video:  {result['video']}")
    print(f"force plot:  {result['force_plot']}")
    print(f"report:      {result['report']}")
    print(f"checkpoint:  {result['checkpoint']}")
    print("stage times: " + ", ".join(f"{k} {v:.0f} s" for k, v in result["timings_s"].items()) + f"; total {time.monotonic() - started:.0f} s")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift demo``."""
    parser = subparsers.add_parser("demo", help="the simulated record -> label -> train -> eval pipeline on a CPU")
    parser.add_argument("--workdir", default="outputs/demo", help="where every stage writes (stages already done are skipped)")
    parser.add_argument("--episodes", type=int, default=20, help="expert demonstrations to record")
    parser.add_argument("--train-steps", type=int, default=1000, help="lerobot-train steps")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--image-size", type=int, default=96)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-max-steps", type=int, default=None, help="cut evaluation episodes to this many steps (default: the task's limit)")
    parser.add_argument("--print-policy-flags", action="store_true",
                        help="print the CPU policy's --policy.* flags (one per line) and exit, for lerobot-train by hand")
    parser.set_defaults(func=run)
