"""The policy's torch pose9 helpers agree with the numpy geometry and invert each other."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from acp_helpers import tiny_config

from lerobot_policy_acp_umift.modeling_acp_umift import relative_action_bounds
from lerobot_policy_acp_umift.pose_ops import (
    dataset_action_to_model,
    matrix_to_pose9,
    model_action_to_absolute,
    pose9_to_matrix,
    relative_pose9,
    spring_force_n,
)
from lerobot_umift.geometry import matrix_to_pose9 as np_matrix_to_pose9
from lerobot_umift.geometry import pose9_to_matrix as np_pose9_to_matrix
from lerobot_umift.geometry import relative_pose as np_relative_pose


def _random_transforms(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    q, _ = torch.linalg.qr(torch.randn(n, 3, 3, generator=g, dtype=torch.float64))
    q = q * torch.sign(torch.linalg.det(q))[:, None, None]
    out = torch.eye(4, dtype=torch.float64).repeat(n, 1, 1)
    out[:, :3, :3] = q
    out[:, :3, 3] = torch.randn(n, 3, generator=g, dtype=torch.float64)
    return out


def test_torch_pose9_matches_numpy_geometry():
    transforms = _random_transforms(16)
    pose9 = matrix_to_pose9(transforms)
    np.testing.assert_allclose(pose9.numpy(), np_matrix_to_pose9(transforms.numpy()), atol=1e-12)
    noisy = pose9 + 0.01 * torch.randn_like(pose9)
    np.testing.assert_allclose(pose9_to_matrix(noisy).numpy(), np_pose9_to_matrix(noisy.numpy()), atol=1e-10)
    world_T_current = _random_transforms(16, seed=1)
    relative = relative_pose9(world_T_current, pose9[:, None])[:, 0]
    expected = np_matrix_to_pose9(np_relative_pose(world_T_current.numpy(), transforms.numpy()))
    np.testing.assert_allclose(relative.numpy(), expected, atol=1e-10)


@pytest.mark.parametrize("encoding", ["pose", "spring_force"])
def test_model_space_round_trip_is_the_identity_for_acp(encoding):
    world_T_current = _random_transforms(4, seed=2)
    reference = matrix_to_pose9(_random_transforms(4 * 5, seed=3)).view(4, 5, 9)
    virtual = reference.clone()
    virtual[..., :3] += 0.01
    extra = torch.tensor([1500.0, 0.05, 7.0], dtype=torch.float64).expand(4, 5, 3)
    action = torch.cat([reference, virtual, extra], dim=-1)
    model = dataset_action_to_model(action, world_T_current, "acp", encoding)
    back = model_action_to_absolute(model, world_T_current, "acp", 3000.0, (200.0, 3000.0), encoding)
    torch.testing.assert_close(back, action, atol=1e-10, rtol=0)


def _contact_action(offset_z_m: float, stiffness: float) -> torch.Tensor:
    """One ACP action at the origin, pointing down, its virtual target ``offset_z_m`` below the reference."""
    reference = torch.tensor([0.0, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0], dtype=torch.float64)
    virtual = reference.clone()
    virtual[2] -= offset_z_m
    return torch.cat([reference, virtual, torch.tensor([stiffness, 0.05, 10.0], dtype=torch.float64)])[None, None]


def test_spring_force_encoding_is_the_force_the_controller_will_command():
    """k * (virtual - reference) in the current TCP frame: 500 N/m x 2 cm along world -z = 10 N along tool +z."""
    world_T_current = torch.eye(4, dtype=torch.float64)[None]
    world_T_current[0, :3, :3] = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))
    world_T_current[0, 2, 3] = 0.12
    model = dataset_action_to_model(_contact_action(0.02, 500.0), world_T_current, "acp", "spring_force")
    torch.testing.assert_close(model[0, 0, 9:12], torch.tensor([0.0, 0.0, 10.0], dtype=torch.float64), atol=1e-9, rtol=0)
    # The stiffness is clamped before decoding, so the commanded force stays the predicted one.
    model[..., 18] = 50.0
    decoded = model_action_to_absolute(model, world_T_current, "acp", 3000.0, (200.0, 3000.0), "spring_force")
    assert decoded[0, 0, 18] == 200.0
    torch.testing.assert_close(spring_force_n(decoded)[0, 0], torch.tensor([0.0, 0.0, -10.0], dtype=torch.float64), atol=1e-9, rtol=0)


def test_the_mean_of_two_contact_modes_asks_for_a_labelled_force_only_under_spring_force():
    """Before contact (k_max, no offset) and pressing (k_min, 10 N): the midpoint of the two chunks, where
    a denoiser that regresses to the mean lands, is a 5 N press under spring_force and a 40 N one under pose."""
    world_T_current = torch.eye(4, dtype=torch.float64)[None]
    free, pressing = _contact_action(0.0, 3000.0), _contact_action(10.0 / 200.0, 200.0)
    forces = {}
    for encoding in ("pose", "spring_force"):
        modes = [dataset_action_to_model(a, world_T_current, "acp", encoding) for a in (free, pressing)]
        midpoint = 0.5 * (modes[0] + modes[1])
        decoded = model_action_to_absolute(midpoint, world_T_current, "acp", 3000.0, (200.0, 3000.0), encoding)
        forces[encoding] = float(-spring_force_n(decoded)[0, 0, 2])  # pressing down, world -z
    assert forces["spring_force"] == pytest.approx(5.0)
    assert forces["pose"] == pytest.approx(1600.0 * 0.025) and forces["pose"] > 10.0


def test_relative_action_bounds_cover_every_training_chunk():
    config = tiny_config("acp")
    rng = np.random.default_rng(0)
    n = 30
    episode = np.repeat([0, 1], n // 2)
    frame = np.tile(np.arange(n // 2), 2)
    poses = np_matrix_to_pose9(_random_transforms(n, seed=4).numpy())
    state = np.zeros((n, 22))
    state[:, :9] = poses
    action = np.concatenate([poses, poses, rng.uniform(200, 3000, (n, 1)), rng.uniform(0, 0.1, (n, 1)), rng.uniform(0, 9, (n, 1))], axis=1)
    low, high = relative_action_bounds(config, action, state, episode, frame)
    assert low.shape == high.shape == (21,)
    # Every (anchor, chunk step) pair within an episode, chunk indices clamped at the episode ends.
    for t in range(n):
        start = 0 if episode[t] == 0 else n // 2
        for offset in config.action_delta_indices:
            j = int(np.clip(t + offset, start, start + n // 2 - 1))
            rel = np_matrix_to_pose9(np_relative_pose(np_pose9_to_matrix(poses[t]), np_pose9_to_matrix(poses[j])))
            assert np.all(rel[:3] >= low[:3] - 1e-9) and np.all(rel[:3] <= high[:3] + 1e-9)
    assert low[18] >= 200 and high[18] <= 3000 and high[20] <= 9


def test_stiffness_labels_outside_the_policy_range_are_refused_with_the_flags_to_set():
    from lerobot_policy_acp_umift.modeling_acp_umift import check_stiffness_labels_in_range

    config = tiny_config("acp")
    low, high = np.zeros(21), np.ones(21)
    low[18], high[18] = 200.0, 3000.0  # the default label constants (SPEC 5, UMI-FT public code)
    check_stiffness_labels_in_range(config, low, high)
    high[18] = 5000.0  # labelled with the ACP paper's k_max: clipped to 3000 at inference otherwise
    with pytest.raises(ValueError, match=r"span \[200, 5000\] N/m.*--policy.k_max_n_per_m=5000"):
        check_stiffness_labels_in_range(config, low, high)
    dp_force = tiny_config("dp_force")  # no stiffness output: nothing to compare
    width = len(dp_force.model_action_names)
    check_stiffness_labels_in_range(dp_force, np.full(width, -1e6), np.full(width, 1e6))


def test_pose_history_bounds_are_tight_on_every_past_pose_and_normalise_them_to_unit_range():
    from lerobot_policy_acp_umift.modeling_acp_umift import pose_history_normalizer, relative_pose_history_bounds

    config = tiny_config("acp")
    n = 30
    episode = np.repeat([0, 1], n // 2)
    frame = np.tile(np.arange(n // 2), 2)
    state = np.zeros((n, 22))
    state[:, :9] = np_matrix_to_pose9(_random_transforms(n, seed=5).numpy())
    low, high = relative_pose_history_bounds(config, state, episode, frame)
    assert low.shape == high.shape == (9 * config.n_obs_steps,)
    # The last entry is the current pose relative to itself: zero translation, identity rotation rows.
    np.testing.assert_allclose(low[-9:], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-9)
    # Each past translation is reached by some anchor (tight) and lies inside the bounds.
    seen = []
    for t in range(n):
        start = 0 if episode[t] == 0 else n // 2
        j = int(np.clip(t + config.observation_delta_indices[0], start, start + n // 2 - 1))
        seen.append(np_matrix_to_pose9(np_relative_pose(np_pose9_to_matrix(state[t, :9]), np_pose9_to_matrix(state[j, :9]))))
    seen = np.array(seen)
    np.testing.assert_allclose(seen[:, :3].min(axis=0), low[:3], atol=1e-9)
    np.testing.assert_allclose(seen[:, :3].max(axis=0), high[:3], atol=1e-9)
    normalizer = pose_history_normalizer(config)
    normalizer.set_bounds(low, high)
    flat = torch.as_tensor(np.concatenate([seen, np.tile(low[-9:], (n, 1))], axis=1), dtype=torch.float32)
    normalised = normalizer.normalize(flat)
    assert normalised[:, :3].min() == pytest.approx(-1.0, abs=1e-5) and normalised[:, :3].max() == pytest.approx(1.0, abs=1e-5)
    torch.testing.assert_close(normalised[:, 3:9], flat[:, 3:9])  # rotation rows pass through
