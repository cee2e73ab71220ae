"""CompliantArm on the point-mass backend: action gates, workspace, lockstep and threaded runners, safety."""

from __future__ import annotations

import time

import numpy as np
import pytest

from lerobot_umift.control.point_mass_backend import PointMassBackend
from lerobot_umift.control.plant import SpringWall
from lerobot_umift.control.safety import SafetyThresholdExceeded
from lerobot_umift.deploy.arm import CompliantArm, CompliantArmConfig, WorkspaceBox
from lerobot_umift.geometry import make_transform, matrix_to_pose9


def acp(reference_xyz, virtual_xyz, k=1000.0, width=0.05, force=0.0):
    return np.concatenate(
        [matrix_to_pose9(make_transform(translation=reference_xyz)), matrix_to_pose9(make_transform(translation=virtual_xyz)), [k, width, force]]
    )


def make_arm(wall=None, start=(0.3, 0.0, 0.3), **config):
    backend = PointMassBackend(wall, make_transform(translation=start))
    arm = CompliantArm(backend, camera=None, config=CompliantArmConfig(**config), runner_mode="lockstep")
    arm.connect()
    return arm, backend


def test_lockstep_runs_one_policy_period_per_action_at_500_hz():
    arm, backend = make_arm()
    for _ in range(10):
        arm.act(acp([0.32, 0.0, 0.3], [0.32, 0.0, 0.3]))
    assert backend.time_s == pytest.approx(1.0)
    assert arm.loop.timing.achieved_rate_hz == pytest.approx(500.0, rel=0.05)
    assert backend.plant.world_T_body[0, 3] == pytest.approx(0.32, abs=1e-3)


def test_contact_force_tracks_the_commanded_stiffness():
    wall = SpringWall(normal=(0.0, 0.0, 1.0), surface_point_m=(0.0, 0.0, 0.2), stiffness_n_per_m=8000.0)
    for k in (300.0, 1500.0):
        arm, backend = make_arm(wall, start=(0.3, 0.0, 0.201))
        for _ in range(30):
            arm.act(acp([0.3, 0.0, 0.2], [0.3, 0.0, 0.19], k=k))
        z = backend.plant.world_T_body[2, 3]
        force = wall.stiffness_n_per_m * (0.2 - z)
        assert force == pytest.approx(k * (z - 0.19), rel=0.05)
        assert arm.observe()["state"][10:22].any()  # the sensors saw the contact


def test_bad_actions_are_refused_and_the_last_safe_target_held():
    arm, backend = make_arm()
    safe = acp([0.31, 0.0, 0.3], [0.31, 0.0, 0.3])
    arm.act(safe)
    bad_nan = safe.copy()
    bad_nan[0] = np.nan
    bad_k = safe.copy()
    bad_k[18] = 50_000.0
    for bad in (bad_nan, bad_k, safe[:10]):
        executed = arm.act(bad)
        assert np.array_equal(executed, safe)
    assert arm.rejected_actions == 3
    for _ in range(10):
        arm.act(bad_nan)
    assert backend.plant.world_T_body[0, 3] == pytest.approx(0.31, abs=1e-3)


@pytest.mark.parametrize("action_mode", ["acp", "position"])
def test_a_refused_first_action_reports_the_hold_it_executed(action_mode):
    """What act() returns is what LeRobot records as executed: before any safe action, the start pose held."""
    arm, backend = make_arm(start=(0.3, 0.0, 0.3), action_mode=action_mode)
    executed = arm.act(np.full(arm.config.action_dim, np.nan))
    assert arm.rejected_actions == 1 and np.all(np.isfinite(executed))
    np.testing.assert_allclose(executed[:3], [0.3, 0.0, 0.3])  # pose9 starts with the position
    assert executed[-1 if action_mode == "position" else -2] == pytest.approx(backend.gripper_width_m)
    executed_targets = arm._targets(executed)  # a valid action, holding where the arm is
    np.testing.assert_allclose(executed_targets.world_T_reference, backend.plant.world_T_body, atol=1e-6)


def test_targets_outside_the_workspace_are_clipped():
    arm, backend = make_arm(workspace=WorkspaceBox(min_m=(0.0, -0.5, 0.1), max_m=(0.5, 0.5, 0.8)))
    for _ in range(20):
        arm.act(acp([0.9, 0.0, 0.3], [0.9, 0.0, 0.3], k=3000.0))
    assert arm.clipped_targets == 20
    assert backend.plant.world_T_body[0, 3] == pytest.approx(0.5, abs=2e-3)


def test_a_press_at_the_box_floor_keeps_the_force_it_asks_for():
    """A press 1 cm into a table at z = 3 cm ends 1 cm under the default box floor (z = 0): the virtual
    target is where the spring pulls to, not where the TCP goes, so the force stays k x offset."""
    wall = SpringWall(normal=(0.0, 0.0, 1.0), surface_point_m=(0.0, 0.0, 0.03), stiffness_n_per_m=10_000.0)
    arm, backend = make_arm(wall, start=(0.5, 0.0, 0.031))
    for _ in range(30):
        arm.act(acp([0.5, 0.0, 0.03], [0.5, 0.0, -0.01], k=200.0))
    assert arm.clipped_targets == 0
    assert backend.plant.wrench_world()[2] == pytest.approx(200.0 * 0.04, rel=0.05)


