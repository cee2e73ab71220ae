"""The shared handheld device: one set of settings, lost force samples said, phone clock offsets named."""

from __future__ import annotations

import asyncio
import base64
import logging
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_umift.recording.device import HandheldDevice, HandheldSourceSettings, PhoneClockError, check_phone_clock
from lerobot_umift.recording.session import write_session
from lerobot_umift.recording.synthetic import synthetic_session

SHARED_ONNX = Path(__file__).resolve().parents[3] / "shared" / "data" / "coinft" / "NFT4_MLP_5L_norm_L2.onnx"


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory):
    return write_session(tmp_path_factory.mktemp("device") / "session", synthetic_session(duration_s=6.0))


def test_robot_and_teleop_with_different_device_flags_are_refused(session_dir):
    from lerobot_robot_umift import UmiFtHandheld, UmiFtHandheldConfig, UmiFtHandheldTeleop, UmiFtHandheldTeleopConfig

    teleop = UmiFtHandheldTeleop(UmiFtHandheldTeleopConfig(session=str(session_dir)))
    robot = UmiFtHandheld(UmiFtHandheldConfig(session=str(session_dir), wrench_stale_after_s=1.0))
    teleop.connect()  # lerobot-record connects the teleoperator first
    try:
        with pytest.raises(ValueError) as refused:
            robot.connect()
        message = str(refused.value)
        assert "--teleop.wrench_stale_after_s=0.1 vs --robot.wrench_stale_after_s=1.0" in message
        assert "Give --teleop.* the same values as --robot.*" in message
        assert "session" not in message.split("differ:")[1].split(".")[0]  # only the fields that differ
        # The same flags join the one device.
        same = UmiFtHandheld(UmiFtHandheldConfig(session=str(session_dir)))
        same.connect()
        assert same._device is teleop._device
        same.disconnect()
    finally:
        teleop.disconnect()
    robot.connect()  # nothing held any more: its own settings are fine
    robot.disconnect()


def test_force_samples_that_fall_in_no_frame_are_warned(session_dir, caplog):
    device = HandheldDevice(HandheldSourceSettings(session=str(session_dir), image_height=24, image_width=32))
    device.connect()
    try:
        with caplog.at_level(logging.WARNING, logger="lerobot_umift.recording.device"):
            device.capture()
            time.sleep(0.26)  # more than the block's two periods at 10 fps
            late = device.capture()
            time.sleep(0.45)  # more than three periods: the block restarts
            paused = device.capture()
    finally:
        device.disconnect()
    lost = late.block_overflow + late.skipped_samples
    assert lost > 0 and paused.skipped_samples > 0
    warned = [r.getMessage() for r in caplog.records]
    assert any(f"{lost} CoinFT samples" in m and ("record loop" in m) for m in warned), warned
    assert any(f"{paused.skipped_samples} CoinFT samples fall in no frame" in m for m in warned), warned


def test_phone_clock_check_names_the_offset_flag():
    settings = HandheldSourceSettings(source="live", coinft_port="/dev/null", phone_clock_offset_s=0.2)
    check_phone_clock("rgb", 100.0, 100.3, settings)  # latency, not an offset
    with pytest.raises(PhoneClockError, match=r"ahead of.*--robot.phone_clock_offset_s=-0.800 and --teleop.phone_clock_offset_s=-0.800"):
        check_phone_clock("pose", 101.0, 100.0, settings)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class SkewedPhone(threading.Thread):
    """A phone streaming rgb, depth and pose at 30 Hz with its clock ``skew_s`` behind the laptop's."""

    def __init__(self, port: int, skew_s: float) -> None:
        super().__init__(daemon=True)
        self.port, self.skew_s = port, skew_s
        self.stop = threading.Event()

    def run(self) -> None:
        asyncio.run(self._run())

    async def _run(self) -> None:
        import cv2
        import socketio

        client = socketio.AsyncClient()
        while not self.stop.is_set():
            try:
                await client.connect(f"http://127.0.0.1:{self.port}", transports=["websocket"], wait_timeout=2)
                break
            except socketio.exceptions.ConnectionError:
                await asyncio.sleep(0.05)
        image = base64.b64encode(cv2.imencode(".png", np.zeros((240, 320, 3), np.uint8))[1].tobytes()).decode()
        depth = base64.b64encode(np.full((240, 320), 0.4, dtype="<f4").tobytes()).decode()
        while not self.stop.is_set():
            stamp = time.time() - self.skew_s
            await client.emit("rgb", {"image": image, "timestamp": stamp})
            await client.emit("depth", {"depth": depth, "timestamp": stamp})
            await client.emit("pose", {"transform": np.eye(4).reshape(-1).tolist(), "timestamp": stamp})
            await client.emit("width", {"width_m": 0.05, "timestamp": stamp})
            await asyncio.sleep(1 / 30)
        await client.disconnect()


@pytest.mark.timeout(60)
def test_an_unsynchronised_phone_is_named_as_a_clock_offset_at_connect():
    from lerobot_umift.sensors.coinft.emulator import EmulatedCoinFT

    if not SHARED_ONNX.is_file():
        pytest.skip(f"public CoinFT calibration not found at {SHARED_ONNX}")
    port = _free_port()
    with EmulatedCoinFT() as coinft:
        settings = HandheldSourceSettings(
            source="live", coinft_port=coinft.port, left_calibration=str(SHARED_ONNX), right_calibration=str(SHARED_ONNX),
            phone_port=port, coinft_frame_timeout_s=3.0, wrench_stale_after_s=3.0,
        )
        phone = SkewedPhone(port, skew_s=1.0)
        phone.start()
        device = HandheldDevice(settings)
        try:
            with pytest.raises(PhoneClockError) as error:
                device.connect()
        finally:
            phone.stop.set()
            device.disconnect()
            phone.join(timeout=5)
    message = str(error.value)
    assert "behind the laptop clock" in message and "not a dropout" in message
    measured = float(message.split("--robot.phone_clock_offset_s=")[1].split(" ")[0])
    assert measured == pytest.approx(1.0, abs=0.3)
