"""sim/visibility: rays from a camera to a target, against occluders and the field of view; the bulb's socket in the wrist camera."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lerobot_umift.geometry import make_transform
from lerobot_umift.sim.env import UmiftEnv
from lerobot_umift.sim.robot_model import CAMERA_NAME
from lerobot_umift.sim.visibility import ring_points, subtree_geoms, visible_fraction

# a camera 1 m above a 10 cm target plate, looking straight down, 40 deg field of view; a sphere
# that can be slid over the plate; a second body under the target's body to check the subtree
SCENE = """
<mujoco>
  <worldbody>
    <camera name="eye" pos="0 0 1" xyaxes="1 0 0 0 1 0" fovy="40"/>
    <body name="target" pos="0 0 0">
      <geom name="plate" type="box" size="0.05 0.05 0.01"/>
      <body name="knob" pos="0.3 0 0"><geom name="knob" type="box" size="0.02 0.02 0.01"/></body>
    </body>
    <body name="occluder" pos="0 0 0.5" mocap="true"><geom name="ball" type="sphere" size="0.02"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture()
def scene():
    model = mujoco.MjModel.from_xml_string(SCENE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def plate_points(spacing_m: float = 0.01) -> np.ndarray:
    """A grid of points on the plate's top face."""
    xs = np.arange(-0.045, 0.046, spacing_m)
    return np.array([[x, y, 0.01] for x in xs for y in xs])


def move_occluder(model, data, xyz) -> None:
    data.mocap_pos[0] = xyz
    mujoco.mj_forward(model, data)


def test_subtree_holds_the_body_and_its_children_only(scene):
    model, _ = scene
    mask = subtree_geoms(model, model.body("target").id)
    assert mask[model.geom("plate").id] and mask[model.geom("knob").id] and not mask[model.geom("ball").id]
    assert subtree_geoms(model, model.body("knob").id).sum() == 1


def test_clear_view_sees_all_and_a_ball_over_the_plate_hides_the_part_under_it(scene):
    model, data = scene
    camera, target = model.camera("eye").id, subtree_geoms(model, model.body("target").id)
    points = plate_points()
    move_occluder(model, data, [0.5, 0.5, 0.5])  # out of the way (and out of view)
    assert visible_fraction(model, data, camera, points, target) == 1.0
    radius = np.hypot(points[:, 0], points[:, 1])
    # halfway up, the 2 cm ball's shadow on the plate (0.99 m below the camera) has a radius of
    # 0.99 tan(asin(0.02 / 0.5)) = 39.6 mm
    move_occluder(model, data, [0.0, 0.0, 0.5])
    assert visible_fraction(model, data, camera, points, target) == pytest.approx(1 - (radius < 0.0396).mean())
    # resting on the plate, it hides only the points under it (shadow radius 0.02 x 0.99 / 0.97 = 20.4 mm)
    move_occluder(model, data, [0.0, 0.0, 0.03])
    assert visible_fraction(model, data, camera, points, target) == pytest.approx(1 - (radius < 0.0204).mean())


def test_points_outside_the_field_of_view_or_behind_the_camera_are_not_seen(scene):
    model, data = scene
    camera, target = model.camera("eye").id, subtree_geoms(model, model.body("target").id)
    knob = [[0.3, 0.0, 0.01]]  # 17 deg off the axis with a 20 deg half view: in view
    assert visible_fraction(model, data, camera, knob, target) == 1.0
    model.cam_fovy[camera] = 30.0  # half view 15 deg: now outside
    mujoco.mj_forward(model, data)
    assert visible_fraction(model, data, camera, knob, target) == 0.0
    assert visible_fraction(model, data, camera, [[0.0, 0.0, 1.5]], target) == 0.0  # above the camera


def test_bad_arguments_name_the_fix(scene):
    model, data = scene
    with pytest.raises(ValueError, match="at least one point"):
        visible_fraction(model, data, 0, np.zeros((0, 3)), np.ones(model.ngeom, dtype=bool))
    with pytest.raises(ValueError, match="mask over the model's 3 geoms"):
        visible_fraction(model, data, 0, [[0, 0, 0]], np.ones(5, dtype=bool))
    with pytest.raises(ValueError, match="positive radius"):
        ring_points(np.eye(4), 0.0)


def test_ring_points_lie_on_the_circle_in_the_frames_plane():
    world_T_centre = make_transform(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), [0.1, 0.2, 0.3])  # x-y plane -> world x-z
    points = ring_points(world_T_centre, 0.02, count=8)
    offsets = points - [0.1, 0.2, 0.3]
    assert points.shape == (8, 3) and np.allclose(np.linalg.norm(offsets, axis=1), 0.02)
    assert np.allclose(offsets[:, 1], 0.0) and np.allclose(offsets[0], [0.02, 0.0, 0.0])


def socket_pixels(env: UmiftEnv) -> int:
    """Pixels of the 96x96 wrist image whose front-most geom belongs to the socket (segmentation render)."""
    model = env.sim.model
    renderer = mujoco.Renderer(model, 96, 96)
    renderer.enable_segmentation_rendering()
    renderer.update_scene(env.sim.data, camera=CAMERA_NAME)
    segmentation = renderer.render()
    renderer.close()
    geom_ids = np.where(segmentation[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, segmentation[..., 0], -1)
    socket = env.task_impl.socket_geoms
    return int(sum(socket[g] for g in geom_ids.ravel() if g >= 0))


def test_bulb_info_reports_how_much_of_the_socket_the_wrist_camera_sees():
    env = UmiftEnv("BulbInsertion-v0", cameras=False)
    fractions, pixels = [], []
    for seed in range(8):
        _, info = env.reset(seed=seed)
        fractions.append(info["socket_rim_visible_fraction"])
        pixels.append(socket_pixels(env))
    env.close()
    fractions, pixels = np.array(fractions), np.array(pixels)
    assert ((fractions >= 0) & (fractions <= 1)).all()
    # the random starts put the socket both behind the bulb and beside it ...
    assert (fractions == 0).any() and (fractions == 1).any()
    # ... and the renderer agrees: a socket the rays call hidden shows few of its pixels, a visible one many
    assert pixels[fractions == 1].min() > 3 * max(pixels[fractions == 0].max(), 1)
