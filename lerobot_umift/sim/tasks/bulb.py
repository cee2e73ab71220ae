"""Bayonet lightbulb insertion (SPEC 7): align the pins with the slots, push against the spring, twist, let it seat.

Modelling choice: the bayonet is built from contacts, not from a joint-space mechanism, so every
force the fingers feel comes from the pins, the base and the plunger touching the socket.

- Bulb (a free body, pre-grasped and handed over as in skewering): a base cylinder with two pins
  sticking out on opposite sides (rectangular in section: a round pin pressed against a wall's lower
  edge by the twist would wedge itself under it and seat with less than the spring's force), a grip section the pads squeeze (a box, so box-box
  contacts give the pads a real patch that transmits the twist) and the glass (visual).
- Socket (fixed): a collar ring of :data:`SEGMENTS` box segments around a bore with 1.5 mm
  clearance; two slots (segments left out at 0 and 180 deg) let the pins down; below the collar a
  cavity lets them turn; the two collar segments :data:`LOCK_DEG` past each slot are
  :data:`NOTCH_DEPTH_M` shorter underneath: those recesses are the notches.
- Electrode: a plunger on a vertical slide joint with a spring (stiffness per scenario); the base
  lands on it when the pins are halfway down the slots. The pins clear the collar only once the
  spring is compressed by :data:`CLEAR_COMPRESSION_M`, i.e. with at least :attr:`BulbGeometry.seat_force_n`
  (15 N; ``stiffer_socket`` 20 N). Twisted under the collar and released, the spring lifts the pins
  into the notches and keeps pushing: seated.

The bulb lights (``info["lit"]``, emissive glass in the render) only when both pins sit in their
notches (angle and height) with the spring compressed. Twisting without pushing stops at the slot
walls; pushing misaligned lands the pins on the collar top; neither lights it.

Scenarios: ``normal``, ``table_height`` (table 5 cm lower), ``stiffer_socket`` (20 N spring).
Safety: 50 N on the grasp axis (SPEC 4), 20 N on the other axes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from lerobot_umift.control.safety import SafetyConfig
from lerobot_umift.geometry import make_transform, rotation_to_quaternion
from lerobot_umift.geometry.se3 import rot_z
from lerobot_umift.sim.robot_model import CAMERA_NAME
from lerobot_umift.sim.scene import ModelFragment
from lerobot_umift.sim.tasks.base import StartState, Task, TaskStatus, counted, register_task
from lerobot_umift.sim.visibility import ring_points, subtree_geoms, visible_fraction

BULB_GRASP_AXIS_LIMIT_N = 50.0  # SPEC 4: lightbulb task
SEGMENTS = 36  # 10 deg collar segments
SEGMENT_DEG = 360.0 / SEGMENTS
SLOT_HALF_DEG = 10.0  # slot: two segments wide
LOCK_DEG = 40.0  # notch centre past each slot
NOTCH_HALF_DEG = 10.0  # notch: two segments wide
COLLAR_HEIGHT_M = 0.006
COLLAR_R_IN_M = 0.0125
COLLAR_R_OUT_M = 0.019
NOTCH_DEPTH_M = 0.002
CAVITY_DEPTH_M = 0.016  # below the collar
CAVITY_R_IN_M = 0.0165
BASE_RADIUS_M = 0.011
BASE_LENGTH_M = 0.022
PIN_HEIGHT_M = 0.004  # pin axis above the base bottom
PIN_RADIUS_M = 0.0015  # half the pin's height
PIN_HALF_WIDTH_M = 0.001  # half the pin's width (tangential): a few degrees of play in slot and notch
PIN_REACH_M = 0.0145  # pin tip radius
PLUNGER_RADIUS_M = 0.007
PLUNGER_TOP_M = -0.008  # free plunger top below the collar top: the base lands on it mid-slot
PLUNGER_TRAVEL_M = 0.012
# pins clear the collar underside once the base bottom is below -(collar + pin height + pin radius)
CLEAR_DEPTH_M = COLLAR_HEIGHT_M + PIN_HEIGHT_M + PIN_RADIUS_M  # 11.5 mm below the collar top
CLEAR_COMPRESSION_M = CLEAR_DEPTH_M + PLUNGER_TOP_M  # 3.5 mm of spring travel
BORE_CLEARANCE_M = COLLAR_R_IN_M - BASE_RADIUS_M  # how far off the axis the base still goes into the bore
PIN_FITS_SLOT_DEG = SLOT_HALF_DEG - math.degrees(PIN_HALF_WIDTH_M / COLLAR_R_IN_M)  # pin angle off a slot that goes down
SEATED_DEPTH_M = COLLAR_HEIGHT_M - NOTCH_DEPTH_M + PIN_HEIGHT_M + PIN_RADIUS_M  # pins up in the notches: 9.5 mm
MIN_SEATED_COMPRESSION_M = 0.0005
SEATED_MIN_RISE_M = 0.0005  # how far a pin's top must be up in the recess to count as locked
GRIP_HALF_M = 0.017  # the pads squeeze a 34 mm grip
GRIP_HALF_HEIGHT_M = 0.016
GRIP_CENTRE_M = BASE_LENGTH_M + GRIP_HALF_HEIGHT_M  # above the base bottom
BULB_MASS_KG = 0.04
GLASS_FRICTION = (0.7, 0.005, 0.0001)
HANDOVER_FORCE_N = 1.5
# Metal on metal (pins, collar, plunger): stiff contacts given directly (not scaled by the light
# bulb's mass; MuJoCo's default would let a twisted pin sink millimetres into a slot wall).
METAL_SOLREF = "-100000 -600"
HANDOVER_TIMEOUT_S = 1.0
MAX_SLIP_M = 0.015
TABLE_TOP_Z_M = 0.0
SOCKET_XY_M = (0.55, 0.05)
SOCKET_BODY_HEIGHT_M = 0.04  # collar top above the table
START_HEIGHT_ABOVE_COLLAR_M = 0.06  # the bulb's bottom above the nominal collar top at the start


@dataclass(frozen=True)
class BulbGeometry:
    """Per-scenario socket.

    Args:
        seat_force_n: spring force at the clearing compression (what a push must reach).
        table_offset_range_m: table height jitter.
    """

    seat_force_n: float = 15.0
    table_offset_range_m: tuple[float, float] = (-0.01, 0.01)

    @property
    def spring_stiffness_n_per_m(self) -> float:
        """Plunger spring stiffness that needs ``seat_force_n`` to clear the collar."""
        return self.seat_force_n / CLEAR_COMPRESSION_M


SCENARIO_GEOMETRY = {
    "normal": BulbGeometry(),
    "table_height": BulbGeometry(table_offset_range_m=(-0.05, -0.05)),
    "stiffer_socket": BulbGeometry(seat_force_n=20.0),
}


def _ring(prefix: str, r_in: float, r_out: float, z_low: float, z_high: float, skip: set[int], rgba: str) -> str:
    """Box segments of a ring (socket frame), leaving out the indices in ``skip``."""
    out = []
    half_radial = (r_out - r_in) / 2
    radius = (r_in + r_out) / 2
    # sized to the inner edge, where the pins touch: a slot is exactly its nominal width there (the
    # sub-mm cracks this leaves at the outer edge are far narrower than a pin)
    half_tangential = r_in * math.tan(math.radians(SEGMENT_DEG / 2))
    half_z = (z_high - z_low) / 2
    for i in range(SEGMENTS):
        if i in skip:
            continue
        angle = math.radians((i + 0.5) * SEGMENT_DEG)
        quat = " ".join(f"{v:.9g}" for v in rotation_to_quaternion(rot_z(angle)))
        out.append(
            f'<geom name="{prefix}_{i}" type="box" pos="{radius * math.cos(angle):.6g} {radius * math.sin(angle):.6g} {(z_low + z_high) / 2:.6g}" '
            f'quat="{quat}" size="{half_radial:.6g} {half_tangential:.6g} {half_z:.6g}" rgba="{rgba}" contype="4" conaffinity="4" '
            f'friction="0.4 0.005 0.0001" solref="{METAL_SOLREF}"/>'
        )
    return "\n      ".join(out)


def _segments_between(low_deg: float, high_deg: float) -> set[int]:
    """Indices of the segments whose centre lies in [low, high) degrees (mod 360)."""
    out = set()
    for i in range(SEGMENTS):
        centre = (i + 0.5) * SEGMENT_DEG
        for shift in (-360.0, 0.0, 360.0):
            if low_deg <= centre + shift < high_deg:
                out.add(i)
    return out


SLOT_SEGMENTS = _segments_between(-SLOT_HALF_DEG, SLOT_HALF_DEG) | _segments_between(180 - SLOT_HALF_DEG, 180 + SLOT_HALF_DEG)
NOTCH_SEGMENTS = _segments_between(LOCK_DEG - NOTCH_HALF_DEG, LOCK_DEG + NOTCH_HALF_DEG) | _segments_between(
    180 + LOCK_DEG - NOTCH_HALF_DEG, 180 + LOCK_DEG + NOTCH_HALF_DEG
)


def wrap_deg(angle: float) -> float:
    """An angle in (-180, 180] degrees."""
    return (angle + 180.0) % 360.0 - 180.0


def pin_turn_deg(angles_deg: Sequence[float] | np.ndarray) -> float:
    """Net turn (deg, + is +yaw) over a sequence of ``info["pin_angle_deg"]``, the pins' angle from the nearest
    slot, which repeats every 180 deg (two pins, two slots): unwrapped with that period, last minus first."""
    unwrapped = np.unwrap(np.asarray(angles_deg, dtype=float), period=180.0)
    return float(unwrapped[-1] - unwrapped[0])


@register_task
class BulbInsertionTask(Task):
    """Insert the pre-grasped bayonet bulb into the socket until it lights (SPEC 7)."""

    name = "BulbInsertion-v0"
    scenarios = ("normal", "table_height", "stiffer_socket")
    max_episode_steps = 150
    description = "Insert the bayonet lightbulb into the socket: align the pins, push, twist until it lights."

    def __init__(self, scenario: str | None = None) -> None:
        super().__init__(scenario)
        self.geometry = SCENARIO_GEOMETRY[self.scenario]
        self._force = np.zeros(6)
        self.lit = False

    @property
    def safety(self) -> SafetyConfig:
        """SPEC 4: 50 N on the grasp axis for the lightbulb, 20 N on the other axes."""
        return SafetyConfig(grasp_axis_limit_n=BULB_GRASP_AXIS_LIMIT_N)

    # ---- model ----
    def fragment(self) -> ModelFragment:
        """Table, socket (collar, slots, notches, cavity, spring plunger), bulb, hand-over weld."""
        g = self.geometry
        sx, sy = SOCKET_XY_M
        full = set(range(SEGMENTS))
        collar = _ring("collar", COLLAR_R_IN_M, COLLAR_R_OUT_M, -COLLAR_HEIGHT_M, 0.0, SLOT_SEGMENTS | NOTCH_SEGMENTS, "0.85 0.85 0.8 1")
        notches = _ring("notch", COLLAR_R_IN_M, COLLAR_R_OUT_M, -COLLAR_HEIGHT_M + NOTCH_DEPTH_M, 0.0, full - NOTCH_SEGMENTS, "0.8 0.8 0.75 1")
        cavity = _ring("cavity", CAVITY_R_IN_M, COLLAR_R_OUT_M, -COLLAR_HEIGHT_M - CAVITY_DEPTH_M, -COLLAR_HEIGHT_M, set(), "0.3 0.3 0.32 1")
        floor_z = -COLLAR_HEIGHT_M - CAVITY_DEPTH_M
        stiffness = g.spring_stiffness_n_per_m
        assets = """
    <material name="table_mat" rgba="0.62 0.48 0.33 1" reflectance="0"/>
    <material name="bulb_glass" rgba="0.92 0.92 0.88 0.55" emission="0" specular="0.5"/>"""
        worldbody = f"""
    <body name="table" pos="0.6 0 {TABLE_TOP_Z_M - 0.02}">
      <geom name="table" type="box" size="0.4 0.55 0.02" material="table_mat" friction="0.6 0.005 0.0001" contype="3" conaffinity="3"/>
      <geom type="box" pos="0 0 -0.37" size="0.38 0.53 0.35" rgba="0.45 0.35 0.25 1" contype="0" conaffinity="0" group="1"/>
    </body>
    <body name="socket" pos="{sx} {sy} {TABLE_TOP_Z_M + SOCKET_BODY_HEIGHT_M}">
      {collar}
      {notches}
      {cavity}
      <geom name="socket_floor" type="cylinder" pos="0 0 {floor_z - 0.002:.6g}" size="{COLLAR_R_OUT_M} 0.002" rgba="0.3 0.3 0.32 1" contype="4" conaffinity="4"/>
      <geom type="cylinder" pos="0 0 {(floor_z - 0.004 - SOCKET_BODY_HEIGHT_M) / 2:.6g}" size="0.024 {(SOCKET_BODY_HEIGHT_M + floor_z - 0.004) / 2:.6g}"
            rgba="0.2 0.2 0.22 1" contype="0" conaffinity="0"/>
      <geom type="cylinder" pos="0 0 {floor_z / 2:.6g}" size="0.0215 {-floor_z / 2:.6g}" rgba="0.35 0.35 0.38 0.35" contype="0" conaffinity="0"/>
      <body name="plunger" pos="0 0 {PLUNGER_TOP_M}" gravcomp="1">
        <joint name="plunger" type="slide" axis="0 0 1" range="{-PLUNGER_TRAVEL_M} 0" stiffness="{stiffness:.6g}" springref="0" damping="5"
               armature="0.05" solreflimit="0.004 1"/>
        <geom name="plunger" type="cylinder" pos="0 0 -0.003" size="{PLUNGER_RADIUS_M} 0.003" mass="0.2" rgba="0.8 0.6 0.2 1"
              contype="4" conaffinity="4" friction="0.5 0.005 0.0001" solref="{METAL_SOLREF}"/>
      </body>
    </body>
    <body name="bulb" pos="{sx} {sy} 0.3">
      <freejoint name="bulb"/>
      <geom name="bulb_base" type="cylinder" pos="0 0 {BASE_LENGTH_M / 2}" size="{BASE_RADIUS_M} {BASE_LENGTH_M / 2}" mass="{0.25 * BULB_MASS_KG}"
            rgba="0.75 0.72 0.6 1" contype="4" conaffinity="4" friction="0.4 0.005 0.0001" solref="{METAL_SOLREF}"/>
      <geom name="bulb_pin_0" type="box" pos="{(BASE_RADIUS_M - 0.002 + PIN_REACH_M) / 2:.6g} 0 {PIN_HEIGHT_M}"
            size="{(PIN_REACH_M - BASE_RADIUS_M + 0.002) / 2:.6g} {PIN_HALF_WIDTH_M} {PIN_RADIUS_M}" mass="0.001" rgba="0.7 0.7 0.72 1"
            contype="4" conaffinity="4" friction="0.4 0.005 0.0001" solref="{METAL_SOLREF}"/>
      <geom name="bulb_pin_1" type="box" pos="{-(BASE_RADIUS_M - 0.002 + PIN_REACH_M) / 2:.6g} 0 {PIN_HEIGHT_M}"
            size="{(PIN_REACH_M - BASE_RADIUS_M + 0.002) / 2:.6g} {PIN_HALF_WIDTH_M} {PIN_RADIUS_M}" mass="0.001" rgba="0.7 0.7 0.72 1"
            contype="4" conaffinity="4" friction="0.4 0.005 0.0001" solref="{METAL_SOLREF}"/>
      <geom name="bulb_grip" type="box" pos="0 0 {GRIP_CENTRE_M}" size="{GRIP_HALF_M} {GRIP_HALF_M} {GRIP_HALF_HEIGHT_M}" mass="{0.5 * BULB_MASS_KG}"
            rgba="0 0 0 0" friction="{' '.join(map(str, GLASS_FRICTION))}" condim="4" priority="1" solref="0.004 1" solimp="0.95 0.99 0.0005"
            contype="1" conaffinity="1" group="3"/>
      <geom name="bulb_glass" type="cylinder" pos="0 0 {GRIP_CENTRE_M}" size="{GRIP_HALF_M + 0.0005} {GRIP_HALF_HEIGHT_M}" material="bulb_glass"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="bulb_dome" type="sphere" pos="0 0 {BASE_LENGTH_M + 2 * GRIP_HALF_HEIGHT_M + 0.012}" size="0.024" material="bulb_glass"
            contype="0" conaffinity="0" mass="{0.25 * BULB_MASS_KG}"/>
    </body>"""
        equality = """
    <weld name="handover" body1="gripper" body2="bulb" active="false" solref="0.01 1"/>"""
        return ModelFragment(assets=assets, worldbody=worldbody, equality=equality)

    def bind(self, sim) -> None:
        """Ids; installs the hand-over and contact hook."""
        model = sim.model
        self.sim = sim
        self.table_body = model.body("table").id
        self.socket_body = model.body("socket").id
        self.socket_geoms = subtree_geoms(model, self.socket_body)
        self.wrist_camera = model.camera(CAMERA_NAME).id
        self.bulb_body = model.body("bulb").id
        self.grip_geom = model.geom("bulb_grip").id
        self.pin_geoms = (model.geom("bulb_pin_0").id, model.geom("bulb_pin_1").id)
        self.glass_material = model.material("bulb_glass").id
        self.glass_rgba0 = model.mat_rgba[self.glass_material].copy()
        self.bulb_qpos = model.jnt_qposadr[model.joint("bulb").id]
        self.bulb_dof = model.jnt_dofadr[model.joint("bulb").id]
        self.plunger_qpos = model.jnt_qposadr[model.joint("plunger").id]
        self.handover_eq = model.equality("handover").id
        self.socket_pos0 = model.body_pos[self.socket_body].copy()
        self.table_pos0 = model.body_pos[self.table_body].copy()
        self.flange_to_tcp_m = sim.robot_config.flange_to_tcp_m
        sim.add_step_hook(self._on_step)
        self._reset_counters()

    def _reset_counters(self) -> None:
        self.handed_over = False
        self._armed = False
        self._start_time_s = 0.0
        self.pad_forces_n = np.zeros(2)
        self.lit = False
        self.bulb_in_tcp0: np.ndarray | None = None
        self.slip_m = 0.0

    # ---- episode ----
    def reset(self, sim, rng: np.random.Generator) -> StartState:
        """Place the socket (random yaw), the bulb in the fingers (random yaw relative to the slots)."""
        model, data = sim.model, sim.data
        g = self.geometry
        table_dz = float(rng.uniform(*g.table_offset_range_m))
        socket_dxy = rng.uniform(-0.02, 0.02, 2)
        self.socket_yaw = float(rng.uniform(-math.pi, math.pi))
        model.body_pos[self.table_body] = self.table_pos0 + [0.0, 0.0, table_dz]
        model.body_pos[self.socket_body] = self.socket_pos0 + [socket_dxy[0], socket_dxy[1], table_dz]
        model.body_quat[self.socket_body] = rotation_to_quaternion(rot_z(self.socket_yaw))
        self.table_top_z = TABLE_TOP_Z_M + table_dz
        self.collar_top = np.array([SOCKET_XY_M[0] + socket_dxy[0], SOCKET_XY_M[1] + socket_dxy[1], self.table_top_z + SOCKET_BODY_HEIGHT_M])
        # the bulb sits at a slightly different spot on the pads each time (TCP x and along the fingers)
        self.grasp_offset_tcp = np.array([rng.uniform(-0.003, 0.003), 0.0, rng.uniform(-0.004, 0.004)])
        # pins start 5-50 deg before a slot (the expert's search turns in +yaw)
        pin_offset = -math.radians(float(rng.uniform(5.0, 50.0)))
        tcp_yaw = self.socket_yaw + pin_offset + (math.pi if rng.random() < 0.5 else 0.0)
        world_R_tcp = rot_z(tcp_yaw) @ np.diag([1.0, -1.0, -1.0])
        tcp_T_bulb = make_transform(np.diag([1.0, -1.0, -1.0]), self.grasp_offset_tcp + [0.0, 0.0, GRIP_CENTRE_M])
        # the start height is fixed in the robot's base frame (a home pose), not above the jittered or
        # lowered socket: a lower table is seen lower and needs a longer way down
        bottom_z = TABLE_TOP_Z_M + SOCKET_BODY_HEIGHT_M + START_HEIGHT_ABOVE_COLLAR_M
        start_xy = self.collar_top[:2] + rng.uniform(-0.04, 0.04, 2)
        world_T_tcp = make_transform(world_R_tcp, [start_xy[0], start_xy[1], bottom_z + GRIP_CENTRE_M + self.grasp_offset_tcp[2]])
        world_T_bulb = world_T_tcp @ tcp_T_bulb
        q = self.bulb_qpos
        data.qpos[q : q + 3] = world_T_bulb[:3, 3]
        data.qpos[q + 3 : q + 7] = rotation_to_quaternion(world_T_bulb[:3, :3])
        data.qvel[self.bulb_dof : self.bulb_dof + 6] = 0.0
        gripper_T_bulb = make_transform(np.eye(3), [0.0, 0.0, self.flange_to_tcp_m]) @ tcp_T_bulb
        model.eq_data[self.handover_eq, 3:6] = gripper_T_bulb[:3, 3]
        model.eq_data[self.handover_eq, 6:10] = rotation_to_quaternion(gripper_T_bulb[:3, :3])
        model.eq_data[self.handover_eq, 10] = 1.0
        data.eq_active[self.handover_eq] = True
        self._reset_counters()
        return StartState(world_T_tcp=world_T_tcp, gripper_width_m=2 * GRIP_HALF_M + 0.004)

    def after_settle(self, sim) -> None:
        """The hand-over clock starts once the robot is at rest."""
        self._start_time_s = sim.time_s
        self._armed = True

    # ---- physics-rate observation ----
    def _pad_forces(self) -> np.ndarray:
        sim = self.sim
        data = sim.data
        pads = np.zeros(2)
        ncon = data.ncon
        if ncon == 0:
            return pads
        geoms = data.contact.geom[:ncon]
        active = data.contact.efc_address[:ncon] >= 0
        for side, pad in enumerate(sim.pad_geom_ids):
            pair = ((geoms[:, 0] == pad) & (geoms[:, 1] == self.grip_geom)) | ((geoms[:, 1] == pad) & (geoms[:, 0] == self.grip_geom))
            for i in np.flatnonzero(pair & active):
                mujoco.mj_contactForce(sim.model, data, int(i), self._force)
                pads[side] += self._force[0]
        return pads

    def _on_step(self) -> None:
        data = self.sim.data
        self.pad_forces_n = self._pad_forces()
        if self._armed and not self.handed_over and (
            self.pad_forces_n.min() >= HANDOVER_FORCE_N or data.time - self._start_time_s > HANDOVER_TIMEOUT_S
        ):
            data.eq_active[self.handover_eq] = False
            self.handed_over = True

    # ---- state ----
    def world_T_bulb(self) -> np.ndarray:
        """The bulb pose (origin at the base bottom centre, z along the bulb towards the glass)."""
        data = self.sim.data
        return make_transform(data.xmat[self.bulb_body].reshape(3, 3), data.xpos[self.bulb_body])

    def world_T_socket(self) -> np.ndarray:
        """The socket frame (origin at the collar top centre, x towards the first slot)."""
        data = self.sim.data
        return make_transform(data.xmat[self.socket_body].reshape(3, 3), data.xpos[self.socket_body])

    def pins_in_socket(self) -> np.ndarray:
        """Each pin's (angle from its slot in deg, height of its axis below the collar top in m), shape (2, 2)."""
        socket = self.world_T_socket()
        out = np.zeros((2, 2))
        bulb = self.world_T_bulb()
        for k, sign in enumerate((1.0, -1.0)):
            pin_world = bulb[:3, :3] @ np.array([sign * (PIN_REACH_M - PIN_RADIUS_M), 0.0, PIN_HEIGHT_M]) + bulb[:3, 3]
            p = socket[:3, :3].T @ (pin_world - socket[:3, 3])
            direction = socket[:3, :3].T @ bulb[:3, :3] @ np.array([sign, 0.0, 0.0])  # where the pin points
            angle = math.degrees(math.atan2(direction[1], direction[0]))
            slot = 0.0 if abs(wrap_deg(angle)) < 90.0 else 180.0
            out[k] = (wrap_deg(angle - slot), -p[2])
        return out

    def offset_socket_height(self, dz_m: float) -> None:
        """Move the socket (and the table) by ``dz_m`` after a reset: the few-mm geometric change a replayed trajectory meets."""
        self.sim.model.body_pos[self.socket_body][2] += dz_m
        self.sim.model.body_pos[self.table_body][2] += dz_m
        self.collar_top[2] += dz_m
        self.table_top_z += dz_m
        self.sim.forward()

    def axis_offset_m(self) -> float:
        """How far the bulb's base centre is off the bore's axis, sideways in the socket frame."""
        socket = self.world_T_socket()
        lateral = socket[:3, :3].T @ (self.world_T_bulb()[:3, 3] - socket[:3, 3])
        return float(np.hypot(lateral[0], lateral[1]))

    def plunger_compression_m(self) -> float:
        """How far the bulb has pushed the plunger down."""
        return float(-self.sim.data.qpos[self.plunger_qpos])

    def is_lit(self) -> bool:
        """Both pins up in their notches with the spring compressed."""
        pins = self.pins_in_socket()
        in_notch = np.abs(pins[:, 0] - LOCK_DEG) <= NOTCH_HALF_DEG
        # locked: the pin's top is up inside the recess, above the underside of the neighbouring segments
        top = COLLAR_HEIGHT_M - NOTCH_DEPTH_M + PIN_RADIUS_M  # pin axis depth when pressed against the notch ceiling
        raised = (pins[:, 1] <= COLLAR_HEIGHT_M + PIN_RADIUS_M - SEATED_MIN_RISE_M) & (pins[:, 1] >= top - 0.001)
        centred = self.axis_offset_m() < BORE_CLEARANCE_M + 0.0005  # inside the bore
        return bool(centred and in_notch.all() and raised.all() and self.plunger_compression_m() >= MIN_SEATED_COMPRESSION_M)

    def socket_rim_visible_fraction(self) -> float:
        """Share of the collar's top face the wrist camera sees directly (16 points on its mid-radius ring).

        The policy's only cue for where the socket is before contact. The bulb hangs between the
        camera and the table, so from some starts the socket is behind it (seen at most through its
        translucent glass, which counts as hidden).
        """
        rim = ring_points(self.world_T_socket(), (COLLAR_R_IN_M + COLLAR_R_OUT_M) / 2)
        return visible_fraction(self.sim.model, self.sim.data, self.wrist_camera, rim, self.socket_geoms)

    def evaluate(self, sim) -> TaskStatus:
        """Success when lit; a dropped or slipped bulb ends the episode."""
        world_R_tcp = sim.data.site_xmat[sim.tcp_site_id].reshape(3, 3)
        world_T_tcp = make_transform(world_R_tcp, sim.data.site_xpos[sim.tcp_site_id])
        tcp_T_bulb = np.linalg.inv(world_T_tcp) @ self.world_T_bulb()
        if self.handed_over and self.bulb_in_tcp0 is None:
            self.bulb_in_tcp0 = tcp_T_bulb
        if self.bulb_in_tcp0 is not None:
            self.slip_m = float(np.linalg.norm(tcp_T_bulb[:3, 3] - self.bulb_in_tcp0[:3, 3]))
        self.lit = self.is_lit()
        pins = self.pins_in_socket()
        grasped = bool(self.pad_forces_n.min() > 0.0)
        info = {
            "bulb_axis_offset_m": self.axis_offset_m(),
            "socket_rim_visible_fraction": self.socket_rim_visible_fraction(),
            "lit": self.lit,
            "pin_angle_deg": float(np.mean(pins[:, 0])),
            "pin_depth_m": float(np.mean(pins[:, 1])),
            "plunger_compression_m": self.plunger_compression_m(),
            "spring_force_n": self.geometry.spring_stiffness_n_per_m * self.plunger_compression_m(),
            "bulb_slip_m": self.slip_m,
            "bulb_grasped": grasped,
        }
        status = TaskStatus(info=info)
        if self.lit:
            status.is_success = status.terminated = True
            status.reward = 1.0
        elif self.slip_m > MAX_SLIP_M:
            status.terminated, status.failure = True, "bulb_slipped"
        elif self.handed_over and not grasped and self.sim.data.xpos[self.bulb_body][2] < self.table_top_z + 0.01:
            status.terminated, status.failure = True, "bulb_dropped"
        return status

    @classmethod
    def progress(cls, infos: Sequence[Mapping[str, Any]]) -> str:
        """How close the bulb came to the bore's axis, how often it was there with the pins at a slot, how close it
        came while the pins were at a slot, how far it turned them and how far the plunger went: ``"closest 1.3 mm
        off the socket's axis; within the bore's 1.5 mm for 6 steps, 0 of them with the pins at a slot; the pins at a
        slot for 15 steps, at best 3.3 mm off the axis; turned +130 deg in all; plunger pushed 0.0 of the 3.5 mm the
        pins need"``."""
        if not infos:
            return ""
        offsets = np.array([info["bulb_axis_offset_m"] for info in infos])
        angles = np.array([info["pin_angle_deg"] for info in infos])
        at_slot = np.abs(angles) < PIN_FITS_SLOT_DEG
        centred = offsets < BORE_CLEARANCE_M
        pushed = max(0.0, *(info["plunger_compression_m"] for info in infos))  # the free plunger reads -0.0
        slot = (f"the pins at a slot for {counted(int(at_slot.sum()), 'step')}, at best {offsets[at_slot].min() * 1e3:.1f} mm "
                "off the axis" if at_slot.any() else "the pins never at a slot")
        return (f"closest {offsets.min() * 1e3:.1f} mm off the socket's axis; within the bore's "
                f"{BORE_CLEARANCE_M * 1e3:.1f} mm for {counted(int(centred.sum()), 'step')}, {int((centred & at_slot).sum())} "
                f"of them with the pins at a slot; {slot}; turned {pin_turn_deg(angles):+.0f} deg in all; plunger pushed "
                f"{pushed * 1e3:.1f} of the {CLEAR_COMPRESSION_M * 1e3:.1f} mm the pins need")

    def privileged_state(self, sim) -> dict[str, Any]:
        """Bulb and socket poses, pin state, spring compression."""
        return {
            "world_T_bulb": self.world_T_bulb(),
            "world_T_socket": self.world_T_socket(),
            "collar_top_m": self.collar_top.copy(),
            "pins_in_socket": self.pins_in_socket(),
            "plunger_compression_m": self.plunger_compression_m(),
            "handed_over": self.handed_over,
            "lit": self.lit,
            "grip_width_m": 2 * GRIP_HALF_M,
            "table_top_z_m": self.table_top_z,
        }

    # ---- render ----
    def before_render(self, renderer) -> None:
        """Glow when lit (the material's emission and colour)."""
        model = self.sim.model
        if self.lit:
            model.mat_emission[self.glass_material] = 1.0
            model.mat_rgba[self.glass_material] = (1.0, 0.9, 0.45, 0.95)
        else:
            model.mat_emission[self.glass_material] = 0.0
            model.mat_rgba[self.glass_material] = self.glass_rgba0
