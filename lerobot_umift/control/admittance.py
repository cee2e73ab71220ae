"""6-D task-space admittance: a virtual spring-mass-damper on the TCP, ticked at 500 Hz (SPEC 4).

``M dV/dt = K e - D V + W_ext`` where ``e = [p_target - p, log(R_target R^T)]`` is the pose error
in world axes at the TCP, ``W_ext`` the external wrench measured by the fingers, and the
integrated pose is the command sent to the arm (servoL) for the next tick. The spring wrench is
clipped (SPEC 4: 25 N, 4 N·m) so a far target never yanks the arm.

Semi-implicit Euler: velocity first, then pose with the new velocity; this keeps the contact
stable for ``dt * sqrt(k / m)`` well below 2 (the stability grid in the tests covers the
public inertias with 5000 N/m against a 20,000 N/m wall).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lerobot_umift.control.errors import ControlInputError
from lerobot_umift.control.stiffness import check_stiffness_matrix

__all__ = ["AdmittanceConfig", "AdmittanceController", "ControlInputError"]

_IDENTITY3 = np.eye(3)


def _vector_field(values, name: str, length: int, positive: bool = True) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (length,):
        raise ValueError(f"AdmittanceConfig.{name} must have {length} values, got shape {array.shape}")
    if not np.all(np.isfinite(array)) or (positive and np.any(array <= 0)):
        raise ValueError(f"AdmittanceConfig.{name} must be finite and positive, got {array.tolist()}")
    return array


@dataclass(frozen=True)
class AdmittanceConfig:
    """Virtual dynamics and limits; defaults are the public UMI-FT values (SPEC 4).

    Args:
        inertia: virtual mass (kg) x3 then rotational inertia (kg·m^2) x3.
        damping: translational (N·s/m) x3 then rotational (N·m·s/rad) x3.
        dt_s: control period (500 Hz).
        max_spring_force_n, max_spring_torque_nm: clip of the spring wrench magnitude.
        max_linear_speed_m_s: TCP speed limit (UR5e rated tool speed 1 m/s).
        max_angular_speed_rad_s: TCP angular speed limit.
        max_measured_force_n, max_measured_torque_nm: a measured wrench beyond these is a sensor
            fault, not a contact, and is rejected (CoinFT range is about 25 N; both fingers summed).
        compliant_rotation: False makes rotation track the target exactly (translation-only
            compliance, as in the paper's experiments); True is full 6-D.
    """

    inertia: tuple[float, ...] = (0.2, 0.2, 0.2, 0.001, 0.001, 0.001)
    damping: tuple[float, ...] = (5.0, 5.0, 5.0, 0.3, 0.3, 0.3)
    dt_s: float = 0.002
    max_spring_force_n: float = 25.0
    max_spring_torque_nm: float = 4.0
    max_linear_speed_m_s: float = 1.0
    max_angular_speed_rad_s: float = 3.0
    max_measured_force_n: float = 500.0
    max_measured_torque_nm: float = 50.0
    compliant_rotation: bool = True
    inertia_array: np.ndarray = field(init=False, repr=False, compare=False)
    damping_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia_array", _vector_field(self.inertia, "inertia", 6))
        object.__setattr__(self, "damping_array", _vector_field(self.damping, "damping", 6, positive=False))
        if np.any(self.damping_array < 0):
            raise ValueError(f"AdmittanceConfig.damping must be non-negative, got {list(self.damping)}")
        for name in (
            "dt_s",
            "max_spring_force_n",
            "max_spring_torque_nm",
            "max_linear_speed_m_s",
            "max_angular_speed_rad_s",
            "max_measured_force_n",
            "max_measured_torque_nm",
        ):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"AdmittanceConfig.{name} must be a positive finite number, got {value!r}")


def _rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """log of a single rotation matrix, scalar math for speed (angles up to pi)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation.tolist()
    cos_theta = max(-1.0, min(1.0, (r00 + r11 + r22 - 1.0) * 0.5))
    theta = math.acos(cos_theta)
    if theta > math.pi - 1e-3:
        from lerobot_umift.geometry import log_so3

        return log_so3(rotation)
    scale = 0.5 if theta < 1e-6 else theta / (2.0 * math.sin(theta))
    return np.array([scale * (r21 - r12), scale * (r02 - r20), scale * (r10 - r01)])


def _rotation_from_vector(omega: np.ndarray) -> np.ndarray:
    """exp of a single rotation vector (Rodrigues), scalar math for speed."""
    x, y, z = omega.tolist()
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-12:
        a, b = 1.0, 0.5
    else:
        theta = math.sqrt(theta2)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    return np.array(
        [
            [1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z],
            [a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z],
            [-a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y)],
        ]
    )


