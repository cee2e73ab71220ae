"""How much of a target a simulated camera sees directly: one ray from the camera to each point on it.

A policy learns where a target is from its wrist images alone, while a scripted expert reads the
target's pose from the simulation. Where the camera cannot see the target (behind the held object,
the fingers, out of the frame), the demonstrations move towards something the observations do not
show. :func:`visible_fraction` measures that per frame, for the tasks' ``info``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lerobot_umift.geometry import transform_points

# a ray that stops this close before the point still counts as reaching it (the point lies on the
# target's surface, and a box's edge or a mesh facet can sit a little in front of it)
DEFAULT_SURFACE_TOLERANCE_M = 0.003


def subtree_geoms(model: mujoco.MjModel, body_id: int) -> np.ndarray:
    """Mask over the model's geoms: True for those of ``body_id`` and of every body below it."""
    in_subtree = np.zeros(model.nbody, dtype=bool)
    in_subtree[body_id] = True
    for body in range(body_id + 1, model.nbody):  # MuJoCo numbers a parent before its children
        in_subtree[body] = in_subtree[model.body_parentid[body]]
    return in_subtree[model.geom_bodyid]


def visible_fraction(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera_id: int,
    world_points: np.ndarray,
    target_geoms: np.ndarray,
    surface_tolerance_m: float = DEFAULT_SURFACE_TOLERANCE_M,
) -> float:
    """Share of ``world_points`` (N x 3, on the target's surface) that the camera sees unoccluded.

    A point counts when it lies in the camera's square field of view (the camera's ``fovy`` on both
    image axes: the policy's images are square) and the first geom on the ray from the camera to it
    is one of ``target_geoms`` (a mask over the model's geoms, see :func:`subtree_geoms`), reached
    within ``surface_tolerance_m`` of the point. Every geom occludes, transparent ones included: a
    target seen only through glass counts as hidden. ``data`` must be forwarded (camera and geom
    poses current).
    """
    points = np.asarray(world_points, dtype=float).reshape(-1, 3)
    if len(points) == 0:
        raise ValueError("world_points is empty: pass at least one point on the target")
    target_geoms = np.asarray(target_geoms, dtype=bool)
    if target_geoms.shape != (model.ngeom,):
        raise ValueError(f"target_geoms must be a mask over the model's {model.ngeom} geoms, got shape {target_geoms.shape}")
    world_p_camera = data.cam_xpos[camera_id].copy()
    world_R_camera = data.cam_xmat[camera_id].reshape(3, 3)
    half_view = math.tan(math.radians(model.cam_fovy[camera_id]) / 2)
    hit_geom = np.array([-1], dtype=np.int32)
    seen = 0
    for world_p_point in points:
        ray = world_p_point - world_p_camera
        distance = float(np.linalg.norm(ray))
        camera_p_point = world_R_camera.T @ ray  # a MuJoCo camera looks along its -z
        depth = -camera_p_point[2]
        if depth <= 0 or max(abs(camera_p_point[0]), abs(camera_p_point[1])) > half_view * depth:
            continue
        hit_distance = mujoco.mj_ray(model, data, world_p_camera, ray / distance, None, 1, -1, hit_geom)
        if hit_geom[0] >= 0 and target_geoms[hit_geom[0]] and hit_distance > distance - surface_tolerance_m:
            seen += 1
    return seen / len(points)


def ring_points(world_T_centre: np.ndarray, radius_m: float, count: int = 16) -> np.ndarray:
    """``count`` points evenly spaced on a circle of ``radius_m`` in the x-y plane of ``world_T_centre``."""
    if radius_m <= 0 or count <= 0:
        raise ValueError(f"a ring needs a positive radius and point count, got {radius_m} m and {count}")
    angles = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    centre_p_points = np.stack([radius_m * np.cos(angles), radius_m * np.sin(angles), np.zeros(count)], axis=1)
    return transform_points(world_T_centre, centre_p_points)
