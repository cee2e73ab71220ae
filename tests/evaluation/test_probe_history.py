"""The probe's pose-history swap moves motion between frames, not places."""

from __future__ import annotations

import torch

from lerobot_policy_acp_umift.pose_ops import matrix_to_pose9, pose9_to_matrix, relative_pose9


def _random_states(n: int, steps: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    q, _ = torch.linalg.qr(torch.randn(n, steps, 3, 3, generator=g, dtype=torch.float64))
    q = q * torch.sign(torch.linalg.det(q))[..., None, None]
    transform = torch.eye(4, dtype=torch.float64).repeat(n, steps, 1, 1)
    transform[..., :3, :3] = q
    transform[..., :3, 3] = torch.rand(n, steps, 3, generator=g, dtype=torch.float64)
    state = torch.randn(n, steps, 22, generator=g, dtype=torch.float64)
    state[..., :9] = matrix_to_pose9(transform)
    return state


def test_reanchored_history_keeps_the_current_pose_and_carries_the_other_frames_motion():
    from lerobot_umift.evaluation.probe import reanchored_history

    state = _random_states(4, 2, seed=0)
    same = reanchored_history(state, torch.arange(4))
    torch.testing.assert_close(same, state, atol=1e-9, rtol=0)

    permutation = torch.tensor([1, 2, 3, 0])
    swapped = reanchored_history(state, permutation)
    torch.testing.assert_close(swapped[:, -1, :9], state[:, -1, :9], atol=1e-9, rtol=0)  # current pose kept
    torch.testing.assert_close(swapped[..., 9:], state[..., 9:])  # width and wrenches untouched
    own_motion = relative_pose9(pose9_to_matrix(swapped[:, -1, :9]), swapped[..., :9])
    other_motion = relative_pose9(pose9_to_matrix(state[permutation, -1, :9]), state[permutation, ..., :9])
    torch.testing.assert_close(own_motion, other_motion, atol=1e-9, rtol=0)
