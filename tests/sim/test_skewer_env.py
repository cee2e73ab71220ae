"""SkewerZucchini-v0: gym contract, puncture gating, slip/rotation detection, scenarios, determinism, expert."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_umift.geometry import rotation_to_quaternion
from lerobot_umift.geometry.se3 import rot_y
from lerobot_umift.sim.env import UmiftEnv, acp_action
from lerobot_umift.sim.experts import SkewerExpert, SkewerExpertConfig, run_episode
from lerobot_umift.sim.tasks.skewer import (
    MAX_ROTATION_DEG,
    SCENARIO_GEOMETRY,
    SLICE_RADIUS_M,
    SPIKE_RADIUS_M,
    START_HEIGHT_ABOVE_TIP_M,
    TABLE_TOP_Z_M,
    SkewerZucchiniTask,
    is_face_contact,
)

TASK = "SkewerZucchini-v0"


@pytest.fixture()
def skewer_env():
    env = UmiftEnv(TASK, cameras=False)
    yield env
    env.close()


def run_expert(env, seed: int, max_steps: int | None = None, infos: list | None = None, **config):
    expert = SkewerExpert(SkewerExpertConfig(**config) if config else None, seed=seed)
    return run_episode(env, expert, seed=seed, max_steps=max_steps, infos=infos)


@pytest.mark.parametrize("scenario", SkewerZucchiniTask.scenarios)
def test_check_env_passes(scenario):
    env = UmiftEnv(TASK, scenario=scenario, observation_height=32, observation_width=32, visualization_height=48, visualization_width=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=False)
    env.close()


def test_slice_starts_between_the_fingers_and_is_handed_over_only_when_squeezed(skewer_env):
    env = skewer_env
    env.reset(seed=2)
    task = env.task_impl
    assert not task.handed_over and env.sim.data.eq_active[task.handover_eq]
    pose = env.backend.tcp_pose()
    env.step(acp_action(pose, pose, 3000.0, 0.044, 0.0))  # fingers stay open: the hand-over weld still holds it
    assert not task.handed_over and task.pad_forces_n.max() == 0.0
    for _ in range(5):
        _, _, _, _, info = env.step(acp_action(pose, pose, 3000.0, 0.038, 15.0))
    assert task.handed_over and not env.sim.data.eq_active[task.handover_eq]
    assert task.pad_forces_n.min() > 10.0 and info["slice_grasped"]
    # held by friction alone: a second of holding still does not move it
    for _ in range(10):
        _, _, terminated, _, info = env.step(acp_action(pose, pose, 3000.0, 0.038, 15.0))
    assert not terminated and info["slice_slip_m"] < 0.001


def test_opening_the_fingers_drops_the_slice(skewer_env):
    env = skewer_env
    env.reset(seed=0)
    pose = env.backend.tcp_pose()
    info = {}
    for _ in range(30):
        _, _, terminated, _, info = env.step(acp_action(pose, pose, 3000.0, 0.08, 0.0))
        if terminated:
            break
    assert info["failure"] in ("slice_dropped", "slice_slipped") and not info["is_success"]


def test_info_says_where_the_slice_is_against_the_spike(skewer_env):
    _, start = skewer_env.reset(seed=4)
    # the start height is the home pose's: above the tip by the nominal height, less the table's jitter
    table_dz = skewer_env.task_impl.table_top_z - TABLE_TOP_Z_M
    assert start["slice_bottom_above_tip_m"] == pytest.approx(START_HEIGHT_ABOVE_TIP_M - table_dz, abs=0.001)
    assert 0.0 < start["slice_axis_offset_m"] < math.hypot(0.04, 0.04) + 0.006  # the start is drawn within 4 cm of the tip
    infos = []
    end = run_expert(skewer_env, seed=4, infos=infos)
    assert end["is_success"]
    assert end["slice_axis_offset_m"] < 0.25 * SLICE_RADIUS_M  # the spike went through near the centre
    # past the tip, the bottom face is as far below it as the slice has slid down the spike
    assert end["slice_bottom_above_tip_m"] == pytest.approx(-end["penetration_m"], abs=0.001)
    # the rollout's progress line: where the slice came down on the tip, how far the spike went in
    down = next(info for info in infos if info["slice_bottom_above_tip_m"] <= 0.0)
    assert SkewerZucchiniTask.progress(infos) == (f"down to the tip {down['slice_axis_offset_m'] * 1e3:.1f} mm off the spike's "
                                                  f"axis; spike in {end['penetration_m'] * 1e3:.1f} mm")
    assert down["slice_axis_offset_m"] < 0.25 * SLICE_RADIUS_M


def test_progress_of_a_slice_that_never_came_down_to_the_tip():
    def info(above_mm: float, offset_mm: float) -> dict:
        return {"slice_bottom_above_tip_m": above_mm / 1e3, "slice_axis_offset_m": offset_mm / 1e3, "penetration_m": 0.0}

    infos = [info(70, 30), info(12.5, 41), info(20, 22)]
    assert SkewerZucchiniTask.progress(infos) == ("never down to the tip: lowest 12.5 mm above it, 41.0 mm off the spike's "
                                                  "axis; spike in 0.0 mm")
    assert SkewerZucchiniTask.progress([]) == ""


def test_puncture_only_above_the_threshold_force():
    env = UmiftEnv(TASK, cameras=False)
    threshold = SCENARIO_GEOMETRY["normal"].puncture_force_n
    below = run_expert(env, seed=3, max_steps=60, push_margin_range_n=(-5.0, -5.0))
    assert not below["punctured"] and below["penetration_m"] == 0.0
    assert 0.6 * threshold < below["max_spike_force_n"] < threshold
    above = run_expert(env, seed=3, push_margin_range_n=(6.0, 6.0))
    assert above["punctured"] and above["is_success"]
    assert above["max_spike_force_n"] >= threshold and above["max_face_force_n"] >= threshold  # the tip on the face
    env.close()


def test_only_contacts_on_the_bottom_face_inside_the_rim_are_face_contacts():
    t = 0.01
    assert is_face_contact(np.array([0.0, 0.0, -t / 2]), t)
    assert is_face_contact(np.array([SLICE_RADIUS_M - SPIKE_RADIUS_M - 1e-4, 0.0, -t / 2]), t)
    assert not is_face_contact(np.array([SLICE_RADIUS_M - SPIKE_RADIUS_M + 1e-4, 0.0, -t / 2]), t)  # the tip would break out
    assert not is_face_contact(np.array([0.0, SLICE_RADIUS_M, 0.0]), t)  # the rim, at mid-height
    assert not is_face_contact(np.array([0.0, 0.0, t / 2]), t)  # the top face


def _move_slice(env, goal, steps, stiffness=3000.0, push=(0.0, 0.0, 0.0)):
    """Servo the held slice's centre to ``goal`` in ``steps`` env steps, the virtual target ``push`` past it."""
    start = env.backend.tcp_pose()
    delta = goal - env.privileged_state()["world_T_slice"][:3, 3]
    info = {}
    for k in range(1, steps + 1):
        reference = start.copy()
        reference[:3, 3] += delta * k / steps
        virtual = reference.copy()
        virtual[:3, 3] += push
        _, _, terminated, truncated, info = env.step(acp_action(reference, virtual, stiffness, 0.038, 15.0))
        if terminated or truncated:
            break
    return info


