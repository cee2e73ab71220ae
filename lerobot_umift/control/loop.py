"""The compliance loop: 500 Hz admittance + 30 Hz grasp force + safety, against any :class:`RobotBackend`.

One tick: read the new finger wrenches, check every sample against the safety thresholds, fuse
the latest pair at the TCP, step the admittance towards the virtual target, send the servo
command; every ``grasp_period_ticks`` ticks also run the grasp-force loop. A safety event or a
stale sensor stops motion in that same tick (``backend.hold()``) and the loop stays stopped
until :meth:`ComplianceLoop.clear_stop`; it is reported in the tick's :class:`TickReport`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lerobot_umift.backends.interface import RobotBackend
from lerobot_umift.control.admittance import AdmittanceConfig, AdmittanceController
from lerobot_umift.control.errors import ControlInputError
from lerobot_umift.control.fingers import FingerGeometry, WrenchFusion
from lerobot_umift.control.grasp import GraspForceConfig, GraspForceController
from lerobot_umift.control.safety import SafetyConfig, SafetyEvent, SafetyMonitor
from lerobot_umift.control.stiffness import STIFF_ROTATION_NM_PER_RAD, STIFF_TRANSLATION_N_PER_M
from lerobot_umift.control.targets import ControlTargets

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ComplianceLoopConfig:
    """Everything the loop needs besides the backend.

    Args:
        admittance, grasp, safety, geometry: the parts' own configs (SPEC 4 defaults).
        stale_wrench_timeout_s: no finger wrench sample for this long stops motion (20 ms).
        wrench_history_samples: how many consumed wrench samples the loop keeps for the policy's
            force window (32 samples at stride 4 need 125).
    """

    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    grasp: GraspForceConfig = field(default_factory=GraspForceConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    geometry: FingerGeometry = field(default_factory=FingerGeometry)
    stale_wrench_timeout_s: float = 0.02
    wrench_history_samples: int = 512

    def __post_init__(self) -> None:
        if not math.isfinite(self.stale_wrench_timeout_s) or self.stale_wrench_timeout_s <= 0:
            raise ValueError(f"ComplianceLoopConfig.stale_wrench_timeout_s must be positive, got {self.stale_wrench_timeout_s}")
        if self.safety.grasp_axis_index != self.geometry.grasp_axis_index:
            raise ValueError(
                f"ComplianceLoopConfig: safety.grasp_axis_index ({self.safety.grasp_axis_index}) differs from "
                f"geometry.grasp_axis_index ({self.geometry.grasp_axis_index}): the grasp-axis limit would land on "
                "another axis; set both to the sensors' grasp axis"
            )

    @property
    def grasp_period_ticks(self) -> int:
        """Admittance ticks per grasp-force tick (500 Hz / 30 Hz -> 17)."""
        return max(1, round(1.0 / (self.grasp.rate_hz * self.admittance.dt_s)))


@dataclass
class TickReport:
    """What happened in one tick."""

    time_s: float
    world_T_command: np.ndarray
    wrench_tcp: np.ndarray
    grasp_force_n: float
    safety_event: SafetyEvent | None = None
    stopped: bool = False


REFUSAL_LOG_EVERY_TICKS = 500
"""A stretch of refused admittance inputs is logged at its first tick and then once a second (at 500 Hz)."""


@dataclass
class LoopTiming:
    """Achieved rate and lateness of the ticks, on the backend's clock."""

    ticks: int = 0
    first_time_s: float | None = None
    last_time_s: float | None = None
    worst_lateness_s: float = 0.0

    def record(self, time_s: float, period_s: float) -> None:
        """Add one tick time."""
        if self.last_time_s is not None:
            self.worst_lateness_s = max(self.worst_lateness_s, time_s - self.last_time_s - period_s)
        if self.first_time_s is None:
            self.first_time_s = time_s
        self.last_time_s = time_s
        self.ticks += 1

    @property
    def achieved_rate_hz(self) -> float:
        """Ticks per second over the recorded span (nan with fewer than two ticks)."""
        if self.ticks < 2 or self.last_time_s == self.first_time_s:
            return math.nan
        return (self.ticks - 1) / (self.last_time_s - self.first_time_s)


