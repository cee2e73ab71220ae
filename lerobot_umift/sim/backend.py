"""The MuJoCo robot backend: the same :class:`RobotBackend` interface as the UR5e + WSG50 + CoinFT hardware.

Arm: every tick one damped least-squares step from the measured joints towards the commanded
TCP pose becomes the joint servo target, so the servos pull the TCP towards the command like a
stiff Cartesian spring (the UR5e's servoL). Gripper: the velocity command integrates a width
target for force-limited finger servos (WSG50 velocity mode: the fingers stall on an object and
squeeze with the force the target lead implies, up to the force limit).

Finger wrenches: MuJoCo's ``force``/``torque`` sensors give the interaction between the pad and
its finger, in the CoinFT site frame, as the force the pad exerts on the finger, which at rest
equals the EXTERNAL wrench on the pad (the object pushing the pad). Readings are sampled at
the CoinFT rate (360 Hz) on the sim clock, tared at rest after reset, with optional Gaussian
noise and latency (SPEC 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lerobot_umift.backends.interface import RobotState, WrenchSamples
from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.features import WRENCH_SAMPLE_RATE_HZ
from lerobot_umift.sim.ik import IKError, TcpJacobian, dls_gain, servo_error, solve_ik
from lerobot_umift.sim.robot_model import WSG50_STROKE_M
from lerobot_umift.sim.simulation import PhysicsDivergedError, Simulation

# CoinFT accuracy of the calibrated finger (SPEC 2), used as per-axis noise std when noise is on.
COINFT_NOISE_STD = (0.18, 0.15, 0.58, 0.159, 0.231, 0.017)
# MuJoCo's sensor reports the force the finger exerts on the pad; the external wrench on the pad at
# rest is its negative (checked by tests/sim/test_backend.py pressing a pad on a box).
_SENSOR_TO_EXTERNAL_SIGN = -1.0
# The full finite-state check costs ~10 us; MuJoCo's own bad-acceleration warning is read every tick.
_FINITE_CHECK_PERIOD_TICKS = 10
# The DLS gain J^T (J J^T + l^2 I)^-1 is refreshed every 10 ms; the arm moves < 1 cm in that time,
# so the stale Jacobian only changes how fast, not where, the servo converges.
_JACOBIAN_PERIOD_TICKS = 5
# Readable samples kept for observation windows (32 x stride 4 = 125 needed), independent of
# read_new_wrenches(), which the compliance loop consumes.
_HISTORY_SAMPLES = 256
_MAX_UNREAD_SAMPLES = 4096


@dataclass(frozen=True)
class SimSensorConfig:
    """The simulated CoinFT pair.

    Args:
        sample_rate_hz: wrench sampling rate on the sim clock (CoinFT about 360 Hz).
        noise_std: per-axis Gaussian noise std [fx, fy, fz (N), tx, ty, tz (N·m)]; zeros = ideal.
        latency_s: delay before a sample becomes readable (USB + filtering).
        tare_duration_s: length of the at-rest window averaged for the tare after each reset.
    """

    sample_rate_hz: float = WRENCH_SAMPLE_RATE_HZ
    noise_std: tuple[float, ...] = (0.0,) * 6
    latency_s: float = 0.0
    tare_duration_s: float = 0.02

    def __post_init__(self) -> None:
        if not math.isfinite(self.sample_rate_hz) or self.sample_rate_hz <= 0:
            raise ValueError(f"SimSensorConfig.sample_rate_hz must be positive, got {self.sample_rate_hz}")
        if len(self.noise_std) != 6 or any((not math.isfinite(v)) or v < 0 for v in self.noise_std):
            raise ValueError(f"SimSensorConfig.noise_std needs 6 values >= 0, got {self.noise_std}")
        if not math.isfinite(self.latency_s) or self.latency_s < 0:
            raise ValueError(f"SimSensorConfig.latency_s must be >= 0, got {self.latency_s}")
        if not math.isfinite(self.tare_duration_s) or self.tare_duration_s < 0:
            raise ValueError(f"SimSensorConfig.tare_duration_s must be >= 0, got {self.tare_duration_s}")

    @classmethod
    def coinft_like(cls, latency_s: float = 0.003) -> SimSensorConfig:
        """Noise at the paper's calibration accuracy (SPEC 2) and a few ms of latency."""
        return cls(noise_std=COINFT_NOISE_STD, latency_s=latency_s)


