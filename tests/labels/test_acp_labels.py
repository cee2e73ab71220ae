"""SPEC 5 label rule: hand-computed cases and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.geometry import make_transform, matrix_to_pose9, pose9_to_matrix, rot_x, rot_z
from lerobot_umift.labels import AcpLabelConfig, centred_moving_average, label_episode, stiffness_from_force, virtual_target_pose9
from lerobot_umift.labels.synthetic import finger_wrenches_for

RATE = 360.0


def _streams(wrench_tcp_fn, n_frames=20, fps=10, world_R_tcp=None, grasp_n=0.0):
    """Poses at fps and full-rate finger wrenches whose TCP sum is wrench_tcp_fn(t)."""
    world_R_tcp = np.eye(3) if world_R_tcp is None else world_R_tcp
    frames = np.arange(n_frames) / fps
    samples = np.arange(int(n_frames / fps * RATE)) / RATE
    poses = np.stack([matrix_to_pose9(make_transform(world_R_tcp, [0.3, 0.1 * t, 0.2])) for t in frames])
    pairs = [finger_wrenches_for(wrench_tcp_fn(t), grasp_n, 0.05) for t in samples]
    left = np.stack([p[0] for p in pairs])
    right = np.stack([p[1] for p in pairs])
    return poses, np.full(n_frames, 0.05), left, right, frames, samples


def test_free_space_motion_is_stiff_and_tracks_the_reference():
    poses, width, left, right, frames, samples = _streams(lambda t: np.zeros(6))
    labels = label_episode(poses, width, left, right, frame_times_s=frames, sample_times_s=samples)
    np.testing.assert_allclose(labels.stiffness_n_per_m, 3000.0)
    np.testing.assert_allclose(labels.virtual_pose9, poses, atol=1e-12)
    np.testing.assert_allclose(labels.reference_pose9, poses)


def test_constant_push_gives_offset_f_over_k_in_the_tool_frame():
    # The environment pushes the tool along tool -x with 5 N, so the tool applies f = +5 N along tool x.
    world_R_tcp = rot_z(np.pi / 2) @ rot_x(0.3)
    poses, width, left, right, frames, samples = _streams(
        lambda t: np.array([-5.0, 0.0, 0.0, 0.0, 0.0, 0.0]), world_R_tcp=world_R_tcp, grasp_n=7.0
    )
    labels = label_episode(poses, width, left, right, frame_times_s=frames, sample_times_s=samples)
    k = 3000.0 - 2800.0 * (5.0 - 2.0) / 6.0  # 1600 N/m
    np.testing.assert_allclose(labels.stiffness_n_per_m, k)
    np.testing.assert_allclose(labels.force_tcp_n, np.tile([5.0, 0.0, 0.0], (len(frames), 1)), atol=1e-9)
    world_T_reference = pose9_to_matrix(poses)
    world_T_virtual = pose9_to_matrix(labels.virtual_pose9)
    offset_world = world_T_virtual[:, :3, 3] - world_T_reference[:, :3, 3]
    np.testing.assert_allclose(offset_world, np.tile(world_R_tcp[:, 0] * 5.0 / k, (len(frames), 1)), atol=1e-9)
    np.testing.assert_allclose(world_T_virtual[:, :3, :3], world_T_reference[:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(labels.grasp_force_n, 7.0, atol=1e-9)


def test_stiffness_band_endpoints_and_continuity():
    config = AcpLabelConfig()
    assert stiffness_from_force(np.array(0.0)) == 3000.0
    assert stiffness_from_force(np.array(2.0)) == 3000.0
    assert stiffness_from_force(np.array(8.0)) == 200.0
    assert stiffness_from_force(np.array(50.0)) == 200.0
    forces = np.linspace(0.0, 12.0, 120001)
    k = stiffness_from_force(forces, config)
    assert np.max(np.abs(np.diff(k))) <= 2800.0 / 6.0 * (forces[1] - forces[0]) * (1 + 1e-9)
    assert np.all(np.diff(k) <= 0)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 30.0), st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5))
def test_virtual_offset_is_f_over_k_or_zero(magnitude, azimuth, elevation):
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    force = magnitude * direction
    reference = matrix_to_pose9(make_transform(rot_x(0.7), [0.1, 0.2, 0.3]))
    virtual, k = virtual_target_pose9(reference[None], force[None])
    reference_T_virtual = np.linalg.inv(pose9_to_matrix(reference)) @ pose9_to_matrix(virtual[0])
    expected = np.zeros(3) if magnitude < 2.0 else force / k[0]
    np.testing.assert_allclose(reference_T_virtual[:3, 3], expected, atol=1e-9)
    assert 200.0 <= k[0] <= 3000.0


def test_smoothing_is_a_centred_average_over_200_samples():
    step = np.r_[np.zeros(1000), np.full(1000, 10.0)]
    smoothed = centred_moving_average(step, 200)
    assert smoothed[1000 - 101] == 0.0  # the window does not reach the step yet
    assert smoothed[999] == pytest.approx(10.0 * 100 / 200)  # centred: half the window past the step
    assert smoothed[1100] == 10.0
    np.testing.assert_allclose(centred_moving_average(np.ones(7), 200), 1.0)  # ends use the samples that exist


def test_per_frame_fallback_matches_full_rate_labels_for_a_constant_push():
    poses, width, left, right, frames, samples = _streams(lambda t: np.array([0.0, 0.0, -10.0, 0, 0, 0]))
    per_frame = np.searchsorted(samples, frames)
    full = label_episode(poses, width, left, right, frame_times_s=frames, sample_times_s=samples)
    fallback = label_episode(poses, width, left[per_frame], right[per_frame], frame_times_s=frames)
    np.testing.assert_allclose(fallback.virtual_pose9, full.virtual_pose9, atol=1e-9)
    np.testing.assert_allclose(full.stiffness_n_per_m, 200.0)


def test_per_frame_fallback_smooths_over_the_window_in_time_not_in_samples():
    """A push starting mid-episode: with per-frame wrenches the 0.56 s window spans about 6 frames at 10 fps,
    so free-space frames well before the push stay stiff, as with the full-rate stream."""
    poses, width, left, right, frames, samples = _streams(lambda t: np.array([0.0, 0.0, -10.0 * (t >= 1.5), 0, 0, 0]), n_frames=30)
    per_frame = np.searchsorted(samples, frames)
    full = label_episode(poses, width, left, right, frame_times_s=frames, sample_times_s=samples)
    fallback = label_episode(poses, width, left[per_frame], right[per_frame], frame_times_s=frames)
    for labels in (full, fallback):
        np.testing.assert_allclose(labels.stiffness_n_per_m[:10], 3000.0)  # up to 0.9 s: free space
        np.testing.assert_allclose(labels.stiffness_n_per_m[20:], 200.0)  # from 2.0 s: the full 10 N push
    with pytest.raises(ValueError, match="per-frame wrenches need frame_times_s"):
        label_episode(poses, width, left[per_frame], right[per_frame])  # 200 frames of window would blur it all


def test_acp_action_layout_follows_the_feature_contract():
    from lerobot_umift import features as F

    poses, width, left, right, frames, samples = _streams(lambda t: np.array([0.0, 0.0, -6.0, 0, 0, 0]))
    labels = label_episode(poses, width, left, right, frame_times_s=frames, sample_times_s=samples)
    action = labels.acp_action()
    assert action.shape == (len(frames), F.ACP_ACTION_DIM) and action.dtype == np.float32
    np.testing.assert_allclose(action[:, F.ACP_ACTION_SLICES["stiffness"]][:, 0], labels.stiffness_n_per_m, rtol=1e-6)
    np.testing.assert_allclose(action[:, F.ACP_ACTION_SLICES["virtual_pose9"]], labels.virtual_pose9, atol=1e-6)
    np.testing.assert_allclose(labels.position_action()[:, :9], poses, atol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"k_min_n_per_m": 4000.0}, "k_min_n_per_m"),
        ({"f_low_n": 9.0}, "f_low_n"),
        ({"smoothing_window_samples": 0}, "smoothing_window_samples"),
        ({"k_max_n_per_m": -1.0}, "k_max_n_per_m"),
    ],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        AcpLabelConfig(**kwargs)


def test_nan_wrenches_are_rejected_with_the_fix():
    poses, width, left, right, frames, samples = _streams(lambda t: np.zeros(6))
    left[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        label_episode(poses, width, left, right, frame_times_s=frames, sample_times_s=samples)


def test_geometry_sums_synthetic_finger_wrenches_back():
    wrench = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    left, right = finger_wrenches_for(wrench, 6.0, 0.03)
    geometry = FingerGeometry()
    np.testing.assert_allclose(geometry.wrench_tcp(left, right, 0.03), wrench, atol=1e-12)
    assert geometry.grasp_force_n(left, right) == pytest.approx(6.0)  # the shared load cancels between the opposed pads
