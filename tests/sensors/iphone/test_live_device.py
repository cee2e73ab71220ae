"""source=live end to end: an emulated CoinFT on a pty and a socket.io phone client on 127.0.0.1 feeding HandheldDevice."""

from __future__ import annotations

import asyncio
import base64
import socket
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import socketio

from lerobot_umift.recording.device import HandheldDevice, HandheldSourceSettings, PhoneClockError
from lerobot_umift.sensors.aruco import CameraIntrinsics, WidthCalibration, render_tag_scene
from lerobot_umift.sensors.coinft.emulator import EmulatedCoinFT

# The emulator and the fake phone are threads of this process: on a machine busy with other work the
# emulator can go quiet for longer than the real sensor's 0.4 s silence limit, the reader can fall behind a
# frame's 0.1 s wrench dropout limit (once in CI, at 0.12 s), and the phone can go quiet for longer than its
# streams' 0.5 s limit (once at load 5, for 1.15 s), so these tests allow more of each.
LOADED_MACHINE_SILENCE_S = 3.0
SHARED_ONNX = Path(__file__).resolve().parents[4] / "shared" / "data" / "coinft" / "NFT4_MLP_5L_norm_L2.onnx"
INTRINSICS = CameraIntrinsics.from_fov(320, 240)
PX_PER_M = INTRINSICS.fx / 0.12
OFFSET_M = 0.012
WIDTHS_M = (0.02, 0.05, 0.08)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def tags(width_m: float) -> str:
    half = width_m / 2 + OFFSET_M
    rgb = render_tag_scene(INTRINSICS, (240, 320), {0: np.array([-half, 0.03, 0.12]), 1: np.array([half, 0.03, 0.12])})
    return base64.b64encode(cv2.imencode(".png", rgb)[1].tobytes()).decode()