def test_pressing_the_rim_on_the_shaft_beside_the_spike_does_not_skewer(skewer_env):
    """A slice brought down beside the spike and pushed sideways into its shaft, past the puncture force."""
    env = skewer_env
    env.reset(seed=2)
    task = env.task_impl
    pose = env.backend.tcp_pose()
    for _ in range(5):  # squeeze: the hand-over
        env.step(acp_action(pose, pose, 3000.0, 0.038, 15.0))
    centre_z = task.spike_tip[2] - 0.025 + task.geometry.thickness_m / 2  # the bottom face 25 mm below the tip
    beside = np.array([task.spike_tip[0] + 0.030, task.spike_tip[1], centre_z])
    _move_slice(env, np.array([beside[0], beside[1], env.privileged_state()["world_T_slice"][2, 3]]), 10)
    info = _move_slice(env, beside, 10)
    assert info["max_spike_force_n"] == 0.0 and info["slice_bottom_above_tip_m"] < -0.02  # below the tip, not touching
    info = _move_slice(env, beside - [0.012, 0.0, 0.0], 10, stiffness=2000.0, push=np.array([-0.02, 0.0, 0.0]))
    assert info["max_spike_force_n"] > SCENARIO_GEOMETRY["normal"].puncture_force_n  # the rim pressed hard on the shaft
    assert info["max_face_force_n"] == 0.0
    assert not info["punctured"] and not info["is_success"]
    assert info["slice_axis_offset_m"] > SLICE_RADIUS_M  # pushed aside, still beside the spike


