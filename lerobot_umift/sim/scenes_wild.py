"""In-the-wild surroundings for any task (the paper's in-the-wild study): ``UmiftEnv(scene=...)``.

A scene changes only what the cameras see, never the task's physics: table texture, a wall and
its texture, extra lights, and clutter (objects standing on the table around the work area, plus
distractors nearer to it). Clutter geoms do not collide (contype 0), so a policy meets visual
novelty with the same contact mechanics, and a scripted expert behaves identically.

Names: ``lab`` (default, the plain lab look), ``wild_00`` .. ``wild_14`` (the 15 training
scenes of the paper's in-the-wild data), ``wild_test`` (the held-out scene, never used for
training: more clutter, object shapes and colours no training scene uses, a darker room).
Every scene is generated from its own fixed seed, so a name always gives the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_umift.sim.scene import ModelFragment

TRAINING_SCENES = tuple(f"wild_{i:02d}" for i in range(15))
TEST_SCENE = "wild_test"
SCENES = ("lab", *TRAINING_SCENES, TEST_SCENE)
# the work area every task uses (world x, y), kept clear of clutter so the objects stay in view
WORK_AREA_XY_M = ((0.33, 0.77), (-0.32, 0.36))
TABLE_XY_M = ((0.22, 0.98), (-0.53, 0.53))
TRAINING_SHAPES = ("box", "cylinder", "sphere")
TEST_SHAPES = ("capsule", "ellipsoid")
TABLE_GEOM_NAME = "table"
SCENE_TABLE_MATERIAL = "scene_table_mat"


@dataclass(frozen=True)
class WildScene:
    """One generated scene: its MJCF fragment plus what tests and reports want to know."""

    name: str
    fragment: ModelFragment
    clutter_count: int
    shapes: frozenset[str]
    held_out: bool


class UnknownSceneError(ValueError):
    """A scene name that does not exist; the message lists the valid ones."""


def _rgb(rng: np.random.Generator, low: float = 0.1, high: float = 0.95) -> str:
    return " ".join(f"{v:.3f}" for v in rng.uniform(low, high, 3))


def _clutter_xy(rng: np.random.Generator, near: bool) -> tuple[float, float]:
    """A table position outside the work area (``near``: within 12 cm of it, as a distractor)."""
    (x0, x1), (y0, y1) = WORK_AREA_XY_M
    (tx0, tx1), (ty0, ty1) = TABLE_XY_M
    margin = 0.12
    for _ in range(100):
        if near:
            x = rng.uniform(x0 - margin, x1 + margin)
            y = rng.uniform(y0 - margin, y1 + margin)
        else:
            x = rng.uniform(tx0, tx1)
            y = rng.uniform(ty0, ty1)
        inside = x0 < x < x1 and y0 < y < y1
        on_table = tx0 < x < tx1 and ty0 < y < ty1
        if on_table and not inside:
            return float(x), float(y)
    return float(tx1 - 0.02), float(ty1 - 0.02)


def _object(index: int, shape: str, rng: np.random.Generator, near: bool, table_top_z: float) -> str:
    x, y = _clutter_xy(rng, near)
    size = rng.uniform(0.015, 0.05)
    height = rng.uniform(0.02, 0.12)
    yaw = rng.uniform(-np.pi, np.pi)
    if shape == "box":
        dims, z = f"{size:.4f} {rng.uniform(0.6, 1.4) * size:.4f} {height / 2:.4f}", height / 2
    elif shape == "cylinder":
        dims, z = f"{size:.4f} {height / 2:.4f}", height / 2
    elif shape == "sphere":
        dims, z = f"{size:.4f}", size
    elif shape == "capsule":
        dims, z = f"{0.6 * size:.4f} {height / 2:.4f}", height / 2 + 0.6 * size
    else:  # ellipsoid
        dims, z = f"{size:.4f} {0.7 * size:.4f} {height / 2:.4f}", height / 2
    return (
        f'<geom name="clutter_{index}" type="{shape}" pos="{x:.4f} {y:.4f} {table_top_z + z:.4f}" euler="0 0 {yaw:.3f}" '
        f'size="{dims}" rgba="{_rgb(rng)} 1" contype="0" conaffinity="0" group="2"/>'
    )


def check_scene(name: str) -> None:
    """Raise :class:`UnknownSceneError`, naming the valid scenes, unless ``name`` is one of :data:`SCENES`."""
    if name not in SCENES:
        raise UnknownSceneError(f"unknown scene {name!r}; valid scenes: lab, wild_00 .. wild_14 (training), {TEST_SCENE} (held out)")


def build_scene(name: str, table_top_z_m: float = 0.0) -> WildScene:
    """The scene called ``name`` (see :data:`SCENES`); raises :class:`UnknownSceneError` for others."""
    check_scene(name)
    if name == "lab":
        return WildScene(name, ModelFragment(), 0, frozenset(), held_out=False)
    held_out = name == TEST_SCENE
    # one fixed seed per scene; the held-out scene's seed is outside the training range
    rng = np.random.default_rng(9_999 if held_out else 1_000 + TRAINING_SCENES.index(name))
    shapes = TEST_SHAPES if held_out else TRAINING_SHAPES
    count = int(rng.integers(14, 18)) if held_out else int(rng.integers(3, 8))
    distractors = int(rng.integers(4, 6)) if held_out else int(rng.integers(0, 3))
    table_kind = rng.choice(["checker", "gradient", "flat"])
    wall_kind = rng.choice(["checker", "gradient", "flat"])
    light_level = rng.uniform(0.15, 0.3) if held_out else rng.uniform(0.3, 0.7)
    light_dir = rng.uniform([-0.6, -0.6, -1.0], [0.6, 0.6, -0.5])
    wall_x = rng.uniform(1.15, 1.5)
    assets = f"""
    <texture name="scene_table_tex" type="2d" builtin="{table_kind}" width="128" height="128" rgb1="{_rgb(rng, 0.2, 0.8)}" rgb2="{_rgb(rng, 0.2, 0.8)}"/>
    <material name="{SCENE_TABLE_MATERIAL}" texture="scene_table_tex" texrepeat="{rng.integers(1, 8)} {rng.integers(1, 8)}" reflectance="0"/>
    <texture name="scene_wall_tex" type="2d" builtin="{wall_kind}" width="128" height="128" rgb1="{_rgb(rng)}" rgb2="{_rgb(rng)}"/>
    <material name="scene_wall_mat" texture="scene_wall_tex" texrepeat="{rng.integers(1, 6)} {rng.integers(1, 4)}" reflectance="0"/>"""
    objects = [_object(i, str(rng.choice(shapes)), rng, near=i < distractors, table_top_z=table_top_z_m) for i in range(count)]
    worldbody = f"""
    <light name="scene_light" directional="true" pos="0.5 0 2" dir="{light_dir[0]:.3f} {light_dir[1]:.3f} {light_dir[2]:.3f}"
           diffuse="{light_level:.3f} {light_level:.3f} {light_level:.3f}" castshadow="false"/>
    <geom name="scene_wall" type="box" pos="{wall_x:.3f} 0 0.3" size="0.01 1.5 1.05" material="scene_wall_mat" contype="0" conaffinity="0" group="2"/>
    <geom name="scene_side_wall" type="box" pos="0.5 {rng.choice([-1, 1]) * rng.uniform(0.9, 1.3):.3f} 0.3" size="1.0 0.01 1.05"
          material="scene_wall_mat" contype="0" conaffinity="0" group="2"/>
    {chr(10).join("    " + o for o in objects)}"""
    return WildScene(name, ModelFragment(assets=assets, worldbody=worldbody), count, frozenset(shapes), held_out)


def merge_fragments(*fragments: ModelFragment) -> ModelFragment:
    """One fragment holding every section of the given ones, in order."""
    return ModelFragment(**{key: "\n".join(getattr(f, key) for f in fragments) for key in ("assets", "worldbody", "contact", "sensors", "equality")})


def apply_scene(model, scene: WildScene) -> None:
    """Dress the task's table in the scene's material (after compiling; the task keeps its own table geometry)."""
    if scene.name == "lab":
        return
    import mujoco

    table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM_NAME)
    material = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, SCENE_TABLE_MATERIAL)
    if table >= 0 and material >= 0:
        model.geom_matid[table] = material
        model.geom_rgba[table] = (1.0, 1.0, 1.0, 1.0)
