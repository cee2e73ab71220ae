"""Where the two CoinFT sensors sit relative to the TCP, and their wrenches fused at the TCP (SPEC 4).

TCP frame of this project: origin at the centre point between the two fingertip pads, ``z`` along
the approach direction (out of the gripper), ``y`` the grasp axis with the left finger on ``+y``,
``x = y cross z``. Each sensor's ``z`` axis points from the sensor towards the grasped object, so a
compressive grasp reads a negative ``Fz`` (as the real CoinFT does: its calibration mean ``Fz`` is
negative) and the grasp force is ``-Fz``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_umift.geometry import adjoint, invert, make_transform, rot_x, rot_y, transform_wrench
from lerobot_umift.geometry.se3 import rot_z

FINGER_NAMES = ("left", "right")


@dataclass(frozen=True)
class SensorMount:
    """One sensor's pose in the TCP frame at zero gripper width, plus how it moves with the width.

    Args:
        tcp_R_sensor: 3x3 rotation of the sensor frame in the TCP frame.
        position_at_zero_width_m: sensor origin in the TCP frame when the gripper is closed.
        width_direction: unit vector (TCP frame) the sensor moves along by ``width / 2`` as the
            gripper opens.
    """

    tcp_R_sensor: np.ndarray
    position_at_zero_width_m: np.ndarray
    width_direction: np.ndarray

    def __post_init__(self) -> None:
        rotation = np.asarray(self.tcp_R_sensor, dtype=float)
        if rotation.shape != (3, 3) or not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ValueError(f"SensorMount.tcp_R_sensor must be a 3x3 rotation matrix, got {rotation.tolist()}")
        for name in ("position_at_zero_width_m", "width_direction"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"SensorMount.{name} must be 3 finite numbers, got {value.tolist()}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "tcp_R_sensor", rotation)

    def tcp_T_sensor(self, width_m: float | np.ndarray) -> np.ndarray:
        """The sensor's pose in the TCP frame at gripper width(s) ``width_m``; shape (..., 4, 4)."""
        width = np.asarray(width_m, dtype=float)[..., None]
        position = self.position_at_zero_width_m + 0.5 * width * self.width_direction
        return make_transform(self.tcp_R_sensor, position)


