"""pose9 (SPEC 1, rows convention) in torch, and the action's conversion to and from the current TCP frame.

The network sees every pose relative to the current TCP pose (SPEC 6) so that a policy trained in
one part of the workspace transfers to another; the robot takes absolute poses in its base frame.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_umift import features as F

_EPS = 1e-8


def pose9_to_matrix(pose9: Tensor) -> Tensor:
    """(..., 9) pose9 to (..., 4, 4), projecting the two rotation rows onto SO(3) by Gram-Schmidt."""
    row1 = pose9[..., 3:6]
    row1 = row1 / row1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    row2 = pose9[..., 6:9]
    row2 = row2 - (row1 * row2).sum(-1, keepdim=True) * row1
    row2 = row2 / row2.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    row3 = torch.cross(row1, row2, dim=-1)
    out = torch.zeros(pose9.shape[:-1] + (4, 4), dtype=pose9.dtype, device=pose9.device)
    out[..., :3, :3] = torch.stack([row1, row2, row3], dim=-2)
    out[..., :3, 3] = pose9[..., :3]
    out[..., 3, 3] = 1.0
    return out


def matrix_to_pose9(transform: Tensor) -> Tensor:
    """(..., 4, 4) to (..., 9): position then the first two rotation rows."""
    rows = transform[..., :2, :3].reshape(transform.shape[:-2] + (6,))
    return torch.cat([transform[..., :3, 3], rows], dim=-1)


def invert(a_T_b: Tensor) -> Tensor:
    """Inverse of rigid transforms (..., 4, 4)."""
    rotation_t = a_T_b[..., :3, :3].transpose(-1, -2)
    out = torch.zeros_like(a_T_b)
    out[..., :3, :3] = rotation_t
    out[..., :3, 3] = -(rotation_t @ a_T_b[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def relative_pose9(world_T_current: Tensor, world_pose9: Tensor) -> Tensor:
    """``current_T_pose`` as pose9, for poses (B, T, 9) and current transforms (B, 4, 4)."""
    return matrix_to_pose9(invert(world_T_current)[:, None] @ pose9_to_matrix(world_pose9))


def absolute_pose9(world_T_current: Tensor, current_pose9: Tensor) -> Tensor:
    """``world_T_pose = world_T_current @ current_T_pose`` as pose9 (orthonormal rows)."""
    return matrix_to_pose9(world_T_current[:, None] @ pose9_to_matrix(current_pose9))


def spring_force_n(action: Tensor) -> Tensor:
    """The spring force ``k * (p_virtual - p_reference)`` (..., 3) of 21-D ACP actions (..., 21), in
    their frame: what the admittance loop pushes with when the reference is held (SPEC 4/5)."""
    s = F.ACP_ACTION_SLICES
    reference, virtual = action[..., s["reference_pose9"]], action[..., s["virtual_pose9"]]
    return action[..., s["stiffness"]] * (virtual[..., :3] - reference[..., :3])


def dataset_action_to_model(action: Tensor, world_T_current: Tensor, variant: str, virtual_encoding: str = "pose") -> Tensor:
    """Dataset actions (B, T, 21 or 10; absolute) to the variant's model space (relative poses).

    ``virtual_encoding="spring_force"`` replaces the virtual target's relative position by the spring
    force ``k * (p_virtual - p_reference)`` in the current TCP frame (``AcpUmiftConfig.virtual_target_encoding``).
    """
    reference = relative_pose9(world_T_current, action[..., 0:9])
    if action.shape[-1] == F.POSITION_ACTION_DIM:
        if variant != "dp":
            raise ValueError(f"a 10-D position action only trains the 'dp' variant, not {variant!r}: run `umift label`")
        return torch.cat([reference, action[..., 9:10]], dim=-1)
    s = F.ACP_ACTION_SLICES
    width, force = action[..., s["gripper_width_m"]], action[..., s["grasp_force_n"]]
    if variant == "acp":
        virtual = relative_pose9(world_T_current, action[..., s["virtual_pose9"]])
        stiffness = action[..., s["stiffness"]]
        if virtual_encoding == "spring_force":
            virtual = torch.cat([stiffness * (virtual[..., :3] - reference[..., :3]), virtual[..., 3:]], dim=-1)
        return torch.cat([reference, virtual, stiffness, width, force], dim=-1)
    if variant == "dp_force":
        return torch.cat([reference, width, force], dim=-1)
    return torch.cat([reference, width], dim=-1)


def model_action_to_absolute(
    model_action: Tensor,
    world_T_current: Tensor,
    variant: str,
    stiff_n_per_m: float,
    k_range: tuple[float, float],
    virtual_encoding: str = "pose",
) -> Tensor:
    """The variant's model-space actions (B, T, D) to the 21-D absolute action the env and robot execute.

    The stiffness is clamped to ``k_range`` first; a ``spring_force`` virtual target is decoded with
    the clamped value, so the commanded spring force is the predicted one.
    """
    reference = absolute_pose9(world_T_current, model_action[..., 0:9])
    shape = model_action.shape[:-1] + (1,)
    if variant == "acp":
        stiffness = model_action[..., 18:19].clamp(*k_range)
        virtual_relative = model_action[..., 9:18]
        if virtual_encoding == "spring_force":
            position = model_action[..., 0:3] + virtual_relative[..., :3] / stiffness
            virtual_relative = torch.cat([position, virtual_relative[..., 3:]], dim=-1)
        virtual = absolute_pose9(world_T_current, virtual_relative)
        width, force = model_action[..., 19:20], model_action[..., 20:21]
    else:
        # No compliance: the virtual target is the reference, tracked with the stiff value.
        virtual = reference
        stiffness = torch.full(shape, stiff_n_per_m, dtype=model_action.dtype, device=model_action.device)
        width = model_action[..., 9:10]
        force = model_action[..., 10:11] if variant == "dp_force" else torch.zeros_like(width)
    return torch.cat([reference, virtual, stiffness, width.clamp_min(0.0), force.clamp_min(0.0)], dim=-1)
