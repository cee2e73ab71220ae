"""Whiteboard wiping (SPEC 7): grasp the eraser firmly, wipe the drawing off within 5 wipes.

Scene: an eraser (felt pad under a holder, a free body) lies on the table beside a whiteboard
with a drawing. The drawing is a texture on the board whose texels are cleared only under the
felt, and only while the felt presses on the board with more than
:data:`ERASE_THRESHOLD_N` (force-gated erasing, checked at 100 Hz) and lies flat on it (a
tilted eraser, e.g. one that rotated in a weak grasp, does not erase). A grasp must hold the
eraser against the board's reaction and the wiping friction; the pads are the only contacts,
so a weak grasp lets the eraser slide up between the fingers or drop.

Success: less than 1 cm^2 of ink left within :data:`MAX_WIPES` wipes. A wipe is one pressing
stroke: it starts when the felt begins to press and when a pressing stroke reverses after
travelling :data:`STROKE_MIN_TRAVEL_M`.

Scenarios (the paper's five): ``normal`` (training range: table height +-1 cm, board riser
0..1 cm, ink black/blue/red scribbles), ``board_height`` (the board on a 4 cm riser),
``table_height`` (table 5 cm lower), ``new_color`` (green/orange/purple ink, rings and zigzags),
``narrow_eraser`` (7 mm narrower eraser).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from lerobot_umift.geometry import make_transform
from lerobot_umift.geometry.se3 import rot_z
from lerobot_umift.sim.scene import ModelFragment
from lerobot_umift.sim.tasks.base import StartState, Task, TaskStatus, counted, register_task

ERASE_THRESHOLD_N = 4.0  # felt-on-board normal force below which nothing is erased
ERASE_MAX_TILT_DEG = 8.0  # the felt must lie flat to erase
ERASE_PERIOD_TICKS = 5  # 100 Hz at the 500 Hz physics rate
MAX_WIPES = 5  # SPEC 7
SUCCESS_REMAINING_CM2 = 1.0  # SPEC 7: less than 1 cm x 1 cm left
STROKE_MIN_TRAVEL_M = 0.02
RELEASE_CHECKS = 10  # 0.1 s below a quarter of the threshold ends a pressing spell
TEXEL_M = 0.002
# Felt on a whiteboard: low friction (about 0.25) and a soft, foam-like contact (a few mm under
# 10 N), which also keeps the felt's contact patch from chattering on its corners.
FELT_FRICTION = 0.25
# Collision bits: the felt (2) touches only the table and board (3), never the pads (1), which
# grip the holder; that halves the contact count of a grasp.
FELT_SOLREF = "0.01 1"
FELT_SOLIMP = "0.95 0.99 0.001"

ERASER_LENGTH_M = 0.13
ERASER_WIDTH_M = 0.05
NARROW_ERASER_WIDTH_M = ERASER_WIDTH_M - 0.007  # SPEC 7: 7 mm narrower
ERASER_HOLDER_HEIGHT_M = 0.025
ERASER_FELT_HEIGHT_M = 0.008
BOARD_HALF_X_M = 0.12
BOARD_HALF_Y_M = 0.17
BOARD_THICKNESS_M = 0.012
DRAWING_HALF_X_M = 0.05  # drawing area across the strokes (the eraser is 13 cm long)
DRAWING_HALF_Y_M = 0.11  # along the strokes
INK_HALF_X_M = 0.04
INK_HALF_Y_M = 0.09
TABLE_TOP_Z_M = 0.0
START_HEIGHT_ABOVE_TABLE_M = 0.25  # TCP start height above the nominal table top
BOARD_CENTER_XY_M = (0.55, -0.08)
ERASER_CENTER_XY_M = (0.50, 0.22)

TRAINING_INK = ((0.05, 0.05, 0.05), (0.10, 0.20, 0.80), (0.80, 0.10, 0.10))
UNSEEN_INK = ((0.10, 0.60, 0.20), (0.95, 0.50, 0.05), (0.50, 0.10, 0.60))
BOARD_WHITE = (0.96, 0.96, 0.96)


@dataclass(frozen=True)
class WipeGeometry:
    """Scenario geometry (fixed per env) and the per-seed jitter ranges."""

    eraser_width_m: float = ERASER_WIDTH_M
    table_offset_range_m: tuple[float, float] = (-0.01, 0.01)
    riser_range_m: tuple[float, float] = (0.0, 0.01)
    unseen_ink: bool = False


SCENARIO_GEOMETRY = {
    "normal": WipeGeometry(),
    "board_height": WipeGeometry(riser_range_m=(0.04, 0.04)),
    "table_height": WipeGeometry(table_offset_range_m=(-0.05, -0.05)),
    "new_color": WipeGeometry(unseen_ink=True),
    "narrow_eraser": WipeGeometry(eraser_width_m=NARROW_ERASER_WIDTH_M),
}


def _segments_mask(xs: np.ndarray, ys: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """Texels within ``radius`` of the polyline ``points`` (N, 2)."""
    mask = np.zeros(xs.shape, dtype=bool)
    for a, b in zip(points[:-1], points[1:]):
        d = b - a
        length2 = float(d @ d) or 1e-12
        t = np.clip(((xs - a[0]) * d[0] + (ys - a[1]) * d[1]) / length2, 0.0, 1.0)
        mask |= (xs - a[0] - t * d[0]) ** 2 + (ys - a[1] - t * d[1]) ** 2 <= radius * radius
    return mask


def draw_ink(xs: np.ndarray, ys: np.ndarray, center: np.ndarray, rng: np.random.Generator, unseen: bool) -> np.ndarray:
    """A random drawing inside the ink area: scribbles (training) or rings and zigzags (unseen patterns)."""
    mask = np.zeros(xs.shape, dtype=bool)
    half = np.array([INK_HALF_X_M, INK_HALF_Y_M])
    for _ in range(int(rng.integers(2, 4))):
        radius = float(rng.uniform(0.0025, 0.0035))  # 5-7 mm marker strokes
        if not unseen:
            start = center + rng.uniform(-0.6, 0.6, 2) * half
            steps = rng.normal(0.0, 0.02, (int(rng.integers(4, 8)), 2))
            points = np.clip(start + np.cumsum(steps, axis=0), center - half, center + half)
            points = np.vstack([start, points])
        elif rng.random() < 0.5:
            ring_center = center + rng.uniform(-0.5, 0.5, 2) * half
            ring_radius = float(rng.uniform(0.015, 0.035))
            angles = np.linspace(0.0, 2 * np.pi, 25)
            points = ring_center + ring_radius * np.column_stack([np.cos(angles), np.sin(angles)])
        else:
            n = int(rng.integers(4, 8))
            y = np.linspace(-1.0, 1.0, n) * half[1] * rng.uniform(0.4, 0.9) + center[1]
            x = center[0] + np.where(np.arange(n) % 2 == 0, 1.0, -1.0) * half[0] * rng.uniform(0.3, 0.8)
            points = np.column_stack([x, y])
        mask |= _segments_mask(xs, ys, points, radius)
    return mask


@register_task
class WhiteboardWipeTask(Task):
    """Wipe the drawing off the whiteboard with the eraser (SPEC 7)."""

    name = "WhiteboardWipe-v0"
    scenarios = ("normal", "board_height", "table_height", "new_color", "narrow_eraser")
    max_episode_steps = 300
    description = "Grasp the eraser and wipe the drawing off the whiteboard."

    def __init__(self, scenario: str | None = None) -> None:
        super().__init__(scenario)
        self.geometry = SCENARIO_GEOMETRY[self.scenario]
        self.nx = round(2 * DRAWING_HALF_X_M / TEXEL_M)
        self.ny = round(2 * DRAWING_HALF_Y_M / TEXEL_M)
        self.ink = np.zeros((self.nx, self.ny), dtype=bool)
        self.ink_color = np.array(TRAINING_INK[0])
        self._texture_version = 0
        self._uploaded_versions: dict[int, int] = {}

    # ---- model ----
    def fragment(self) -> ModelFragment:
        """Table, board (with riser), drawing texture, eraser."""
        g = self.geometry
        bx, by = BOARD_CENTER_XY_M
        ex, ey = ERASER_CENTER_XY_M
        riser = g.riser_range_m[1]
        board_z = TABLE_TOP_Z_M + riser + BOARD_THICKNESS_M / 2
        half_l, half_w = ERASER_LENGTH_M / 2, g.eraser_width_m / 2
        felt_z = ERASER_FELT_HEIGHT_M / 2
        holder_z = ERASER_FELT_HEIGHT_M + ERASER_HOLDER_HEIGHT_M / 2
        assets = f"""
    <texture name="ink_tex" type="2d" builtin="flat" width="{self.nx}" height="{self.ny}" rgb1="{' '.join(map(str, BOARD_WHITE))}"/>
    <material name="ink_mat" texture="ink_tex" texrepeat="1 1" reflectance="0"/>
    <material name="table_mat" rgba="0.62 0.48 0.33 1" reflectance="0"/>"""
        riser_geom = (
            f'<geom name="riser" type="box" pos="0 0 {-BOARD_THICKNESS_M / 2 - riser / 2:.6g}" size="{BOARD_HALF_X_M} {BOARD_HALF_Y_M} {riser / 2:.6g}" '
            'rgba="0.3 0.3 0.32 1" contype="0" conaffinity="0"/>'
            if riser > 0
            else ""
        )
        worldbody = f"""
    <body name="table" pos="0.6 0 {TABLE_TOP_Z_M - 0.02}">
      <geom name="table" type="box" size="0.4 0.55 0.02" material="table_mat" friction="0.6 0.005 0.0001" contype="3" conaffinity="3"/>
      <geom type="box" pos="0 0 -0.37" size="0.38 0.53 0.35" rgba="0.45 0.35 0.25 1" contype="0" conaffinity="0" group="1"/>
    </body>
    <body name="board" pos="{bx} {by} {board_z:.6g}">
      <geom name="board" type="box" size="{BOARD_HALF_X_M} {BOARD_HALF_Y_M} {BOARD_THICKNESS_M / 2}" rgba="{' '.join(map(str, BOARD_WHITE))} 1"
            friction="0.2 0.005 0.0001" contype="3" conaffinity="3"/>
      <geom name="board_frame" type="box" pos="0 0 -0.0005" size="{BOARD_HALF_X_M + 0.008} {BOARD_HALF_Y_M + 0.008} {BOARD_THICKNESS_M / 2}"
            rgba="0.7 0.72 0.75 1" contype="0" conaffinity="0"/>
      <geom name="drawing" type="plane" pos="0 0 {BOARD_THICKNESS_M / 2 + 0.0003}" size="{DRAWING_HALF_X_M} {DRAWING_HALF_Y_M} 0.01"
            material="ink_mat" contype="0" conaffinity="0"/>
      {riser_geom}
    </body>
    <body name="eraser" pos="{ex} {ey} {TABLE_TOP_Z_M + 0.001}">
      <freejoint name="eraser"/>
      <geom name="eraser_felt" type="box" pos="0 0 {felt_z}" size="{half_l} {half_w} {felt_z}" mass="0.01" rgba="0.25 0.25 0.28 1"
            friction="{FELT_FRICTION} 0.005 0.0001" solref="{FELT_SOLREF}" solimp="{FELT_SOLIMP}" contype="2" conaffinity="2"/>
      <geom name="eraser_holder" type="box" pos="0 0 {holder_z}" size="{half_l} {half_w} {ERASER_HOLDER_HEIGHT_M / 2}" mass="0.06"
            rgba="0.15 0.35 0.75 1" friction="0.8 0.005 0.0001"/>
    </body>"""
        return ModelFragment(assets=assets, worldbody=worldbody)

    def bind(self, sim) -> None:
        """Ids, nominal body positions, texel coordinates; installs the erasing hook."""
        model = sim.model
        self.sim = sim
        self.table_body = model.body("table").id
        self.board_body = model.body("board").id
        self.eraser_body = model.body("eraser").id
        self.felt_geom = model.geom("eraser_felt").id
        self.holder_geom = model.geom("eraser_holder").id
        self.board_geom = model.geom("board").id
        self.eraser_geoms = (self.felt_geom, self.holder_geom)
        self.eraser_qpos = model.jnt_qposadr[model.joint("eraser").id]
        self.eraser_dof = model.jnt_dofadr[model.joint("eraser").id]
        self.texture_id = model.texture("ink_tex").id
        self.table_pos0 = model.body_pos[self.table_body].copy()
        self.board_pos0 = model.body_pos[self.board_body].copy()
        self.riser_nominal = self.geometry.riser_range_m[1]
        ix = (np.arange(self.nx) + 0.5) * TEXEL_M - DRAWING_HALF_X_M
        iy = (np.arange(self.ny) + 0.5) * TEXEL_M - DRAWING_HALF_Y_M
        self.texel_dx, self.texel_dy = np.meshgrid(ix, iy, indexing="ij")  # board-centred texel offsets
        self._force = np.zeros(6)
        self._tick = 0
        sim.add_step_hook(self._on_step)
        self._reset_counters()

    def _reset_counters(self) -> None:
        self.erased = np.zeros((self.nx, self.ny), dtype=bool)
        self.wipe_count = 0
        self._pressing = False
        self._below_checks = 0
        self._stroke_dir = 0
        self._stroke_extreme = 0.0
        self.press_force_n = 0.0
        self.max_press_force_n = 0.0
        self._eraser_in_tcp0: np.ndarray | None = None
        self._last_remaining_cm2: float | None = None
        self._texture_version += 1

    # ---- episode ----
    def reset(self, sim, rng: np.random.Generator) -> StartState:
        """Jitter table/board heights, place the eraser, draw a new drawing."""
        g = self.geometry
        model, data = sim.model, sim.data
        table_dz = float(rng.uniform(*g.table_offset_range_m))
        riser = float(rng.uniform(*g.riser_range_m))
        board_dx, board_dy = rng.uniform(-0.015, 0.015, 2)
        model.body_pos[self.table_body] = self.table_pos0 + [0.0, 0.0, table_dz]
        model.body_pos[self.board_body] = self.board_pos0 + [board_dx, board_dy, table_dz + riser - self.riser_nominal]
        self.table_top_z = TABLE_TOP_Z_M + table_dz
        self.board_surface_z = self.table_top_z + riser + BOARD_THICKNESS_M
        self.board_center_xy = np.array(BOARD_CENTER_XY_M) + [board_dx, board_dy]

        ex, ey = np.array(ERASER_CENTER_XY_M) + rng.uniform(-0.02, 0.02, 2)
        yaw = float(rng.uniform(-math.radians(15), math.radians(15)))
        q = self.eraser_qpos
        data.qpos[q : q + 3] = [ex, ey, self.table_top_z + 0.0005]
        data.qpos[q + 3 : q + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        data.qvel[self.eraser_dof : self.eraser_dof + 6] = 0.0

        palette = UNSEEN_INK if g.unseen_ink else TRAINING_INK
        self.ink_color = np.array(palette[int(rng.integers(len(palette)))])
        ink_center = rng.uniform(-0.005, 0.005, 2)
        self.ink = draw_ink(self.texel_dx, self.texel_dy, ink_center, rng, g.unseen_ink)
        self._reset_counters()
        # the start pose is fixed in the robot's base frame, as a real robot's home pose: it does not
        # follow the table, so a lower table (``table_height``, the training jitter) is seen lower
        start_z = TABLE_TOP_Z_M + START_HEIGHT_ABOVE_TABLE_M
        start = make_transform(rot_z(float(rng.uniform(-0.1, 0.1))) @ np.diag([1.0, -1.0, -1.0]), [0.45, 0.05, start_z])
        return StartState(world_T_tcp=start, gripper_width_m=0.08)

    def after_settle(self, sim) -> None:
        """Erasing and wipe counting start only once the robot is at rest."""
        self.erased[:] = False
        self.wipe_count = 0
        self._texture_version += 1

    def offset_board_height(self, dz_m: float) -> None:
        """Move the board by ``dz_m`` after a reset: the few-mm change a replayed press meets (the eraser stays put)."""
        self.sim.model.body_pos[self.board_body][2] += dz_m
        self.board_surface_z += dz_m
        self.sim.forward()

    # ---- physics-rate observation ----
    def felt_board_force_n(self) -> float:
        """Total normal force between the felt and the board now."""
        data = self.sim.data
        ncon = data.ncon
        if ncon == 0:
            return 0.0
        geoms = data.contact.geom[:ncon]  # the contact buffer holds stale entries past ncon
        felt, board = self.felt_geom, self.board_geom
        active = data.contact.efc_address[:ncon] >= 0  # contacts outside the margin carry no force
        pair = ((geoms[:, 0] == felt) & (geoms[:, 1] == board)) | ((geoms[:, 0] == board) & (geoms[:, 1] == felt))
        hits = np.flatnonzero(pair & active)
        total = 0.0
        for i in hits:
            mujoco.mj_contactForce(self.sim.model, data, int(i), self._force)
            total += self._force[0]
        return total

    def _on_step(self) -> None:
        self._tick += 1
        if self._tick % ERASE_PERIOD_TICKS:
            return
        force = self.felt_board_force_n()
        self.press_force_n = force
        self.max_press_force_n = max(self.max_press_force_n, force)
        data = self.sim.data
        eraser_pos = data.xpos[self.eraser_body]
        eraser_rot = data.xmat[self.eraser_body].reshape(3, 3)
        pressing = force > ERASE_THRESHOLD_N
        self._count_wipes(force, float(eraser_pos[1]))
        if not pressing or eraser_rot[2, 2] < math.cos(math.radians(ERASE_MAX_TILT_DEG)):
            return
        # felt footprint in board-centred coordinates; erase texels inside it
        offset = eraser_pos[:2] - self.board_center_xy
        along_x = eraser_rot[:2, 0] / (np.linalg.norm(eraser_rot[:2, 0]) or 1.0)
        rel_x = self.texel_dx - offset[0]
        rel_y = self.texel_dy - offset[1]
        local_l = rel_x * along_x[0] + rel_y * along_x[1]
        local_w = -rel_x * along_x[1] + rel_y * along_x[0]
        inside = (np.abs(local_l) <= ERASER_LENGTH_M / 2) & (np.abs(local_w) <= self.geometry.eraser_width_m / 2)
        newly = inside & self.ink & ~self.erased
        if newly.any():
            self.erased |= newly
            self._texture_version += 1

    def _count_wipes(self, force_n: float, stroke_coordinate: float) -> None:
        # hysteresis: a pressing spell starts above the threshold and ends only after
        # RELEASE_CHECKS checks below a quarter of it, so force ripple is not counted as wipes
        if force_n > ERASE_THRESHOLD_N:
            pressing = True
            self._below_checks = 0
        elif force_n < 0.25 * ERASE_THRESHOLD_N:
            self._below_checks += 1
            pressing = self._pressing and self._below_checks < RELEASE_CHECKS
        else:
            pressing = self._pressing
        if pressing and not self._pressing:
            self.wipe_count += 1
            self._stroke_dir = 0
            self._stroke_extreme = stroke_coordinate
        elif pressing:
            travel = stroke_coordinate - self._stroke_extreme
            if self._stroke_dir == 0 and abs(travel) >= STROKE_MIN_TRAVEL_M:
                self._stroke_dir = 1 if travel > 0 else -1
                self._stroke_extreme = stroke_coordinate
            elif self._stroke_dir != 0:
                if travel * self._stroke_dir > 0:
                    self._stroke_extreme = stroke_coordinate
                elif abs(travel) >= STROKE_MIN_TRAVEL_M:  # reversed: a new wipe
                    self.wipe_count += 1
                    self._stroke_dir = -self._stroke_dir
                    self._stroke_extreme = stroke_coordinate
        self._pressing = pressing

    # ---- verdicts ----
    @property
    def remaining_ink_cm2(self) -> float:
        """Ink area not yet erased."""
        return float(np.count_nonzero(self.ink & ~self.erased)) * (TEXEL_M * 100) ** 2

    def eraser_grasped(self) -> bool:
        """Both pads touch the eraser."""
        data = self.sim.data
        if data.ncon == 0:
            return False
        geoms = data.contact.geom[: data.ncon]
        touching = set()
        for pad in self.sim.pad_geom_ids:
            for eraser_geom in self.eraser_geoms:
                if np.any(((geoms[:, 0] == pad) & (geoms[:, 1] == eraser_geom)) | ((geoms[:, 0] == eraser_geom) & (geoms[:, 1] == pad))):
                    touching.add(pad)
        return len(touching) == 2

    def world_T_eraser(self) -> np.ndarray:
        """The eraser body pose (origin at the felt's bottom centre)."""
        data = self.sim.data
        return make_transform(data.xmat[self.eraser_body].reshape(3, 3), data.xpos[self.eraser_body])

    def evaluate(self, sim) -> TaskStatus:
        """Success when under 1 cm^2 is left within 5 wipes; more wipes end the episode as a failure."""
        remaining = self.remaining_ink_cm2
        grasped = self.eraser_grasped()
        tcp = sim.data.site_xpos[sim.tcp_site_id]
        world_R_tcp = sim.data.site_xmat[sim.tcp_site_id].reshape(3, 3)
        eraser_in_tcp = world_R_tcp.T @ (sim.data.xpos[self.eraser_body] - tcp)
        if grasped and self._eraser_in_tcp0 is None:
            self._eraser_in_tcp0 = eraser_in_tcp
        slip = float(np.linalg.norm(eraser_in_tcp - self._eraser_in_tcp0)) if self._eraser_in_tcp0 is not None else 0.0
        info = {
            "remaining_ink_cm2": remaining,
            "wipe_count": self.wipe_count,
            "press_force_n": self.press_force_n,
            "eraser_grasped": grasped,
            "eraser_slip_m": slip,
        }
        # reward: the fraction of the drawing erased since the last step, plus 1 on success
        total = max(float(np.count_nonzero(self.ink)) * (TEXEL_M * 100) ** 2, 1e-9)
        progress = (self._last_remaining_cm2 - remaining) / total if self._last_remaining_cm2 is not None else 0.0
        self._last_remaining_cm2 = remaining
        status = TaskStatus(info=info, reward=progress)
        if remaining < SUCCESS_REMAINING_CM2 and self.wipe_count <= MAX_WIPES:
            status.is_success = True
            status.terminated = True
            status.reward += 1.0
        elif self.wipe_count > MAX_WIPES:
            status.terminated = True
            status.failure = "too_many_wipes"
        elif sim.data.xpos[self.eraser_body][2] < self.table_top_z - 0.05:
            status.terminated = True
            status.failure = "eraser_fell_off_table"
        return status

    @classmethod
    def progress(cls, infos: Sequence[Mapping[str, Any]]) -> str:
        """The ink left at the end and the wipes it took, the hardest press: ``"3.21 cm^2 of ink left after 4 wipes
        (success: under 1 within 5); pressed at most 12.3 N"`` (two decimals: a success can leave 0.96)."""
        if not infos:
            return ""
        last = infos[-1]
        return (f"{last['remaining_ink_cm2']:.2f} cm^2 of ink left after {counted(int(last['wipe_count']), 'wipe')} (success: under "
                f"{SUCCESS_REMAINING_CM2:g} within {MAX_WIPES}); pressed at most "
                f"{max(info['press_force_n'] for info in infos):.1f} N")

    def privileged_state(self, sim) -> dict[str, Any]:
        """Eraser pose and size, board height and centre, remaining ink bounds (world x/y)."""
        remaining = self.ink & ~self.erased
        if remaining.any():
            xs = self.texel_dx[remaining] + self.board_center_xy[0]
            ys = self.texel_dy[remaining] + self.board_center_xy[1]
            ink_bounds = np.array([xs.min(), xs.max(), ys.min(), ys.max()])
        else:
            ink_bounds = None
        return {
            "world_T_eraser": self.world_T_eraser(),
            "eraser_size_m": np.array([ERASER_LENGTH_M, self.geometry.eraser_width_m, ERASER_FELT_HEIGHT_M + ERASER_HOLDER_HEIGHT_M]),
            "felt_height_m": ERASER_FELT_HEIGHT_M,
            "table_top_z_m": self.table_top_z,
            "board_surface_z_m": self.board_surface_z,
            "board_center_xy_m": self.board_center_xy.copy(),
            "board_half_size_m": np.array([BOARD_HALF_X_M, BOARD_HALF_Y_M]),
            "ink_bounds_xy_m": ink_bounds,
            "remaining_ink_cm2": self.remaining_ink_cm2,
            "wipe_count": self.wipe_count,
        }

    # ---- render ----
    def before_render(self, renderer) -> None:
        """Write the ink (minus what is erased) into the texture and upload it when it changed."""
        if self._uploaded_versions.get(id(renderer)) == self._texture_version:
            return
        model = self.sim.model
        remaining = self.ink & ~self.erased
        colours = np.where(remaining[..., None], self.ink_color, np.array(BOARD_WHITE))
        # texture columns run along board x (width = nx), rows along board y (height = ny), row 0 at +y
        texture = (255 * colours).astype(np.uint8).transpose(1, 0, 2)
        adr = model.tex_adr[self.texture_id]
        size = self.nx * self.ny * 3
        model.tex_data[adr : adr + size] = texture[::-1].reshape(-1)
        renderer.upload_texture(self.texture_id)
        self._uploaded_versions[id(renderer)] = self._texture_version