class Phone(threading.Thread):
    """A phone streaming rgb (finger tags), depth and pose at 30 Hz, stamped with its clock: synchronised,
    or ``clock_skew_s`` behind the laptop's."""

    def __init__(self, port: int, clock_skew_s: float = 0.0) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.clock_skew_s = clock_skew_s
        self.stop = threading.Event()
        self.sent: list[tuple[float, float, float]] = []  # (time, width, pose x)
        self.images = [tags(w) for w in WIDTHS_M]
        self.depth = base64.b64encode(np.full((240, 320), 0.4, dtype="<f4").tobytes()).decode()

    def run(self) -> None:
        asyncio.run(self._run())

    async def _run(self) -> None:
        client = socketio.AsyncClient()
        while not self.stop.is_set():
            try:
                await client.connect(f"http://127.0.0.1:{self.port}", transports=["websocket"], wait_timeout=2)
                break
            except socketio.exceptions.ConnectionError:
                await asyncio.sleep(0.05)
        i = 0
        while not self.stop.is_set():
            now = time.time() - self.clock_skew_s
            k = (i // 15) % len(WIDTHS_M)  # hold each width for half a second
            pose = np.eye(4)
            pose[0, 3] = 0.001 * i
            await client.emit("rgb", {"image": self.images[k], "timestamp": now})
            await client.emit("depth", {"depth": self.depth, "timestamp": now})
            await client.emit("pose", {"transform": pose.reshape(-1).tolist(), "timestamp": now})
            self.sent.append((now, WIDTHS_M[k], pose[0, 3]))
            i += 1
            await asyncio.sleep(1 / 30)
        await client.disconnect()


@pytest.mark.timeout(60)
def test_live_source_records_frames_from_the_coinft_and_the_phone(tmp_path):
    if not SHARED_ONNX.is_file():
        pytest.skip(f"public CoinFT calibration not found at {SHARED_ONNX}")
    calibration = WidthCalibration(PX_PER_M * 2 * OFFSET_M, PX_PER_M * (2 * OFFSET_M + 0.11)).save(tmp_path / "width.json")
    port = free_port()
    with EmulatedCoinFT() as coinft:
        settings = HandheldSourceSettings(
            source="live", coinft_port=coinft.port, left_calibration=str(SHARED_ONNX), right_calibration=str(SHARED_ONNX),
            phone_port=port, width_calibration=str(calibration), coinft_frame_timeout_s=LOADED_MACHINE_SILENCE_S,
            wrench_stale_after_s=LOADED_MACHINE_SILENCE_S, phone_stale_after_s=LOADED_MACHINE_SILENCE_S,
        )
        phone = Phone(port)
        phone.start()
        device = HandheldDevice(settings)
        try:
            device.connect()  # waits for the CoinFT tare at rest and the first phone frames
            frames = []
            for _ in range(12):
                time.sleep(0.1)
                frames.append(device.capture())
            receiver = device._source.receiver
            assert device._source.reader.config.frame_timeout_s == LOADED_MACHINE_SILENCE_S
            assert sum(receiver.stats.dropped.values()) == 0
        finally:
            phone.stop.set()
            device.disconnect()
            phone.join(timeout=5)
    sent = np.array(phone.sent)
    counts = []
    for frame in frames:
        assert frame.rgb.shape == (240, 320, 3) and frame.depth_m.shape == (240, 320, 1)
        assert np.all(np.isfinite(frame.state))
        # The pose is that of one phone message, and the width (read from the tags of an rgb message, a
        # stream of its own) that of one, both stamped at or before the frame and within the assembler's
        # limits (how recent depends on the scheduling of the phone's thread).
        (message,) = np.flatnonzero(np.abs(sent[:, 2] - frame.state[0]) < 1e-6)  # camera_T_tcp has no x offset
        assert frame.time_s - LOADED_MACHINE_SILENCE_S < sent[message, 0] <= frame.time_s
        recent = sent[(sent[:, 0] <= frame.time_s) & (sent[:, 0] > frame.time_s - LOADED_MACHINE_SILENCE_S)]
        assert np.min(np.abs(recent[:, 1] - frame.state[9])) < 2e-3
        valid = ~np.isnan(frame.wrench_block[:, 0])
        counts.append(valid.sum())
        assert np.all(np.diff(frame.wrench_block[valid, 0]) > 0)
    # 360 Hz: the blocks of frames 1.. hold the samples stamped after frame 0, about 36 a frame at 10 fps
    # (the frames' spacing is the capture loop's, which a busy machine stretches).
    span_s = frames[-1].time_s - frames[0].time_s
    assert 0.85 * 360 <= np.sum(counts[1:]) / span_s <= 1.15 * 360
    assert np.allclose(frames[-1].state[10:22], frames[-1].wrench_block[valid][-1, 1:], atol=1e-6)


@pytest.mark.timeout(60)
def test_an_unsynchronised_phone_is_named_as_a_clock_offset_at_connect():
    if not SHARED_ONNX.is_file():
        pytest.skip(f"public CoinFT calibration not found at {SHARED_ONNX}")
    port = free_port()
    with EmulatedCoinFT() as coinft:
        settings = HandheldSourceSettings(
            source="live", coinft_port=coinft.port, left_calibration=str(SHARED_ONNX), right_calibration=str(SHARED_ONNX),
            phone_port=port, coinft_frame_timeout_s=LOADED_MACHINE_SILENCE_S, wrench_stale_after_s=LOADED_MACHINE_SILENCE_S,
        )
        phone = Phone(port, clock_skew_s=1.0)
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


def test_live_without_calibrations_names_the_fix():
    with EmulatedCoinFT() as coinft:
        device = HandheldDevice(HandheldSourceSettings(source="live", coinft_port=coinft.port, phone_port=free_port()))
        with pytest.raises(ValueError, match="left_calibration and right_calibration"):
            device.connect()


@pytest.mark.timeout(180)
def test_lerobot_record_with_the_live_source(tmp_path, hf_home):
    """The user's command: lerobot-record --robot.source=live against the pty CoinFT and a phone on 127.0.0.1."""
    import os
    import subprocess
    import sys

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_umift.features import block_rows_from_names, split_raw_state

    if not SHARED_ONNX.is_file():
        pytest.skip(f"public CoinFT calibration not found at {SHARED_ONNX}")
    calibration = WidthCalibration(PX_PER_M * 2 * OFFSET_M, PX_PER_M * (2 * OFFSET_M + 0.11)).save(tmp_path / "width.json")
    port = free_port()
    device_flags = {
        "source": "live", "phone_port": port, "left_calibration": SHARED_ONNX, "right_calibration": SHARED_ONNX,
        "width_calibration": calibration, "image_height": 48, "image_width": 64,
        "coinft_frame_timeout_s": LOADED_MACHINE_SILENCE_S, "wrench_stale_after_s": LOADED_MACHINE_SILENCE_S,
        "phone_stale_after_s": LOADED_MACHINE_SILENCE_S,
    }
    with EmulatedCoinFT() as coinft:
        device_flags["coinft_port"] = coinft.port
        phone = Phone(port)
        phone.start()
        try:
            command = [
                str(Path(sys.executable).with_name("lerobot-record")),
                "--robot.type=umi_ft_handheld",
                "--teleop.type=umi_ft_handheld",
                *[f"--{side}.{key}={value}" for side in ("robot", "teleop") for key, value in device_flags.items()],
                "--dataset.repo_id=local/live",
                f"--dataset.root={tmp_path / 'dataset'}",
                "--dataset.single_task=wipe",
                "--dataset.num_episodes=1",
                "--dataset.episode_time_s=1",
                "--dataset.reset_time_s=0",
                "--dataset.fps=10",
                "--dataset.push_to_hub=false",
                "--play_sounds=false",
            ]
            result = subprocess.run(command, capture_output=True, text=True, timeout=150, env=dict(os.environ))
        finally:
            phone.stop.set()
            phone.join(timeout=5)
    assert result.returncode == 0, result.stderr[-3000:]
    dataset = LeRobotDataset("local/live", root=tmp_path / "dataset")
    # LeRobot's loop takes a frame every 0.1 s while the episode's 1 s lasts; a step that overruns on a loaded
    # machine (8 frames once in CI) costs frames; a frame up to one period late still holds every sample since
    # the one before (the block has room for two periods), so the counts below scale with the frames.
    frames = dataset.num_frames
    assert dataset.num_episodes == 1 and 3 <= frames <= 10
    states = np.stack([dataset[i]["observation.state"].numpy() for i in range(frames)])
    state, blocks = split_raw_state(states, block_rows_from_names(dataset.features["observation.state"]["names"]))
    assert np.all(np.isfinite(state))
    # ArUco widths of the phone's frames, within 2 mm.
    assert np.all(np.min(np.abs(state[:, 9:10] - np.asarray(WIDTHS_M)[None, :]), axis=1) < 2e-3)
    counts = (~np.isnan(blocks[..., 0])).sum(axis=1)
    # Every CoinFT sample (360 Hz, from a real serial stream) between the first frame and the last: frames are at
    # least 0.1 s apart and all fall inside the 1 s episode, so frames 1.. hold 36 x (frames - 1) to 360 samples
    # (15 % for the arrival stamps' jitter).
    assert 0.85 * 36 * (frames - 1) <= counts[1:].sum() <= 1.15 * 360


@pytest.mark.timeout(60)
def test_catch_up_drains_the_coinft_reader_when_the_pump_thread_lags():
    """The wrench pump may not be scheduled for longer than a frame's 0.1 s limit on a loaded CPU; capture()
    first moves every wrench the reader has parsed into the stream, so only a silent sensor is a dropout."""
    from lerobot_umift.recording.assembler import FrameAssembler
    from lerobot_umift.recording.live import LiveSource

    if not SHARED_ONNX.is_file():
        pytest.skip(f"public CoinFT calibration not found at {SHARED_ONNX}")
    assembler = FrameAssembler()
    stream = assembler.streams["wrench"]
    with EmulatedCoinFT() as coinft:
        settings = HandheldSourceSettings(
            source="live", coinft_port=coinft.port, left_calibration=str(SHARED_ONNX), right_calibration=str(SHARED_ONNX),
            phone_port=free_port(), coinft_frame_timeout_s=LOADED_MACHINE_SILENCE_S,
        )
        source = LiveSource(settings, assembler, poll_s=30.0)  # the pump drains once at start, then waits 30 s
        source.start()
        try:
            deadline = time.monotonic() + 30.0
            while stream.received == 0 and time.monotonic() < deadline:  # the tare at rest comes first
                time.sleep(0.05)
                source.catch_up(time.time())
            assert stream.received > 0, "no tared wrench within 30 s"
            received, newest = stream.received, stream.last_time_s
            time.sleep(0.3)
            assert stream.received == received  # nothing moved them while the pump waited
            source.catch_up(time.time())
        finally:
            source.stop()
    assert not source.running
    assert stream.received - received >= 50  # about 108 at 360 Hz in 0.3 s
    assert stream.last_time_s > newest
    assert source.wrench_samples == stream.received
