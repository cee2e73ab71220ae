"""The phone receiver over a real socket.io connection on 127.0.0.1, with a client speaking the app's events."""

from __future__ import annotations

import asyncio
import base64
import time

import cv2
import numpy as np
import pytest
import socketio

from lerobot_umift.recording.assembler import FrameAssembler
from lerobot_umift.sensors.iphone import MessageLimits, PhoneReceiver, PhoneReceiverConfig
from lerobot_umift.sensors.iphone.messages import decode_rgb, encoded_image_size

H, W = 240, 320


def jpeg_b64(rgb: np.ndarray) -> str:
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return base64.b64encode(data.tobytes()).decode()


def depth_b64(depth: np.ndarray) -> str:
    return base64.b64encode(depth.astype("<f4").tobytes()).decode()


def frame(i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rgb = np.zeros((H, W, 3), dtype=np.uint8)
    rgb[:, :, 0] = 40 + 10 * i
    rgb[:, : W // 2, 1] = 200
    depth = np.full((H, W), 0.3 + 0.01 * i, dtype=np.float32)
    pose = np.eye(4)
    pose[:3, 3] = [0.1 * i, 0.0, 0.5]
    return rgb, depth, pose


async def stream(url: str, events: list[tuple[str, object]], auth=None, settle_s: float = 0.3) -> None:
    client = socketio.AsyncClient()
    await client.connect(url, transports=["websocket"], auth=auth, wait_timeout=5)
    for name, payload in events:
        await client.emit(name, payload)
    await asyncio.sleep(settle_s)
    await client.disconnect()


def wait_for(predicate, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.fixture()
def assembler():
    return FrameAssembler()


def test_synthetic_frames_arrive_on_the_laptop_clock(assembler):
    config = PhoneReceiverConfig(port=0, phone_clock_offset_s=2.5)
    with PhoneReceiver(config, assembler.streams) as receiver:
        events = []
        for i in range(5):
            rgb, depth, pose = frame(i)
            t = 100.0 + 0.1 * i
            events += [
                ("rgb", {"image": jpeg_b64(rgb), "timestamp": t}),
                ("depth", {"depth": depth_b64(depth), "timestamp": t}),
                ("pose", {"transform": pose.reshape(-1).tolist(), "timestamp": t}),
            ]
        asyncio.run(stream(receiver.url, events))
        assert wait_for(lambda: receiver.stats.accepted["pose"] == 5)
        stats = receiver.stats
    assert dict(stats.accepted) == {"rgb": 5, "depth": 5, "pose": 5}
    assert sum(stats.dropped.values()) == 0
    times, rgbs = assembler.streams["rgb"].arrays()
    assert np.allclose(times, 102.5 + 0.1 * np.arange(5))
    assert rgbs.shape == (5, H, W, 3)
    assert np.abs(rgbs[3].astype(int) - frame(3)[0]).mean() < 2  # JPEG round trip
    _, depths = assembler.streams["depth"].arrays()
    assert np.allclose(depths[4], 0.34)
    sample = assembler.streams["pose"].latest_at_or_before(102.5 + 0.25)
    assert sample[1][0, 3] == pytest.approx(0.2)


def test_raw_payloads_and_missing_timestamps_are_accepted(assembler):
    clock = iter(np.arange(500.0, 600.0, 0.5)).__next__
    receiver = PhoneReceiver(PhoneReceiverConfig(port=0), assembler.streams, clock=clock)
    rgb, depth, _ = frame(1)
    assert receiver.handle("rgb", base64.b64encode(rgb.tobytes()).decode())
    assert receiver.handle("depth", depth_b64(depth))
    times, values = assembler.streams["rgb"].arrays()
    assert times.tolist() == [500.0] and np.array_equal(values[0], rgb)
    # socket.io binary attachments instead of base64 text.
    assert receiver.handle("depth", {"depth": depth.astype("<f4").tobytes(), "timestamp": 900.0})
    assert receiver.handle("rgb", {"image": cv2.imencode(".png", rgb)[1].tobytes(), "timestamp": 900.0})


def test_malformed_and_oversized_messages_are_dropped_and_counted(assembler):
    limits = MessageLimits(max_message_bytes=600_000)
    with PhoneReceiver(PhoneReceiverConfig(port=0, limits=limits), assembler.streams) as receiver:
        rgb, depth, pose = frame(0)
        bad = [
            ("rgb", "not base64 at all!!"),
            ("rgb", {"image": base64.b64encode(b"\xff\xd8garbage").decode(), "timestamp": 1.0}),
            ("rgb", 12345),
            ("depth", {"depth": depth_b64(depth[:10]), "timestamp": 1.0}),
            ("depth", {"depth": depth_b64(depth), "timestamp": float("nan")}),
            ("pose", {"transform": [1, 2, 3], "timestamp": 1.0}),
            ("pose", {"transform": (2 * np.eye(4)).reshape(-1).tolist(), "timestamp": 1.0}),
            ("pose", {"transform": "__import__('os').system('touch /tmp/pwned')", "timestamp": 1.0}),
            ("rgb", "A" * 700_000),
            ("shell", "rm -rf /"),
            ("rgb", {"image": jpeg_b64(rgb), "timestamp": 5.0}),
            ("rgb", {"image": jpeg_b64(rgb), "timestamp": 4.0}),  # older than the previous frame
        ]
        asyncio.run(stream(receiver.url, bad))
        assert wait_for(lambda: sum(receiver.stats.dropped.values()) + sum(receiver.stats.accepted.values()) == len(bad))
        # The server still serves a good client afterwards.
        asyncio.run(stream(receiver.url, [("pose", {"transform": pose.reshape(-1).tolist(), "timestamp": 6.0})]))
        assert wait_for(lambda: receiver.stats.accepted["pose"] == 1)
        stats = receiver.stats
    assert stats.accepted["rgb"] == 1
    assert stats.dropped["malformed_rgb"] == 3
    assert stats.dropped["malformed_depth"] == 2
    assert stats.dropped["malformed_pose"] == 3
    assert stats.dropped["oversized_rgb"] == 1
    assert stats.dropped["unknown_event"] == 1
    assert stats.dropped["out_of_order"] == 1


def test_a_wrong_token_is_rejected(assembler):
    config = PhoneReceiverConfig(port=0, token="s3cret-token")
    with PhoneReceiver(config, assembler.streams) as receiver:
        for auth in (None, {"token": "wrong-token!"}):
            with pytest.raises(socketio.exceptions.ConnectionError):
                asyncio.run(stream(receiver.url, [("pose", {"transform": np.eye(4).reshape(-1).tolist()})], auth=auth))
        asyncio.run(stream(receiver.url, [("pose", {"transform": np.eye(4).reshape(-1).tolist(), "timestamp": 1.0})], auth={"token": "s3cret-token"}))
        assert wait_for(lambda: receiver.stats.accepted["pose"] == 1)
        assert receiver.stats.rejected_connections == 2


def test_network_binding_requires_a_token():
    with pytest.raises(ValueError, match="token is required to listen on '0.0.0.0'"):
        PhoneReceiverConfig(host="0.0.0.0")
    assert PhoneReceiverConfig(host="0.0.0.0", token="long-enough").host == "0.0.0.0"


def test_a_busy_port_names_the_fix(assembler):
    with PhoneReceiver(PhoneReceiverConfig(port=0), assembler.streams) as first:
        with pytest.raises(Exception, match="another recorder running"):
            PhoneReceiver(PhoneReceiverConfig(port=first.port), assembler.streams).start()


def test_a_retry_after_a_busy_port_listens_and_stops(assembler):
    import socket

    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    port = blocker.getsockname()[1]
    receiver = PhoneReceiver(PhoneReceiverConfig(port=port), assembler.streams)
    with pytest.raises(Exception, match="another recorder running"):
        receiver.start()
    blocker.close()
    receiver.start()  # the port is free now: the retry listens, it does not report the first failure
    try:
        asyncio.run(stream(receiver.url, [("pose", {"transform": np.eye(4).reshape(-1).tolist(), "timestamp": 1.0})]))
        assert wait_for(lambda: receiver.stats.accepted["pose"] == 1)
    finally:
        receiver.stop()
    with pytest.raises(ConnectionRefusedError):  # and stop() closed it
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()


def test_a_mirrored_pose_is_not_a_rigid_transform(assembler):
    receiver = PhoneReceiver(PhoneReceiverConfig(port=0), assembler.streams)
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])  # orthonormal, determinant -1: a left-handed frame
    assert not receiver.handle("pose", {"transform": mirror.reshape(-1).tolist(), "timestamp": 1.0})
    assert receiver.stats.dropped["malformed_pose"] == 1
    assert receiver.handle("pose", {"transform": np.eye(4).reshape(-1).tolist(), "timestamp": 1.0})


def test_a_jpeg_as_long_as_the_raw_pixels_is_decoded_as_a_jpeg():
    rgb, _, _ = frame(3)
    data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    padded = data + b"\0" * (H * W * 3 - len(data))  # bytes after the JPEG's end marker are ignored by decoders
    decoded, _ = decode_rgb({"image": base64.b64encode(padded).decode(), "timestamp": 1.0}, MessageLimits())
    assert np.abs(decoded.astype(int) - rgb.astype(int)).mean() < 3  # the picture, not its bytes read as pixels
    # raw pixels that start like a JPEG (a pixel of 255, 216, ...) stay raw pixels
    raw = rgb.copy()
    raw[0, 0] = [0xFF, 0xD8, 0xFF]
    decoded, _ = decode_rgb({"image": base64.b64encode(raw.tobytes()).decode(), "timestamp": 2.0}, MessageLimits())
    np.testing.assert_array_equal(decoded, raw)


def test_image_bombs_are_refused_from_the_header():
    png = cv2.imencode(".png", np.zeros((8, 8), dtype=np.uint8))[1].tobytes()
    forged = png[:16] + (50_000).to_bytes(4, "big") + (50_000).to_bytes(4, "big") + png[24:]
    assert encoded_image_size(forged) == (50_000, 50_000)
    receiver = PhoneReceiver(PhoneReceiverConfig(port=0), FrameAssembler().streams)
    assert not receiver.handle("rgb", base64.b64encode(forged).decode())
    assert receiver.stats.dropped["oversized_rgb"] == 1
