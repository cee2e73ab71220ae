"""WSG50Gripper's 30 Hz thread against the fake gripper on a real socket: hold() is the last word."""

from __future__ import annotations

import logging
import struct
import threading
import time

from lerobot_umift.hardware import WSG50Error
from lerobot_umift.hardware import wsg50_protocol as proto
from lerobot_umift.hardware.fake_wsg50 import FakeFingers, FakeWSG50Server
from lerobot_umift.hardware.wsg50_client import WSG50Client, WSG50Config
from lerobot_umift.hardware.wsg50_gripper import WSG50Gripper


def wait_for(condition, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached in time"
        time.sleep(0.005)


def test_no_finger_move_goes_out_after_hold_returns():
    with FakeWSG50Server(fingers=FakeFingers(referenced=True)) as server:
        client = WSG50Client(WSG50Config(host=server.host, port=server.port, timeout_s=0.5))
        client.connect()
        gripper = WSG50Gripper(client)
        # Widen the gap between the thread reading the velocity and sending it (the real client
        # still sends it): hold() lands exactly there, which a 30 Hz thread hits only by chance.
        send_velocity = client.set_velocity
        in_gap, hold_returned = threading.Event(), threading.Event()

        def slow_send(opening_speed_mm_s, width_mm=None):
            if threading.current_thread().name == "wsg50-30hz" and opening_speed_mm_s != 0.0 and not in_gap.is_set():
                in_gap.set()
                hold_returned.wait(0.3)
            return send_velocity(opening_speed_mm_s, width_mm)

        client.set_velocity = slow_send
        gripper.start()
        try:
            gripper.set_velocity(-100.0)
            assert in_gap.wait(2.0)
            gripper.hold()
            moves_at_hold = len(server.commands(proto.CommandId.MOVE))
            hold_returned.set()
            time.sleep(0.15)  # the thread's next cycles
            assert len(server.commands(proto.CommandId.MOVE)) == moves_at_hold
            assert server.fingers.motion_id is None
        finally:
            gripper.stop()
            client.close()


def script_gripper(server: FakeWSG50Server) -> WSG50Gripper:
    client = WSG50Client(WSG50Config(host=server.host, port=server.port, timeout_s=0.1, velocity_mode="script"))
    client.connect()
    return WSG50Gripper(client)


def script_speed_mm_s(packet: proto.Packet) -> float:
    return struct.unpack("<Bff", packet.payload)[2]


def thread_failed(gripper: WSG50Gripper) -> bool:
    try:
        gripper.latest()
    except WSG50Error as error:
        return "gripper thread stopped" in str(error)
    return False


def close_then_lose_a_reply(gripper: WSG50Gripper, server: FakeWSG50Server) -> None:
    """Start closing at a script speed, then lose one reply: the thread stops on a timeout, the socket stays open."""
    gripper.start()
    gripper.set_velocity(-20.0)
    wait_for(lambda: server.fingers.motion_id is not None)
    server.inject("silent")
    wait_for(lambda: thread_failed(gripper))


def test_hold_after_the_thread_failed_still_stops_a_script_speed():
    with FakeWSG50Server(script_loaded=True, fingers=FakeFingers(width_mm=100.0, referenced=True)) as server:
        gripper = script_gripper(server)
        try:
            close_then_lose_a_reply(gripper, server)
            assert gripper.client.connected
            sent_before = len(server.commands(proto.SCRIPT_SPEED_ID))
            gripper.hold()
            speeds = [script_speed_mm_s(p) for p in server.commands(proto.SCRIPT_SPEED_ID)]
            assert len(speeds) == sent_before + 1 and speeds[-1] == 0.0
            assert server.fingers.motion_id is None
        finally:
            gripper.stop()
            gripper.client.close()


def test_a_failed_stop_after_the_thread_failed_is_logged(caplog):
    with FakeWSG50Server(script_loaded=True, fingers=FakeFingers(width_mm=100.0, referenced=True)) as server:
        gripper = script_gripper(server)
        try:
            close_then_lose_a_reply(gripper, server)
            server.inject("silent")  # the stop's reply is lost too
            with caplog.at_level(logging.ERROR, logger="lerobot_umift.hardware.wsg50_gripper"):
                gripper.hold()  # the thread's error is what the caller gets, at its next read
            assert len(server.commands(proto.SCRIPT_SPEED_ID)) >= 2
            assert any(
                "WSG50 stop on hold failed" in r.getMessage() and "did not answer" in r.getMessage()
                for r in caplog.records
            )
        finally:
            gripper.stop()
            gripper.client.close()
