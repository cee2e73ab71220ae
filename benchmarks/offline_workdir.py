"""A scratch folder for a benchmark that writes LeRobot datasets, with the Hub kept offline."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path


def offline_workdir(name: str) -> Path:
    """A new temporary folder, removed at exit; points ``HF_LEROBOT_HOME`` into it and the Hub offline,
    unless the caller's environment already sets them."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    workdir = Path(tempfile.mkdtemp(prefix=f"umift-bench-{name}-"))
    atexit.register(shutil.rmtree, workdir, ignore_errors=True)
    os.environ.setdefault("HF_LEROBOT_HOME", str(workdir / "hf"))
    return workdir
