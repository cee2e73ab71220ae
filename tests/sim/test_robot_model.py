"""The MJCF robot: UR5e DH kinematics, sensor sites where FingerGeometry says, pads the only contacts."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.geometry import invert, make_transform, rot_x, rot_z
from lerobot_umift.sim.robot_model import (
    CAMERA_NAME,
    PAD_BODY_NAMES,
    UR5E_A2_M,
    UR5E_A3_M,
    UR5E_D1_M,
    UR5E_D4_M,
    UR5E_D5_M,
    UR5E_D6_M,
    UR5E_LINK_MASSES_KG,
    RobotModelConfig,
)
from lerobot_umift.sim.scene import ModelFragment
from lerobot_umift.sim.simulation import Simulation


@pytest.fixture(scope="module")
def sim():
    return Simulation(ModelFragment())


def dh_flange(q: np.ndarray) -> np.ndarray:
    """Hand-written standard DH product of the UR5e (base turned by pi, as the controller's base frame)."""
    d = [UR5E_D1_M, 0, 0, UR5E_D4_M, UR5E_D5_M, UR5E_D6_M]
    a = [0, UR5E_A2_M, UR5E_A3_M, 0, 0, 0]
    alpha = [math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0]
    out = make_transform(rot_z(math.pi))
    for i in range(6):
        out = out @ make_transform(rot_z(q[i])) @ make_transform(translation=[a[i], 0, d[i]]) @ make_transform(rot_x(alpha[i]))
    return out


def test_forward_kinematics_match_the_ur5e_dh_parameters(sim):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, 6)
        sim.data.qpos[sim.arm_qpos_indices] = q
        mujoco.mj_kinematics(sim.model, sim.data)
        world_T_tcp = make_transform(sim.data.site_xmat[sim.tcp_site_id].reshape(3, 3), sim.data.site_xpos[sim.tcp_site_id])
        expected = dh_flange(q) @ make_transform(translation=[0, 0, RobotModelConfig().flange_to_tcp_m])
        np.testing.assert_allclose(world_T_tcp, expected, atol=1e-9)


def test_link_masses_are_the_published_ones(sim):
    for name, mass in zip(("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"), UR5E_LINK_MASSES_KG):
        assert sim.model.body(name).mass[0] == pytest.approx(mass, rel=1e-6)


@pytest.mark.parametrize("width_m", [0.0, 0.043, 0.08, 0.11])
def test_sensor_sites_sit_where_finger_geometry_says(sim, width_m):
    sim.data.qpos[:] = 0
    sim.data.qpos[sim.finger_qpos_indices] = width_m / 2
    mujoco.mj_kinematics(sim.model, sim.data)
    world_T_tcp = make_transform(sim.data.site_xmat[sim.tcp_site_id].reshape(3, 3), sim.data.site_xpos[sim.tcp_site_id])
    geometry = FingerGeometry()
    for finger, site in zip(("left", "right"), sim.sensor_site_ids):
        world_T_sensor = make_transform(sim.data.site_xmat[site].reshape(3, 3), sim.data.site_xpos[site])
        np.testing.assert_allclose(invert(world_T_tcp) @ world_T_sensor, geometry.mount(finger).tcp_T_sensor(width_m), atol=1e-9)


def test_only_the_pads_collide(sim):
    model = sim.model
    robot_bodies = {model.body(n).id for n in ("ur_base", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
                                                "wrist_3_link", "gripper", "left_finger", "right_finger", *PAD_BODY_NAMES)}
    colliding = [model.geom(g).name or g for g in range(model.ngeom) if model.geom_bodyid[g] in robot_bodies and (model.geom_contype[g] or model.geom_conaffinity[g])]
    assert sorted(colliding) == sorted(PAD_BODY_NAMES)


def test_camera_is_tilted_15_degrees_towards_the_fingers():
    tcp_T_camera = RobotModelConfig().tcp_T_camera()
    view_tcp = -tcp_T_camera[:3, 2]  # MuJoCo cameras look along -z
    angle = math.degrees(math.acos(np.clip(view_tcp @ np.array([0, 0, 1.0]), -1, 1)))
    assert angle == pytest.approx(15.0, abs=1e-6)
    assert view_tcp[0] < 0  # the camera sits at +x and looks back towards the fingers


def test_wrist_camera_sees_about_80_degrees_on_the_image_diagonal(sim):
    """SPEC 3: the iPhone main camera has about 80 deg FoV; the square sim image's diagonal is that angle."""
    fovy = sim.model.cam_fovy[mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)]
    diagonal_deg = math.degrees(2 * math.atan(math.sqrt(2) * math.tan(math.radians(fovy) / 2)))
    assert diagonal_deg == pytest.approx(80.0, abs=3.0)


def test_bad_model_config_names_the_field():
    with pytest.raises(ValueError, match="joint_kp_nm_per_rad"):
        RobotModelConfig(joint_kp_nm_per_rad=(1.0,) * 5)
    with pytest.raises(ValueError, match="flange_to_tcp_m"):
        RobotModelConfig(flange_to_tcp_m=0.05)
