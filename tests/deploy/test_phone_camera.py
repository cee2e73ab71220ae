"""The deployed arm's wrist camera: the phone app's frames over a real socket.io connection on 127.0.0.1."""

from __future__ import annotations

import asyncio
import base64
import threading
import time

import cv2
import numpy as np
import pytest
import socketio

from lerobot_umift.deploy.phone_camera import CameraStale, PhoneWristCamera
from lerobot_umift.sensors.iphone import PhoneReceiverConfig
from lerobot_umift.sensors.iphone.clock import PhoneClockError


def rgb_event(value: int, clock_skew_s: float = 0.0) -> dict:
    """An RGB message stamped by a phone clock ``clock_skew_s`` behind the laptop's."""
    rgb = np.full((240, 320, 3), value, dtype=np.uint8)
    ok, data = cv2.imencode(".jpg", rgb)
    assert ok
    return {"image": base64.b64encode(data.tobytes()).decode(), "timestamp": time.time() - clock_skew_s}


def depth_event(metres: float, clock_skew_s: float = 0.0) -> dict:
    depth = np.full((240, 320), metres, dtype="<f4")
    return {"depth": base64.b64encode(depth.tobytes()).decode(), "timestamp": time.time() - clock_skew_s}


async def send(url: str, events: list[tuple[str, dict]]) -> None:
    client = socketio.AsyncClient()
    await client.connect(url, transports=["websocket"], wait_timeout=5)
    for name, payload in events:
        await client.emit(name, payload)
    await asyncio.sleep(0.2)
    await client.disconnect()


def test_latest_frames_resized_and_stale_stream_reported():
    camera = PhoneWristCamera(PhoneReceiverConfig(port=0), image_height=96, image_width=128, stale_after_s=0.5)
    sender = threading.Thread(
        target=lambda: (time.sleep(0.5), asyncio.run(send(camera.receiver.url, [("rgb", rgb_event(120)), ("depth", depth_event(0.42))]))),
        daemon=True,
    )
    camera.receiver.start()
    sender.start()
    try:
        camera.start(wait_s=10.0)
        rgb, depth = camera.read()
        assert rgb.shape == (96, 128, 3) and rgb.dtype == np.uint8
        assert abs(int(rgb.mean()) - 120) <= 2
        assert depth.shape == (96, 128) and np.allclose(depth, 0.42)
        time.sleep(0.7)
        with pytest.raises(CameraStale, match=r"older than 0.5 s.*--robot.phone_stale_after_s"):
            camera.read()
    finally:
        sender.join(timeout=5)
        camera.stop()


def test_no_phone_is_a_clear_error():
    camera = PhoneWristCamera(PhoneReceiverConfig(port=0), image_height=96, image_width=128)
    with pytest.raises(CameraStale, match="is the app streaming"):
        camera.start(wait_s=0.3)


def start_with_a_phone_behind(clock_skew_s: float, phone_clock_offset_s: float) -> PhoneWristCamera:
    camera = PhoneWristCamera(PhoneReceiverConfig(port=0, phone_clock_offset_s=phone_clock_offset_s), 96, 128)
    camera.receiver.start()

    def phone() -> None:
        time.sleep(0.3)  # stamped when sent
        asyncio.run(send(camera.receiver.url, [("rgb", rgb_event(120, clock_skew_s)), ("depth", depth_event(0.42, clock_skew_s))]))

    sender = threading.Thread(target=phone, daemon=True)
    sender.start()
    try:
        camera.start(wait_s=10.0)
    finally:
        sender.join(timeout=5)
    return camera


def test_an_unsynchronised_phone_is_refused_at_start_naming_the_offset():
    """A phone clock 2 s behind would make every frame read as stale: start() names the clock instead."""
    with pytest.raises(PhoneClockError) as refused:
        start_with_a_phone_behind(clock_skew_s=2.0, phone_clock_offset_s=0.0)
    message = str(refused.value)
    assert "behind the laptop clock" in message and "not a dropout" in message
    assert float(message.split("--robot.phone_clock_offset_s=")[1].split(" ")[0]) == pytest.approx(2.0, abs=0.3)
    # The offset it names puts the frames on the laptop clock: they start and read as fresh.
    camera = start_with_a_phone_behind(clock_skew_s=2.0, phone_clock_offset_s=2.0)
    try:
        rgb, depth = camera.read()
        assert abs(int(rgb.mean()) - 120) <= 2 and np.allclose(depth, 0.42)
    finally:
        camera.stop()