class AdmittanceController:
    """Integrates the virtual dynamics and returns the commanded TCP pose for the next tick.

    Inputs to :meth:`step` are checked first; a bad one raises :class:`ControlInputError` and
    leaves the state (and so the last command) untouched, so the caller can keep sending it.
    """

    def __init__(self, config: AdmittanceConfig | None = None) -> None:
        self.config = config or AdmittanceConfig()
        self._position = np.zeros(3)
        self._rotation = np.eye(3)
        self._twist = np.zeros(6)
        self._last_checked_stiffness: np.ndarray | None = None
        self.rejected_inputs = 0
        self._initialised = False

    def reset(self, world_T_tcp: np.ndarray) -> None:
        """Start from the robot's current TCP pose, at rest."""
        pose = np.asarray(world_T_tcp, dtype=float)
        self._check_pose(pose, "world_T_tcp")
        self._position = pose[:3, 3].copy()
        self._rotation = pose[:3, :3].copy()
        self._twist = np.zeros(6)
        self._initialised = True

    @property
    def world_T_command(self) -> np.ndarray:
        """The last commanded TCP pose."""
        out = np.eye(4)
        out[:3, :3] = self._rotation
        out[:3, 3] = self._position
        return out

    @property
    def twist_world(self) -> np.ndarray:
        """The virtual body's velocity ``[v, w]`` in world axes."""
        return self._twist.copy()

    def step(self, world_T_target: np.ndarray, stiffness_world: np.ndarray, wrench_world: np.ndarray) -> np.ndarray:
        """Advance one tick and return the commanded ``world_T_tcp``.

        Args:
            world_T_target: the virtual target pose (4x4) the spring pulls towards.
            stiffness_world: 6x6 SPD stiffness in world axes at the TCP
                (``rotate_stiffness(world_R_target, stiffness_matrix_tool(...))``).
            wrench_world: external wrench on the tool, world axes, about the TCP.
        """
        if not self._initialised:
            raise ControlInputError("AdmittanceController.step() before reset(world_T_tcp): start it at the robot's current pose")
        try:
            target = np.asarray(world_T_target, dtype=float)
            self._check_pose(target, "world_T_target")
            stiffness = self._check_stiffness(stiffness_world)
            wrench = self._check_wrench(wrench_world)
        except ControlInputError:
            self.rejected_inputs += 1
            raise

        config = self.config
        error = np.empty(6)
        error[:3] = target[:3, 3] - self._position
        if config.compliant_rotation:
            error[3:] = _rotation_vector(target[:3, :3] @ self._rotation.T)
        else:
            error[3:] = 0.0
        spring = stiffness @ error
        sx, sy, sz, mx, my, mz = spring.tolist()
        force_norm = math.sqrt(sx * sx + sy * sy + sz * sz)
        if force_norm > config.max_spring_force_n:
            spring[:3] *= config.max_spring_force_n / force_norm
        torque_norm = math.sqrt(mx * mx + my * my + mz * mz)
        if torque_norm > config.max_spring_torque_nm:
            spring[3:] *= config.max_spring_torque_nm / torque_norm

        dt = config.dt_s
        twist = self._twist + dt * (spring + wrench - config.damping_array * self._twist) / config.inertia_array
        vx, vy, vz, wx, wy, wz = twist.tolist()
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed > config.max_linear_speed_m_s:
            twist[:3] *= config.max_linear_speed_m_s / speed
        angular_speed = math.sqrt(wx * wx + wy * wy + wz * wz)
        if angular_speed > config.max_angular_speed_rad_s:
            twist[3:] *= config.max_angular_speed_rad_s / angular_speed

        self._position = self._position + dt * twist[:3]
        if config.compliant_rotation:
            self._rotation = _rotation_from_vector(dt * twist[3:]) @ self._rotation
        else:
            twist[3:] = 0.0
            self._rotation = target[:3, :3].copy()
        self._twist = twist
        return self.world_T_command

    # ---- input checks: cheap enough for every tick ----
    @staticmethod
    def _check_pose(pose: np.ndarray, name: str) -> None:
        if pose.shape != (4, 4):
            raise ControlInputError(f"{name} must be a 4x4 transform, got shape {pose.shape}")
        if not math.isfinite(pose.sum()):  # NaN and inf propagate through the sum
            raise ControlInputError(f"{name} contains NaN or inf; holding the previous command")
        rotation = pose[:3, :3]
        if np.abs(rotation.T @ rotation - _IDENTITY3).max() > 1e-5:
            raise ControlInputError(f"{name} rotation is not orthonormal: build it with pose9_to_matrix() (Gram-Schmidt)")

    def _check_stiffness(self, stiffness_world) -> np.ndarray:
        stiffness = np.asarray(stiffness_world, dtype=float)
        last = self._last_checked_stiffness
        if last is not None and stiffness.shape == (6, 6) and np.array_equal(stiffness, last):
            return last
        try:
            checked = check_stiffness_matrix(stiffness, "stiffness_world")
        except ValueError as error:
            raise ControlInputError(str(error)) from None
        self._last_checked_stiffness = checked.copy()
        return self._last_checked_stiffness

    def _check_wrench(self, wrench_world) -> np.ndarray:
        wrench = np.asarray(wrench_world, dtype=float)
        if wrench.shape != (6,):
            raise ControlInputError(f"wrench_world must have 6 values [fx, fy, fz, tx, ty, tz], got shape {wrench.shape}")
        fx, fy, fz, tx, ty, tz = wrench.tolist()
        force = math.sqrt(fx * fx + fy * fy + fz * fz)
        torque = math.sqrt(tx * tx + ty * ty + tz * tz)
        if not (math.isfinite(force) and math.isfinite(torque)):
            raise ControlInputError("wrench_world contains NaN or inf (sensor fault?); holding the previous command")
        if force > self.config.max_measured_force_n or torque > self.config.max_measured_torque_nm:
            raise ControlInputError(
                f"measured wrench |f|={force:.1f} N, |tau|={torque:.2f} N·m is beyond the sensor range "
                f"({self.config.max_measured_force_n} N, {self.config.max_measured_torque_nm} N·m): check the F/T calibration"
            )
        return wrench
