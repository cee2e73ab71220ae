"""The deployed robot as an MJCF fragment built from primitives: UR5e + WSG50-like gripper + two UMI-FT fingers.

Nothing is downloaded: the arm is its published Denavit-Hartenberg chain (UR5e: d1 0.1625,
a2 -0.425, a3 -0.3922, d4 0.1333, d5 0.0997, d6 0.0996 m) with capsule links, the link masses
of UR's published dynamics parameters, and joint position servos (what servoJ/servoL drive).
Each body frame is the DH frame ``{i-1}``, so joint ``i`` turns about the body's local ``z``.

The gripper frame is the flange frame (``z`` out of the flange = approach, ``y`` = grasp axis),
so the TCP site (centre between the pads) has the orientation of :mod:`lerobot_umift.control.fingers`.
Each finger ends in a separate pad body, welded to the finger (no joint), carrying the MuJoCo
``force`` and ``torque`` sensors at a site in the CoinFT frame: the pads are the only robot geoms
that collide, so every contact the arm makes is measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_umift.geometry import rot_x, rotation_to_quaternion

# UR5e DH parameters (Universal Robots, "DH parameters for calculations of kinematics and dynamics").
UR5E_D1_M = 0.1625
UR5E_A2_M = -0.425
UR5E_A3_M = -0.3922
UR5E_D4_M = 0.1333
UR5E_D5_M = 0.0997
UR5E_D6_M = 0.0996
UR5E_LINK_MASSES_KG = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
# UR5e rated joint torques (N·m) and limits (rad): +-360 deg, elbow limited to +-180 deg by the arm's self-collision.
UR5E_MAX_TORQUE_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
UR5E_JOINT_LIMITS_RAD = ((-2 * math.pi, 2 * math.pi),) * 2 + ((-math.pi, math.pi),) + ((-2 * math.pi, 2 * math.pi),) * 3
ARM_JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
FINGER_JOINT_NAMES = ("left_finger", "right_finger")
SENSOR_SITE_NAMES = ("left_sensor", "right_sensor")
PAD_BODY_NAMES = ("left_pad", "right_pad")
TCP_SITE_NAME = "tcp"
CAMERA_NAME = "wrist_cam"

# WSG50: 110 mm stroke, about 80 N grasp force (Weiss Robotics datasheet).
WSG50_STROKE_M = 0.110
WSG50_MAX_FORCE_N = 80.0


def _quat(rotation: np.ndarray) -> str:
    return " ".join(f"{v:.9g}" for v in rotation_to_quaternion(rotation))


def _vec(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


@dataclass(frozen=True)
class RobotModelConfig:
    """Geometry and servo gains of the simulated robot.

    Args:
        flange_to_tcp_m: TCP distance along the approach axis from the flange (WSG50 housing
            72 mm + UMI-FT finger to the pad centre).
        housing_length_m: WSG50 housing height along the approach axis.
        pad_half_size_m: pad half extents (along TCP x, thickness, along TCP z).
        pad_friction: sliding, torsional, rolling friction of the pad rubber.
        joint_kp_nm_per_rad, joint_kv_nms_per_rad: arm position servo gains.
        finger_kp_n_per_m, finger_kv_ns_per_m: finger position servo gains (the width command
            integrates the velocity command; see :class:`lerobot_umift.sim.backend.MujocoBackend`).
        max_finger_force_n: per-finger force limit (WSG50 about 80 N).
        fingertip_stiffness_n_per_m, fingertip_damping_ns_per_m, fingertip_travel_m: the pad
            sits on three spring-damper slides (TCP x, grasp axis, approach): the compliance of the printed finger, the rubber
            and the CoinFT's elastomer. Without it the chain servo -> pad -> object is so stiff
            that the 500 Hz admittance with its 0.2 kg virtual mass chatters on contact.
        camera_tcp_position_m, camera_tilt_deg, camera_fovy_deg: wrist camera (iPhone) mount:
            position in the TCP frame, tilt towards the fingers (SPEC 3: 15 deg), vertical FoV. The
            images are square, so 60 deg across is 78.5 deg on the diagonal: SPEC 3's "about 80 degree"
            main camera, read as the diagonal figure phone cameras are quoted by (a 4:3 24 mm-equivalent
            main camera centre-cropped to a square sees about 57 deg across).
        base_yaw_rad: rotation of the DH base frame about world z; pi makes world the UR controller's
            `base` frame (it is turned 180 deg from the DH frame), the frame RTDE reports poses in.
    """

    flange_to_tcp_m: float = 0.20
    housing_length_m: float = 0.072
    pad_half_size_m: tuple[float, float, float] = (0.012, 0.002, 0.015)
    pad_friction: tuple[float, float, float] = (1.0, 0.02, 0.0001)
    joint_kp_nm_per_rad: tuple[float, ...] = (60000.0, 60000.0, 30000.0, 5000.0, 5000.0, 5000.0)
    joint_kv_nms_per_rad: tuple[float, ...] = (400.0, 400.0, 250.0, 40.0, 40.0, 40.0)
    finger_kp_n_per_m: float = 5000.0
    finger_kv_ns_per_m: float = 40.0
    max_finger_force_n: float = WSG50_MAX_FORCE_N
    fingertip_stiffness_n_per_m: tuple[float, float, float] = (4000.0, 20000.0, 4000.0)
    fingertip_damping_ns_per_m: tuple[float, float, float] = (15.0, 30.0, 15.0)
    fingertip_travel_m: float = 0.004
    camera_tcp_position_m: tuple[float, float, float] = (0.065, 0.0, -0.19)
    camera_tilt_deg: float = 15.0
    camera_fovy_deg: float = 60.0
    base_yaw_rad: float = math.pi

    def __post_init__(self) -> None:
        for name in (
            "flange_to_tcp_m",
            "housing_length_m",
            "finger_kp_n_per_m",
            "finger_kv_ns_per_m",
            "max_finger_force_n",
            "camera_fovy_deg",
            "fingertip_travel_m",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"RobotModelConfig.{name} must be a positive finite number, got {value}")
        if self.flange_to_tcp_m <= self.housing_length_m + self.pad_half_size_m[2]:
            raise ValueError(
                f"RobotModelConfig.flange_to_tcp_m ({self.flange_to_tcp_m}) must exceed housing_length_m + pad half height "
                "so the fingers reach past the housing"
            )
        for name in ("fingertip_stiffness_n_per_m", "fingertip_damping_ns_per_m"):
            values = getattr(self, name)
            if len(values) != 3 or any((not math.isfinite(v)) or v <= 0 for v in values):
                raise ValueError(f"RobotModelConfig.{name} needs 3 positive values (x, grasp axis, approach), got {values}")
        for name in ("joint_kp_nm_per_rad", "joint_kv_nms_per_rad"):
            values = getattr(self, name)
            if len(values) != 6 or any((not math.isfinite(v)) or v <= 0 for v in values):
                raise ValueError(f"RobotModelConfig.{name} needs 6 positive gains, got {values}")
        if len(self.pad_half_size_m) != 3 or min(self.pad_half_size_m) <= 0:
            raise ValueError(f"RobotModelConfig.pad_half_size_m needs 3 positive half sizes, got {self.pad_half_size_m}")

    def tcp_T_camera(self) -> np.ndarray:
        """The camera pose in the TCP frame (MuJoCo camera axes: looks along -z, image up = +y)."""
        # Untilted: looking along the approach axis with the fingers towards the bottom of the image.
        tcp_R_cam0 = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        tcp_R_camera = tcp_R_cam0 @ rot_x(-math.radians(self.camera_tilt_deg))
        out = np.eye(4)
        out[:3, :3] = tcp_R_camera
        out[:3, 3] = self.camera_tcp_position_m
        return out


def _capsule(fromto, radius: float, mass: float, rgba: str = "0.7 0.75 0.8 1") -> str:
    return (
        f'<geom type="capsule" fromto="{_vec(fromto)}" size="{radius}" mass="{mass:.6g}" rgba="{rgba}" '
        'contype="0" conaffinity="0" group="1"/>'
    )


def _finger(side: str, sign: int, config: RobotModelConfig) -> str:
    """One finger: slide joint, visual finger geoms, then the pad body with the F/T sensor site."""
    hx, hy, hz = config.pad_half_size_m
    down = config.flange_to_tcp_m - config.housing_length_m
    rotation = rot_x(sign * math.pi / 2)  # sensor z points from the pad towards the grasped object
    outward = sign * (2 * hy)
    travel = config.fingertip_travel_m
    pad_joints = "\n          ".join(
        f'<joint name="{side}_pad_{axis}" type="slide" axis="{vector}" stiffness="{k}" damping="{c}" armature="0.05" range="{-travel} {travel}"/>'
        for axis, vector, k, c in zip(
            ("x", "y", "z"), ("1 0 0", "0 1 0", "0 0 1"), config.fingertip_stiffness_n_per_m, config.fingertip_damping_ns_per_m
        )
    )
    return f"""
      <body name="{side}_finger" pos="0 0 {config.housing_length_m}">
        <joint name="{side}_finger" type="slide" axis="0 {sign} 0" range="0 {WSG50_STROKE_M / 2}" damping="2" armature="0.01"/>
        <geom type="box" pos="0 {sign * (2 * hy + 0.006):.6g} {down / 2:.6g}" size="0.01 0.006 {down / 2 + hz:.6g}" mass="0.1"
              rgba="0.2 0.2 0.22 1" contype="0" conaffinity="0" group="1"/>
        <body name="{side}_pad" pos="0 0 {down:.6g}">
          {pad_joints}
          <geom name="{side}_pad" type="box" pos="0 {outward / 2:.6g} 0" size="{hx} {hy} {hz}" mass="0.005"
                rgba="0.1 0.1 0.1 1" friction="{_vec(config.pad_friction)}" condim="4" solref="-30000 -300" solimp="0.95 0.99 0.0005"/>
          <site name="{side}_sensor" pos="0 0 0" quat="{_quat(rotation)}" size="0.004" rgba="1 0.5 0 1" group="3"/>
        </body>
      </body>"""


def robot_worldbody(config: RobotModelConfig) -> str:
    """The arm, gripper, fingers and camera as a ``<body>`` tree for ``<worldbody>``."""
    masses = UR5E_LINK_MASSES_KG
    limits = UR5E_JOINT_LIMITS_RAD
    camera = config.tcp_T_camera()
    camera_pos = camera[:3, 3] + np.array([0.0, 0.0, config.flange_to_tcp_m])
    # the phone is a slab behind its lens (the main camera sits near one edge of the phone's back)
    phone_pos = camera_pos + camera[:3, :3] @ np.array([0.0, 0.045, 0.005])

    def joint(i: int) -> str:
        lo, hi = limits[i]
        return f'<joint name="{ARM_JOINT_NAMES[i]}" axis="0 0 1" range="{lo:.6g} {hi:.6g}" damping="0.5" armature="0.2"/>'

    return f"""
    <body name="ur_base" quat="{_quat(np.array([[math.cos(config.base_yaw_rad), -math.sin(config.base_yaw_rad), 0], [math.sin(config.base_yaw_rad), math.cos(config.base_yaw_rad), 0], [0, 0, 1]]))}">
      <geom type="cylinder" size="0.075 0.04" pos="0 0 0.04" rgba="0.35 0.37 0.4 1" contype="0" conaffinity="0" group="1"/>
      <body name="shoulder_link" gravcomp="1">
        {joint(0)}
        {_capsule((0, 0, 0.05, 0, 0, UR5E_D1_M), 0.06, masses[0])}
        <body name="upper_arm_link" pos="0 0 {UR5E_D1_M}" quat="{_quat(rot_x(math.pi / 2))}" gravcomp="1">
          {joint(1)}
          {_capsule((0, 0, 0.0, 0, 0, 0.135), 0.06, 0.0)}
          {_capsule((0, 0, 0.135, UR5E_A2_M, 0, 0.135), 0.055, masses[1])}
          <body name="forearm_link" pos="{UR5E_A2_M} 0 0" gravcomp="1">
            {joint(2)}
            {_capsule((0, 0, 0.0, UR5E_A3_M, 0, 0.0), 0.045, masses[2])}
            <body name="wrist_1_link" pos="{UR5E_A3_M} 0 0" gravcomp="1">
              {joint(3)}
              {_capsule((0, 0, -0.02, 0, 0, UR5E_D4_M), 0.04, masses[3])}
              <body name="wrist_2_link" pos="0 0 {UR5E_D4_M}" quat="{_quat(rot_x(math.pi / 2))}" gravcomp="1">
                {joint(4)}
                {_capsule((0, 0, 0, 0, 0, UR5E_D5_M), 0.04, masses[4])}
                <body name="wrist_3_link" pos="0 0 {UR5E_D5_M}" quat="{_quat(rot_x(-math.pi / 2))}" gravcomp="1">
                  {joint(5)}
                  {_capsule((0, 0, 0, 0, 0, UR5E_D6_M - 0.01), 0.038, masses[5])}
                  <body name="gripper" pos="0 0 {UR5E_D6_M}" gravcomp="1">
                    <geom type="box" pos="0 0 {config.housing_length_m / 2}" size="0.025 0.073 {config.housing_length_m / 2}" mass="1.2"
                          rgba="0.55 0.57 0.6 1" contype="0" conaffinity="0" group="1"/>
                    <geom type="box" pos="{_vec(phone_pos)}" quat="{_quat(camera[:3, :3])}" size="0.037 0.074 0.004" mass="0.2"
                          rgba="0.05 0.05 0.06 1" contype="0" conaffinity="0" group="1"/>
                    <site name="{TCP_SITE_NAME}" pos="0 0 {config.flange_to_tcp_m}" size="0.003" rgba="0 1 0 1" group="3"/>
                    <camera name="{CAMERA_NAME}" pos="{_vec(camera_pos)}" quat="{_quat(camera[:3, :3])}" fovy="{config.camera_fovy_deg}"/>
                    {_finger("left", 1, config)}
                    {_finger("right", -1, config)}
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def robot_actuators(config: RobotModelConfig) -> str:
    """Joint position servos for the arm, force-limited position servos for the fingers."""
    lines = []
    for i, name in enumerate(ARM_JOINT_NAMES):
        lo, hi = UR5E_JOINT_LIMITS_RAD[i]
        torque = UR5E_MAX_TORQUE_NM[i]
        lines.append(
            f'<position name="{name}" joint="{name}" kp="{config.joint_kp_nm_per_rad[i]}" kv="{config.joint_kv_nms_per_rad[i]}" '
            f'ctrlrange="{lo:.6g} {hi:.6g}" forcerange="{-torque} {torque}"/>'
        )
    for name in FINGER_JOINT_NAMES:
        lines.append(
            f'<position name="{name}" joint="{name}" kp="{config.finger_kp_n_per_m}" kv="{config.finger_kv_ns_per_m}" '
            f'ctrlrange="0 {WSG50_STROKE_M / 2}" forcerange="{-config.max_finger_force_n} {config.max_finger_force_n}"/>'
        )
    return "\n    ".join(lines)


def robot_sensors() -> str:
    """Force and torque sensors at both CoinFT sites."""
    return "\n    ".join(
        f'<force name="{side}_force" site="{side}_sensor"/><torque name="{side}_torque" site="{side}_sensor"/>' for side in ("left", "right")
    )


def robot_contact_excludes() -> str:
    """The two pads never touch each other (the stroke stops at width 0)."""
    return '<exclude body1="left_pad" body2="right_pad"/>'
