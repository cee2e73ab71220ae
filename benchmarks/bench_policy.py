"""CPU cost of acp_umift next to LeRobot's own ``diffusion`` policy on the same inputs and batch size.

Prints, for the paper-size network (two ViT-B/32 encoders at 224x224, random init, no download) and
for the small CPU configuration: inference latency per action chunk (batch 1) and training samples
per second, each with the ratio to ``diffusion`` measured in the same run; then the levers on the
small configuration (UNet width, denoising steps, bf16 autocast). Prints only; asserts nothing.

    .venv/bin/python benchmarks/bench_policy.py            # 3-5 minutes on 2 cores, depending on load
    .venv/bin/python benchmarks/bench_policy.py --section small --threads 1

Figures are best-of-N wall times; on a machine shared with other work they still move by 2-5x
between runs, and ``--threads 1`` is steadier there than torch's default of one thread per core.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402
from lerobot.configs.types import FeatureType, PolicyFeature  # noqa: E402

from lerobot_umift import features as F  # noqa: E402
from lerobot_umift.demo import cpu_policy_kwargs  # noqa: E402

PAPER = {"vision_backbone": "vit_base_patch32_clip_224.openai", "pretrained_backbone": False, "image_size": 224}
# The small CPU configuration of `umift demo` (lerobot_umift/demo.py CPU_POLICY_FLAGS): a tiny
# random-init ConvNeXt read by a spatial soft-argmax. fp32: bf16 autocast costs more than it saves here.
SMALL = cpu_policy_kwargs(96)

def _features(image: int, action_dim: int = F.ACP_ACTION_DIM):
    inputs = {
        "observation.state": PolicyFeature(FeatureType.STATE, (F.STATE_DIM,)),
        F.RGB_KEY: PolicyFeature(FeatureType.VISUAL, (3, image, image)),
        F.DEPTH_KEY: PolicyFeature(FeatureType.VISUAL, (1, image, image)),
        F.WRENCH_WINDOW_KEY: PolicyFeature(FeatureType.STATE, (F.WRENCH_WINDOW_LENGTH, 12)),
    }
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (action_dim,))}


def acp_policy(overrides: dict, image: int):
    """An acp_umift policy (random init) with the given config overrides."""
    from lerobot_policy_acp_umift import AcpUmiftConfig, AcpUmiftPolicy

    inputs, outputs = _features(image)
    config = AcpUmiftConfig(input_features=inputs, output_features=outputs, device="cpu", push_to_hub=False, **overrides)
    return AcpUmiftPolicy(config)


def diffusion_policy(image: int, num_inference_steps: int = 16):
    """LeRobot's diffusion policy (0.6.1 defaults, random init) on the same observations, DDIM-16 like ACP.

    Depth reaches it as a second 3-channel camera (its encoder takes RGB); its horizon is its default 16.
    """
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    inputs = {
        "observation.state": PolicyFeature(FeatureType.STATE, (F.STATE_DIM,)),
        F.RGB_KEY: PolicyFeature(FeatureType.VISUAL, (3, image, image)),
        F.DEPTH_KEY: PolicyFeature(FeatureType.VISUAL, (3, image, image)),
    }
    config = DiffusionConfig(
        input_features=inputs,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (F.ACP_ACTION_DIM,))},
        device="cpu",
        push_to_hub=False,
        pretrained_backbone_weights=None,
        noise_scheduler_type="DDIM",
        num_inference_steps=num_inference_steps,
    )
    return DiffusionPolicy(config)


def _batch(policy, batch_size: int, image: int, training: bool) -> dict:
    c = policy.config
    n_obs = c.n_obs_steps
    state = torch.zeros(batch_size, n_obs, F.STATE_DIM)
    state[..., 3] = state[..., 7] = 1.0
    depth_channels = c.input_features[F.DEPTH_KEY].shape[0]
    batch = {
        "observation.state": state,
        F.RGB_KEY: torch.rand(batch_size, n_obs, 3, image, image),
        F.DEPTH_KEY: torch.rand(batch_size, n_obs, depth_channels, image, image),
        F.WRENCH_WINDOW_KEY: torch.randn(batch_size, n_obs, F.WRENCH_WINDOW_LENGTH, 12),
    }
    if training:
        action = torch.zeros(batch_size, c.horizon, F.ACP_ACTION_DIM)
        action[..., [3, 7, 12, 16]] = 1.0
        action[..., 18] = 1000.0
        batch["action"] = action
        batch["action_is_pad"] = torch.zeros(batch_size, c.horizon, dtype=torch.bool)
    return batch


def chunk_latency_s(policy, image: int, repeats: int, warmup: bool = True) -> float:
    """Best wall time of one action chunk (batch 1) over ``repeats``, after one warm-up (unless ``warmup=False``).

    The best, not the median: on a shared machine it is the figure least disturbed by other load.
    """
    policy.eval()
    batch = _batch(policy, 1, image, training=False)
    if policy.name == "diffusion":
        batch = {k: v for k, v in batch.items() if k != F.WRENCH_WINDOW_KEY}
    times = []
    with torch.no_grad():
        for i in range(repeats + int(warmup)):
            policy.reset()
            start = time.perf_counter()
            policy.predict_action_chunk(batch)
            if i or not warmup:
                times.append(time.perf_counter() - start)
    return min(times)


def training_samples_per_s(policy, image: int, batch_size: int, steps: int) -> float:
    """Samples per second of forward + backward + AdamW step (best step of ``steps``, after a warm-up)."""
    policy.train()
    batch = _batch(policy, batch_size, image, training=True)
    if policy.name == "diffusion":
        batch = {k: v for k, v in batch.items() if k != F.WRENCH_WINDOW_KEY}
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-4)
    best = float("inf")
    for i in range(steps + 1):
        start = time.perf_counter()
        # use_amp: bf16 autocast as LeRobot's accelerator applies it in lerobot-train.
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bool(getattr(policy.config, "use_amp", False))):
            loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if i:
            best = min(best, time.perf_counter() - start)
    return batch_size / best


def compare(label: str, acp_overrides: dict, image: int, train_batch: int, args) -> None:
    """One row pair: acp_umift and diffusion, inference and training, with ratios."""
    torch.manual_seed(0)
    acp = acp_policy(acp_overrides, image)
    diffusion = diffusion_policy(image)
    acp_chunk = chunk_latency_s(acp, image, args.repeats)
    # diffusion is 5-100x slower: one chunk (its first UNet step warms the other 15) and one timed
    # training step keep the run under 5 minutes.
    dif_chunk = chunk_latency_s(diffusion, image, 1, warmup=False)
    acp_train = training_samples_per_s(acp, image, train_batch, args.train_steps)
    dif_train = training_samples_per_s(diffusion, image, train_batch, 1)
    print(f"\n{label} ({image}x{image}, training batch {train_batch})")
    print(f"  {'':22s}{'chunk ms':>10s}{'train samples/s':>18s}")
    print(f"  {'acp_umift':22s}{acp_chunk * 1e3:10.0f}{acp_train:18.1f}")
    print(f"  {'lerobot diffusion':22s}{dif_chunk * 1e3:10.0f}{dif_train:18.1f}")
    print(f"  {'ratio acp/diffusion':22s}{acp_chunk / dif_chunk:10.3g}{acp_train / dif_train:18.3g}", flush=True)


def levers(args) -> None:
    """What each lever buys, from the paper's head on a small backbone down to SMALL (chunk at batch 1)."""
    paper_head = {"d_model": 768, "n_heads": 8, "dim_feedforward": 2048, "obs_feature_dim": 768,
                  "down_dims": (256, 512, 1024), "diffusion_step_embed_dim": 128, "num_inference_steps": 16,
                  "use_amp": False}
    rows = [
        ("resnet18 96px, paper head (d 768, UNet 256/512/1024, 16 st)", {**SMALL, **paper_head, "vision_backbone": "resnet18", "vision_pool": "backbone"}),
        ("tiny ViT (test_vit) 96px, paper head", {**SMALL, **paper_head, "vision_backbone": "test_vit", "vision_pool": "backbone"}),
        ("tiny ConvNeXt + soft-argmax 96px, paper head", {**SMALL, **paper_head}),
        ("  + fusion d 128", {**SMALL, **paper_head, "d_model": 128, "n_heads": 4, "dim_feedforward": 256,
                              "obs_feature_dim": 256}),
        ("  + UNet 32/64/128", {**SMALL, "num_inference_steps": 16}),
        ("  + 8 DDIM steps (= SMALL)", SMALL),
        ("  SMALL + bf16 autocast on the encoders (use_amp)", {**SMALL, "use_amp": True}),
        ("  SMALL with 4 DDIM steps", {**SMALL, "num_inference_steps": 4}),
        ("paper-size + bf16 autocast on the ViT-B/32 encoders", {**PAPER, "use_amp": True}),
    ]
    print(f"\nlevers (chunk at batch 1; training at batch {args.small_batch}, paper-size row at {args.paper_batch})")
    print(f"  {'':62s}{'chunk ms':>10s}{'train samples/s':>18s}")
    for label, overrides in rows:
        torch.manual_seed(0)
        size = overrides["image_size"]
        policy = acp_policy(overrides, size)
        chunk = chunk_latency_s(policy, size, max(1, args.repeats - 1))
        batch = args.paper_batch if size == 224 else args.small_batch
        train = training_samples_per_s(policy, size, batch, 1)
        print(f"  {label:62s}{chunk * 1e3:10.0f}{train:18.1f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--section", choices=("all", "paper", "small", "levers"), default="all")
    parser.add_argument("--repeats", type=int, default=3, help="timed chunks per acp_umift policy")
    parser.add_argument("--train-steps", type=int, default=2, help="timed training steps per acp_umift policy")
    parser.add_argument("--paper-batch", type=int, default=8, help="training batch of the paper-size comparison")
    parser.add_argument("--small-batch", type=int, default=32, help="training batch of the small comparison")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU; random init; best of repeats")
    start = time.perf_counter()
    if args.section in ("all", "paper"):
        compare("paper-size acp_umift: 2x ViT-B/32, d 768, UNet 256/512/1024, DDIM 16", PAPER, 224, args.paper_batch, args)
    if args.section in ("all", "small"):
        compare("small acp_umift: " + ", ".join(f"{k}={v}" for k, v in SMALL.items() if k != "pretrained_backbone"),
                SMALL, SMALL["image_size"], args.small_batch, args)
    if args.section in ("all", "levers"):
        levers(args)
    print(f"\n(total {time.perf_counter() - start:.0f} s; diffusion: 0.6.1 defaults, resnet18, UNet 512/1024/2048, "
          "horizon 16, DDIM 16 steps)")


if __name__ == "__main__":
    main()
