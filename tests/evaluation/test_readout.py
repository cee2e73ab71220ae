"""evaluation/readout: the TCP-frame motion and the episode-grouped ridge readout behind `umift probe-encoder`."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.evaluation.readout import grouped_ridge_r2, median_feature_spread, tcp_frame_motion
from lerobot_umift.geometry import make_transform
from lerobot_umift.geometry.se3 import rot_z


def test_motion_is_expressed_in_the_tcp_frame_of_now():
    # a TCP turned 90 deg about z that moves 1 cm along world +y has moved along its own +x
    now = make_transform(rot_z(np.pi / 2), [0.5, 0.0, 0.2])[None]
    later = make_transform(rot_z(np.pi / 2), [0.5, 0.01, 0.19])[None]
    assert np.allclose(tcp_frame_motion(now, later), [[0.01, 0.0, -0.01]])
    assert np.allclose(tcp_frame_motion(now, now), 0.0)


def test_a_linear_target_is_read_out_and_noise_is_not():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(300, 8))
    groups = np.repeat(np.arange(30), 10)
    weights = rng.normal(size=(8, 2))
    targets = np.c_[features @ weights[:, :1], rng.normal(size=(300, 1))]
    r2, penalty = grouped_ridge_r2(features, targets, groups)
    assert r2[0] > 0.99 and r2[1] < 0.05
    assert penalty in (0.1, 1.0, 10.0, 100.0, 1000.0)


def test_whole_episodes_are_held_out_so_recognising_an_episode_does_not_pass():
    # the target is a per-episode constant and the features name the episode: within an episode the
    # readout would be perfect, across episodes there is nothing to learn
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(20), 5)
    features = np.eye(20)[groups] + 0.01 * rng.normal(size=(100, 20))
    targets = rng.normal(size=20)[groups][:, None]
    r2, _ = grouped_ridge_r2(features, targets, groups)
    assert r2[0] < 0.1


def test_bad_shapes_and_a_single_episode_are_refused():
    with pytest.raises(ValueError, match="at least 2 episodes"):
        grouped_ridge_r2(np.zeros((4, 2)), np.zeros((4, 1)), np.zeros(4))
    with pytest.raises(ValueError, match="must agree"):
        grouped_ridge_r2(np.zeros((4, 2)), np.zeros((3, 1)), np.arange(4))


def test_feature_spread_is_the_median_column_spread_and_ignores_the_offset():
    rng = np.random.default_rng(0)
    scales = np.array([1e-3, 2e-3, 5.0])
    features = 0.7 + rng.standard_normal((4000, 3)) * scales  # a large common offset, small spreads
    assert median_feature_spread(features) == pytest.approx(2e-3, rel=0.05)
    assert median_feature_spread(np.ones((5, 4))) == 0.0
    with pytest.raises(ValueError, match="N >= 2"):
        median_feature_spread(np.ones((1, 4)))