def test_thicker_slice_needs_more_force_than_normal():
    push = {"push_margin_range_n": (3.0, 3.0)}  # 18 N: enough for 1 cm, not for 2 cm (22 N)
    normal = UmiftEnv(TASK, scenario="normal", cameras=False)
    thicker = UmiftEnv(TASK, scenario="thicker", cameras=False)
    assert run_expert(normal, seed=4, **push)["punctured"]
    # the expert adds its margin to the scenario's threshold: ask thicker for 18 N explicitly
    info = run_expert(thicker, seed=4, max_steps=60, push_margin_range_n=(18.0 - 22.0, 18.0 - 22.0))
    assert not info["punctured"] and info["max_spike_force_n"] < SCENARIO_GEOMETRY["thicker"].puncture_force_n
    normal.close()
    thicker.close()


def test_position_only_grasp_slips_under_the_spike_force(skewer_env):
    firm = run_expert(skewer_env, seed=5)
    weak = run_expert(skewer_env, seed=5, grasp_force_override_n=0.0)
    assert firm["is_success"] and firm["slice_slip_m"] < 0.004
    assert not weak["is_success"] and weak["failure"] in ("slice_slipped", "slice_dropped")
    assert weak["max_slice_rotation_deg"] > firm["max_slice_rotation_deg"] or weak["slice_slip_m"] > 0.01


def test_off_centre_push_turns_a_weak_grasp_but_not_a_firm_one(skewer_env):
    # the spike 12 mm beside the grasp line: its force is a torque about the grasp axis
    weak = run_expert(skewer_env, seed=0, grasp_force_range_n=(6.0, 6.0), aim_offset_m=(0.012, 0.0))
    firm = run_expert(skewer_env, seed=0, grasp_force_range_n=(18.0, 18.0), aim_offset_m=(0.012, 0.0))
    assert weak["failure"] == "slice_rotated" and weak["max_slice_rotation_deg"] >= MAX_ROTATION_DEG
    assert firm["is_success"] and firm["max_slice_rotation_deg"] < 15.0


def test_rotation_in_the_grasp_is_measured_and_ends_the_episode(skewer_env):
    env = skewer_env
    env.reset(seed=1)
    task = env.task_impl
    pose = env.backend.tcp_pose()
    for _ in range(5):
        _, _, _, _, info = env.step(acp_action(pose, pose, 3000.0, 0.038, 15.0))
    assert info["slice_rotation_deg"] < 1.0
    # turn the slice about the grasp axis (TCP y) in place, as a torque it could not hold would
    world_T_tcp = env.backend.tcp_pose()
    world_R_slice = env.sim.data.xmat[task.slice_body].reshape(3, 3)
    turned = world_T_tcp[:3, :3] @ rot_y(math.radians(50.0)) @ world_T_tcp[:3, :3].T @ world_R_slice
    q = task.slice_qpos
    env.sim.data.qpos[q + 3 : q + 7] = rotation_to_quaternion(turned)
    env.sim.forward()
    status = task.evaluate(env.sim)
    assert status.info["slice_rotation_deg"] == pytest.approx(50.0, abs=1.0)
    assert status.terminated and status.failure == "slice_rotated" and MAX_ROTATION_DEG < 50.0