class ComplianceLoop:
    """Drives one backend; call :meth:`start`, then :meth:`set_targets` and :meth:`tick` repeatedly."""

    def __init__(self, backend: RobotBackend, config: ComplianceLoopConfig | None = None) -> None:
        self.backend = backend
        self.config = config or ComplianceLoopConfig()
        self.admittance = AdmittanceController(self.config.admittance)
        self.grasp = GraspForceController(self.config.grasp)
        self.safety = SafetyMonitor(self.config.safety)
        self._fusion = WrenchFusion(self.config.geometry)
        self.timing = LoopTiming()
        self.targets: ControlTargets | None = None
        self._wrench_left = np.zeros(6)
        self._wrench_right = np.zeros(6)
        self._last_wrench_time_s: float | None = None
        self._grasp_target_over_limit = False
        self._tick_index = 0
        self.refused_admittance_ticks = 0  # consecutive ticks whose admittance input was refused (held)
        self._stopped_by: SafetyEvent | None = None
        self._grasp_force_n = 0.0
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=self.config.wrench_history_samples)

    @property
    def stopped_by(self) -> SafetyEvent | None:
        """The event that stopped motion, if any."""
        return self._stopped_by

    def wrench_history(self) -> tuple[np.ndarray, np.ndarray]:
        """The samples the loop consumed most recently: times (N,) and left+right wrenches (N, 12), oldest first."""
        if not self._history:
            return np.zeros(0), np.zeros((0, 12))
        times, values = zip(*list(self._history))
        return np.asarray(times), np.asarray(values)

    def start(self) -> None:
        """Begin at the robot's current pose, holding it stiffly until the first targets arrive.

        The wrench history and the grasp schedule start afresh. A safety stop stays latched until
        :meth:`clear_stop`: restarting does not re-arm a stopped loop.
        """
        state = self.backend.read_state()
        self._history.clear()
        self._tick_index = 0
        self._grasp_target_over_limit = False
        self.admittance.reset(state.world_T_tcp)
        stiff = np.diag([STIFF_TRANSLATION_N_PER_M] * 3 + [STIFF_ROTATION_NM_PER_RAD] * 3)
        self.targets = ControlTargets(state.world_T_tcp.copy(), state.world_T_tcp.copy(), stiff, state.gripper_width_m, 0.0)
        self._last_wrench_time_s = state.time_s
        self.timing = LoopTiming()

    def set_targets(self, targets: ControlTargets) -> None:
        """Track ``targets`` from the next tick on (they are held until replaced).

        A grasp-force target at or above the grasp-axis safety limit would close the fingers until
        the limit stops the arm: that is said once (per stretch of such targets), not left to the stop.
        """
        limit = self.config.safety.grasp_axis_limit_n
        over = targets.grasp_force_n >= limit
        if over and not self._grasp_target_over_limit:
            logger.warning(
                "grasp-force target %.1f N is at or above the %.0f N grasp-axis safety limit: the squeeze will stop the "
                "arm (raise the limit for this task, or check the policy's force output)", targets.grasp_force_n, limit
            )
        self._grasp_target_over_limit = over
        self.targets = targets

    def clear_stop(self) -> None:
        """Re-arm after a safety stop, resuming from the robot's current pose."""
        self._stopped_by = None
        self.safety.clear()
        self.start()

    def _stop(self, event: SafetyEvent) -> None:
        if self._stopped_by is None:
            logger.error("safety stop: %s", event.describe())
            self._stopped_by = event
        self.backend.hold()

    def tick(self) -> TickReport:
        """Run one control tick, then wait for the next one."""
        return self.await_next_tick(self.command_tick())

    def await_next_tick(self, commanded: TickReport) -> TickReport:
        """Wait for the next tick (:meth:`RobotBackend.wait_for_tick`) after :meth:`command_tick`; the report with its time."""
        time_s = self.backend.wait_for_tick()
        self.timing.record(time_s, self.config.admittance.dt_s)
        return dataclasses.replace(commanded, time_s=time_s)

    def command_tick(self) -> TickReport:
        """The tick's work before its wait: read the sensors, check safety, command the arm and (at the grasp
        rate) the fingers. Its report's time is NaN until :meth:`await_next_tick` sets it."""
        if self.targets is None:
            raise RuntimeError("ComplianceLoop.tick() before start(): call start() once the backend is connected")
        state = self.backend.read_state()
        samples = self.backend.read_new_wrenches()
        event: SafetyEvent | None = None
        for i in range(len(samples)):
            event = self.safety.check(samples.left[i], samples.right[i], float(samples.time_s[i]))
            if event is not None:
                break
        for i in range(len(samples)):
            self._history.append((float(samples.time_s[i]), np.concatenate((samples.left[i], samples.right[i]))))
        if len(samples):
            self._wrench_left = samples.left[-1]
            self._wrench_right = samples.right[-1]
            self._last_wrench_time_s = float(samples.time_s[-1])
        elif self._last_wrench_time_s is not None and state.time_s - self._last_wrench_time_s > self.config.stale_wrench_timeout_s:
            age_ms = 1000 * (state.time_s - self._last_wrench_time_s)
            event = SafetyEvent("both", f"stale ({age_ms:.0f} ms without a wrench sample)", math.nan, self.config.stale_wrench_timeout_s, state.time_s)

        geometry = self.config.geometry
        wrench_tcp = self._fusion(self._wrench_left, self._wrench_right, state.gripper_width_m)
        self._grasp_force_n = float(geometry.grasp_force_n(self._wrench_left, self._wrench_right))
        if event is not None:
            self._stop(event)
        if self._stopped_by is not None:
            self.backend.hold()
            return TickReport(math.nan, self.admittance.world_T_command, wrench_tcp, self._grasp_force_n, event, stopped=True)

        world_R_tcp = state.world_T_tcp[:3, :3]
        wrench_world = np.concatenate([world_R_tcp @ wrench_tcp[:3], world_R_tcp @ wrench_tcp[3:]])
        try:
            command = self.admittance.step(self.targets.world_T_virtual, self.targets.stiffness_world, wrench_world)
        except ControlInputError as error:
            self.refused_admittance_ticks += 1
            if self.refused_admittance_ticks == 1 or self.refused_admittance_ticks % REFUSAL_LOG_EVERY_TICKS == 0:
                logger.warning("admittance input refused (%d ticks in a row), holding the previous command: %s",
                               self.refused_admittance_ticks, error)
            command = self.admittance.world_T_command
        else:
            if self.refused_admittance_ticks:
                logger.warning("admittance input accepted again after %d refused ticks", self.refused_admittance_ticks)
            self.refused_admittance_ticks = 0
        self.backend.command_tcp_pose(command)

        if self._tick_index % self.config.grasp_period_ticks == 0:
            try:
                speed_mm_s = self.grasp.velocity_mm_s(
                    1000.0 * self.targets.gripper_width_m, 1000.0 * state.gripper_width_m, self.targets.grasp_force_n, self._grasp_force_n
                )
            except ControlInputError as error:
                logger.warning("grasp input refused: %s", error)
                speed_mm_s = 0.0
            self.backend.command_gripper_velocity(speed_mm_s / 1000.0)
        self._tick_index += 1
        return TickReport(math.nan, command, wrench_tcp, self._grasp_force_n)