def test_a_clipped_reference_carries_its_virtual_target_and_stiffness_with_it():
    arm, _ = make_arm(workspace=WorkspaceBox(min_m=(0.0, -0.5, 0.1), max_m=(0.5, 0.5, 0.8)))
    targets = arm._targets(acp([0.6, 0.0, 0.05], [0.62, 0.0, 0.01], k=200.0))
    clipped = arm._clip_to_workspace(targets)
    np.testing.assert_allclose(clipped.world_T_reference[:3, 3], [0.5, 0.0, 0.1])
    offset = clipped.world_T_virtual[:3, 3] - clipped.world_T_reference[:3, 3]
    np.testing.assert_allclose(offset, [0.02, 0.0, -0.04], atol=1e-12)  # the force asked, unchanged
    np.testing.assert_allclose(clipped.stiffness_world, targets.stiffness_world)  # built around that offset
    assert arm.clipped_targets == 1


def test_a_threshold_crossing_stops_within_one_tick_and_is_raised():
    arm, backend = make_arm()
    arm.act(acp([0.35, 0.0, 0.3], [0.35, 0.0, 0.3], k=3000.0))
    backend.extra_wrench_tcp = np.array([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])
    with pytest.raises(SafetyThresholdExceeded, match="safety limit"):
        arm.act(acp([0.4, 0.0, 0.3], [0.4, 0.0, 0.3], k=3000.0))
    stopped_at = backend.plant.world_T_body.copy()
    assert backend.held
    with pytest.raises(SafetyThresholdExceeded):
        arm.act(acp([0.4, 0.0, 0.3], [0.4, 0.0, 0.3], k=3000.0))
    assert np.array_equal(backend.plant.world_T_body, stopped_at)


def test_threaded_runner_paced_in_wall_clock():
    backend = PointMassBackend(None, make_transform(translation=(0.3, 0.0, 0.3)))
    arm = CompliantArm(backend, camera=None, runner_mode="thread", pace_wall_clock=True)
    arm.connect()
    try:
        arm.act(acp([0.32, 0.0, 0.3], [0.32, 0.0, 0.3], k=2000.0))
        time.sleep(1.0)
        timing = arm.timing()
    finally:
        arm.disconnect()
    # The grid keeps it from running fast, never above 500 Hz; how far below depends on the machine's load
    # (benchmarks measure that), so the floor only says the thread kept ticking through the second.
    assert 50.0 < timing["wall_rate_hz"] <= 505.0
    assert backend.plant.world_T_body[0, 3] == pytest.approx(0.32, abs=2e-3)
    assert backend.held  # disconnect holds the arm


def test_force_window_is_the_consumed_stream_at_stride_4():
    arm, backend = make_arm()
    for i in range(3):
        backend.extra_wrench_tcp = np.array([float(i), 0.0, 0.0, 0.0, 0.0, 0.0])
        arm.act(acp([0.3, 0.0, 0.3], [0.3, 0.0, 0.3]))
    _, history = arm.loop.wrench_history()
    window = arm.wrench_window()
    assert window.shape == (32, 12)
    np.testing.assert_allclose(window[-1], history[-1], atol=1e-6)
    np.testing.assert_allclose(window[-2], history[-5], atol=1e-6)
    np.testing.assert_allclose(window[0], history[-1 - 4 * 31], atol=1e-6)


class SleepingBackend(PointMassBackend):
    """A point mass whose tick wait blocks until the test lets it go, as the real arm's rate limiter sleeps."""

    waits_by_sleeping = True

    def __init__(self, *args, **kwargs) -> None:
        import threading

        super().__init__(*args, **kwargs)
        self.in_wait = threading.Event()
        self.release = threading.Event()

    def wait_for_tick(self) -> float:
        self.in_wait.set()
        self.release.wait()
        return super().wait_for_tick()


class PhoneStandIn:
    """A camera that, like the phone, does not render the backend's state."""

    def read(self):
        return np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 0.4, np.float32)


def test_observing_a_real_arm_does_not_wait_for_the_control_thread_s_sleep():
    import threading

    backend = SleepingBackend(None, make_transform(translation=(0.3, 0.0, 0.3)))
    arm = CompliantArm(backend, camera=PhoneStandIn(), config=CompliantArmConfig(), runner_mode="thread")
    arm.connect()
    try:
        assert backend.in_wait.wait(5.0)  # the control thread sleeps to its next tick
        observed = []
        reader = threading.Thread(target=lambda: observed.append(arm.observe()), daemon=True)
        reader.start()
        reader.join(5.0)  # a deadlock guard, not a timing: the sleep never ends until released below
        assert observed, "observe() waited for the control thread's sleep"
        assert observed[0]["state"][:3] == pytest.approx([0.3, 0.0, 0.3], abs=1e-6) and observed[0]["rgb"].shape == (8, 8, 3)
    finally:
        backend.release.set()
        arm.disconnect()
