"""The CoinFT reader (emulated device on a pty, the real public calibration) feeding the real backend's loop."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_umift.control.loop import ComplianceLoop, ComplianceLoopConfig
from lerobot_umift.hardware.coinft_source import CoinFTWrenchSource
from lerobot_umift.hardware.fake_wsg50 import FakeWSG50Server
from lerobot_umift.hardware.real_backend import RealBackendConfig, RealUmiFtBackend
from lerobot_umift.hardware.ur5e import UR5eConfig
from lerobot_umift.hardware.wsg50_client import WSG50Config
from lerobot_umift.sensors.coinft.calibration import load_calibration
from lerobot_umift.sensors.coinft.emulator import EmulatedCoinFT
from lerobot_umift.sensors.coinft.reader import CoinFTReader, CoinFTReaderConfig

from .fake_rtde import FakeUR

SHARED_ONNX = Path(__file__).resolve().parents[3] / "shared" / "data" / "coinft" / "NFT4_MLP_5L_norm_L2.onnx"


class Press:
    """Counts of a sensor at rest (baseline + a few counts of noise), plus a load the test switches on."""

    def __init__(self) -> None:
        self.load_counts = 0.0
        self._rng = np.random.default_rng(0)
        self._baseline = 20000.0 + 700.0 * np.arange(24).reshape(2, 12)

    def __call__(self, i: int) -> np.ndarray:
        noise = self._rng.integers(-3, 4, size=(2, 12))
        return (self._baseline + noise + self.load_counts).astype(np.uint16)


@pytest.fixture()
def press() -> Press:
    return Press()


@pytest.fixture()
def coinft_reader(press):
    if not SHARED_ONNX.is_file():
        pytest.skip(f"public CoinFT calibration not found at {SHARED_ONNX}")
    calibration = load_calibration(SHARED_ONNX)
    with EmulatedCoinFT(counts_fn=press) as device:
        config = CoinFTReaderConfig(port=device.port, tare_samples=60, tare_skip_samples=10)
        reader = CoinFTReader(config, calibrations={"left": calibration, "right": calibration})
        yield reader
        reader.stop()


def test_samples_reach_the_backend_on_the_monotonic_clock(coinft_reader):
    source = CoinFTWrenchSource(coinft_reader)
    source.connect()
    time.sleep(0.1)
    samples = source.read_new_wrenches()
    assert len(samples) > 10
    assert np.all(np.isfinite(samples.left)) and np.all(np.isfinite(samples.right))
    assert np.all(np.diff(samples.time_s) >= 0)
    assert abs(samples.time_s[-1] - time.monotonic()) < 0.1
    source.disconnect()


def test_compliance_loop_runs_on_emulated_coinft_fake_wsg_and_fake_rtde(coinft_reader, press):
    robot = FakeUR()
    with FakeWSG50Server() as gripper:
        config = RealBackendConfig(
            arm=UR5eConfig(host="10.0.0.2", tcp_offset=(0.0, 0.0, 0.21, 0.0, 0.0, 0.0)),
            gripper=WSG50Config(host=gripper.host, port=gripper.port),
            home_gripper=True,
            # The gripper thread's 0.5 s stall stop has its own test (test_real_backend); here it shares the GIL
            # with the emulated sensor's threads and the fake peers, and on 2 busy cores it once missed 0.5 s.
            gripper_stale_after_s=2.0,
        )
        backend = RealUmiFtBackend(
            config, CoinFTWrenchSource(coinft_reader), rtde_control_factory=robot.control_factory, rtde_receive_factory=robot.receive_factory
        )
        backend.connect()
        try:
            # Likewise the 20 ms wrench staleness stop (its tests are in tests/control): a scheduling gap is not
            # what this test is about.
            loop = ComplianceLoop(backend, ComplianceLoopConfig(stale_wrench_timeout_s=0.5))
            loop.start()
            reports = [loop.tick() for _ in range(200)]
            assert not any(r.stopped for r in reports), [r.safety_event for r in reports if r.safety_event]
            assert len(robot.named("servoL")) == 200
            assert np.all(np.isfinite(reports[-1].wrench_tcp)) and np.abs(reports[-1].wrench_tcp[:3]).max() < 5.0
            # A press on the sensors (about 35 N through the real calibration) stops the arm within 0.1 s (50 ticks).
            press.load_counts = 400.0
            for tick in range(100):
                if loop.tick().stopped:
                    break
            assert loop.stopped_by is not None and tick < 50
            assert robot.named("servoStop") == [("servoStop", 10.0)]
        finally:
            backend.disconnect()
    assert not coinft_reader.running
