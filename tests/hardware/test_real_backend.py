"""RealUmiFtBackend end to end: the compliance loop drives fake ur_rtde + the fake WSG50 over a real socket."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from lerobot_umift.backends import RobotBackend, WrenchSamples
from lerobot_umift.control.loop import ComplianceLoop
from lerobot_umift.control.targets import ControlTargets
from lerobot_umift.hardware import UR5eError, WSG50Error
from lerobot_umift.hardware import wsg50_protocol as proto
from lerobot_umift.hardware.fake_wsg50 import FakeWSG50Server
from lerobot_umift.hardware.real_backend import RealBackendConfig, RealUmiFtBackend
from lerobot_umift.hardware.ur5e import UR5eConfig
from lerobot_umift.hardware.wsg50_client import WSG50Config

from .fake_rtde import FakeUR

TCP = (0.0, 0.0, 0.21, 0.0, 0.0, 0.0)


class SteadyWrenches:
    """360 Hz finger wrench samples on time.monotonic; the test sets what they read."""

    rate_hz = 360.0

    def __init__(self) -> None:
        self.left = np.zeros(6)
        self.right = np.zeros(6)
        self._last = time.monotonic()
        self._lock = threading.Lock()
        self.connected = False

    def connect(self) -> None:
        self.connected = True

    def disconnect(self) -> None:
        self.connected = False

    def read_new_wrenches(self) -> WrenchSamples:
        with self._lock:
            now = time.monotonic()
            n = int((now - self._last) * self.rate_hz)
            if n == 0:
                return WrenchSamples()
            self._last += n / self.rate_hz
            times = self._last - np.arange(n)[::-1] / self.rate_hz
            return WrenchSamples(times, np.tile(self.left, (n, 1)), np.tile(self.right, (n, 1)))


def rig_backend(robot: FakeUR, gripper_server: FakeWSG50Server, wrenches, gripper_timeout_s: float = 0.3, **overrides) -> RealUmiFtBackend:
    """The rig's backend on the fakes; ``overrides`` replace fields of its RealBackendConfig."""
    config = RealBackendConfig(
        arm=UR5eConfig(host="10.0.0.2", tcp_offset=TCP),
        gripper=WSG50Config(host=gripper_server.host, port=gripper_server.port, timeout_s=gripper_timeout_s),
        gripper_force_limit_n=40.0,
        home_gripper=True,
        **overrides,
    )
    return RealUmiFtBackend(config, wrenches, rtde_control_factory=robot.control_factory, rtde_receive_factory=robot.receive_factory)


@pytest.fixture()
def rig():
    robot = FakeUR()
    wrenches = SteadyWrenches()
    with FakeWSG50Server() as gripper_server:
        backend = rig_backend(robot, gripper_server, wrenches)
        yield backend, robot, gripper_server, wrenches
        backend.disconnect()


def targets_from(backend: RealUmiFtBackend, dx_m: float, width_m: float) -> ControlTargets:
    state = backend.read_state()
    reference = state.world_T_tcp.copy()
    reference[0, 3] += dx_m
    stiffness = np.diag([1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0])
    return ControlTargets(reference, reference, stiffness, width_m, 0.0)


def test_backend_satisfies_the_interface(rig):
    backend, *_ = rig
    assert isinstance(backend, RobotBackend)
    assert backend.control_period_s == 0.002


def test_compliance_loop_servos_the_arm_and_the_fingers(rig):
    backend, robot, gripper_server, wrenches = rig
    backend.connect()
    assert wrenches.connected
    assert gripper_server.fingers.force_limit_n == 40.0 and gripper_server.fingers.referenced
    start_width = backend.read_state().gripper_width_m
    assert start_width == pytest.approx(0.110)
    loop = ComplianceLoop(backend)
    loop.start()
    x0 = backend.read_state().world_T_tcp[0, 3]
    loop.set_targets(targets_from(backend, 0.01, 0.080))
    ticks = 250
    for _ in range(ticks):
        report = loop.tick()
        assert not report.stopped
    servo = robot.named("servoL")
    assert len(servo) == ticks
    assert all(call[4:] == (0.002, 0.1, 600.0) for call in servo)
    x = backend.read_state().world_T_tcp[0, 3]
    assert x == pytest.approx(x0 + 0.01, abs=5e-4)  # reached the 1 cm reference within 0.5 s
    # The grasp loop (30 Hz through the gripper thread) closed the fingers towards 80 mm.
    time.sleep(0.1)
    width = backend.read_state().gripper_width_m
    assert 0.079 < width < start_width - 0.005
    moves = gripper_server.commands(proto.CommandId.MOVE)
    assert len(moves) >= 5
    assert backend.timing.ticks == ticks
    assert backend.timing.achieved_rate_hz > 0


def test_safety_threshold_holds_the_arm_and_the_grasp(rig):
    backend, robot, gripper_server, wrenches = rig
    backend.connect()
    loop = ComplianceLoop(backend)
    loop.start()
    loop.set_targets(targets_from(backend, 0.01, 0.060))
    for _ in range(60):
        loop.tick()
    wrenches.left = np.array([0.0, 0.0, -30.0, 0.0, 0.0, 0.0])  # 30 N on the grasp axis > 25 N
    report = loop.tick()
    for _ in range(10):
        if report.stopped:
            break
        report = loop.tick()
    assert report.stopped and loop.stopped_by is not None
    servo_count = len(robot.named("servoL"))
    for _ in range(20):
        assert loop.tick().stopped
    assert len(robot.named("servoL")) == servo_count  # no motion commands while stopped
    assert robot.named("servoStop") == [("servoStop", 10.0)]  # one stop, not one per tick
    time.sleep(0.1)
    width = backend.read_state().gripper_width_m
    time.sleep(0.1)
    assert backend.read_state().gripper_width_m == pytest.approx(width)  # fingers stay where they are
    assert not gripper_server.fingers.motion_id