@dataclass(frozen=True)
class FingerGeometry:
    """Both sensor mounts plus the grasp-axis convention in the sensor frames.

    Args:
        left, right: the two sensor mounts.
        grasp_axis_index: index of the grasp (finger-closing) axis in the sensor wrench (2 = Fz).
        compression_sign: sign that turns that component into a compressive, positive grasp force.
    """

    left: SensorMount = field(default_factory=lambda: FingerGeometry.umift_mounts()[0])
    right: SensorMount = field(default_factory=lambda: FingerGeometry.umift_mounts()[1])
    grasp_axis_index: int = 2
    compression_sign: float = -1.0

    def __post_init__(self) -> None:
        if self.grasp_axis_index not in (0, 1, 2):
            raise ValueError(f"FingerGeometry.grasp_axis_index must be 0, 1 or 2 (a force axis), got {self.grasp_axis_index}")
        if self.compression_sign not in (-1.0, 1.0):
            raise ValueError(f"FingerGeometry.compression_sign must be +1 or -1, got {self.compression_sign}")
        # The fingers face each other: their grasp axes point opposite ways in the TCP frame, so an
        # object squeezed between them (equal and opposite forces) adds nothing to the TCP wrench.
        left_axis = self.left.tcp_R_sensor[:, self.grasp_axis_index]
        right_axis = self.right.tcp_R_sensor[:, self.grasp_axis_index]
        if float(left_axis @ right_axis) > -0.99:
            axis = "xyz"[self.grasp_axis_index]
            raise ValueError(
                f"FingerGeometry: the sensors' grasp axes ({axis}: left {np.round(left_axis, 3).tolist()}, right "
                f"{np.round(right_axis, 3).tolist()} in the TCP frame) do not face each other, so a squeeze would "
                "read as a push on the arm: fix grasp_axis_index or the mounts' tcp_R_sensor"
            )

    @staticmethod
    def umift_mounts(pad_to_sensor_m: float = 0.0) -> tuple[SensorMount, SensorMount]:
        """The mounts of this project's TCP convention (module docstring), used by the simulator."""
        left = SensorMount(rot_x(np.pi / 2), np.array([0.0, pad_to_sensor_m, 0.0]), np.array([0.0, 1.0, 0.0]))
        right = SensorMount(rot_x(-np.pi / 2), np.array([0.0, -pad_to_sensor_m, 0.0]), np.array([0.0, -1.0, 0.0]))
        return left, right

    @classmethod
    def public_pipeline(cls) -> FingerGeometry:
        """The sensor frames of the public UMI-FT training pipeline (SPEC 4), in that pipeline's tool frame.

        Left: ``Ry(-90 deg)`` at ``(0.166, -0.081, w/2)``; right: intrinsic ZY Euler (180, 90) deg at
        ``(0.166, 0.081, w/2)``. Unverified against the finger CAD; kept for data recorded with it.
        In these frames both sensors' ``z`` axes point along the tool's ``-x``; it is their ``y`` axes
        that face each other (left ``+y``, right ``-y``, each towards the object), so the grasp axis
        is ``Fy`` here, not ``Fz``.
        """
        left = SensorMount(rot_y(-np.pi / 2), np.array([0.166, -0.081, 0.0]), np.array([0.0, 0.0, 1.0]))
        right = SensorMount(rot_z(np.pi) @ rot_y(np.pi / 2), np.array([0.166, 0.081, 0.0]), np.array([0.0, 0.0, 1.0]))
        return cls(left=left, right=right, grasp_axis_index=1)

    def mount(self, finger: str) -> SensorMount:
        """The mount of ``finger`` ('left' or 'right')."""
        if finger not in FINGER_NAMES:
            raise ValueError(f"finger must be one of {FINGER_NAMES}, got {finger!r}")
        return self.left if finger == "left" else self.right

    def wrench_tcp(self, wrench_left: np.ndarray, wrench_right: np.ndarray, width_m: float | np.ndarray) -> np.ndarray:
        """Sum of both finger wrenches expressed at the TCP: ``W = Ad^T W_S1 + Ad^T W_S2`` (SPEC 4); batched."""
        return transform_wrench(self.left.tcp_T_sensor(width_m), wrench_left) + transform_wrench(
            self.right.tcp_T_sensor(width_m), wrench_right
        )

    def grasp_force_n(self, wrench_left: np.ndarray, wrench_right: np.ndarray) -> np.ndarray:
        """Mean compressive grasp-axis force of the two fingers (SPEC 4/5), positive when squeezing."""
        left = np.asarray(wrench_left, dtype=float)[..., self.grasp_axis_index]
        right = np.asarray(wrench_right, dtype=float)[..., self.grasp_axis_index]
        return self.compression_sign * 0.5 * (left + right)

    def fusion_matrix(self, width_m: float) -> np.ndarray:
        """The 6x12 matrix ``[Ad(sensor_L_T_tcp)^T, Ad(sensor_R_T_tcp)^T]``: ``wrench_tcp = M @ [w_left, w_right]``."""
        return np.hstack(
            [adjoint(invert(self.left.tcp_T_sensor(width_m))).T, adjoint(invert(self.right.tcp_T_sensor(width_m))).T]
        )


class WrenchFusion:
    """Per-tick fusion of both finger wrenches at the TCP, caching the matrix while the width holds still.

    Same result as :meth:`FingerGeometry.wrench_tcp`, at a fraction of its cost for a single sample:
    the 500 Hz loop calls this.
    """

    def __init__(self, geometry: FingerGeometry, width_tolerance_m: float = 1e-5) -> None:
        self.geometry = geometry
        self.width_tolerance_m = width_tolerance_m
        self._width_m = float("nan")
        self._matrix = np.zeros((6, 12))

    def __call__(self, wrench_left: np.ndarray, wrench_right: np.ndarray, width_m: float) -> np.ndarray:
        """Sum of both wrenches at the TCP, TCP frame."""
        if not abs(width_m - self._width_m) <= self.width_tolerance_m:
            self._matrix = self.geometry.fusion_matrix(width_m)
            self._width_m = float(width_m)
        return self._matrix @ np.concatenate((wrench_left, wrench_right))
