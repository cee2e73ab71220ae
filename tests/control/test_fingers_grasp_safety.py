"""Finger wrench fusion at the TCP, the grasp-force loop and the safety monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_umift.control.fingers import FingerGeometry, SensorMount
from lerobot_umift.control.grasp import GraspForceConfig, GraspForceController
from lerobot_umift.control.safety import SafetyConfig, SafetyMonitor


def test_squeeze_cancels_at_the_tcp_and_reads_as_grasp_force():
    geometry = FingerGeometry()
    # An object squeezed with 10 N pushes each pad outward: along -z of each sensor (z points at the object).
    squeeze = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    assert np.allclose(geometry.wrench_tcp(squeeze, squeeze, width_m=0.04), 0.0, atol=1e-12)
    assert np.isclose(geometry.grasp_force_n(squeeze, squeeze), 10.0)


def test_sensor_positions_follow_the_width():
    geometry = FingerGeometry()
    assert np.allclose(geometry.left.tcp_T_sensor(0.08)[:3, 3], [0.0, 0.04, 0.0])
    assert np.allclose(geometry.right.tcp_T_sensor(0.08)[:3, 3], [0.0, -0.04, 0.0])
    # Left sensor z points at the object: towards -y in the TCP frame.
    assert np.allclose(geometry.left.tcp_T_sensor(0.08)[:3, 2], [0.0, -1.0, 0.0])
    assert np.allclose(geometry.right.tcp_T_sensor(0.08)[:3, 2], [0.0, 1.0, 0.0])


def test_contact_at_the_fingertips_adds_up_with_lever_arms():
    geometry = FingerGeometry()
    width = 0.06
    # Pushing the gripper down onto a table: each pad feels 3 N along TCP -z (up into the gripper: external force +... )
    # Express a TCP-frame force (0, 0, -3) in each sensor frame and check the fused result by hand.
    force_tcp = np.array([0.0, 0.0, -3.0])
    left_R = geometry.left.tcp_T_sensor(width)[:3, :3]
    right_R = geometry.right.tcp_T_sensor(width)[:3, :3]
    left = np.concatenate([left_R.T @ force_tcp, np.zeros(3)])
    right = np.concatenate([right_R.T @ force_tcp, np.zeros(3)])
    fused = geometry.wrench_tcp(left, right, width)
    # Forces add; the moments p x f of the two pads (+-0.03 m along y) cancel.
    assert np.allclose(fused, [0, 0, -6.0, 0, 0, 0], atol=1e-12)
    # Only the left pad loaded: torque = (0, 0.03, 0) x (0, 0, -3) = (-0.09, 0, 0).
    assert np.allclose(geometry.wrench_tcp(left, np.zeros(6), width), [0, 0, -3.0, -0.09, 0, 0], atol=1e-12)


def test_batched_fusion():
    geometry = FingerGeometry()
    rng = np.random.default_rng(3)
    left, right, widths = rng.normal(size=(7, 6)), rng.normal(size=(7, 6)), rng.uniform(0, 0.1, 7)
    batched = geometry.wrench_tcp(left, right, widths)
    for i in range(7):
        assert np.allclose(batched[i], geometry.wrench_tcp(left[i], right[i], widths[i]))


def test_public_pipeline_geometry_matches_spec_numbers():
    geometry = FingerGeometry.public_pipeline()
    assert np.allclose(geometry.left.tcp_T_sensor(0.02)[:3, 3], [0.166, -0.081, 0.01])
    assert np.allclose(geometry.right.tcp_T_sensor(0.02)[:3, 3], [0.166, 0.081, 0.01])


@pytest.mark.parametrize("geometry", [FingerGeometry(), FingerGeometry.public_pipeline()], ids=["umift", "public"])
def test_a_pure_squeeze_reads_as_grasp_force_and_adds_nothing_at_the_tcp(geometry):
    """Equal compression on both pads: the grasp force is its size and the fused TCP wrench is zero."""
    squeeze = np.zeros(6)
    squeeze[geometry.grasp_axis_index] = 10.0 * geometry.compression_sign  # 10 N of compression, as each sensor reads it
    assert np.isclose(geometry.grasp_force_n(squeeze, squeeze), 10.0)
    for width in (0.0, 0.04, 0.09):
        np.testing.assert_allclose(geometry.wrench_tcp(squeeze, squeeze, width), np.zeros(6), atol=1e-9)


def test_a_geometry_whose_grasp_axes_do_not_face_each_other_is_refused():
    public = FingerGeometry.public_pipeline()
    with pytest.raises(ValueError, match="do not face each other.*fix grasp_axis_index"):
        FingerGeometry(left=public.left, right=public.right, grasp_axis_index=2)  # both sensors' z point along -x


def test_the_loop_refuses_a_safety_axis_other_than_the_geometry_grasp_axis():
    from lerobot_umift.control.loop import ComplianceLoopConfig

    with pytest.raises(ValueError, match=r"safety.grasp_axis_index \(2\) differs from geometry.grasp_axis_index \(1\)"):
        ComplianceLoopConfig(geometry=FingerGeometry.public_pipeline())
    ComplianceLoopConfig(geometry=FingerGeometry.public_pipeline(), safety=SafetyConfig(grasp_axis_index=1))


def test_sensor_mount_rejects_a_non_rotation():
    with pytest.raises(ValueError, match="tcp_R_sensor"):
        SensorMount(np.diag([1.0, 1.0, -1.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="grasp_axis_index"):
        FingerGeometry(grasp_axis_index=4)


def test_grasp_loop_closes_until_the_force_is_reached():
    controller = GraspForceController()
    # Holding an object at 40 mm with 2 N of a 10 N target: close (negative opening speed) at Kf * 8 N.
    assert np.isclose(controller.velocity_mm_s(40.0, 40.0, 10.0, 2.0), -3.0 * 8.0)
    # At the force target and width target: stand still.
    assert controller.velocity_mm_s(40.0, 40.0, 10.0, 10.0) == 0.0
    # Free space, open towards the width target: Kp * error.
    assert np.isclose(controller.velocity_mm_s(80.0, 60.0, 0.0, 0.0), 5.0 * 20.0)


def test_grasp_loop_respects_limits():
    controller = GraspForceController(GraspForceConfig(max_speed_mm_s=50.0))
    assert controller.velocity_mm_s(110.0, 0.0, 0.0, 0.0) == 50.0
    assert controller.velocity_mm_s(0.0, 0.0, 80.0, 0.0) == 0.0  # already closed: no further closing
    assert controller.velocity_mm_s(200.0, 110.0, 0.0, 0.0) == 0.0  # fully open
    # Force targets above the gripper's limit are clipped to it (80 N).
    assert np.isclose(GraspForceController().velocity_mm_s(40.0, 40.0, 500.0, 80.0), 0.0)


def test_grasp_loop_rejects_nan():
    controller = GraspForceController()
    with pytest.raises(ValueError, match="finite"):
        controller.velocity_mm_s(math.nan, 40.0, 0.0, 0.0)
    assert controller.rejected_inputs == 1


def test_grasp_config_validation():
    with pytest.raises(ValueError, match="rate_hz"):
        GraspForceConfig(rate_hz=0.0)
    with pytest.raises(ValueError, match="min_width_mm"):
        GraspForceConfig(min_width_mm=120.0)


def test_safety_thresholds_per_axis():
    monitor = SafetyMonitor()
    assert monitor.check(np.array([19.0, -19.0, -24.0, 0.4, 0, 0]), np.zeros(6)) is None
    event = monitor.check(np.zeros(6), np.array([0.0, 0.0, -26.0, 0, 0, 0]), time_s=1.5)
    assert event is not None and event.finger == "right" and event.axis == "fz" and event.limit == 25.0
    assert "exceeds the 25 N safety limit" in event.describe()
    event = monitor.check(np.array([20.5, 0, 0, 0, 0, 0]), np.zeros(6))
    assert event.axis == "fx" and event.limit == 20.0
    assert monitor.tripped.axis == "fz"  # the first event is kept until clear()
    monitor.clear()
    assert monitor.tripped is None


def test_safety_lightbulb_limit_and_nan():
    monitor = SafetyMonitor(SafetyConfig(grasp_axis_limit_n=50.0))
    assert monitor.check(np.array([0, 0, -45.0, 0, 0, 0]), np.zeros(6)) is None
    event = monitor.check(np.array([0, np.nan, 0, 0, 0, 0]), np.zeros(6))
    assert event is not None and event.axis == "fy" and "NaN" in event.describe()


def test_safety_config_validation():
    with pytest.raises(ValueError, match="other_force_limit_n"):
        SafetyConfig(other_force_limit_n=0.0)
    with pytest.raises(ValueError, match="grasp_axis_limit_n must be finite"):
        SafetyConfig(grasp_axis_limit_n=math.inf)  # a force limit is never switched off
    SafetyConfig(torque_limit_nm=math.inf)  # the paper sets no torque limit


def test_safety_flags_an_infinite_reading_and_refuses_a_wrong_sized_wrench():
    monitor = SafetyMonitor()  # torque limit inf: inf <= inf, so only the finiteness check catches it
    event = monitor.check(np.zeros(6), np.array([0, 0, 0, np.inf, 0, 0]))
    assert event is not None and event.finger == "right" and event.axis == "tx" and "is +inf: sensor fault" in event.describe()
    with pytest.raises(ValueError, match="left wrench must have 6 values"):
        monitor.check(np.zeros(7), np.zeros(5))  # 12 values in all: the shape of the pair alone would pass


def test_cached_fusion_matches_the_batched_formula_and_follows_the_width():
    from lerobot_umift.control.fingers import WrenchFusion

    geometry = FingerGeometry()
    fusion = WrenchFusion(geometry)
    rng = np.random.default_rng(5)
    for width in (0.02, 0.02, 0.09, 0.0):
        left, right = rng.normal(size=6), rng.normal(size=6)
        assert np.allclose(fusion(left, right, width), geometry.wrench_tcp(left, right, width), atol=1e-12)