@dataclass(frozen=True)
class MujocoBackendConfig:
    """Servo-side settings of the simulated arm.

    Args:
        sensors: the CoinFT simulation.
        ik_damping: DLS damping (m / rad) near singularities.
        max_joint_lead_rad: largest joint target lead per tick (keeps a far command from
            slamming the servos; 0.05 rad at 500 Hz is 25 rad/s).
    """

    sensors: SimSensorConfig = field(default_factory=SimSensorConfig)
    ik_damping: float = 0.02
    max_joint_lead_rad: float = 0.05

    def __post_init__(self) -> None:
        for name in ("ik_damping", "max_joint_lead_rad"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"MujocoBackendConfig.{name} must be positive, got {value}")


class MujocoBackend:
    """:class:`lerobot_umift.backends.interface.RobotBackend` on a :class:`Simulation`."""

    def __init__(self, sim: Simulation, config: MujocoBackendConfig | None = None, seed: int | None = None) -> None:
        self.sim = sim
        self.config = config or MujocoBackendConfig()
        self.control_period_s = sim.timestep_s
        self.finger_geometry = FingerGeometry()
        self._jacobian = TcpJacobian(sim.model, sim.tcp_site_id, sim.arm_dof_indices)
        self._rng = np.random.default_rng(seed)
        finger_kp = float(sim.model.actuator_gainprm[sim.finger_actuator_ids[0], 0])
        self._max_lead_m = float(sim.robot_config.max_finger_force_n) / finger_kp
        self._sample_period_s = 1.0 / self.config.sensors.sample_rate_hz
        self._connected = False
        self._bind_views()
        self._dls_gain: np.ndarray | None = None
        self._reset_buffers()

    # ---- lifecycle ----
    def connect(self) -> None:
        """Nothing to open; marks the backend usable."""
        self._connected = True

    def disconnect(self) -> None:
        """Hold position; the simulation stays inspectable."""
        self.hold()
        self._connected = False

    def _reset_buffers(self) -> None:
        # The tick count sets when the servo Jacobian is recomputed: counted from each reset, so an episode
        # does not depend on where the one before it stopped (a safety stop ends it mid-step).
        self._ticks = 0
        self._world_T_command: np.ndarray | None = None
        self._world_T_hold: np.ndarray | None = None
        self._opening_speed_m_s = 0.0
        self._half_width_target_m = float(self.sim.data.qpos[self.sim.finger_qpos_indices].mean())
        self._tare = np.zeros(12)
        self._next_sample_time_s = self.sim.time_s
        self._pending_times: list[float] = []
        self._pending: list[np.ndarray] = []
        self._ready_times: list[float] = []
        self._ready: list[np.ndarray] = []
        self._last_wrench = np.zeros(12)
        self._history = np.zeros((_HISTORY_SAMPLES, 12))
        self._history_times = np.full(_HISTORY_SAMPLES, -np.inf)
        self._history_count = 0

    def reset(self, arm_qpos: np.ndarray, width_m: float, settle_s: float = 0.05) -> None:
        """Put the arm at ``arm_qpos`` with the gripper at ``width_m``, at rest; settle, then tare the sensors."""
        sim = self.sim
        data = sim.data
        data.qpos[sim.arm_qpos_indices] = arm_qpos
        half = min(max(0.5 * width_m, 0.0), WSG50_STROKE_M / 2)
        data.qpos[sim.finger_qpos_indices] = half
        data.qvel[:] = 0.0
        data.ctrl[sim.arm_actuator_ids] = arm_qpos
        data.ctrl[sim.finger_actuator_ids] = half
        sim.forward()
        self._reset_buffers()
        self._dls_gain = None
        self._half_width_target_m = half
        self._world_T_command = self.tcp_pose()
        tare_samples = []
        for _ in range(max(1, round(settle_s / self.control_period_s))):
            self.wait_for_tick()
            tare_samples.append(self._raw_wrench())
        count = max(1, round(self.config.sensors.tare_duration_s / self.control_period_s))
        self._tare = np.mean(tare_samples[-count:], axis=0)
        self._pending_times, self._pending, self._ready_times, self._ready = [], [], [], []
        self._last_wrench = np.zeros(12)
        self._history_count = 0

    def solve_arm_ik(self, world_T_tcp: np.ndarray, qpos_init: np.ndarray) -> np.ndarray:
        """Joint angles for a TCP pose (start configurations); raises :class:`IKError`."""
        sim = self.sim
        return solve_ik(
            sim.model, world_T_tcp, qpos_init, sim.arm_qpos_indices, sim.arm_dof_indices, sim.tcp_site_id, sim.joint_limits
        )

    # ---- reads ----
    def tcp_pose(self) -> np.ndarray:
        """The measured ``world_T_tcp``."""
        data = self.sim.data
        out = np.eye(4)
        out[:3, :3] = data.site_xmat[self.sim.tcp_site_id].reshape(3, 3)
        out[:3, 3] = data.site_xpos[self.sim.tcp_site_id]
        return out

    def gripper_width_m(self) -> float:
        """Distance between the two pad faces (finger stroke plus the fingertips' deflection)."""
        qpos = self.sim.data.qpos
        fingers = qpos[self.sim.finger_qpos_indices]
        pads = qpos[self.sim.pad_y_qpos_indices]
        return float(fingers[0] + fingers[1] + pads[0] - pads[1])

    def read_state(self) -> RobotState:
        """The latest TCP pose, joints and gripper width."""
        data = self.sim.data
        return RobotState(
            time_s=self.sim.time_s,
            world_T_tcp=self.tcp_pose(),
            joint_positions_rad=data.qpos[self.sim.arm_qpos_indices].copy(),
            gripper_width_m=self.gripper_width_m(),
        )

    def read_new_wrenches(self) -> WrenchSamples:
        """All wrench samples that became readable since the previous call (sensor frames, tared)."""
        if not self._ready:
            return WrenchSamples()
        samples = np.array(self._ready)
        out = WrenchSamples(time_s=np.array(self._ready_times), left=samples[:, :6], right=samples[:, 6:])
        self._ready_times, self._ready = [], []
        return out

    def wrench_history(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """The last ``count`` readable samples since the reset (fewer if not yet that many): ``(times (n,), wrenches (n, 12))``."""
        n = min(count, self._history_count, _HISTORY_SAMPLES)
        index = (np.arange(self._history_count - n, self._history_count)) % _HISTORY_SAMPLES
        return self._history_times[index].copy(), self._history[index].copy()

    def latest_wrench(self) -> np.ndarray:
        """The most recent (left 6, right 6) sample, tared; for observations between reads."""
        return self._last_wrench.copy()

    # ---- commands ----
    def command_tcp_pose(self, world_T_tcp: np.ndarray) -> None:
        """Servo target for the next tick (servoL)."""
        pose = np.asarray(world_T_tcp, dtype=float)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"command_tcp_pose needs a finite 4x4 transform, got shape {pose.shape}")
        self._world_T_command = pose
        self._world_T_hold = None

    def command_gripper_velocity(self, opening_speed_m_s: float) -> None:
        """Finger opening speed (positive opens, negative closes)."""
        if not math.isfinite(opening_speed_m_s):
            raise ValueError(f"gripper velocity must be finite, got {opening_speed_m_s}")
        self._opening_speed_m_s = float(opening_speed_m_s)

    def hold(self) -> None:
        """Stop the arm where it is now and keep the gripper's grasp (the finger targets stay)."""
        if self._world_T_hold is None:
            self._world_T_hold = self.tcp_pose()
        self._opening_speed_m_s = 0.0

    # ---- time ----
    def _bind_views(self) -> None:
        """Views into MjData rows used every tick (MuJoCo never reallocates them)."""
        sim = self.sim
        data = sim.data

        def index(ids: np.ndarray):
            ids = np.asarray(ids)
            contiguous = len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids)))
            return slice(int(ids[0]), int(ids[0]) + len(ids)) if contiguous else ids

        self._arm_q = index(sim.arm_qpos_indices)
        self._arm_u = index(sim.arm_actuator_ids)
        self._finger_u = index(sim.finger_actuator_ids)
        self._tcp_position = data.site_xpos[sim.tcp_site_id]
        self._tcp_rotation = data.site_xmat[sim.tcp_site_id].reshape(3, 3)
        self._joint_low = sim.joint_limits[:, 0].copy()
        self._joint_high = sim.joint_limits[:, 1].copy()

    def wait_for_tick(self) -> float:
        """Apply the servo targets, step the physics by one control period, sample the sensors."""
        sim = self.sim
        data = sim.data
        target = self._world_T_hold if self._world_T_hold is not None else self._world_T_command
        if target is not None:
            error = servo_error(target, self._tcp_position, self._tcp_rotation)
            if self._ticks % _JACOBIAN_PERIOD_TICKS == 0 or self._dls_gain is None:
                self._dls_gain = dls_gain(self._jacobian.compute(data), self.config.ik_damping)
            step = self._dls_gain @ error
            largest = float(np.abs(step).max())
            if largest > self.config.max_joint_lead_rad:
                step *= self.config.max_joint_lead_rad / largest
            data.ctrl[self._arm_u] = np.minimum(np.maximum(data.qpos[self._arm_q] + step, self._joint_low), self._joint_high)
        fingers = data.qpos[sim.finger_qpos_indices]
        half = 0.5 * float(fingers[0] + fingers[1])
        lead = self._max_lead_m
        self._half_width_target_m = min(
            max(self._half_width_target_m + 0.5 * self._opening_speed_m_s * self.control_period_s, half - lead, 0.0),
            half + lead,
            WSG50_STROKE_M / 2,
        )
        data.ctrl[self._finger_u] = self._half_width_target_m
        sim.step()
        self._ticks += 1
        if self._ticks % _FINITE_CHECK_PERIOD_TICKS == 0 or data.warning[sim.bad_acceleration_warning].number > 0:
            sim.check_finite()
        now = float(data.time)
        if now + 1e-9 >= self._next_sample_time_s or self._pending_times:
            self._sample_sensors(now)
        return now

    def _raw_wrench(self) -> np.ndarray:
        return _SENSOR_TO_EXTERNAL_SIGN * self.sim.data.sensordata[self.sim.wrench_sensor_adr]

    def _sample_sensors(self, now: float) -> None:
        if now + 1e-9 >= self._next_sample_time_s:
            self._next_sample_time_s += self._sample_period_s
            if self._next_sample_time_s <= now:  # after a long pause, do not burst
                self._next_sample_time_s = now + self._sample_period_s
            wrench = self._raw_wrench() - self._tare
            noise = self.config.sensors.noise_std
            if any(noise):
                wrench = wrench + self._rng.normal(0.0, np.tile(noise, 2))
            self._pending_times.append(now)
            self._pending.append(wrench)
        latency = self.config.sensors.latency_s
        while self._pending_times and self._pending_times[0] <= now - latency + 1e-9:
            time_s = self._pending_times.pop(0)
            wrench = self._pending.pop(0)
            self._ready_times.append(time_s)
            self._ready.append(wrench)
            self._last_wrench = wrench
            slot = self._history_count % _HISTORY_SAMPLES
            self._history[slot] = wrench
            self._history_times[slot] = time_s
            self._history_count += 1
        if len(self._ready) > _MAX_UNREAD_SAMPLES:  # nobody reads: keep memory bounded
            del self._ready[:-_MAX_UNREAD_SAMPLES], self._ready_times[:-_MAX_UNREAD_SAMPLES]


__all__ = ["IKError", "MujocoBackend", "MujocoBackendConfig", "PhysicsDivergedError", "SimSensorConfig"]
