"""Zucchini skewering (SPEC 7): push a pre-grasped slice onto a spike until it is fully punctured.

Scene: a spike (or a fork) stands on the table; a zucchini slice (a disc, its axis along the
approach axis) starts between the fingers, pinched on its rim, at a position along the pads that
varies per seed. A person "hands it over": the slice is welded to the gripper until both pads
squeeze it with :data:`HANDOVER_FORCE_N` (or :data:`HANDOVER_TIMEOUT_S` passes); from then on only
pad friction holds it (a free body, ``condim`` 4 with torsional friction, so the grasp resists
rotation about the grasp axis only as much as the squeeze allows).

Puncture (all in the physics, gated by a hook): the spike's tip is a real contact until the
normal force it presses into the slice's bottom face passes the scenario's threshold; then that
contact is switched off and a ``connect`` constraint ties the slice at the pierced point to a
carriage on a slide joint along the spike, whose ``frictionloss`` (a constant cutting force) and
damping resist the slide.
Both forces act on the slice and reach the pads as shear, so a weak grasp slips up the pads or
rotates about the grasp axis. Only contacts on the face count towards the threshold, at least a
spike radius inside the rim (:func:`is_face_contact`): a slice that comes down beside the spike and
presses its rim on the shaft, or on the tip from the side, is pushed aside, never skewered.

Success: the slice slides :data:`EXIT_MARGIN_M` past its thickness down the spike (the tip shows
on top) with less than :data:`MAX_ROTATION_DEG` of rotation relative to the fingers. Slip
(displacement of the slice in the TCP frame since the handover) and rotation are measured every
env step and reported in ``info``.

Scenarios (the paper's four): ``normal`` (1 cm green slice, 15 N), ``yellow`` (an unseen colour),
``thicker`` (2 cm, 22 N), ``fork`` (three tines on a fork instead of the spike, 22 N).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from lerobot_umift.geometry import make_transform, rotation_to_quaternion
from lerobot_umift.geometry.se3 import log_so3, rot_z
from lerobot_umift.sim.scene import ModelFragment
from lerobot_umift.sim.tasks.base import StartState, Task, TaskStatus, register_task

SLICE_RADIUS_M = 0.02
SLICE_MASS_KG = 0.012  # a 4 cm x 1 cm zucchini disc
# Wet zucchini on rubber: lower than the pad's own friction, so the slice's parameters win (priority).
SLICE_FRICTION = (0.8, 0.004, 0.0001)
MAX_ROTATION_DEG = 45.0  # SPEC 7
MAX_SLIP_M = 0.015  # beyond this the slice has slid out of the pad area
EXIT_MARGIN_M = 0.005  # the tip must come out this far above the top face
HANDOVER_FORCE_N = 1.5  # per pad: the person lets go once the fingers squeeze
HANDOVER_TIMEOUT_S = 1.0
SPIKE_RADIUS_M = 0.002
SPIKE_TIP_HEIGHT_M = 0.07
SPIKE_BASE_HALF_M = (0.025, 0.025, 0.006)
TABLE_TOP_Z_M = 0.0
SPIKE_XY_M = (0.55, 0.05)
FORK_TINE_SPACING_M = 0.007
START_HEIGHT_ABOVE_TIP_M = 0.07
# The flesh around the spike: a stiff spring-damper (direct N/m, N·s/m) independent of the light
# slice's mass (MuJoCo's default mass-scaled softness would let the carriage lag by centimetres).
PIERCED_SOLREF = "-100000 -600"  # slice bottom above the tip at the start

GREEN = (0.35, 0.6, 0.25)
GREEN_FLESH = (0.85, 0.9, 0.65)
YELLOW = (0.95, 0.8, 0.15)
YELLOW_FLESH = (0.98, 0.95, 0.7)


@dataclass(frozen=True)
class SkewerGeometry:
    """Per-scenario slice and spike.

    Args:
        thickness_m: slice thickness.
        puncture_force_n: normal force of the tip(s) on the bottom face that breaks the skin.
        cutting_force_n: constant resistance of the flesh while it slides down (carriage friction loss).
        cutting_damping_ns_per_m: viscous part of the cutting resistance.
        skin_rgb, flesh_rgb: colours (the flesh shows on the faces, the skin on the rim).
        fork: three tines on a fork instead of one spike.
    """

    thickness_m: float = 0.01
    puncture_force_n: float = 15.0
    cutting_force_n: float = 5.0
    cutting_damping_ns_per_m: float = 150.0
    skin_rgb: tuple[float, float, float] = GREEN
    flesh_rgb: tuple[float, float, float] = GREEN_FLESH
    fork: bool = False


SCENARIO_GEOMETRY = {
    "normal": SkewerGeometry(),
    "yellow": SkewerGeometry(skin_rgb=YELLOW, flesh_rgb=YELLOW_FLESH),
    "thicker": SkewerGeometry(thickness_m=0.02, puncture_force_n=22.0, cutting_force_n=8.0),
    "fork": SkewerGeometry(puncture_force_n=22.0, cutting_force_n=8.0, fork=True),
}


def is_face_contact(contact_in_slice_m: np.ndarray, thickness_m: float) -> bool:
    """Whether a contact point (slice frame: origin at the centre, z along the axis) is on the bottom face.

    The face of a tine's puncture: below the slice's mid-plane and at least a spike radius inside the
    rim, so the whole tip presses into flesh. Anything else (the rim, the top) is a side contact.
    """
    x, y, z = (float(v) for v in contact_in_slice_m)
    return z < -0.25 * thickness_m and math.hypot(x, y) <= SLICE_RADIUS_M - SPIKE_RADIUS_M


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """Angle of a rotation matrix (degrees)."""
    return math.degrees(float(np.linalg.norm(log_so3(rotation))))


@register_task
class SkewerZucchiniTask(Task):
    """Push the pre-grasped zucchini slice fully onto the spike without it turning in the grasp (SPEC 7)."""

    name = "SkewerZucchini-v0"
    scenarios = ("normal", "yellow", "thicker", "fork")
    max_episode_steps = 120
    description = "Push the zucchini slice down onto the spike until it is fully skewered."

    def __init__(self, scenario: str | None = None) -> None:
        super().__init__(scenario)
        self.geometry = SCENARIO_GEOMETRY[self.scenario]
        self._force = np.zeros(6)

    # ---- model ----
    def _tine_offsets_m(self) -> list[float]:
        return [-FORK_TINE_SPACING_M, 0.0, FORK_TINE_SPACING_M] if self.geometry.fork else [0.0]

    def fragment(self) -> ModelFragment:
        """Table, spike (or fork) with its cutting carriage, the slice, the hand-over weld."""
        g = self.geometry
        sx, sy = SPIKE_XY_M
        bx, by, bz = SPIKE_BASE_HALF_M
        half_t = g.thickness_m / 2
        tines = []
        for i, dx in enumerate(self._tine_offsets_m()):
            # contype 4 / conaffinity 4: the tines touch only the slice (bit 4), never the pads (bit 1)
            tines.append(
                f'<geom name="spike_{i}" type="capsule" fromto="{dx} 0 {2 * bz} {dx} 0 {SPIKE_TIP_HEIGHT_M - SPIKE_RADIUS_M}" '
                f'size="{SPIKE_RADIUS_M}" rgba="{"0.75 0.75 0.78 1" if g.fork else "0.8 0.68 0.45 1"}" contype="4" conaffinity="4"/>'
            )
        if g.fork:
            # the fork: handle lying on the base, a bridge under the tines
            tines.append(
                f'<geom type="box" pos="0 0 {2 * bz + 0.003}" size="{FORK_TINE_SPACING_M + 0.004} 0.003 0.003" rgba="0.75 0.75 0.78 1" '
                'contype="0" conaffinity="0"/>'
            )
            tines.append(
                f'<geom type="box" pos="0 -0.05 {2 * bz + 0.003}" size="0.004 0.05 0.003" rgba="0.75 0.75 0.78 1" contype="0" conaffinity="0"/>'
            )
        assets = """
    <material name="table_mat" rgba="0.62 0.48 0.33 1" reflectance="0"/>"""
        worldbody = f"""
    <body name="table" pos="0.6 0 {TABLE_TOP_Z_M - 0.02}">
      <geom name="table" type="box" size="0.4 0.55 0.02" material="table_mat" friction="0.6 0.005 0.0001" contype="3" conaffinity="3"/>
      <geom type="box" pos="0 0 -0.37" size="0.38 0.53 0.35" rgba="0.45 0.35 0.25 1" contype="0" conaffinity="0" group="1"/>
    </body>
    <body name="spike" pos="{sx} {sy} {TABLE_TOP_Z_M}">
      <geom name="spike_base" type="box" pos="0 0 {bz}" size="{bx} {by} {bz}" rgba="0.55 0.4 0.25 1" contype="3" conaffinity="3"/>
      {" ".join(tines)}
      <body name="carriage" pos="0 0 {SPIKE_TIP_HEIGHT_M}" gravcomp="1">
        <joint name="carriage" type="slide" axis="0 0 1" range="{-(SPIKE_TIP_HEIGHT_M - 2 * bz)} 0.001"
               damping="{g.cutting_damping_ns_per_m}" frictionloss="{g.cutting_force_n}" armature="0.01"/>
        <geom type="sphere" size="0.001" mass="0.05" rgba="0 0 0 0" contype="0" conaffinity="0" group="3"/>
      </body>
    </body>
    <body name="slice" pos="{sx} {sy} {SPIKE_TIP_HEIGHT_M + 0.05}">
      <freejoint name="slice"/>
      <geom name="slice" type="cylinder" size="{SLICE_RADIUS_M} {half_t}" mass="{SLICE_MASS_KG * g.thickness_m / 0.01:.6g}"
            rgba="{' '.join(map(str, g.skin_rgb))} 1" friction="{' '.join(map(str, SLICE_FRICTION))}" condim="4" priority="1"
            solref="0.004 1" solimp="0.95 0.99 0.0005" contype="5" conaffinity="5"/>
      <geom type="cylinder" size="{SLICE_RADIUS_M - 0.0015} {half_t + 0.0003}" rgba="{' '.join(map(str, g.flesh_rgb))} 1"
            contype="0" conaffinity="0" mass="0"/>
    </body>"""
        equality = f"""
    <weld name="handover" body1="gripper" body2="slice" active="false" solref="0.01 1"/>
    <connect name="pierced" body1="slice" body2="carriage" anchor="0 0 0" active="false" solref="{PIERCED_SOLREF}"/>"""
        return ModelFragment(assets=assets, worldbody=worldbody, equality=equality)

    def bind(self, sim) -> None:
        """Ids; installs the puncture/hand-over hook."""
        model = sim.model
        self.sim = sim
        self.table_body = model.body("table").id
        self.spike_body = model.body("spike").id
        self.slice_body = model.body("slice").id
        self.slice_geom = model.geom("slice").id
        self.spike_geoms = np.array([model.geom(f"spike_{i}").id for i in range(len(self._tine_offsets_m()))])
        self.spike_contype = model.geom_contype[self.spike_geoms].copy()
        self.spike_conaffinity = model.geom_conaffinity[self.spike_geoms].copy()
        self.slice_qpos = model.jnt_qposadr[model.joint("slice").id]
        self.slice_dof = model.jnt_dofadr[model.joint("slice").id]
        self.carriage_qpos = model.jnt_qposadr[model.joint("carriage").id]
        self.carriage_dof = model.jnt_dofadr[model.joint("carriage").id]
        self.handover_eq = model.equality("handover").id
        self.pierced_eq = model.equality("pierced").id
        self.spike_pos0 = model.body_pos[self.spike_body].copy()
        self.table_pos0 = model.body_pos[self.table_body].copy()
        self.flange_to_tcp_m = sim.robot_config.flange_to_tcp_m
        sim.add_step_hook(self._on_step)
        self._reset_counters()

    def _reset_counters(self) -> None:
        self.punctured = False
        self.handed_over = False
        self.spike_force_n = 0.0
        self.max_spike_force_n = 0.0
        self.max_face_force_n = 0.0
        self.pad_forces_n = np.zeros(2)
        self.slice_in_tcp0: np.ndarray | None = None
        self.slip_m = 0.0
        self.rotation_deg = 0.0
        self.max_slip_m = 0.0
        self.max_rotation_deg = 0.0
        self._start_time_s = 0.0
        self._armed = False

    # ---- episode ----
    def reset(self, sim, rng: np.random.Generator) -> StartState:
        """Place the spike, put the slice between the fingers at a random spot on the pads, arm the hand-over weld."""
        model, data = sim.model, sim.data
        g = self.geometry
        table_dz = float(rng.uniform(-0.01, 0.01))
        spike_dxy = rng.uniform(-0.02, 0.02, 2)
        model.body_pos[self.table_body] = self.table_pos0 + [0.0, 0.0, table_dz]
        model.body_pos[self.spike_body] = self.spike_pos0 + [spike_dxy[0], spike_dxy[1], table_dz]
        model.geom_contype[self.spike_geoms] = self.spike_contype
        model.geom_conaffinity[self.spike_geoms] = self.spike_conaffinity
        self.table_top_z = TABLE_TOP_Z_M + table_dz
        self.spike_tip = np.array([SPIKE_XY_M[0] + spike_dxy[0], SPIKE_XY_M[1] + spike_dxy[1], self.table_top_z + SPIKE_TIP_HEIGHT_M])
        # where the slice sits on the pads: along the pad width (TCP x) and along the fingers (TCP z)
        self.grasp_offset_tcp = np.array([rng.uniform(-0.005, 0.005), 0.0, rng.uniform(-0.006, 0.006)])
        yaw = float(rng.uniform(-0.15, 0.15))
        world_R_tcp = rot_z(yaw) @ np.diag([1.0, -1.0, -1.0])
        start_xy = self.spike_tip[:2] + rng.uniform(-0.04, 0.04, 2)
        # the start height is fixed in the robot's base frame (a home pose), not above the jittered spike
        slice_bottom_z = TABLE_TOP_Z_M + SPIKE_TIP_HEIGHT_M + START_HEIGHT_ABOVE_TIP_M
        # TCP z is down: the slice centre is grasp_offset below/above the TCP along the approach
        tcp_z = slice_bottom_z + g.thickness_m / 2 + self.grasp_offset_tcp[2]
        world_T_tcp = make_transform(world_R_tcp, [start_xy[0], start_xy[1], tcp_z])
        tcp_T_slice = make_transform(np.diag([1.0, -1.0, -1.0]), self.grasp_offset_tcp)  # slice axis up (world)
        world_T_slice = world_T_tcp @ tcp_T_slice
        q = self.slice_qpos
        data.qpos[q : q + 3] = world_T_slice[:3, 3]
        data.qpos[q + 3 : q + 7] = rotation_to_quaternion(world_T_slice[:3, :3])
        data.qvel[self.slice_dof : self.slice_dof + 6] = 0.0
        data.qpos[self.carriage_qpos] = 0.0
        # the weld's reference pose: the slice in the gripper (flange) frame
        gripper_T_slice = make_transform(np.eye(3), [0.0, 0.0, self.flange_to_tcp_m]) @ tcp_T_slice
        model.eq_data[self.handover_eq, 3:6] = gripper_T_slice[:3, 3]
        model.eq_data[self.handover_eq, 6:10] = rotation_to_quaternion(gripper_T_slice[:3, :3])
        model.eq_data[self.handover_eq, 10] = 1.0
        data.eq_active[self.handover_eq] = True
        data.eq_active[self.pierced_eq] = False
        self._reset_counters()
        return StartState(world_T_tcp=world_T_tcp, gripper_width_m=2 * SLICE_RADIUS_M + 0.004)

    def after_settle(self, sim) -> None:
        """The hand-over clock starts once the robot is at rest."""
        self._start_time_s = sim.time_s
        self._armed = True

    # ---- physics-rate observation ----
    def _contact_forces(self) -> tuple[float, float, np.ndarray]:
        """(spike-to-slice normal force, the part of it on the bottom face, per-pad normal force on the slice) now."""
        sim = self.sim
        data = sim.data
        ncon = data.ncon
        pads = np.zeros(2)
        if ncon == 0:
            return 0.0, 0.0, pads
        geoms = data.contact.geom[:ncon]
        active = data.contact.efc_address[:ncon] >= 0
        with_slice = active & ((geoms[:, 0] == self.slice_geom) | (geoms[:, 1] == self.slice_geom))
        spike = face = 0.0
        world_R_slice = data.xmat[self.slice_body].reshape(3, 3)  # views: the slice pose of this step, read once
        slice_centre = data.xpos[self.slice_body]
        for i in np.flatnonzero(with_slice):
            other = geoms[i, 1] if geoms[i, 0] == self.slice_geom else geoms[i, 0]
            if other in self.spike_geoms:
                mujoco.mj_contactForce(sim.model, data, int(i), self._force)
                spike += self._force[0]
                in_slice = world_R_slice.T @ (data.contact.pos[i] - slice_centre)
                if is_face_contact(in_slice, self.geometry.thickness_m):
                    face += self._force[0]
            elif other == sim.pad_geom_ids[0] or other == sim.pad_geom_ids[1]:
                mujoco.mj_contactForce(sim.model, data, int(i), self._force)
                pads[0 if other == sim.pad_geom_ids[0] else 1] += self._force[0]
        return spike, face, pads

    def _on_step(self) -> None:
        sim = self.sim
        data = sim.data
        spike, face, pads = self._contact_forces()
        self.spike_force_n = spike
        self.max_spike_force_n = max(self.max_spike_force_n, spike)
        self.max_face_force_n = max(self.max_face_force_n, face)
        self.pad_forces_n = pads
        if self._armed and not self.handed_over and (pads.min() >= HANDOVER_FORCE_N or data.time - self._start_time_s > HANDOVER_TIMEOUT_S):
            data.eq_active[self.handover_eq] = False
            self.handed_over = True
        if not self.punctured and face > self.geometry.puncture_force_n:
            self._puncture()

    def _puncture(self) -> None:
        """Skin broken: the tine contacts go, the slice rides the cutting carriage from the pierced point."""
        sim = self.sim
        model, data = sim.model, sim.data
        model.geom_contype[self.spike_geoms] = 0
        model.geom_conaffinity[self.spike_geoms] = 0
        world_T_slice = self.world_T_slice()
        # the pierced point: where the (middle) tine's axis meets the slice's bottom face
        bottom_z_local = -self.geometry.thickness_m / 2
        axis_point = self.spike_tip
        slice_p = world_T_slice[:3, :3].T @ (axis_point - world_T_slice[:3, 3])
        slice_p[2] = bottom_z_local
        pierced_world = world_T_slice[:3, :3] @ slice_p + world_T_slice[:3, 3]
        carriage_travel = float(pierced_world[2] - self.spike_tip[2])
        data.qpos[self.carriage_qpos] = min(carriage_travel, 0.0)
        data.qvel[self.carriage_dof] = 0.0
        carriage_world = self.spike_tip + [0.0, 0.0, data.qpos[self.carriage_qpos]]
        model.eq_data[self.pierced_eq, 0:3] = slice_p
        model.eq_data[self.pierced_eq, 3:6] = pierced_world - carriage_world
        data.eq_active[self.pierced_eq] = True
        self.pierced_slice_p = slice_p
        self.punctured = True

    # ---- verdicts ----
    def world_T_slice(self) -> np.ndarray:
        """The slice body pose (origin at its centre, z along its axis)."""
        data = self.sim.data
        return make_transform(data.xmat[self.slice_body].reshape(3, 3), data.xpos[self.slice_body])

    def penetration_m(self) -> float:
        """How far the slice has slid down the spike since the puncture (0 before)."""
        if not self.punctured:
            return 0.0
        world_T_slice = self.world_T_slice()
        pierced_world = world_T_slice[:3, :3] @ self.pierced_slice_p + world_T_slice[:3, 3]
        return max(float(self.spike_tip[2] - pierced_world[2]), 0.0)

    def slice_in_tcp(self, sim) -> np.ndarray:
        """``tcp_T_slice`` now."""
        world_R_tcp = sim.data.site_xmat[sim.tcp_site_id].reshape(3, 3)
        world_T_tcp = make_transform(world_R_tcp, sim.data.site_xpos[sim.tcp_site_id])
        return np.linalg.inv(world_T_tcp) @ self.world_T_slice()

    def evaluate(self, sim) -> TaskStatus:
        """Success once fully skewered with < 45 deg rotation in the grasp; rotation, slip or a drop end it."""
        tcp_T_slice = self.slice_in_tcp(sim)
        if self.handed_over and self.slice_in_tcp0 is None:
            self.slice_in_tcp0 = tcp_T_slice
        if self.slice_in_tcp0 is not None:
            self.slip_m = float(np.linalg.norm(tcp_T_slice[:3, 3] - self.slice_in_tcp0[:3, 3]))
            self.rotation_deg = rotation_angle_deg(self.slice_in_tcp0[:3, :3].T @ tcp_T_slice[:3, :3])
            self.max_slip_m = max(self.max_slip_m, self.slip_m)
            self.max_rotation_deg = max(self.max_rotation_deg, self.rotation_deg)
        needed = self.geometry.thickness_m + EXIT_MARGIN_M
        depth = self.penetration_m()
        grasped = bool(self.pad_forces_n.min() > 0.0)
        slice_centre = self.world_T_slice()[:3, 3]
        info = {
            # where the slice is against the spike, for step logs: its centre off the spike's axis (the
            # fork's middle tine), and its bottom face's height above the tip (negative once past it)
            "slice_axis_offset_m": float(np.linalg.norm(slice_centre[:2] - self.spike_tip[:2])),
            "slice_bottom_above_tip_m": float(slice_centre[2] - 0.5 * self.geometry.thickness_m - self.spike_tip[2]),
            "punctured": self.punctured,
            "penetration_m": depth,
            "spike_force_n": self.spike_force_n,
            "max_spike_force_n": self.max_spike_force_n,
            "max_face_force_n": self.max_face_force_n,
            "slice_slip_m": self.slip_m,
            "slice_rotation_deg": self.rotation_deg,
            "max_slice_rotation_deg": self.max_rotation_deg,
            "slice_grasped": grasped,
        }
        progress = min(depth / needed, 1.0)
        status = TaskStatus(info=info, reward=0.0)
        if self.rotation_deg >= MAX_ROTATION_DEG:
            status.terminated, status.failure = True, "slice_rotated"
        elif self.slip_m > MAX_SLIP_M:
            status.terminated, status.failure = True, "slice_slipped"
        elif self.handed_over and not grasped and not self.punctured:
            status.terminated, status.failure = True, "slice_dropped"
        elif depth >= needed:
            status.is_success = status.terminated = True
            status.reward = 1.0
        status.reward += 0.01 * progress
        return status

    @classmethod
    def progress(cls, infos: Sequence[Mapping[str, Any]]) -> str:
        """Where the slice came down against the spike and how far the spike went in: ``"down to the tip 22.5 mm
        off the spike's axis; spike in 0.0 mm"`` (or, if it never came down that far, how low and how far off)."""
        if not infos:
            return ""
        pierced = f"spike in {max(info['penetration_m'] for info in infos) * 1e3:.1f} mm"
        down = next((info for info in infos if info["slice_bottom_above_tip_m"] <= 0.0), None)
        if down is not None:
            return f"down to the tip {down['slice_axis_offset_m'] * 1e3:.1f} mm off the spike's axis; {pierced}"
        lowest = min(infos, key=lambda info: info["slice_bottom_above_tip_m"])
        return (f"never down to the tip: lowest {lowest['slice_bottom_above_tip_m'] * 1e3:.1f} mm above it, "
                f"{lowest['slice_axis_offset_m'] * 1e3:.1f} mm off the spike's axis; {pierced}")

    def privileged_state(self, sim) -> dict[str, Any]:
        """Slice pose and size, spike tip, puncture state, grasp offset on the pads."""
        return {
            "world_T_slice": self.world_T_slice(),
            "slice_radius_m": SLICE_RADIUS_M,
            "slice_thickness_m": self.geometry.thickness_m,
            "spike_tip_m": self.spike_tip.copy(),
            "puncture_force_n": self.geometry.puncture_force_n,
            "cutting_force_n": self.geometry.cutting_force_n,
            "punctured": self.punctured,
            "handed_over": self.handed_over,
            "penetration_m": self.penetration_m(),
            "needed_penetration_m": self.geometry.thickness_m + EXIT_MARGIN_M,
            "table_top_z_m": self.table_top_z,
        }


__all__ = ["SCENARIO_GEOMETRY", "SkewerGeometry", "SkewerZucchiniTask"]
