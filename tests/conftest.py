"""Test-wide isolation: nothing writes to the user's caches and nothing reaches the Hub."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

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