def test_gripper_loss_is_raised_not_swallowed(rig):
    backend, _, gripper_server, _ = rig
    backend.connect()
    gripper_server.inject("disconnect")
    deadline = time.monotonic() + 2.0
    with pytest.raises(WSG50Error, match="gripper thread stopped.*closed the connection"):
        while time.monotonic() < deadline:
            backend.read_state()
            time.sleep(0.01)


def test_a_stalled_gripper_thread_stops_the_loop_with_the_reading_age():
    with FakeWSG50Server() as gripper_server:
        # The client waits 2 s for a reply, so a silent gripper stalls the thread well past the 0.1 s limit.
        backend = rig_backend(FakeUR(), gripper_server, SteadyWrenches(), gripper_timeout_s=2.0, gripper_stale_after_s=0.1)
        backend.connect()
        try:
            backend.read_state()
            gripper_server.inject("silent")
            deadline = time.monotonic() + 1.5
            with pytest.raises(WSG50Error, match=r"reading is \d+\.\d+ s old \(limit 0\.1 s\): the gripper thread is stalled"):
                while time.monotonic() < deadline:
                    backend.read_state()
                    time.sleep(0.01)
        finally:
            backend.disconnect()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"gripper_rate_hz": 0.0}, "gripper_rate_hz must be positive"),
        ({"gripper_stale_after_s": 0.02}, r"gripper_stale_after_s must be longer than one gripper period \(0\.033 s\)"),
        ({"gripper_stale_after_s": float("nan")}, "gripper_stale_after_s must be longer"),
        ({"gripper_force_limit_n": 120.0}, r"gripper_force_limit_n must be in \(0, 80\.0\] N"),
        ({"timing": "wallclock"}, "timing must be one of"),
    ],
)
def test_bad_backend_config_names_the_field_and_its_range(overrides, message):
    with pytest.raises(ValueError, match=message):
        RealBackendConfig(**overrides)


def test_arm_failure_at_connect_releases_the_gripper(rig):
    backend, robot, gripper_server, _ = rig
    robot.refuse_connection = True
    with pytest.raises(UR5eError, match="cannot connect"):
        backend.connect()
    assert not backend.connected
    assert not backend.gripper.client.connected
    assert gripper_server.announced_disconnect


def test_disconnect_closes_everything_and_is_idempotent(rig):
    backend, robot, gripper_server, wrenches = rig
    backend.connect()
    backend.disconnect()
    backend.disconnect()
    assert [c[0] for c in robot.calls].count("stopScript") == 1
    assert gripper_server.announced_disconnect and not wrenches.connected


def test_rtde_timing_mode_uses_init_and_wait_period(rig):
    backend, robot, gripper_server, wrenches = rig
    config = RealBackendConfig(
        arm=backend.config.arm, gripper=backend.config.gripper, gripper_force_limit_n=40.0, timing="rtde"
    )
    other = RealUmiFtBackend(config, wrenches, rtde_control_factory=robot.control_factory, rtde_receive_factory=robot.receive_factory)
    backend.disconnect()
    other.connect()
    try:
        times = [other.wait_for_tick() for _ in range(10)]
        assert all(b - a >= 0.0019 for a, b in zip(times[1:], times[2:], strict=False))
        assert other.timing.ticks == 10
    finally:
        other.disconnect()


def wait_for(condition, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached in time"
        time.sleep(0.005)


def test_a_failed_arm_stop_still_stops_the_fingers_and_is_tried_again(rig):
    backend, robot, gripper_server, _ = rig
    backend.connect()
    backend.command_gripper_velocity(-0.030)  # closing at 30 mm/s
    wait_for(lambda: len(gripper_server.commands(proto.CommandId.MOVE)) >= 2)
    robot.servo_stop_error = "RTDE control script is not running!"
    with pytest.raises(RuntimeError, match="control script is not running"):
        backend.hold()
    moves_at_hold = len(gripper_server.commands(proto.CommandId.MOVE))
    width_at_hold = gripper_server.fingers.width_mm
    time.sleep(0.2)  # six gripper cycles: an unheld gripper would have sent six more moves
    assert len(gripper_server.commands(proto.CommandId.MOVE)) == moves_at_hold
    assert gripper_server.fingers.width_mm == pytest.approx(width_at_hold, abs=0.05)
    assert gripper_server.fingers.motion_id is None
    # The failed stop does not count as a hold: the next call sends both stops again.
    with pytest.raises(RuntimeError, match="control script is not running"):
        backend.hold()
    assert len(robot.named("servoStop")) == 2 and backend.holds == 0
    robot.servo_stop_error = None
    backend.hold()
    backend.hold()
    assert len(robot.named("servoStop")) == 3 and backend.holds == 1


def test_the_default_gripper_force_limit_is_below_the_grasp_axis_safety_limit():
    from lerobot_umift.control.safety import SafetyConfig

    assert RealBackendConfig().gripper_force_limit_n < SafetyConfig().grasp_axis_limit_n
    robot = FakeUR()
    with FakeWSG50Server() as gripper_server:
        config = RealBackendConfig(
            arm=UR5eConfig(host="10.0.0.2", tcp_offset=TCP),
            gripper=WSG50Config(host=gripper_server.host, port=gripper_server.port),
        )
        backend = RealUmiFtBackend(
            config,
            SteadyWrenches(),
            rtde_control_factory=robot.control_factory,
            rtde_receive_factory=robot.receive_factory,
        )
        backend.connect()
        try:
            assert gripper_server.fingers.force_limit_n == pytest.approx(20.0)
        finally:
            backend.disconnect()
