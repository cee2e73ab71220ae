"""The real UMI-FT robot behind :class:`~lerobot_umift.backends.RobotBackend`: UR5e + WSG50 + finger wrenches.

Clock: everything is on ``time.monotonic`` (the CoinFT reader stamps its samples with it too), so
the compliance loop's stale-sensor watchdog compares like with like. Timing: ``wait_for_tick``
sleeps to the next 2 ms deadline of a :class:`~.rate.RateLimiter` (``timing="monotonic"``) or
uses ur_rtde's ``initPeriod``/``waitPeriod`` (``timing="rtde"``); either way the achieved rate and
lateness are in :attr:`RealUmiFtBackend.timing`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from lerobot_umift.backends.interface import RobotState, WrenchSamples
from lerobot_umift.control.rate import RateLimiter
from lerobot_umift.hardware.shutdown import run_every_step
from lerobot_umift.hardware.ur5e import SdkFactory, UR5eArm, UR5eConfig
from lerobot_umift.hardware.wsg50_client import WSG50Client, WSG50Config
from lerobot_umift.hardware.wsg50_gripper import WSG50Gripper

logger = logging.getLogger(__name__)

TIMINGS = ("monotonic", "rtde")


@runtime_checkable
class FingerWrenchSource(Protocol):
    """Anything that yields the finger wrench samples (sensor frames, tared, ``time.monotonic`` stamps)."""

    def read_new_wrenches(self) -> WrenchSamples:
        """All samples since the previous call; possibly none. Never blocks."""


@dataclass(frozen=True)
class RealBackendConfig:
    """The real robot's parts.

    Args:
        arm: the UR5e (its ``frequency_hz`` sets the control period, SPEC 4: 500 Hz).
        gripper: the WSG50.
        gripper_rate_hz: the gripper thread's rate (SPEC 4: the grasp loop's 30 Hz).
        gripper_force_limit_n: force limit set on the WSG50 at connect (WSG50: up to 80 N). Default
            20 N, below SPEC 4's 25 N grasp-axis safety limit: in ``increment`` mode every closing
            command is a move past the object, so the first contact squeezes at this limit whatever
            the grasp-force loop asks, and a limit above the safety stop's would trip it on every
            grasp (and ``hold()`` keeps that squeeze). The authors' WSG driver defaults to 10 N.
        gripper_stale_after_s: a gripper reading older than this stops the loop (the gripper thread
            has stalled, so the grasp-force loop would act on an old width and force).
        home_gripper: reference the fingers at connect (needed once after power-up).
        timing: ``"monotonic"`` (our rate limiter) or ``"rtde"`` (ur_rtde initPeriod/waitPeriod).
    """

    arm: UR5eConfig = field(default_factory=UR5eConfig)
    gripper: WSG50Config = field(default_factory=WSG50Config)
    gripper_rate_hz: float = 30.0
    gripper_force_limit_n: float = 20.0
    gripper_stale_after_s: float = 0.5
    home_gripper: bool = False
    timing: str = "monotonic"

    def __post_init__(self) -> None:
        if not math.isfinite(self.gripper_rate_hz) or self.gripper_rate_hz <= 0:
            raise ValueError(f"RealBackendConfig.gripper_rate_hz must be positive, got {self.gripper_rate_hz}")
        if not 0 < self.gripper_force_limit_n <= self.gripper.force_limit_n:
            raise ValueError(
                f"RealBackendConfig.gripper_force_limit_n must be in (0, {self.gripper.force_limit_n}] N, got {self.gripper_force_limit_n}"
            )
        if not math.isfinite(self.gripper_stale_after_s) or self.gripper_stale_after_s <= 1.0 / self.gripper_rate_hz:
            raise ValueError(
                f"RealBackendConfig.gripper_stale_after_s must be longer than one gripper period ({1.0 / self.gripper_rate_hz:.3f} s), "
                f"got {self.gripper_stale_after_s}"
            )
        if self.timing not in TIMINGS:
            raise ValueError(f"RealBackendConfig.timing must be one of {TIMINGS}, got {self.timing!r}")


class RealUmiFtBackend:
    """UR5e arm + WSG50 gripper + a finger-wrench source, as one :class:`RobotBackend`."""

    waits_by_sleeping = True
    """:meth:`wait_for_tick` only sleeps to the next deadline: the control runner waits outside its tick lock."""

    def __init__(
        self,
        config: RealBackendConfig,
        wrench_source: FingerWrenchSource,
        *,
        rtde_control_factory: SdkFactory | None = None,
        rtde_receive_factory: SdkFactory | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not isinstance(wrench_source, FingerWrenchSource):
            raise TypeError(f"wrench_source must have read_new_wrenches() -> WrenchSamples, got {type(wrench_source).__name__}")
        self.config = config
        self.control_period_s = config.arm.period_s
        self.wrench_source = wrench_source
        self.arm = UR5eArm(config.arm, rtde_control_factory, rtde_receive_factory)
        self.gripper = WSG50Gripper(WSG50Client(config.gripper), rate_hz=config.gripper_rate_hz, stale_after_s=config.gripper_stale_after_s)
        self.timing = RateLimiter(self.control_period_s, clock=clock)
        self._clock = clock
        self._rtde_period_start: Any = None
        self._connected = False
        self._held = False
        self.holds = 0

    @property
    def connected(self) -> bool:
        """Whether :meth:`connect` succeeded and :meth:`disconnect` has not run since."""
        return self._connected

    def connect(self) -> None:
        """Gripper first (so a failure leaves the arm untouched), then the arm, then the wrench source; idempotent."""
        if self._connected:
            return
        client = self.gripper.client
        try:
            client.connect()
            client.set_force_limit(self.config.gripper_force_limit_n)
            if self.config.home_gripper:
                client.homing()
            self.gripper.start()
            self.arm.connect()
            connect_source = getattr(self.wrench_source, "connect", None)
            if callable(connect_source):
                connect_source()
        except BaseException:
            self._shutdown()
            raise
        self.timing.reset()
        self._rtde_period_start = None
        self._connected = True

    def disconnect(self) -> None:
        """Hold the arm, stop the fingers where they are, close everything; idempotent."""
        if not self._connected and not self.arm.connected and not self.gripper.client.connected:
            return
        self._connected = False
        self._shutdown()

    def _shutdown(self) -> None:
        try:
            if self.gripper.client.connected:
                self.gripper.hold()
        except Exception as error:
            logger.warning("WSG50 stop at disconnect failed: %s", error)
        self.gripper.stop()
        self.gripper.client.close()
        self.arm.disconnect()
        close_source = getattr(self.wrench_source, "disconnect", None)
        if callable(close_source):
            try:
                close_source()
            except Exception as error:
                logger.warning("wrench source disconnect failed: %s", error)

    def read_state(self) -> RobotState:
        """Measured TCP pose and joints (RTDE), the latest gripper width (30 Hz thread), stamped now."""
        reading = self.gripper.latest()
        return RobotState(
            time_s=self._clock(),
            world_T_tcp=self.arm.read_tcp_pose(),
            joint_positions_rad=self.arm.read_joint_positions(),
            gripper_width_m=reading.width_mm / 1000.0,
        )

    def read_new_wrenches(self) -> WrenchSamples:
        """The wrench source's new samples."""
        return self.wrench_source.read_new_wrenches()

    def command_tcp_pose(self, world_T_tcp) -> None:
        """servoL towards ``world_T_tcp`` (clipped to the safe box and speed limits); ends a :meth:`hold`."""
        if self._held:
            self.resume()
        self.arm.servo(world_T_tcp)

    def command_gripper_velocity(self, opening_speed_m_s: float) -> None:
        """Finger opening speed in m/s, sent by the gripper thread at its next cycle."""
        self.gripper.set_velocity(1000.0 * opening_speed_m_s)

    def hold(self) -> None:
        """servoStop the arm and stop the fingers where they are, keeping any grasp.

        Idempotent: the compliance loop calls it on every tick while stopped, and only the first
        call of a stop sends anything. The next :meth:`command_tcp_pose` (the loop re-armed) ends it.
        Both stops are attempted whatever the other raises (a failed servoStop must not leave the
        fingers closing); the first error is raised, and the stop counts as sent only when both
        went out, so the next call tries again.
        """
        if self._held:
            return
        run_every_step((("UR5e servoStop", self.arm.hold), ("WSG50 stop", self.gripper.hold)))
        self._held = True
        self.holds += 1

    def resume(self) -> None:
        """End a :meth:`hold`: gripper velocity commands are accepted again, the arm follows the next target."""
        self._held = False
        self.gripper.release_hold()

    def wait_for_tick(self) -> float:
        """Sleep to the next control deadline and return the time (``time.monotonic``)."""
        if self.config.timing == "rtde":
            if self._rtde_period_start is not None:
                self.arm.wait_period(self._rtde_period_start)
            self._rtde_period_start = self.arm.init_period()
            now = self._clock()
            self.timing.mark(now)
            return now
        return self.timing.wait()