def test_same_seed_same_episode_different_seed_different_episode(skewer_env):
    def rollout(seed):
        run_expert(skewer_env, seed=seed, max_steps=18)
        return skewer_env.privileged_state()["world_T_slice"].copy(), skewer_env.task_impl.spike_tip.copy()

    a, tip_a = rollout(7)
    b, tip_b = rollout(7)
    _, tip_c = rollout(8)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(tip_a, tip_b)
    assert not np.allclose(tip_a, tip_c)


def test_scenarios_change_slice_and_spike():
    thick = UmiftEnv(TASK, scenario="thicker", cameras=False)
    fork = UmiftEnv(TASK, scenario="fork", cameras=False)
    yellow = UmiftEnv(TASK, scenario="yellow", cameras=False)
    normal = UmiftEnv(TASK, cameras=False)
    slice_size = lambda env: env.sim.model.geom_size[env.task_impl.slice_geom]  # noqa: E731
    assert slice_size(thick)[1] == pytest.approx(2 * slice_size(normal)[1])
    assert len(fork.task_impl.spike_geoms) == 3 and len(normal.task_impl.spike_geoms) == 1
    rgba = lambda env: env.sim.model.geom_rgba[env.task_impl.slice_geom][:3]  # noqa: E731
    assert not np.allclose(rgba(yellow), rgba(normal))
    for env in (thick, fork, yellow, normal):
        env.close()


@pytest.mark.slow
def test_expert_skewers_normal_in_90_percent_of_50_seeds(skewer_env):
    successes = sum(bool(run_expert(skewer_env, seed=seed)["is_success"]) for seed in range(50))
    assert successes >= 45


def test_lerobot_env_factory_with_env_task_runs_the_expert_to_success():
    import lerobot_env_umift  # noqa: F401 - registers --env.type=umift
    from lerobot.envs.factory import make_env, make_env_config
    from lerobot.envs.utils import preprocess_observation

    config = make_env_config("umift", task=TASK, scenario="yellow", scene="wild_01", observation_height=32, observation_width=32)
    assert config.gym_id == "gym_umift/SkewerZucchini-v0"
    vec = make_env(config, n_envs=1)["umift"][0]
    observation, _ = vec.reset(seed=[3])
    assert preprocess_observation(observation)["observation.state"].shape == (1, 22)
    expert = SkewerExpert(seed=3)
    expert.reset(vec.envs[0])
    for _ in range(SkewerZucchiniTask.max_episode_steps):
        observation, _, terminated, truncated, info = vec.step(expert.act()[None])
        if terminated[0] or truncated[0]:
            break
    assert bool(np.asarray(info["final_info"]["is_success"])[0])
    vec.close()


def test_discrimination_rates_position_only_grasp_fails():
    from lerobot_umift.sim.discrimination import skewer_rates

    expert, weak = skewer_rates(range(3))
    assert expert.successes == 3 and weak.successes == 0
    assert set(weak.failures) <= {"slice_slipped", "slice_dropped", "slice_rotated"}


def test_sim_discrimination_command_prints_the_rates(capsys):
    from lerobot_umift.cli import main

    assert main(["sim-discrimination", "--task", "SkewerZucchini-v0", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    lines = {line.split("  ")[1].strip(): line for line in out.splitlines() if line.startswith("  ")}
    assert "2/2" in lines["expert (grasp force regulated)"]
    assert "0/2" in lines["position-only grasp (grasp force target 0)"]
