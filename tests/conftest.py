"""Test-wide isolation: nothing writes to the user's caches and nothing reaches the Hub."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# Set before any test module imports huggingface_hub / lerobot, which read these at import time.
_SESSION_HOME = tempfile.mkdtemp(prefix="umift-tests-hf-")
atexit.register(shutil.rmtree, _SESSION_HOME, ignore_errors=True)
os.environ["HF_HOME"] = _SESSION_HOME
os.environ["HF_LEROBOT_HOME"] = os.path.join(_SESSION_HOME, "lerobot")
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "disabled")


@pytest.fixture()
def hf_home(tmp_path, monkeypatch):
    """A fresh Hugging Face home for tests that create datasets or checkpoints."""
    home = tmp_path / "hf"
    monkeypatch.setenv("HF_HOME", str(home))
    monkeypatch.setenv("HF_LEROBOT_HOME", str(home / "lerobot"))
    return home


TINY_POLICY_IMAGE = 32  # camera height and width of the tiny policy below


def save_tiny_policy(path: Path) -> None:
    """A random-weight acp_umift checkpoint shaped like the env's features (no download)."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_policy_acp_umift import AcpUmiftConfig, AcpUmiftPolicy
    from lerobot_policy_acp_umift.processor_acp_umift import (
        make_acp_umift_pre_post_processors,
    )

    from lerobot_umift import features as F

    inputs = {
        "observation.state": PolicyFeature(FeatureType.STATE, (F.STATE_DIM,)),
        F.RGB_KEY: PolicyFeature(FeatureType.VISUAL, (3, TINY_POLICY_IMAGE, TINY_POLICY_IMAGE)),
        F.DEPTH_KEY: PolicyFeature(FeatureType.VISUAL, (1, TINY_POLICY_IMAGE, TINY_POLICY_IMAGE)),
        F.WRENCH_WINDOW_KEY: PolicyFeature(FeatureType.STATE, (F.WRENCH_WINDOW_LENGTH, 12)),
    }
    config = AcpUmiftConfig(
        input_features=inputs,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (F.ACP_ACTION_DIM,))},
        device="cpu",
        push_to_hub=False,
        vision_backbone="resnet18",
        pretrained_backbone=False,
        image_size=TINY_POLICY_IMAGE,
        d_model=32,
        n_heads=4,
        dim_feedforward=64,
        obs_feature_dim=32,
        down_dims=(16, 32),
        n_groups=4,
        diffusion_step_embed_dim=16,
        horizon=8,
        n_action_steps=4,
        num_inference_steps=2,
        num_train_timesteps=20,
    )
    torch.manual_seed(0)
    AcpUmiftPolicy(config).save_pretrained(path)
    preprocessor, postprocessor = make_acp_umift_pre_post_processors(config)
    preprocessor.save_pretrained(path)
    postprocessor.save_pretrained(path)


@pytest.fixture()
def tiny_policy_image() -> int:
    """Camera height and width of the tiny policy of ``tiny_policy_dir``."""
    return TINY_POLICY_IMAGE


@pytest.fixture()
def tiny_policy_dir(tmp_path) -> Path:
    """A tiny random acp_umift checkpoint folder (no download) for the env's features at TINY_POLICY_IMAGE."""
    path = tmp_path / "tiny_policy"
    save_tiny_policy(path)
    return path
