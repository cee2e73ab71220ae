"""The policy's action turned into controller targets; one function for the simulator and the real arm.

The 21-D ACP action (SPEC 6, order in ``lerobot_umift.features.ACP_ACTION_NAMES``) holds absolute
poses in the robot base frame. The admittance spring pulls towards the VIRTUAL target with the
stiffness built around the reference-to-virtual direction (SPEC 4); the grasp loop tracks width
and grasp force. The 10-D position action of the DP baseline maps to stiff tracking of the
reference with no grasp-force regulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_umift.control.stiffness import StiffnessConfig, rotate_stiffness, stiffness_matrix_tool
from lerobot_umift.features import ACP_ACTION_DIM, ACP_ACTION_SLICES, POSITION_ACTION_DIM
from lerobot_umift.geometry import exp_so3, log_so3, pose9_to_matrix


class InvalidActionError(ValueError):
    """A policy action that must not reach the controllers; the caller holds its last safe target."""


@dataclass(frozen=True)
class ControlTargets:
    """What the compliance controllers track until the next policy step.

    Attributes:
        world_T_reference: where the policy wants the TCP in free space.
        world_T_virtual: where the admittance spring pulls (equal to the reference when stiff).
        stiffness_world: 6x6 SPD stiffness in world axes at the TCP.
        gripper_width_m: width target.
        grasp_force_n: compressive grasp-force target. 0 asks for no squeeze: the grasp loop's force
            term then backs off any measured one, so an object is held only by the width command past
            it (Kp / Kf = 5/3 N per mm with the public gains; DP's gripper).
        stiffness_clamped: True when the scalar stiffness was outside range and clamped.
    """

    world_T_reference: np.ndarray
    world_T_virtual: np.ndarray
    stiffness_world: np.ndarray
    gripper_width_m: float
    grasp_force_n: float
    stiffness_clamped: bool = False


def _checked_vector(action, length: int, what: str) -> np.ndarray:
    values = np.asarray(action, dtype=float).reshape(-1) if np.ndim(action) <= 1 else np.asarray(action, dtype=float)
    if values.shape != (length,):
        raise InvalidActionError(f"{what} must have {length} values, got shape {np.shape(action)}")
    if not np.all(np.isfinite(values)):
        bad = np.flatnonzero(~np.isfinite(values)).tolist()
        raise InvalidActionError(f"{what} has NaN/inf at indices {bad}; holding the last safe target")
    return values


def _pose_or_raise(pose9: np.ndarray, what: str) -> np.ndarray:
    try:
        return pose9_to_matrix(pose9)
    except ValueError as error:
        raise InvalidActionError(f"{what}: {error}") from None


def action_to_targets(action, stiffness_config: StiffnessConfig | None = None, clamp_stiffness: bool = False) -> ControlTargets:
    """Turn one absolute 21-D ACP action into :class:`ControlTargets`.

    With ``clamp_stiffness`` a scalar outside ``[k_min, k_max]`` is clipped (and flagged);
    otherwise it is rejected with :class:`InvalidActionError`.
    """
    config = stiffness_config or StiffnessConfig()
    values = _checked_vector(action, ACP_ACTION_DIM, "ACP action")
    world_T_reference = _pose_or_raise(values[ACP_ACTION_SLICES["reference_pose9"]], "reference pose")
    world_T_virtual = _pose_or_raise(values[ACP_ACTION_SLICES["virtual_pose9"]], "virtual pose")
    k = float(values[ACP_ACTION_SLICES["stiffness"]][0])
    clamped = False
    if not (config.k_min_n_per_m <= k <= config.k_max_n_per_m):
        if not clamp_stiffness:
            raise InvalidActionError(
                f"stiffness {k:.1f} N/m is outside [{config.k_min_n_per_m:g}, {config.k_max_n_per_m:g}] N/m; "
                "pass clamp_stiffness=True to clip it or fix the policy's normalisation"
            )
        k = float(np.clip(k, config.k_min_n_per_m, config.k_max_n_per_m))
        clamped = True
    world_R_reference = world_T_reference[:3, :3]
    reference_p_virtual = world_R_reference.T @ (world_T_virtual[:3, 3] - world_T_reference[:3, 3])
    stiffness_tool = stiffness_matrix_tool(k, reference_p_virtual, config)
    width = float(values[ACP_ACTION_SLICES["gripper_width_m"]][0])
    force = float(values[ACP_ACTION_SLICES["grasp_force_n"]][0])
    if width < 0:
        raise InvalidActionError(f"gripper width {width} m is negative; widths are in metres, 0 = closed")
    return ControlTargets(
        world_T_reference=world_T_reference,
        world_T_virtual=world_T_virtual,
        stiffness_world=rotate_stiffness(world_R_reference, stiffness_tool),
        gripper_width_m=width,
        grasp_force_n=max(force, 0.0),
        stiffness_clamped=clamped,
    )


def position_action_to_targets(action, stiffness_config: StiffnessConfig | None = None) -> ControlTargets:
    """Turn a 10-D position action (pose9 + width, the DP baseline) into stiff-tracking targets."""
    config = stiffness_config or StiffnessConfig()
    values = _checked_vector(action, POSITION_ACTION_DIM, "position action")
    world_T_reference = _pose_or_raise(values[:9], "pose")
    stiffness = np.diag([config.stiff_translation_n_per_m] * 3 + [config.rotation_n_m_per_rad] * 3)
    width = float(values[9])
    if width < 0:
        raise InvalidActionError(f"gripper width {width} m is negative; widths are in metres, 0 = closed")
    return ControlTargets(world_T_reference, world_T_reference.copy(), stiffness, width, 0.0)


def _blend_pose(start: np.ndarray, end: np.ndarray, alpha: float) -> np.ndarray:
    """The pose ``alpha`` of the way from ``start`` to ``end``: translation linear, rotation along the geodesic."""
    pose = np.eye(4)
    pose[:3, 3] = start[:3, 3] + alpha * (end[:3, 3] - start[:3, 3])
    pose[:3, :3] = start[:3, :3] @ exp_so3(alpha * log_so3(start[:3, :3].T @ end[:3, :3]))
    return pose


def spring_preload_n(targets: ControlTargets) -> np.ndarray:
    """The force (world axes, N) the spring asks for at the reference: ``K_trans (p_virtual - p_reference)``.

    This is what an ACP action encodes (SPEC 5: the virtual target sits ``f / k`` past the reference).
    """
    offset = targets.world_T_virtual[:3, 3] - targets.world_T_reference[:3, 3]
    return targets.stiffness_world[:3, :3] @ offset


def blend_targets(start: ControlTargets, end: ControlTargets, alpha: float) -> ControlTargets:
    """Targets ``alpha`` in [0, 1] of the way from ``start`` to ``end``, moving the spring as one pair.

    The reference pose follows the geodesic, the stiffness matrix and the spring preload
    (:func:`spring_preload_n`) move linearly, and the virtual position is rebuilt from them:
    ``p_virtual = p_reference + K_trans^-1 f``. So the force asked at the reference passes
    from the old action's to the new one's monotonically, whatever the two stiffnesses; moving
    the virtual target alone under the new stiffness would scale the old force by ``k_new / k_old``
    at the ramp's start. The virtual rotation follows its geodesic. Width and grasp force are the
    end's (the grasp loop has its own rate limits).
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"blend_targets: alpha must be in [0, 1], got {alpha}")
    reference = _blend_pose(start.world_T_reference, end.world_T_reference, alpha)
    stiffness = (1.0 - alpha) * start.stiffness_world + alpha * end.stiffness_world
    preload = (1.0 - alpha) * spring_preload_n(start) + alpha * spring_preload_n(end)
    virtual = _blend_pose(start.world_T_virtual, end.world_T_virtual, alpha)
    virtual[:3, 3] = reference[:3, 3] + np.linalg.solve(stiffness[:3, :3], preload)
    return ControlTargets(
        world_T_reference=reference,
        world_T_virtual=virtual,
        stiffness_world=stiffness,
        gripper_width_m=end.gripper_width_m,
        grasp_force_n=end.grasp_force_n,
        stiffness_clamped=end.stiffness_clamped,
    )
