"""Fixtures of the CoinFT tests: the real public calibration files and emulated devices on a pty."""

from __future__ import annotations

import itertools
import os
import shutil
import time
from pathlib import Path

import pytest

from lerobot_umift.sensors.coinft.emulator import EmulatedCoinFT

REPO = Path(__file__).resolve().parents[3]
PUBLIC_ONNX = "NFT4_MLP_5L_norm_L2.onnx"
PUBLIC_JSON = "NFT4_norm.json"


def wait_until(predicate, timeout_s: float, step_s: float = 0.002) -> float:
    """Poll ``predicate`` until true; returns the seconds it took (fails the test on timeout).

    The emulator reads the host's commands on its own thread, so a command the host has written
    may not be in ``device.commands`` yet when the host's call returns.
    """
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            pytest.fail(f"condition not met within {timeout_s} s")
        time.sleep(step_s)
    return time.monotonic() - start


def shared_coinft_dir() -> Path | None:
    """Where the real calibration pair lives: $UMIFT_SHARED_DATA/coinft, else <repo>/../shared/data/coinft."""
    candidates = []
    if os.environ.get("UMIFT_SHARED_DATA"):
        candidates.append(Path(os.environ["UMIFT_SHARED_DATA"]) / "coinft")
    candidates.append(REPO.parent / "shared" / "data" / "coinft")
    return next((c for c in candidates if (c / PUBLIC_ONNX).is_file() and (c / PUBLIC_JSON).is_file()), None)


@pytest.fixture()
def public_calibration_dir(tmp_path) -> Path:
    """A temporary copy of the real public calibration pair (the originals are never touched)."""
    source = shared_coinft_dir()
    if source is None:
        pytest.skip("real CoinFT calibration files not found: set UMIFT_SHARED_DATA or place them in ../shared/data/coinft")
    target = tmp_path / "public_calibration"
    target.mkdir()
    for name in (PUBLIC_ONNX, PUBLIC_JSON):
        shutil.copyfile(source / name, target / name)
    return target


@pytest.fixture()
def make_device():
    """Factory of started :class:`EmulatedCoinFT` devices, all closed at the end of the test."""
    devices: list[EmulatedCoinFT] = []

    def make(**kwargs) -> EmulatedCoinFT:
        device = EmulatedCoinFT(**kwargs).start()
        devices.append(device)
        return device

    yield make
    for device in devices:
        device.close()


def random_calibration(seed: int = 0, scale: float = 1.0):
    """A CoinFT calibration with random weights (a stand-in for a sensor's file); small ``scale`` = smoother map."""
    import numpy as np

    from lerobot_umift.sensors.coinft.calibration import LAYER_SIZES, CoinFTCalibration, NormalisationStats

    rng = np.random.default_rng(seed)
    weights = [rng.normal(0, scale / np.sqrt(a), size=(a, b)) for a, b in itertools.pairwise(LAYER_SIZES)]
    biases = [rng.normal(0, 0.1, size=b) for b in LAYER_SIZES[1:]]
    stats = NormalisationStats(np.zeros(12), np.full(12, 500.0), np.zeros(6), np.array([4.0, 2.0, 6.0, 0.07, 0.16, 0.04]))
    return CoinFTCalibration(weights, biases, stats, source=f"random seed {seed}")
