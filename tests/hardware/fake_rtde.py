"""A fake of the ur_rtde SDK (the hardware boundary): records every call, tracks servo targets ideally."""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass
class FakeUR:
    """State shared by the fake control and receive interfaces of one robot."""

    tcp_pose: list[float] = field(default_factory=lambda: [0.4, 0.0, 0.3, 3.14159, 0.0, 0.0])
    q: list[float] = field(default_factory=lambda: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    calls: list[tuple] = field(default_factory=list)
    protective_stop: bool = False
    refuse_connection: bool = False
    servo_stop_error: str | None = None  # servoStop raises RuntimeError(this), as ur_rtde does when the link is lost

    def control_factory(self, host: str, frequency_hz: float) -> FakeRTDEControl:
        if self.refuse_connection:
            raise RuntimeError("One of the RTDE input registers are already in use!")
        self.calls.append(("RTDEControlInterface", host, frequency_hz))
        return FakeRTDEControl(self, frequency_hz)

    def receive_factory(self, host: str, frequency_hz: float) -> FakeRTDEReceive:
        self.calls.append(("RTDEReceiveInterface", host, frequency_hz))
        return FakeRTDEReceive(self)

    def named(self, name: str) -> list[tuple]:
        return [c for c in self.calls if c[0] == name]


class FakeRTDEControl:
    def __init__(self, robot: FakeUR, frequency_hz: float) -> None:
        self.robot = robot
        self.period_s = 1.0 / frequency_hz

    def setTcp(self, tcp_offset):  # noqa: N802 - the SDK's name
        self.robot.calls.append(("setTcp", list(tcp_offset)))
        return True

    def servoL(self, pose, speed, acceleration, time_s, lookahead_time, gain):  # noqa: N802
        self.robot.calls.append(("servoL", list(pose), speed, acceleration, time_s, lookahead_time, gain))
        if self.robot.protective_stop:
            return False
        self.robot.tcp_pose = list(pose)
        return True

    def servoStop(self, a=10.0):  # noqa: N802
        self.robot.calls.append(("servoStop", a))
        if self.robot.servo_stop_error is not None:
            raise RuntimeError(self.robot.servo_stop_error)
        return True

    def initPeriod(self):  # noqa: N802
        return time.monotonic()

    def waitPeriod(self, t_cycle_start):  # noqa: N802
        remaining = t_cycle_start + self.period_s - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)

    def stopScript(self):  # noqa: N802
        self.robot.calls.append(("stopScript",))

    def disconnect(self):
        self.robot.calls.append(("control.disconnect",))


class FakeRTDEReceive:
    def __init__(self, robot: FakeUR) -> None:
        self.robot = robot

    def getActualTCPPose(self):  # noqa: N802
        return list(self.robot.tcp_pose)

    def getActualQ(self):  # noqa: N802
        return list(self.robot.q)

    def disconnect(self):
        self.robot.calls.append(("receive.disconnect",))
